#include "cli/tabular_cmd.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "algos/tabular.h"
#include "engine/error.h"
#include "envs/grid_worlds.h"
#include "envs/registry.h"
#include "io/config.h"
#include "io/config_fields.h"
#include "io/csv.h"
#include "io/hdf5.h"
#include "io/paths.h"
#include "io/png.h"
#include "runner/run_files.h"
#include "runner/run_folder.h"

namespace lockstep::cli {
namespace fs = std::filesystem;
using namespace lockstep::runner;  // run files, run folders
namespace {

// The tabular config, read through its declared keys (algos/tabular.h).
algos::TabularConfig read_tabular(io::Config& config) {
  std::string algo;
  config.get("algo", algo);
  if (algo != "tabular")
    throw InputError(config.source() + ": key 'algo' must be \"tabular\" here, got \"" + algo +
                     "\"");
  config.require("env_id");
  algos::TabularConfig c;
  io::ConfigReader reader(config);
  visit_fields(reader, c);
  config.finish();
  try {
    algos::validate(c);
  } catch (const InputError& e) {
    throw InputError(config.source() + ": " + e.what());
  }
  return c;
}

// Every key with the value it trained with (the run's stored config).
std::string resolved_text(algos::TabularConfig c) {
  io::ConfigWriter writer;
  writer.add("algo", io::toml_value(std::string("tabular")));
  visit_fields(writer, c);
  return "# resolved by lockstep: every key, with its default where the config gave none\n" +
         writer.text();
}

// `extra`: more ", key: value" members for the same object.
std::string path_json(const algos::GreedyPath& p, const std::string& extra = "") {
  std::ostringstream out;
  out << "{\"cells\": [";
  for (size_t i = 0; i < p.cells.size(); ++i)
    out << (i ? ", " : "") << "[" << p.cells[i] % envs::BookGrid::ncols << ", "
        << p.cells[i] / envs::BookGrid::ncols << "]";
  out << "], \"moves\": " << p.cells.size() - 1 << ", \"return\": " << p.episode_return
      << ", \"reached_goal\": " << (p.reached_goal ? "true" : "false")
      << ", \"fell\": " << (p.fell ? "true" : "false") << extra << "}";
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

void write_file(const fs::path& path, const std::string& text) {
  io::write_file_atomic(path, text);
}

}  // namespace

int train_tabular_command(const TrainOptions& options) {
  io::Config config = io::Config::load(options.config_path, options.overrides);
  algos::TabularConfig c = read_tabular(config);
  const uint64_t path_checks = c.path_checks;
  const fs::path run = options.out ? fs::path(*options.out)
                                   : fs::path("runs") / fs::path(options.config_path).stem();
  ThreadPool pool(options.threads);
  std::printf("training %s on %s: %zu agents x %llu episodes, %d threads\n", c.method.c_str(),
              c.env_id.c_str(), c.agents, static_cast<unsigned long long>(c.episodes),
              pool.threads());
  std::fflush(stdout);
  // With a constant alpha the tables never settle, so one final greedy path
  // says little about what an agent has learned: path checks follow every
  // agent's greedy path at `path_checks` evenly spaced points of the second
  // half of training (by the slowest agent's episodes) and report how often
  // its most frequent route (by length; -1: no goal) was the one taken.
  std::vector<std::map<int64_t, uint32_t>> routes(path_checks > 0 ? c.agents : 0);
  uint64_t checks_done = 0;
  const bool control = c.method != "td0" && c.method != "td_lambda";
  algos::GreedyPathFinder find_path(c);
  const algos::TabularObserver observer{
      path_checks > 0 && control ? 1u : 0u,  // every step: a check lands on its episode count
      [&](uint64_t, uint64_t episodes, const algos::TabularResult& so_far) {
        const uint64_t half = c.episodes / 2;
        if (episodes < half || checks_done >= path_checks) return;
        if ((episodes - half) * path_checks < checks_done * (c.episodes - half)) return;
        ++checks_done;
        for (size_t k = 0; k < c.agents; ++k) {
          const algos::GreedyPath p = find_path(so_far, k);
          ++routes[k][p.reached_goal ? static_cast<int64_t>(p.cells.size() - 1) : -1];
        }
      }};
  const algos::TabularResult result = algos::train_tabular(c, pool, observer);
  // Per agent: its most frequent route length and the share of checks it held.
  std::vector<std::pair<int64_t, double>> held(routes.size());
  for (size_t k = 0; k < routes.size() && checks_done > 0; ++k) {
    const auto usual =
        std::max_element(routes[k].begin(), routes[k].end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; });
    held[k] = {usual->first, static_cast<double>(usual->second) / static_cast<double>(checks_done)};
  }

  // The folder is claimed only now (a replacement is written beside the old
  // run and takes its place at the end); run.h5 first, so that what is in it
  // is provably lockstep's from the start.
  OutputFolder folder(run, options.force, true, require_lockstep_run);
  const fs::path tmp = folder.path();
  const std::string resolved = resolved_text(c);
  write_run_file(tmp / "run.h5", RunInfo{"tabular", resolved, c.seed, pool.threads()}, RunLog{},
                 "");
  write_file(tmp / "config.toml", resolved);
  {
    std::ostringstream q;
    q << "agent,state,action,value\n";
    q.precision(17);
    for (size_t k = 0; k < c.agents; ++k)
      for (size_t s = 0; s < result.num_states; ++s) {
        if (result.q.empty()) {
          q << k << "," << s << ",-1," << result.v[k * result.num_states + s] << "\n";
          continue;
        }
        for (size_t a = 0; a < result.num_actions; ++a)
          q << k << "," << s << "," << a << ","
            << result.q[(k * result.num_states + s) * result.num_actions + a] << "\n";
      }
    write_file(tmp / "values.csv", q.str());
  }
  std::map<size_t, size_t> lengths;
  size_t goal = 0;
  std::ostringstream paths;
  paths << "[";
  for (size_t k = 0; k < c.agents && !result.q.empty(); ++k) {
    const algos::GreedyPath p = find_path(result, k);
    goal += p.reached_goal;
    if (p.reached_goal) ++lengths[p.cells.size() - 1];
    std::ostringstream extra;
    if (checks_done > 0)
      extra << ", \"checks\": " << checks_done << ", \"usual_moves\": " << held[k].first
            << ", \"usual_share\": " << held[k].second;
    paths << (k ? ",\n " : "") << path_json(p, extra.str());
  }
  paths << "]\n";
  write_file(tmp / "paths.json", paths.str());
  const double updates_per_s = static_cast<double>(result.updates) / result.seconds;
  std::ostringstream summary;
  summary << "{\"kind\": \"lockstep summary\", \"method\": \"" << c.method << "\", \"env_id\": \""
          << c.env_id << "\", \"agents\": " << c.agents << ", \"episodes\": " << c.episodes
          << ", \"steps\": " << result.steps << ", \"updates\": " << result.updates
          << ", \"wall_seconds\": " << result.seconds << ", \"updates_per_s\": " << updates_per_s
          << ", \"agents_reaching_goal\": " << goal << "}\n";
  write_file(tmp / "summary.json", summary.str());
  folder.commit();
  if (!options.json_summary.empty()) write_file(options.json_summary, summary.str());

  std::printf("  %.2f s, %llu updates (%.3g per second)\n", result.seconds,
              static_cast<unsigned long long>(result.updates), updates_per_s);
  if (!result.q.empty()) {
    std::printf("  greedy paths: %zu/%zu agents reach the goal; moves:", goal, c.agents);
    for (const auto& [moves, n] : lengths) std::printf(" %zu x%zu", moves, n);
    std::printf("\n");
  }
  if (checks_done > 0) {
    std::map<int64_t, size_t> usual;
    double lowest = 1, mean = 0;
    for (const auto& [moves, share] : held) {
      ++usual[moves];
      lowest = std::min(lowest, share);
      mean += share / static_cast<double>(held.size());
    }
    std::printf("  path checks: %llu in the second half; each agent's usual route, moves:",
                static_cast<unsigned long long>(checks_done));
    for (const auto& [moves, n] : usual)
      std::printf(" %lld x%zu", static_cast<long long>(moves), n);
    std::printf("; taken in %.1f%% of checks on average, %.1f%% at the least\n", 100 * mean,
                100 * lowest);
  }
  std::printf("  run folder: %s\n", run.string().c_str());
  return 0;
}

int show_command(const std::string& run_dir, size_t agent, bool json) {
  const fs::path run(run_dir);
  if (!fs::is_directory(run)) throw InputError(run_dir + ": no such run folder");
  // The run's own config (run.h5), never the editable config.toml.
  const io::H5Reader file((run / "run.h5").string());
  if (file_kind(file) != "lockstep run") throw InputError(file.path() + ": not a run file");
  io::Config config = io::Config::parse(file.attribute("config"), file.path() + " (stored config)");
  const algos::TabularConfig c = read_tabular(config);
  const ColumnTable table = io::read_csv((run / "values.csv").string());
  const std::vector<double> values = table.numbers("value"), actions = table.numbers("action");
  const std::vector<double> agents = table.numbers("agent"), states = table.numbers("state");
  table.require_all_used();
  algos::TabularResult result;
  const EnvSpec& spec = envs::find_env(c.env_id).spec;
  result.num_states = static_cast<size_t>(spec.observation_space.n);
  result.num_actions = static_cast<size_t>(spec.action_space.n);
  if (result.num_states != 48 || result.num_actions != 4)
    throw InputError(run_dir + ": show draws the 4 x 12 grid worlds only; " + c.env_id +
                     " is not one");
  if (!actions.empty() && actions[0] < 0)
    throw InputError(run_dir + ": a prediction run has V only, no policy to show");
  const size_t expected = c.agents * result.num_states * result.num_actions;
  if (values.size() != expected)
    throw InputError((run / "values.csv").string() + ": " + std::to_string(values.size()) +
                     " values, expected " + std::to_string(expected));
  // Rows in the order train wrote them (agent, state, action), finite values.
  for (size_t r = 0; r < values.size(); ++r) {
    const size_t A = result.num_actions, S = result.num_states;
    const double want[3] = {static_cast<double>(r / (S * A)), static_cast<double>(r / A % S),
                            static_cast<double>(r % A)};
    if (agents[r] != want[0] || states[r] != want[1] || actions[r] != want[2])
      throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": expected agent " +
                       std::to_string(r / (S * A)) + ", state " + std::to_string(r / A % S) +
                       ", action " + std::to_string(r % A) + " (rows out of order?)");
    if (!std::isfinite(values[r]))
      throw InputError(table.source + ":" + std::to_string(table.lines[r]) + ": value " +
                       excerpt(table.text("value")[r]) + " is not finite");
  }
  result.q = values;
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
