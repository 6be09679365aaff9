#pragma once
// Tabular TD methods of the book's chapter 2, batched over independent agents.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "engine/config_fields.h"
#include "engine/thread_pool.h"
#include "engine/vector_env.h"

namespace lockstep::algos {

struct TabularConfig {
  std::string env_id = "book/CliffWalking";  // a Discrete-observation env
  // td0, td_lambda (prediction of V for the uniform random policy), sarsa,
  // expected_sarsa, q_learning, sarsa_lambda (control).
  std::string method = "sarsa";
  size_t agents = 100;         // K independent learners, one env instance each
  uint64_t episodes = 100000;  // per agent
  double alpha = 0.1;          // step size, in (0, 1]
  double gamma = 0.95;         // discount, in [0, 1]
  double lambda = 0.9;         // trace decay of the lambda methods, in [0, 1]
  // Eligibility traces: "accumulating" (e += 1 on a visit) or "replacing"
  // (e = 1, and the other actions' traces of that state cleared: Sutton &
  // Barto's remedy for repeated visits, e.g. bumping into a wall, which make
  // accumulating traces unstable in control). TD(lambda) prediction always
  // accumulates.
  std::string traces = "replacing";
  double epsilon = 0.1;                 // exploration at the first episode, in [0, 1]
  double epsilon_final = 0.1;           // ... annealed linearly to this
  uint64_t epsilon_decay_episodes = 0;  // over this many episodes (0: constant)
  // The book's two policy rules (book/CliffWalking and book/GridWorld only):
  // at the start cell always move north and never update its values (the
  // book skips exploration and updates there); in the bottom-right cell, whose
  // south is the goal, the greedy action is south (exploration still applies).
  bool book_rules = false;
  // book/GridWorld: a custom obstacle layout, (x = column, y = row) cells.
  std::vector<std::pair<int, int>> obstacles;
  uint64_t seed = 0;
  // Agents per shard (never derived from the thread count). An agent's step
  // is a few nanoseconds, so a shard must be large to pay for its hand-off:
  // the book's 100 agents run as one shard, 4096 as four (bench/RESULTS.md,
  // Tabular, compares shard sizes).
  size_t shard_size = 1024;
  // Every agent's greedy path is followed at this many points of the second
  // half of training, to report its usual route (a report: no effect on the tables).
  uint64_t path_checks = 0;
};

template <class V>
void visit_fields(V& v, TabularConfig& c) {
  using namespace config;
  v("env_id", c.env_id, "a Discrete-observation environment (book/CliffWalking, ...)");
  v("num_envs", c.agents, "independent agents, one table and instance each", between(1, 1 << 24));
  v("seed", c.seed, "every random stream's seed");
  v("shard_size", c.shard_size, "agents per shard (never from --threads)", between(1, 1 << 24));
  v("tabular.method", c.method, "prediction: td0, td_lambda; control: the others",
    OneOf{"td0", "td_lambda", "sarsa", "expected_sarsa", "q_learning", "sarsa_lambda"});
  v("tabular.episodes", c.episodes, "per agent",
    between(1, static_cast<double>(uint64_t{1} << 40)));
  v("tabular.alpha", c.alpha, "step size", step_size);
  v("tabular.gamma", c.gamma, "discount", unit_interval);
  v("tabular.lambda", c.lambda, "trace decay of the lambda methods", unit_interval);
  v("tabular.traces", c.traces, "eligibility traces", OneOf{"replacing", "accumulating"});
  v("tabular.epsilon", c.epsilon, "exploration at the first episode", unit_interval);
  v("tabular.epsilon_final", c.epsilon_final, "... annealed linearly to this", unit_interval);
  v("tabular.epsilon_decay_episodes", c.epsilon_decay_episodes,
    "over this many episodes (0: constant)");
  v("tabular.book_rules", c.book_rules,
    "the book's rules: north from the start, south next to the goal");
  v("tabular.obstacles", c.obstacles, "book/GridWorld: [x, y] cells of a custom layout");
  v("tabular.path_checks", c.path_checks,
    "greedy-path checks in the second half of training (a report)", between(0, 100000));
}

// Rejects a config whose values are out of range, naming the key.
void validate(const TabularConfig& config);

struct GreedyPath {
  std::vector<int32_t> cells;  // from the start, as visited
  double episode_return = 0;
  bool reached_goal = false;  // ended by termination, not a loop or the cliff
  bool fell = false;          // ended by a -100 reward
};

struct TabularResult {
  size_t num_states = 0, num_actions = 0;
  std::vector<double> q;  // [agent][state][action] (control methods)
  std::vector<double> v;  // [agent][state] (prediction methods; max_a Q for control)
  std::vector<double> mean_return_last_100;  // per agent
  uint64_t steps = 0;                        // environment steps, all agents
  uint64_t updates = 0;                      // value updates, all agents
  double seconds = 0;  // wall time of training, observer calls left out (logging only)
};

// Called every `every` lockstep steps with the tables so far (q only; v and
// the returns are filled at the end) and the fewest episodes any agent has
// finished. It reads, never changes, the numbers.
struct TabularObserver {
  uint64_t every = 0;  // 0: never
  std::function<void(uint64_t step, uint64_t episodes, const TabularResult& so_far)> fn;
};

TabularResult train_tabular(const TabularConfig& config, ThreadPool& pool,
                            const TabularObserver& observer = {});

// Follows agent k's greedy policy (ties broken by a Philox draw) from the
// start for at most max_moves moves, or until a cell repeats. The finder keeps
// one single-instance environment, so following many paths (every agent, at
// many points of a run) builds it once.
class GreedyPathFinder {
 public:
  explicit GreedyPathFinder(const TabularConfig& config);  // config must outlive it
  ~GreedyPathFinder();
  GreedyPath operator()(const TabularResult& result, size_t agent, size_t max_moves = 200);

 private:
  const TabularConfig& config_;
  ThreadPool pool_{1};
  std::unique_ptr<VectorEnv> env_;
  std::vector<uint8_t> seen_;
};

// One path, with a finder of its own.
GreedyPath greedy_path(const TabularConfig& config, const TabularResult& result, size_t agent,
                       size_t max_moves = 200);

}  // namespace lockstep::algos
