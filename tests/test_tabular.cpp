// The tabular chapter: what the book's agents learn, batched over 100 agents;
// determinism over threads; bad input.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <deque>
#include <set>

#include <unistd.h>

#include "algos/tabular.h"
#include "engine/digest.h"
#include "engine/error.h"
#include "envs/grid_worlds.h"
#include "envs/registry.h"

using namespace lockstep;
using namespace lockstep::algos;

namespace {

TabularConfig book(const char* method, const char* env, uint64_t episodes) {
  TabularConfig c;
  c.method = method;
  c.env_id = env;
  c.episodes = episodes;
  c.agents = 100;
  c.book_rules = true;
  c.seed = 7;
  return c;
}

// Fewest moves from the start to the goal, by breadth-first search over the
// environment's own step function (state set through state_buffers()).
int shortest_moves(const char* env_id) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  auto env = envs::make_vector_env(env_id, options, pool);
  env->reset(0);
  const auto start = static_cast<int32_t>(env->observations()[0]);
  int32_t* cell = nullptr;
  for (const BufferView& b : env->state_buffers())
    if (b.name == "s") cell = static_cast<int32_t*>(b.data);
  std::vector<int> distance(48, -1);
  std::deque<int32_t> frontier = {start};
  distance[static_cast<size_t>(start)] = 0;
  while (!frontier.empty()) {
    const int32_t from = frontier.front();
    frontier.pop_front();
    for (int32_t a = 0; a < 4; ++a) {
      *cell = from;
      env->step(std::span<const int32_t>(&a, 1));
      if (env->rewards()[0] <= -100) continue;  // the cliff
      const bool done = env->terminated()[0] != 0;
      if (done) return distance[static_cast<size_t>(from)] + 1;
      const auto to = static_cast<size_t>(env->observations()[0]);
      if (distance[to] < 0) {
        distance[to] = distance[static_cast<size_t>(from)] + 1;
        frontier.push_back(static_cast<int32_t>(to));
      }
    }
  }
  return -1;
}

constexpr int kRow = 12;  // cells per row

}  // namespace

// The book's code: from the bottom-left cell, south is the cliff in the cliff
// walk (the start is never re-entered) and a bump into the border in the grid
// world; from the bottom-right cell, south is the goal.
TEST(Tabular, BookGridsEdgesOfTheBottomRow) {
  for (const char* id : {"book/CliffWalking", "book/GridWorld"}) {
    ThreadPool pool(1);
    auto env = envs::make_vector_env(id, VectorEnvOptions{}, pool);
    env->reset(0);
    int32_t* cell = nullptr;
    for (const BufferView& b : env->state_buffers())
      if (b.name == "s") cell = static_cast<int32_t*>(b.data);
    ASSERT_NE(cell, nullptr);
    const int32_t south = 2;
    *cell = 2 * kRow;  // bottom-left
    env->step(std::span<const int32_t>(&south, 1));
    const bool cliff = std::string(id) == "book/CliffWalking";
    EXPECT_EQ(env->rewards()[0], cliff ? -100.0 : -1.0) << id;
    EXPECT_EQ(env->terminated()[0] != 0, cliff) << id;
    if (!cliff) {
      EXPECT_EQ(env->observations()[0], 2.0f * kRow) << id;
    }
    *cell = envs::BookGrid::before_goal;  // bottom-right
    env->step(std::span<const int32_t>(&south, 1));
    EXPECT_EQ(env->rewards()[0], -1.0) << id;
    EXPECT_TRUE(env->terminated()[0] != 0) << id;
    EXPECT_EQ(env->final_observations()[0], static_cast<float>(envs::BookGrid::goal)) << id;
  }
}

// The book's rule in the bottom-right cell: the greedy path goes south there
// whatever Q says (Q is zero everywhere but that cell, where west looks best).
TEST(Tabular, BookRulesGoSouthNextToTheGoal) {
  TabularConfig c = book("q_learning", "book/CliffWalking", 1);
  c.agents = 1;
  TabularResult r;
  r.num_states = 48;
  r.num_actions = 4;
  r.q.assign(48 * 4, 0.0);
  // A made-up table that walks north, then east along the top row, then down
  // the right column (ties are broken by the agent's stream; make them strict).
  for (int cell = 0; cell < 36; ++cell) {
    const int row = cell / kRow, col = cell % kRow;
    const int best = col == kRow - 1 ? 2 : (row == 0 ? 1 : 0);
    r.q[static_cast<size_t>(cell) * 4 + static_cast<size_t>(best)] = 1.0;
  }
  r.q[static_cast<size_t>(envs::BookGrid::before_goal) * 4 + 3] = 5.0;  // west, in the last cell
  const GreedyPath p = greedy_path(c, r, 0);
  EXPECT_TRUE(p.reached_goal);
  EXPECT_EQ(p.cells.back(), envs::BookGrid::goal);
  c.book_rules = false;  // without the rule, west then east forever: no goal
  EXPECT_FALSE(greedy_path(c, r, 0).reached_goal);
}

TEST(Tabular, QLearningTakesTheShortestRouteAlongTheCliffEdge) {
  ThreadPool pool(2);
  const TabularConfig c = book("q_learning", "book/CliffWalking", 1000);
  const TabularResult r = train_tabular(c, pool);
  for (size_t k = 0; k < c.agents; ++k) {
    const GreedyPath p = greedy_path(c, r, k);
    ASSERT_TRUE(p.reached_goal) << "agent " << k;
    EXPECT_EQ(p.cells.size() - 1, 13u) << "agent " << k;
    EXPECT_EQ(p.episode_return, -13.0) << "agent " << k;
    for (size_t i = 1; i + 1 < p.cells.size(); ++i)
      EXPECT_EQ(p.cells[i] / kRow, 2) << "agent " << k;  // the edge row
  }
}

// With a constant alpha the Q values never settle, so an agent's greedy path
// is checked at many points of the second half of training, not only at the
// end: an agent has learned the safe route when it is its path at most of
// them. A dip into the riskier row 1, or a rare loop next to the goal (after
// an unlucky exploratory step drags Q(south) down), comes and goes.
TEST(Tabular, SarsaTakesTheSafeRouteAwayFromTheCliff) {
  ThreadPool pool(2);
  TabularConfig c = book("sarsa", "book/CliffWalking", 40000);
  std::vector<int> top_route(c.agents, 0);
  int snapshots = 0;
  size_t edge_routes = 0;
  auto highest_row = [](const GreedyPath& p) {
    int highest = 3;
    for (int32_t cell : p.cells) highest = std::min(highest, cell / kRow);
    return highest;
  };
  auto is_top_route = [&](const GreedyPath& p) {
    return p.reached_goal && highest_row(p) == 0 && p.cells.size() - 1 == 17;
  };
  GreedyPathFinder find_path(c);
  // An iteration ends every 100 episodes of the slowest agent: 400 of them,
  // checked from the middle of the run.
  c.episodes_per_iteration = 100;
  TabularTrainer trainer(c, pool);
  while (trainer.more(0)) {
    trainer.iterate();
    if (trainer.iteration() <= 200) continue;
    ++snapshots;
    const TabularResult so_far = trainer.result();
    for (size_t k = 0; k < c.agents; ++k) {
      const GreedyPath p = find_path(so_far, k);
      top_route[k] += is_top_route(p);
      edge_routes += highest_row(p) > 1;
    }
  }
  // Hardly ever along the edge (Q-learning's route): a route climbs to row 1
  // or 0 in all but 2 of the 20,000 paths here, each a dip that comes and goes.
  EXPECT_LE(edge_routes, 20) << "of " << snapshots * c.agents << " paths";
  const TabularResult r = trainer.result();
  ASSERT_EQ(snapshots, 200);
  double mean_share = 0;
  for (size_t k = 0; k < c.agents; ++k) {
    const double share = static_cast<double>(top_route[k]) / snapshots;
    mean_share += share / static_cast<double>(c.agents);
    // Every agent: the top row's 17-move route is its path most of the time
    // (the lowest share is 0.76 here; 0.89 at the book's 100,000 episodes).
    EXPECT_GE(share, 0.6) << "agent " << k;
  }
  EXPECT_GE(mean_share, 0.9);  // 0.94 here; 0.975-0.98 at 100,000 episodes
  size_t at_end = 0;
  for (size_t k = 0; k < c.agents; ++k) at_end += is_top_route(find_path(r, k));
  EXPECT_GE(at_end, 90u);
}

TEST(Tabular, SarsaGoesAroundTheObstaclesByAShortestRoute) {
  ThreadPool pool(2);
  const TabularConfig c = book("sarsa", "book/GridWorld", 5000);
  const TabularResult r = train_tabular(c, pool);
  const int shortest = shortest_moves("book/GridWorld");
  EXPECT_EQ(shortest, 17);
  for (size_t k = 0; k < c.agents; ++k) {
    const GreedyPath p = greedy_path(c, r, k);
    ASSERT_TRUE(p.reached_goal) << "agent " << k;
    EXPECT_EQ(static_cast<int>(p.cells.size()) - 1, shortest) << "agent " << k;
  }
}

TEST(Tabular, OtherMethodsLearnSensibly) {
  ThreadPool pool(2);
  // Expected SARSA and SARSA(lambda) reach the goal without falling.
  for (const char* method : {"expected_sarsa", "sarsa_lambda"}) {
    TabularConfig c = book(method, "book/CliffWalking", 3000);
    c.agents = 20;
    c.lambda = 0.5;
    const TabularResult r = train_tabular(c, pool);
    for (size_t k = 0; k < c.agents; ++k) {
      const GreedyPath p = greedy_path(c, r, k);
      EXPECT_TRUE(p.reached_goal) << method << " agent " << k;
      EXPECT_FALSE(p.fell) << method;
    }
  }
  // TD prediction of the random policy on the grid world: every value is
  // negative, and the cell next to the goal is worth more than one far away.
  for (const char* method : {"td0", "td_lambda"}) {
    TabularConfig c = book(method, "book/GridWorld", 2000);
    c.agents = 10;
    c.gamma = 0.9;
    const TabularResult r = train_tabular(c, pool);
    for (size_t k = 0; k < c.agents; ++k) {
      const double near_goal = r.v[k * 48 + 2 * kRow + 11], far = r.v[k * 48 + 0 * kRow + 0];
      EXPECT_LT(near_goal, 0.0) << method;
      EXPECT_GT(near_goal, far) << method;
    }
  }
}

TEST(Tabular, QTablesBitIdenticalForAnyThreadCount) {
  for (const char* method : {"sarsa", "q_learning", "sarsa_lambda", "td_lambda"}) {
    TabularConfig c = book(method, "book/GridWorld", 60);
    c.agents = 70;
    c.shard_size = 16;  // several shards, the last one short
    c.book_rules = false;
    Digest128 reference;
    for (int threads : {1, 2, 4}) {
      ThreadPool pool(threads);
      const TabularResult r = train_tabular(c, pool);
      Hasher h;
      h.update(r.q);
      h.update(r.v);
      if (threads == 1) reference = h.finish();
      EXPECT_EQ(h.finish(), reference) << method << " threads " << threads;
    }
    c.seed = 8;  // and the tables depend on the seed
    ThreadPool pool(1);
    const TabularResult other = train_tabular(c, pool);
    Hasher h;
    h.update(other.q);
    h.update(other.v);
    EXPECT_NE(h.finish(), reference) << method;
  }
}

TEST(Tabular, BadInputIsAnErrorNamingTheKey) {
  auto rejects = [](TabularConfig c, const char* key) {
    try {
      validate(c);
      ADD_FAILURE() << "accepted " << key;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  TabularConfig c;
  c.alpha = 0;
  rejects(c, "alpha");
  c.alpha = 1.5;
  rejects(c, "alpha");
  c = {};
  c.gamma = -0.1;
  rejects(c, "gamma");
  c = {};
  c.epsilon = 1.1;
  rejects(c, "epsilon");
  c = {};
  c.method = "monte_carlo";
  rejects(c, "method");
  c = {};
  c.env_id = "Pendulum-v1";
  rejects(c, "env_id");
  c = {};
  c.env_id = "CliffWalking-v1";
  c.book_rules = true;
  rejects(c, "book_rules");
  // An obstacle outside the grid in a custom layout.
  try {
    envs::BookGrid grid(VectorEnvOptions{}, false, {{1, 4}, {3, 5}});
    ADD_FAILURE() << "accepted an obstacle in row 3";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("obstacle (x=5, y=3) is outside"), std::string::npos)
        << e.what();
  }
}

// The run folder and its pictures, through the commands a user runs.
#include <filesystem>
#include <fstream>

#include "cli/commands.h"
#include "io/hdf5.h"
#include "io/png.h"

TEST(Tabular, TrainWritesARunFolderAndShowDrawsRealPictures) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("lockstep_tabular_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path config = dir / "cliff.toml";
  std::ofstream(config)
      << "algo = \"tabular\"\nenv_id = \"book/CliffWalking\"\nnum_envs = 8\nseed = 3\n"
         "[tabular]\nmethod = \"q_learning\"\nepisodes = 1000\nbook_rules = true\n";
  cli::TrainOptions options;
  options.config_path = config.string();
  options.out = (dir / "run").string();
  options.threads = 2;
  ASSERT_EQ(cli::train_command(options), 0);
  for (const char* file : {"config.toml", "run.h5", "summary.json"})
    EXPECT_TRUE(fs::exists(dir / "run" / file)) << file;
  // A run like any other: 100 iterations (10 episodes of the slowest agent
  // each) in the log, checkpoints, and the Q tables in the newest one.
  const io::H5Reader run((dir / "run" / "run.h5").string());
  EXPECT_EQ(run.attribute("updates"), "100");
  EXPECT_EQ(run.attribute("algo"), "tabular");
  EXPECT_GE(
      std::distance(fs::directory_iterator(dir / "run" / "checkpoints"), fs::directory_iterator{}),
      10);
  const io::H5Reader last(
      (dir / "run" / "checkpoints" / run.attribute("last_checkpoint")).string());
  EXPECT_EQ(last.dims("state/q"), (std::vector<uint64_t>{8, 48, 4}));  // agents x states x actions
  ASSERT_EQ(cli::show_command((dir / "run").string(), 2, false, false), 0);
  const io::Image heat = io::read_png((dir / "run" / "q_agent2.png").string());
  const io::Image path = io::read_png((dir / "run" / "path_agent2.png").string());
  EXPECT_EQ(heat.width, 384u);
  EXPECT_EQ(heat.height, 4 * 128u + 3 * 8);
  EXPECT_EQ(path.width, 384u);
  EXPECT_EQ(path.height, 128u);
  // A real picture: many distinct colours in the heat map, and path marks.
  std::set<uint32_t> colours;
  for (size_t p = 0; p + 2 < heat.rgb.size(); p += 3)
    colours.insert(heat.rgb[p] << 16 | heat.rgb[p + 1] << 8 | heat.rgb[p + 2]);
  EXPECT_GT(colours.size(), 20u);
  size_t blue = 0;
  for (size_t p = 0; p + 2 < path.rgb.size(); p += 3)
    blue += path.rgb[p] == 40 && path.rgb[p + 2] == 220;
  EXPECT_EQ(blue, 13u * 16 * 16 - 16 * 16);  // 12 interior path cells of the 13-move route
  EXPECT_THROW(io::read_png((dir / "run" / "config.toml").string()), InputError);
  fs::remove_all(dir);
}
