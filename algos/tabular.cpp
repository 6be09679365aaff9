// Tabular TD learning, K agents in lockstep (the book's chapter 2, batched).
//
// Every agent has its own Q (or V) table, eligibility traces, environment
// instance and Philox stream (seed, Sample, agent), so an agent's numbers
// never depend on the other agents or on the thread count. Per step:
//   1. the environment steps all K instances with the agents' chosen actions;
//   2. each agent (in parallel shards) computes its TD target, updates its
//      table, and chooses its next action epsilon-greedily, ties broken by a
//      Philox draw.
#include "algos/tabular.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "engine/digest.h"
#include "engine/error.h"
#include "engine/memory.h"
#include "engine/rng.h"
#include "envs/grid_worlds.h"
#include "envs/registry.h"

namespace lockstep::algos {
namespace {

enum class Method { TD0, TDLambda, Sarsa, ExpectedSarsa, QLearning, SarsaLambda };

Method parse_method(const std::string& name) {
  if (name == "td0") return Method::TD0;
  if (name == "td_lambda") return Method::TDLambda;
  if (name == "sarsa") return Method::Sarsa;
  if (name == "expected_sarsa") return Method::ExpectedSarsa;
  if (name == "q_learning") return Method::QLearning;
  if (name == "sarsa_lambda") return Method::SarsaLambda;
  throw InputError("method: unknown tabular method '" + name +
                   "' (known: td0, td_lambda, sarsa, expected_sarsa, q_learning, sarsa_lambda)");
}

bool is_prediction(Method m) {
  return m == Method::TD0 || m == Method::TDLambda;
}

// Greedy action with ties broken uniformly by a draw from the agent's stream.
uint32_t greedy(const double* q, size_t actions, RngStream& rng) {
  double best = q[0];
  uint32_t count = 1;
  for (size_t a = 1; a < actions; ++a) {
    if (q[a] > best) {
      best = q[a];
      count = 1;
    } else if (q[a] == best) {
      ++count;
    }
  }
  uint32_t pick = count == 1 ? 0 : rng.uniform_int(count);
  for (size_t a = 0; a < actions; ++a)
    if (q[a] == best && pick-- == 0) return static_cast<uint32_t>(a);
  return 0;
}

// The book's rules act on its grids' cells: actions 0-3 = north, east, south, west.
constexpr int32_t kSouth = 2;
constexpr int32_t kBeforeGoal = envs::BookGrid::before_goal;

// `forced` >= 0 replaces the greedy choice (the book's rule next to the goal);
// exploration draws the same either way.
uint32_t epsilon_greedy(const double* q, size_t actions, double epsilon, RngStream& rng,
                        int32_t forced = -1) {
  if (rng.uniform_double() < epsilon) return rng.uniform_int(static_cast<uint32_t>(actions));
  return forced >= 0 ? static_cast<uint32_t>(forced) : greedy(q, actions, rng);
}

// sum_a pi(a|s) Q(s, a) for the epsilon-greedy policy (ties share the greedy mass).
double expected_value(const double* q, size_t actions, double epsilon) {
  const double best = *std::max_element(q, q + actions);
  double sum = 0;
  for (size_t a = 0; a < actions; ++a) sum += q[a];
  return epsilon * sum / static_cast<double>(actions) + (1.0 - epsilon) * best;
}

}  // namespace

void validate(const TabularConfig& c) {
  TabularConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  const envs::EnvInfo& info = envs::find_env(c.env_id);
  // Tables (Q and traces, float64) and each agent's environment and stream.
  const auto states = static_cast<long double>(info.spec.observation_space.n),
             actions = static_cast<long double>(info.spec.action_space.n);
  MemoryBudget()
      .add("the tables", {static_cast<long double>(c.agents), states, actions, 8, 3})
      .add("the agents", {static_cast<long double>(c.agents), 512})
      .check("this config");
  if (c.book_rules && c.env_id != "book/CliffWalking" && c.env_id != "book/GridWorld")
    throw InputError(
        "book_rules applies to the book's grids (book/CliffWalking, book/GridWorld), "
        "not " +
        c.env_id);
  if (!c.obstacles.empty()) {  // constructing one instance checks the layout
    ThreadPool pool(1);
    VectorEnvOptions options;
    options.obstacles = c.obstacles;
    envs::make_vector_env(c.env_id, options, pool);
  }
  if (!info.spec.observation_space.is_discrete() || !info.spec.action_space.is_discrete())
    throw InputError("env_id: tabular methods need discrete observations and actions; " + c.env_id +
                     " has " + info.spec.observation_space.describe());
}

bool is_control(const TabularConfig& config) {
  return !is_prediction(parse_method(config.method));
}

TabularTrainer::TabularTrainer(const TabularConfig& config, ThreadPool& pool)
    : config_(config), pool_(pool) {
  validate(config_);
  const size_t K = config_.agents;
  VectorEnvOptions options;
  options.num_envs = K;
  options.shard_size = config_.shard_size;
  options.obstacles = config_.obstacles;
  env_ = envs::make_vector_env(config_.env_id, options, pool_);
  num_states_ = static_cast<size_t>(env_->spec().observation_space.n);
  num_actions_ = static_cast<size_t>(env_->spec().action_space.n);
  const size_t S = num_states_, A = num_actions_;
  const Method method = parse_method(config_.method);
  method_ = static_cast<uint8_t>(method);
  replacing_ = config_.traces == "replacing";
  per_iteration_ = config_.iteration_episodes();
  (is_prediction(method) ? v_ : q_).assign(is_prediction(method) ? K * S : K * S * A, 0.0);
  traces_.assign(method == Method::SarsaLambda ? K * S * A
                 : method == Method::TDLambda  ? K * S
                                               : 0,
                 0.0);
  cell_.assign(K, 0);
  action_.assign(K, 0);
  episode_return_.assign(K, 0.0);
  recent_.assign(K * kRecent, 0.0);
  stream_words_.assign(K, 0);
  episodes_done_.assign(K, 0);
  value_updates_.assign(K, 0);
  const bool checks = config_.path_checks > 0 && !is_prediction(method);
  route_moves_.assign(checks ? K * config_.path_checks : 0, -1);
  streams_.resize(K);
  ended_.assign(K, 0);
  ended_return_.assign(K, 0.0);
  metrics_.assign(metric_names().size(), 0.0);
  if (checks) find_path_ = std::make_unique<GreedyPathFinder>(config_);

  const std::vector<uint64_t> per_state = {K, S}, per_action = {K, S, A};
  state_ = {is_prediction(method) ? view_of("v", v_, StatePart::Parameters, per_state)
                                  : view_of("q", q_, StatePart::Parameters, per_action)};
  if (!traces_.empty())
    state_.push_back(view_of("traces", traces_, StatePart::Optimizer,
                             method == Method::SarsaLambda ? per_action : per_state));
  for (const BufferView& b : env_->state_buffers()) state_.push_back(b);
  state_.push_back(view_of("agent_cell", cell_, StatePart::Environment));
  state_.push_back(view_of("agent_action", action_, StatePart::Environment));
  state_.push_back(view_of("agent_return", episode_return_, StatePart::Environment));
  state_.push_back(view_of("agent_recent_returns", recent_, StatePart::Environment, {K, kRecent}));
  if (!route_moves_.empty())
    state_.push_back(view_of("agent_route_moves", route_moves_, StatePart::Environment,
                             {K, config_.path_checks}));
  state_.push_back(view_of("agent_stream_words", stream_words_, StatePart::Rng));
  state_.push_back(view_of("agent_episodes", episodes_done_, StatePart::Rng));
  state_.push_back(view_of("agent_value_updates", value_updates_, StatePart::Rng));
  state_.push_back(view_of("counters", counters_, StatePart::Rng));

  // Every agent starts in the start cell with an action drawn from its stream.
  env_->reset(config_.seed);
  start_cell_ = static_cast<int32_t>(env_->observations()[0]);
  pool_.for_each_shard(K, config_.shard_size, [&](size_t, size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) {
      RngStream stream(config_.seed, StreamPurpose::Sample, static_cast<uint32_t>(k));
      cell_[k] = start_cell_;
      action_[k] = choose(k, cell_[k], stream);
      stream_words_[k] = stream.counter;
    }
  });
}

TabularTrainer::~TabularTrainer() = default;

const EnvSpec& TabularTrainer::env_spec() const {
  return env_->spec();
}

const std::vector<std::string>& TabularTrainer::metric_names() const {
  // Of the iteration: the episodes that ended (all agents), their mean return
  // (NaN: none), the slowest agent's exploration rate, the value updates.
  static const std::vector<std::string> names = {"episodes", "mean_return", "epsilon",
                                                 "value_updates"};
  return names;
}

uint64_t TabularTrainer::planned_iterations() const {
  return (config_.episodes + per_iteration_ - 1) / per_iteration_;
}

bool TabularTrainer::more(uint64_t until_steps) const {
  const uint64_t slowest = *std::min_element(episodes_done_.begin(), episodes_done_.end());
  return slowest < config_.episodes && (until_steps == 0 || steps() < until_steps);
}

// The behaviour policy: uniform random for prediction, epsilon-greedy on Q for control.
int32_t TabularTrainer::choose(size_t k, int32_t s, RngStream& rng) const {
  const size_t A = num_actions_;
  if (config_.book_rules && s == start_cell_) return 0;  // north
  if (q_.empty()) return static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(A)));
  const int32_t forced = config_.book_rules && s == kBeforeGoal ? kSouth : -1;
  return static_cast<int32_t>(epsilon_greedy(&q_[(k * num_states_ + static_cast<size_t>(s)) * A], A,
                                             config_.epsilon_at(episodes_done_[k]), rng, forced));
}

void TabularTrainer::iterate() {
  const size_t K = config_.agents;
  const uint64_t target = std::min(config_.episodes, (iteration() + 1) * per_iteration_);
  for (size_t k = 0; k < K; ++k)
    streams_[k] =
        RngStream(config_.seed, StreamPurpose::Sample, static_cast<uint32_t>(k), stream_words_[k]);
  std::fill(ended_.begin(), ended_.end(), 0);
  std::fill(ended_return_.begin(), ended_return_.end(), 0.0);
  const uint64_t updates_before = total_value_updates();
  uint64_t slowest = 0;
  do {
    {
      const PhaseTimer timer(times_.env);
      env_->step(std::span<const int32_t>(action_));
    }
    {
      const PhaseTimer timer(times_.optimizer);  // the TD updates and the next actions
      step_agents();
    }
    counters_[1] += K;
    slowest = *std::min_element(episodes_done_.begin(), episodes_done_.end());
    if (find_path_) check_paths(slowest);
  } while (slowest < target);
  for (size_t k = 0; k < K; ++k) stream_words_[k] = streams_[k].counter;
  ++counters_[0];
  uint64_t ended = 0;
  double returns = 0;
  for (size_t k = 0; k < K; ++k) {  // in agent order: the same sum for any thread count
    ended += ended_[k];
    returns += ended_return_[k];
  }
  metrics_ = {
      static_cast<double>(ended),
      ended ? returns / static_cast<double>(ended) : std::numeric_limits<double>::quiet_NaN(),
      config_.epsilon_at(slowest), static_cast<double>(total_value_updates() - updates_before)};
}

uint64_t TabularTrainer::episodes_done() const {
  uint64_t sum = 0;
  for (uint64_t e : episodes_done_) sum += e;
  return sum;
}

uint64_t TabularTrainer::total_value_updates() const {
  uint64_t sum = 0;
  for (uint64_t u : value_updates_) sum += u;
  return sum;
}

// One lockstep step of every agent: its TD update and its next action.
void TabularTrainer::step_agents() {
  const size_t S = num_states_, A = num_actions_;
  const auto method = static_cast<Method>(method_);
  const bool replacing = replacing_;
  const auto obs = env_->observations();
  const auto final_obs = env_->final_observations();
  pool_.for_each_shard(config_.agents, config_.shard_size, [&](size_t, size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) {
      if (episodes_done_[k] >= config_.episodes) continue;  // finished: frozen
      RngStream& stream = streams_[k];
      const bool terminated = env_->terminated()[k] != 0,
                 done = terminated || env_->truncated()[k] != 0;
      const int32_t s = cell_[k], a = action_[k];
      const double r = env_->rewards()[k];
      const auto s_next = static_cast<int32_t>(done ? final_obs[k] : obs[k]);
      const auto s_reset = static_cast<int32_t>(obs[k]);  // the state the next action is chosen in
      const double gamma = config_.gamma, alpha = config_.alpha;
      const bool update = !(config_.book_rules && s == start_cell_);
      double* q = q_.empty() ? nullptr : &q_[k * S * A];
      double* v = v_.empty() ? nullptr : &v_[k * S];
      int32_t a_next = 0;
      switch (method) {
        case Method::TD0:
        case Method::TDLambda: {
          const double target = r + (terminated ? 0.0 : gamma * v[s_next]);
          const double delta = target - v[s];
          if (method == Method::TD0) {
            if (update) v[s] += alpha * delta;
          } else if (update) {
            double* e = &traces_[k * S];
            e[s] += 1.0;  // accumulating trace
            for (size_t x = 0; x < S; ++x) {
              v[x] += alpha * delta * e[x];
              e[x] *= gamma * config_.lambda;
            }
          }
          a_next = choose(k, done ? s_reset : s_next, stream);
          break;
        }
        case Method::Sarsa:
        case Method::SarsaLambda: {
          // A' from S' before the update (on-policy target).
          const int32_t a_target = terminated ? 0 : choose(k, s_next, stream);
          const double target = r + (terminated ? 0.0 : gamma * q[s_next * A + a_target]);
          const double delta = target - q[s * A + a];
          if (method == Method::Sarsa) {
            if (update) q[s * A + a] += alpha * delta;
          } else if (update) {
            double* e = &traces_[k * S * A];
            if (replacing) {
              for (size_t b = 0; b < A; ++b) e[s * A + b] = 0.0;
              e[s * A + a] = 1.0;
            } else {
              e[s * A + a] += 1.0;
            }
            for (size_t x = 0; x < S * A; ++x) {
              q[x] += alpha * delta * e[x];
              e[x] *= gamma * config_.lambda;
            }
          }
          a_next = done ? choose(k, s_reset, stream) : a_target;
          break;
        }
        case Method::ExpectedSarsa:
        case Method::QLearning: {
          const double* qn = &q[s_next * A];
          const double next_value =
              method == Method::QLearning
                  ? *std::max_element(qn, qn + A)
                  : expected_value(qn, A, config_.epsilon_at(episodes_done_[k]));
          const double target = r + (terminated ? 0.0 : gamma * next_value);
          if (update) q[s * A + a] += alpha * (target - q[s * A + a]);
          a_next = choose(k, done ? s_reset : s_next, stream);
          break;
        }
      }
      value_updates_[k] += update;
      episode_return_[k] += r;
      if (done) {
        ++episodes_done_[k];
        recent_[k * kRecent + (episodes_done_[k] - 1) % kRecent] = episode_return_[k];
        ++ended_[k];
        ended_return_[k] += episode_return_[k];
        episode_return_[k] = 0;
        if (!traces_.empty()) {
          const size_t width = method == Method::SarsaLambda ? S * A : S;
          std::fill(traces_.begin() + static_cast<long>(k * width),
                    traces_.begin() + static_cast<long>((k + 1) * width), 0.0);
        }
      }
      cell_[k] = done ? s_reset : s_next;
      action_[k] = a_next;
    }
  });
}

// With a constant alpha the tables never settle, so one final greedy path
// says little about what an agent has learned: path checks follow every
// agent's greedy path at `path_checks` evenly spaced points of the second
// half of training (by the slowest agent's episodes), after the step on which
// the slowest agent reaches each point. A report: the tables are only read.
void TabularTrainer::check_paths(uint64_t slowest) {
  const uint64_t half = config_.episodes / 2, checks = config_.path_checks;
  uint64_t& done = counters_[2];
  if (slowest < half || done >= checks) return;
  if ((slowest - half) * checks < done * (config_.episodes - half)) return;
  for (size_t k = 0; k < config_.agents; ++k) {
    const GreedyPath& p = (*find_path_)(q_, k);
    route_moves_[k * checks + done] =
        p.reached_goal ? static_cast<int32_t>(p.cells.size() - 1) : -1;
  }
  ++done;
}

Digest128 TabularTrainer::param_digest() const {
  Hasher h;
  h.update(q_.empty() ? v_ : q_);
  return h.finish();
}

TabularResult TabularTrainer::result() const {
  const size_t K = config_.agents, S = num_states_, A = num_actions_;
  TabularResult r;
  r.num_states = S;
  r.num_actions = A;
  r.q = q_;
  r.v = v_;
  r.steps = steps();
  r.updates = total_value_updates();
  if (!q_.empty()) {
    r.v.assign(K * S, 0.0);
    for (size_t x = 0; x < K * S; ++x) r.v[x] = *std::max_element(&q_[x * A], &q_[x * A] + A);
  }
  for (size_t k = 0; k < K; ++k) {
    const size_t n = std::min<uint64_t>(episodes_done_[k], kRecent);
    double sum = 0;
    for (size_t i = 0; i < n; ++i) sum += recent_[k * kRecent + i];
    r.mean_return_last_100.push_back(n == 0 ? 0.0 : sum / static_cast<double>(n));
  }
  return r;
}

RunReport TabularTrainer::report() {
  RunReport report;
  const TabularResult r = result();
  double mean_return = 0;
  for (double x : r.mean_return_last_100) mean_return += x / static_cast<double>(config_.agents);
  const double seconds = times_.env + times_.optimizer;
  report.values = {{"value_updates", static_cast<double>(r.updates)},
                   {"updates_per_s", static_cast<double>(r.updates) / std::max(seconds, 1e-9)},
                   {"mean_return_last_100", mean_return}};
  char line[256];
  std::snprintf(line, sizeof line, "%llu value updates (%.3g per second of training)",
                static_cast<unsigned long long>(r.updates),
                static_cast<double>(r.updates) / std::max(seconds, 1e-9));
  report.lines.push_back(line);
  if (q_.empty()) return report;
  // Every agent's greedy path at the end.
  GreedyPathFinder find_path(config_);
  std::map<size_t, size_t> lengths;
  size_t goal = 0;
  for (size_t k = 0; k < config_.agents; ++k) {
    const GreedyPath p = find_path(q_, k);
    goal += p.reached_goal;
    if (p.reached_goal) ++lengths[p.cells.size() - 1];
  }
  report.values.push_back({"agents_reaching_goal", static_cast<double>(goal)});
  std::string text = "greedy paths: " + std::to_string(goal) + "/" +
                     std::to_string(config_.agents) + " agents reach the goal; moves:";
  for (const auto& [moves, n] : lengths)
    text += " " + std::to_string(moves) + " x" + std::to_string(n);
  report.lines.push_back(text);
  // Path checks: each agent's most frequent route (by moves; -1: no goal;
  // the fewest moves among equally frequent ones) and the share of checks it held.
  const uint64_t checks = counters_[2];
  if (checks == 0) return report;
  std::map<int64_t, size_t> usual;
  double lowest = 1, mean = 0;
  for (size_t k = 0; k < config_.agents; ++k) {
    std::map<int64_t, uint32_t> routes;
    for (uint64_t c = 0; c < checks; ++c) ++routes[route_moves_[k * config_.path_checks + c]];
    const auto most =
        std::max_element(routes.begin(), routes.end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; });
    const double share = static_cast<double>(most->second) / static_cast<double>(checks);
    ++usual[most->first];
    lowest = std::min(lowest, share);
    mean += share / static_cast<double>(config_.agents);
  }
  report.values.push_back({"path_checks", static_cast<double>(checks)});
  report.values.push_back({"usual_route_share", mean});
  text = "path checks: " + std::to_string(checks) +
         " in the second half; each agent's usual route, moves:";
  for (const auto& [moves, n] : usual)
    text += " " + std::to_string(moves) + " x" + std::to_string(n);
  std::snprintf(line, sizeof line, "; taken in %.1f%% of checks on average, %.1f%% at the least",
                100 * mean, 100 * lowest);
  report.lines.push_back(text + line);
  return report;
}

TabularResult train_tabular(const TabularConfig& config, ThreadPool& pool) {
  TabularTrainer trainer(config, pool);
  while (trainer.more(0)) trainer.iterate();
  return trainer.result();
}

GreedyPathFinder::GreedyPathFinder(const TabularConfig& config) : config_(config) {
  VectorEnvOptions options;
  options.obstacles = config.obstacles;
  env_ = envs::make_vector_env(config.env_id, options, pool_);
  seen_.assign(static_cast<size_t>(env_->spec().observation_space.n), 0);
  path_.cells.reserve(201);  // the default 200 moves and the start
}

GreedyPathFinder::~GreedyPathFinder() = default;

const GreedyPath& GreedyPathFinder::operator()(std::span<const double> q, size_t agent,
                                               size_t max_moves) {
  env_->reset(config_.seed);
  const size_t S = static_cast<size_t>(env_->spec().observation_space.n),
               A = static_cast<size_t>(env_->spec().action_space.n);
  GreedyPath& path = path_;  // reused: following paths during training allocates nothing
  path.cells.clear();
  path.cells.reserve(max_moves + 1);
  path.episode_return = 0;
  path.reached_goal = path.fell = false;
  auto cell = static_cast<int32_t>(env_->observations()[0]);
  path.cells.push_back(cell);
  seen_.assign(S, 0);
  seen_[static_cast<size_t>(cell)] = 1;
  RngStream rng(config_.seed, StreamPurpose::Evaluation, static_cast<uint32_t>(agent));
  for (size_t move = 0; move < max_moves; ++move) {
    int32_t a;
    if (config_.book_rules && move == 0)
      a = 0;
    else if (config_.book_rules && cell == kBeforeGoal)
      a = kSouth;
    else if (!q.empty())
      a = static_cast<int32_t>(greedy(&q[(agent * S + static_cast<size_t>(cell)) * A], A, rng));
    else
      break;  // prediction methods have no policy to follow
    env_->step(std::span<const int32_t>(&a, 1));
    path.episode_return += env_->rewards()[0];
    const bool done = env_->terminated()[0] != 0;
    cell = static_cast<int32_t>(done ? env_->final_observations()[0] : env_->observations()[0]);
    if (env_->rewards()[0] <= -100.0) {
      path.fell = true;
      break;
    }
    path.cells.push_back(cell);
    if (done) {
      path.reached_goal = true;
      break;
    }
    if (seen_[static_cast<size_t>(cell)]) break;  // a loop
    seen_[static_cast<size_t>(cell)] = 1;
  }
  return path;
}

GreedyPath greedy_path(const TabularConfig& config, const TabularResult& result, size_t agent,
                       size_t max_moves) {
  return GreedyPathFinder(config)(result, agent, max_moves);
}

}  // namespace lockstep::algos

namespace lockstep::algos {
namespace {

// A trained tabular run's policy on fresh environments: instance i acts with
// agent i mod K's table, greedily (deterministic) or epsilon-greedily at the
// exploration rate training ended with, the book's rules as in training;
// prediction methods act as the uniform random policy they evaluated.
class TabularActor final : public Actor {
 public:
  TabularActor(const TabularConfig& config, ThreadPool& pool, size_t instances, uint64_t seed,
               ActorUse use)
      : config_(config), seed_(seed), purpose_(actor_action_purpose(use)), streams_(instances) {
    VectorEnvOptions options;
    options.num_envs = instances;
    options.shard_size = config.shard_size;
    options.obstacles = config.obstacles;
    options.reset_purpose = actor_reset_purpose(use);
    env_ = std::make_unique<WrappedVectorEnv>(envs::make_vector_env(config.env_id, options, pool),
                                              WrapperOptions{});
    num_states_ = static_cast<size_t>(env_->spec().observation_space.n);
    num_actions_ = static_cast<size_t>(env_->spec().action_space.n);
    if (is_control(config)) q_.assign(config.agents * num_states_ * num_actions_, 0.0);
  }
  const EnvSpec& env_spec() const override { return env_->spec(); }
  std::vector<BufferView> checkpoint_buffers() override {
    if (q_.empty()) return {};
    return {view_of("q", q_, StatePart::Parameters, {config_.agents, num_states_, num_actions_})};
  }
  void reset() override {
    env_->reset(seed_);
    start_cell_ = static_cast<int32_t>(env_->observations()[0]);
    for (size_t i = 0; i < streams_.size(); ++i)
      streams_[i] = RngStream(seed_, purpose_, static_cast<uint32_t>(i));
  }
  void draw_actions(uint64_t, bool deterministic, std::span<int32_t> actions,
                    std::span<float>) override {
    const auto obs = env_->observations();
    const double epsilon = deterministic ? 0.0 : config_.epsilon_at(config_.episodes);
    for (size_t i = 0; i < actions.size(); ++i) {
      const auto cell = static_cast<int32_t>(obs[i]);
      RngStream& rng = streams_[i];
      if (config_.book_rules && cell == start_cell_) {
        actions[i] = 0;  // north
      } else if (q_.empty()) {
        actions[i] = static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(num_actions_)));
      } else {
        const size_t agent = i % config_.agents;
        const int32_t forced = config_.book_rules && cell == kBeforeGoal ? kSouth : -1;
        actions[i] = static_cast<int32_t>(
            epsilon_greedy(&q_[(agent * num_states_ + static_cast<size_t>(cell)) * num_actions_],
                           num_actions_, epsilon, rng, forced));
      }
    }
  }
  void step(std::span<const int32_t> actions) override { env_->step(actions); }
  void step(std::span<const float>) override {
    throw InputError(config_.env_id + ": tabular policies act in discrete action spaces");
  }
  WrappedVectorEnv& env() override { return *env_; }

 private:
  const TabularConfig config_;
  uint64_t seed_;
  StreamPurpose purpose_;
  std::unique_ptr<WrappedVectorEnv> env_;
  size_t num_states_ = 0, num_actions_ = 0;
  int32_t start_cell_ = 0;
  std::vector<double> q_;
  std::vector<RngStream> streams_;
};

}  // namespace

std::unique_ptr<AlgorithmConfig> new_tabular_config() {
  return std::make_unique<ConfigOf<TabularConfig, TabularTrainer, TabularActor>>();
}

}  // namespace lockstep::algos
