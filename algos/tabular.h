#pragma once
// Tabular TD methods of the book's chapter 2, batched over independent agents.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "algos/algorithm.h"
#include "engine/config_fields.h"
#include "engine/rng.h"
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
  // One iteration (a log row; checkpoints fall between iterations) ends when
  // the slowest agent has finished this many more episodes; 0: a hundredth of
  // `episodes`.
  uint64_t episodes_per_iteration = 0;
  // The exploration rate of an agent that has finished `episode` episodes.
  double epsilon_at(uint64_t episode) const {
    if (epsilon_decay_episodes == 0) return epsilon;
    const double frac =
        std::min(1.0, static_cast<double>(episode) / static_cast<double>(epsilon_decay_episodes));
    return epsilon + (epsilon_final - epsilon) * frac;
  }
  uint64_t iteration_episodes() const {
    return episodes_per_iteration ? episodes_per_iteration : std::max<uint64_t>(1, episodes / 100);
  }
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
  v("tabular.episodes_per_iteration", c.episodes_per_iteration,
    "an iteration (log row) ends when the slowest agent has this many more episodes; 0: "
    "episodes / 100");
}

// Rejects a config whose values are out of range, naming the key.
void validate(const TabularConfig& config);

struct GreedyPath {
  std::vector<int32_t> cells;  // from the start, as visited
  double episode_return = 0;
  bool reached_goal = false;  // ended by termination, not a loop or the cliff
  bool fell = false;          // ended by a -100 reward
};

// Every agent's tables.
struct TabularResult {
  size_t num_states = 0, num_actions = 0;
  std::vector<double> q;  // [agent][state][action] (control methods)
  std::vector<double> v;  // [agent][state] (prediction methods; max_a Q for control)
  std::vector<double> mean_return_last_100;  // per agent
  uint64_t steps = 0;                        // environment steps, all agents
  uint64_t updates = 0;                      // value updates, all agents
};

bool is_control(const TabularConfig& config);  // a method with Q and a policy to follow

// Follows agent k's greedy policy (ties broken by a Philox draw) from the
// start for at most max_moves moves, or until a cell repeats. The finder keeps
// one single-instance environment, so following many paths (every agent, at
// many points of a run) builds it once.
class GreedyPathFinder {
 public:
  explicit GreedyPathFinder(const TabularConfig& config);  // config must outlive it
  ~GreedyPathFinder();
  // `q`: every agent's Q table, [agent][state][action]. The path is the
  // finder's own, valid until the next call.
  const GreedyPath& operator()(std::span<const double> q, size_t agent, size_t max_moves = 200);
  const GreedyPath& operator()(const TabularResult& result, size_t agent, size_t max_moves = 200) {
    return (*this)(result.q, agent, max_moves);
  }

 private:
  const TabularConfig& config_;
  ThreadPool pool_{1};
  std::unique_ptr<VectorEnv> env_;
  std::vector<uint8_t> seen_;
  GreedyPath path_;
};

// One path, with a finder of its own.
GreedyPath greedy_path(const TabularConfig& config, const TabularResult& result, size_t agent,
                       size_t max_moves = 200);

// K agents learning in lockstep, one iteration at a time (algos/algorithm.h):
// the tables, traces, environments, streams and counters are its state, so a
// tabular run checkpoints, resumes and verifies as any other. Each iteration's
// log row sums the episodes that ended in it (a book run ends ten million).
class TabularTrainer final : public Trainer {
 public:
  TabularTrainer(const TabularConfig& config, ThreadPool& pool);
  ~TabularTrainer() override;

  const EnvSpec& env_spec() const override;
  bool more(uint64_t until_steps) const override;
  void iterate() override;
  uint64_t iteration() const override { return counters_[0]; }
  uint64_t steps() const override { return counters_[1]; }
  uint64_t planned_iterations() const override;
  uint64_t steps_per_iteration() const override { return 0; }  // episodes vary in length
  uint64_t episodes_done() const override;
  std::span<const EpisodeRecord> episodes() const override { return {}; }
  const std::vector<std::string>& metric_names() const override;
  std::span<const double> metrics() const override { return metrics_; }
  StateDigest digest() override { return digest_of(state_); }
  std::vector<BufferView> state() override { return state_; }
  Digest128 param_digest() const override;
  const PhaseTimes& times() const override { return times_; }
  RunReport report() override;

  // The tables so far (v: max_a Q for control) and each agent's mean return.
  TabularResult result() const;

 private:
  int32_t choose(size_t agent, int32_t cell, RngStream& rng) const;
  void step_agents();
  void check_paths(uint64_t slowest_episodes);
  uint64_t total_value_updates() const;
  static constexpr size_t kRecent = 100;  // each agent's last 100 returns, a ring

  const TabularConfig config_;
  uint8_t method_ = 0;      // the config's method, parsed once (tabular.cpp's Method)
  bool replacing_ = false;  // replacing traces
  ThreadPool& pool_;
  std::unique_ptr<VectorEnv> env_;
  size_t num_states_ = 0, num_actions_ = 0;
  int32_t start_cell_ = 0;
  uint64_t per_iteration_ = 1;
  // The state: q or v (parameters), traces (optimizer), the environments,
  // each agent's cell, action, return so far and last 100 returns
  // (environment), each agent's stream position, episodes and value updates,
  // and the run's counters (rng).
  std::vector<double> q_, v_, traces_;
  std::vector<int32_t> cell_, action_;
  std::vector<double> episode_return_, recent_;
  std::vector<uint64_t> stream_words_, episodes_done_, value_updates_;
  std::vector<uint64_t> counters_{0, 0, 0};  // {iteration, steps, path checks done}
  std::vector<int32_t> route_moves_;  // [agent][check]: moves of its greedy path, -1: no goal
  std::vector<BufferView> state_;
  // Scratch of an iteration: the streams (from stream_words_), the episodes
  // that ended and their returns, per agent (summed in agent order).
  std::vector<RngStream> streams_;
  std::vector<uint64_t> ended_;
  std::vector<double> ended_return_;
  std::vector<double> metrics_;
  std::unique_ptr<GreedyPathFinder> find_path_;
  PhaseTimes times_;
};

// Trains until every agent has finished its episodes.
TabularResult train_tabular(const TabularConfig& config, ThreadPool& pool);

// The registry's entry (algos/registry.cpp).
std::unique_ptr<AlgorithmConfig> new_tabular_config();

}  // namespace lockstep::algos
