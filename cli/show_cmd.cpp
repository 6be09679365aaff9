// `lockstep show RUN_DIR`: a tabular run's greedy path on the grid, drawn as
// text and as pictures (a heat map of Q per action, the path), from the run's
// newest checkpoint; --json every agent's path, --values every table as CSV.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <vector>

#include "algos/tabular.h"
#include "cli/commands.h"
#include "engine/error.h"
#include "envs/grid_worlds.h"
#include "envs/registry.h"
#include "io/config.h"
#include "io/config_fields.h"
#include "io/png.h"
#include "runner/run_files.h"
#include "runner/session.h"

namespace lockstep::cli {
namespace fs = std::filesystem;
namespace {

std::string path_json(const algos::GreedyPath& p) {
  std::ostringstream out;
  out << "{\"cells\": [";
  for (size_t i = 0; i < p.cells.size(); ++i)
    out << (i ? ", " : "") << "[" << p.cells[i] % envs::BookGrid::ncols << ", "
        << p.cells[i] / envs::BookGrid::ncols << "]";
  out << "], \"moves\": " << p.cells.size() - 1 << ", \"return\": " << p.episode_return
      << ", \"reached_goal\": " << (p.reached_goal ? "true" : "false")
      << ", \"fell\": " << (p.fell ? "true" : "false") << "}";
  return out.str();
}

// The grid as text: S start, G goal, C cliff, # obstacle, * path, . other.
std::string draw(const algos::TabularConfig& c, const algos::GreedyPath& p) {
  const bool gym = c.env_id == "CliffWalking-v1";
  const bool cliff = gym || c.env_id == "book/CliffWalking";
  VectorEnvOptions layout;
  layout.obstacles = c.obstacles;
  const envs::BookGridWorld world{layout};
  std::string out;
  for (int row = 0; row < 4; ++row) {
    for (int col = 0; col < 12; ++col) {
      const int cell = row * 12 + col;
      char ch = '.';
      if (row == 3 && col == 0)
        ch = 'S';
      else if (row == 3 && col == 11)
        ch = 'G';
      else if (row == 3)
        ch = cliff ? 'C' : ' ';
      else if (c.env_id == "book/GridWorld" && world.blocked[static_cast<size_t>(cell)])
        ch = '#';
      for (size_t i = 1; i < p.cells.size(); ++i)
        if (p.cells[i] == cell && ch == '.') ch = '*';
      out += ch;
      out += ' ';
    }
    out += '\n';
  }
  return out;
}

// The book's figures as pictures: one heat map of Q per action (blue = low,
// red = high, over the agent's whole table) and the greedy path on the grid.
// 32-pixel cells; cliff black, obstacles grey, start green, goal gold.
void write_pictures(const fs::path& run, const algos::TabularConfig& c,
                    const algos::TabularResult& r, size_t agent, const algos::GreedyPath& path) {
  constexpr uint32_t cell = 32, gap = 8, W = 12 * cell, H = 4 * cell;
  const bool cliff = c.env_id != "book/GridWorld";
  VectorEnvOptions layout;
  layout.obstacles = c.obstacles;
  const envs::BookGridWorld world{layout};
  auto background = [&](io::Image& img, uint32_t top, int row, int col) -> bool {
    const uint32_t x = static_cast<uint32_t>(col) * cell,
                   y = top + static_cast<uint32_t>(row) * cell;
    if (row == 3 && col == 0)
      img.fill(x, y, cell, cell, 60, 170, 60);
    else if (row == 3 && col == 11)
      img.fill(x, y, cell, cell, 230, 190, 40);
    else if (row == 3)
      img.fill(x, y, cell, cell, cliff ? 0 : 255, cliff ? 0 : 255, cliff ? 0 : 255);
    else if (c.env_id == "book/GridWorld" && world.blocked[static_cast<size_t>(row * 12 + col)])
      img.fill(x, y, cell, cell, 128, 128, 128);
    else
      return false;
    return true;
  };
  const size_t S = r.num_states, A = r.num_actions;
  const double* q = &r.q[agent * S * A];
  double lo = 0, hi = -1e300;
  for (size_t i = 0; i < S * A; ++i) {
    lo = std::min(lo, q[i]);
    hi = std::max(hi, q[i]);
  }
  io::Image heat(W, 4 * H + 3 * gap);
  for (int a = 0; a < 4; ++a) {
    const uint32_t top = static_cast<uint32_t>(a) * (H + gap);
    for (int row = 0; row < 4; ++row)
      for (int col = 0; col < 12; ++col) {
        if (background(heat, top, row, col)) continue;
        const double t =
            hi > lo ? (q[static_cast<size_t>(row * 12 + col) * A + static_cast<size_t>(a)] - lo) /
                          (hi - lo)
                    : 0.5;
        heat.fill(static_cast<uint32_t>(col) * cell + 1,
                  top + static_cast<uint32_t>(row) * cell + 1, cell - 2, cell - 2,
                  static_cast<uint8_t>(255 * t), 40, static_cast<uint8_t>(255 * (1 - t)));
      }
  }
  io::write_png((run / ("q_agent" + std::to_string(agent) + ".png")).string(), heat);
  io::Image grid(W, H);
  for (int row = 0; row < 4; ++row)
    for (int col = 0; col < 12; ++col) {
      if (background(grid, 0, row, col)) continue;
      grid.fill(static_cast<uint32_t>(col) * cell + 1, static_cast<uint32_t>(row) * cell + 1,
                cell - 2, cell - 2, 235, 235, 235);
    }
  for (size_t i = 1; i + (path.reached_goal ? 1 : 0) < path.cells.size(); ++i) {
    const auto x = static_cast<uint32_t>(path.cells[i] % 12) * cell,
               y = static_cast<uint32_t>(path.cells[i] / 12) * cell;
    grid.fill(x + 8, y + 8, cell - 16, cell - 16, 40, 80, 220);
  }
  io::write_png((run / ("path_agent" + std::to_string(agent) + ".png")).string(), grid);
}

}  // namespace

int show_command(const std::string& run_dir, size_t agent, bool json, bool values) {
  const fs::path run(run_dir);
  // The run's own config, read once, as tabular's (algos/tabular.h).
  const std::string text = runner::stored_config(run);
  const std::string source = runner::stored_config_source(run);
  // (A run of another algorithm: "...: not a tabular config".)
  const algos::TabularConfig c =
      runner::read_config_as<algos::TabularConfig>(text, source, "tabular");
  const EnvSpec& spec = envs::find_env(c.env_id).spec;
  algos::TabularResult result;
  result.num_states = static_cast<size_t>(spec.observation_space.n);
  result.num_actions = static_cast<size_t>(spec.action_space.n);
  const size_t S = result.num_states, A = result.num_actions;
  const bool control = algos::is_control(c);
  // The tables of the newest checkpoint (checked against the run's identity and digests).
  std::vector<double>& table = control ? result.q : result.v;
  table.assign(control ? c.agents * S * A : c.agents * S, 0.0);
  runner::load_checkpoint(run, runner::find_checkpoint(run),
                          {control ? view_of("q", table, StatePart::Parameters, {c.agents, S, A})
                                   : view_of("v", table, StatePart::Parameters, {c.agents, S})},
                          runner::StateScope::Part);
  if (values) {
    std::printf("agent,state,action,value\n");
    for (size_t k = 0; k < c.agents; ++k)
      for (size_t s = 0; s < S; ++s)
        for (size_t a = 0; a < (control ? A : 1); ++a)
          std::printf("%zu,%zu,%lld,%.17g\n", k, s, control ? static_cast<long long>(a) : -1LL,
                      control ? table[(k * S + s) * A + a] : table[k * S + s]);
    return 0;
  }
  if (!control) throw InputError(run_dir + ": a prediction run has V only, no policy to show");
  if (S != 48 || A != 4)
    throw InputError(run_dir + ": show draws the 4 x 12 grid worlds only; " + c.env_id +
                     " is not one");
  if (json) {
    algos::GreedyPathFinder find_path(c);
    std::printf("[");
    for (size_t k = 0; k < c.agents; ++k)
      std::printf("%s{\"agent\": %zu, \"path\": %s}", k ? ",\n " : "", k,
                  path_json(find_path(result, k)).c_str());
    std::printf("]\n");
    return 0;
  }
  if (agent >= c.agents)
    throw InputError("--agent " + std::to_string(agent) + " is outside [0, " +
                     std::to_string(c.agents) + ")");
  const algos::GreedyPath p = algos::greedy_path(c, result, agent);
  write_pictures(run, c, result, agent, p);
  std::printf("%s, %s, agent %zu: %zu moves, return %g%s\n\n%s", c.env_id.c_str(), c.method.c_str(),
              agent, p.cells.size() - 1, p.episode_return,
              p.reached_goal ? "" : (p.fell ? " (falls)" : " (loops)"), draw(c, p).c_str());
  std::printf("\npictures: %s, %s\n", (run / ("q_agent" + std::to_string(agent) + ".png")).c_str(),
              (run / ("path_agent" + std::to_string(agent) + ".png")).c_str());
  return 0;
}

}  // namespace lockstep::cli
