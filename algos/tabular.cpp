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

TabularResult train_tabular(const TabularConfig& config, ThreadPool& pool,
                            const TabularObserver& observer) {
  validate(config);
  const Method method = parse_method(config.method);
  const bool replacing = config.traces == "replacing";
  const auto start_time = std::chrono::steady_clock::now();
  std::chrono::steady_clock::duration observer_time{};  // not training: left out of `seconds`
  const size_t K = config.agents;
  VectorEnvOptions options;
  options.num_envs = K;
  options.shard_size = config.shard_size;
  options.obstacles = config.obstacles;
  auto env = envs::make_vector_env(config.env_id, options, pool);
  const size_t S = static_cast<size_t>(env->spec().observation_space.n);
  const size_t A = static_cast<size_t>(env->spec().action_space.n);

  TabularResult result;
  result.num_states = S;
  result.num_actions = A;
  result.q.assign(is_prediction(method) ? 0 : K * S * A, 0.0);
  result.v.assign(K * S, 0.0);
  std::vector<double> traces(method == Method::SarsaLambda ? K * S * A
                             : method == Method::TDLambda  ? K * S
                                                           : 0,
                             0.0);
  std::vector<uint64_t> episodes_done(K, 0), updates(K, 0);
  std::vector<RngStream> rng(K);  // per agent; plain data, kept with its block cache
  std::vector<int32_t> state(K), action(K);
  constexpr size_t kRecent = 100;  // last 100 episode returns per agent, a ring buffer
  std::vector<double> recent(K * kRecent, 0.0), episode_return(K, 0.0);

  env->reset(config.seed);
  const auto start_cell = static_cast<int32_t>(env->observations()[0]);
  auto epsilon_at = [&](uint64_t episode) {
    if (config.epsilon_decay_episodes == 0) return config.epsilon;
    const double frac = std::min(
        1.0, static_cast<double>(episode) / static_cast<double>(config.epsilon_decay_episodes));
    return config.epsilon + (config.epsilon_final - config.epsilon) * frac;
  };
  // The behaviour policy: uniform random for prediction, epsilon-greedy on Q for control.
  auto choose = [&](size_t k, int32_t s, RngStream& rng) -> int32_t {
    if (config.book_rules && s == start_cell) return 0;  // north
    if (is_prediction(method))
      return static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(A)));
    const int32_t forced = config.book_rules && s == kBeforeGoal ? kSouth : -1;
    return static_cast<int32_t>(
        epsilon_greedy(&result.q[(k * S + s) * A], A, epsilon_at(episodes_done[k]), rng, forced));
  };
  pool.for_each_shard(K, config.shard_size, [&](size_t, size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) {
      rng[k] = RngStream(config.seed, StreamPurpose::Sample, static_cast<uint32_t>(k));
      state[k] = start_cell;
      action[k] = choose(k, state[k], rng[k]);
    }
  });

  size_t remaining = K;
  while (remaining > 0) {
    env->step(std::span<const int32_t>(action));
    const auto obs = env->observations();
    const auto final_obs = env->final_observations();
    pool.for_each_shard(K, config.shard_size, [&](size_t, size_t begin, size_t end) {
      for (size_t k = begin; k < end; ++k) {
        if (episodes_done[k] >= config.episodes) continue;  // finished: frozen
        RngStream& stream = rng[k];
        const bool terminated = env->terminated()[k] != 0,
                   done = terminated || env->truncated()[k] != 0;
        const int32_t s = state[k], a = action[k];
        const double r = env->rewards()[k];
        const auto s_next = static_cast<int32_t>(done ? final_obs[k] : obs[k]);
        const auto s_reset =
            static_cast<int32_t>(obs[k]);  // the state the next action is chosen in
        const double gamma = config.gamma, alpha = config.alpha;
        const bool update = !(config.book_rules && s == start_cell);
        double* q = result.q.empty() ? nullptr : &result.q[k * S * A];
        double* v = &result.v[k * S];
        int32_t a_next = 0;
        switch (method) {
          case Method::TD0:
          case Method::TDLambda: {
            const double target = r + (terminated ? 0.0 : gamma * v[s_next]);
            const double delta = target - v[s];
            if (method == Method::TD0) {
              if (update) v[s] += alpha * delta;
            } else if (update) {
              double* e = &traces[k * S];
              e[s] += 1.0;  // accumulating trace
              for (size_t x = 0; x < S; ++x) {
                v[x] += alpha * delta * e[x];
                e[x] *= gamma * config.lambda;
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
              double* e = &traces[k * S * A];
              if (replacing) {
                for (size_t b = 0; b < A; ++b) e[s * A + b] = 0.0;
                e[s * A + a] = 1.0;
              } else {
                e[s * A + a] += 1.0;
              }
              for (size_t x = 0; x < S * A; ++x) {
                q[x] += alpha * delta * e[x];
                e[x] *= gamma * config.lambda;
              }
            }
            a_next = done ? choose(k, s_reset, stream) : a_target;
            break;
          }
          case Method::ExpectedSarsa:
          case Method::QLearning: {
            const double* qn = &q[s_next * A];
            const double next_value = method == Method::QLearning
                                          ? *std::max_element(qn, qn + A)
                                          : expected_value(qn, A, epsilon_at(episodes_done[k]));
            const double target = r + (terminated ? 0.0 : gamma * next_value);
            if (update) q[s * A + a] += alpha * (target - q[s * A + a]);
            a_next = choose(k, done ? s_reset : s_next, stream);
            break;
          }
        }
        updates[k] += update;
        episode_return[k] += r;
        if (done) {
          ++episodes_done[k];
          recent[k * kRecent + (episodes_done[k] - 1) % kRecent] = episode_return[k];
          episode_return[k] = 0;
          if (!traces.empty()) {
            const size_t width = method == Method::SarsaLambda ? S * A : S;
            std::fill(traces.begin() + static_cast<long>(k * width),
                      traces.begin() + static_cast<long>((k + 1) * width), 0.0);
          }
        }
        state[k] = done ? s_reset : s_next;
        action[k] = a_next;
      }
    });
    result.steps += K;
    if (observer.every > 0 && observer.fn && (result.steps / K) % observer.every == 0) {
      const auto observe_start = std::chrono::steady_clock::now();
      observer.fn(result.steps / K, *std::min_element(episodes_done.begin(), episodes_done.end()),
                  result);
      observer_time += std::chrono::steady_clock::now() - observe_start;
    }
    remaining = 0;
    for (size_t k = 0; k < K; ++k) remaining += episodes_done[k] < config.episodes;
  }
  for (size_t k = 0; k < K; ++k) {
    result.updates += updates[k];
    const size_t n = std::min<uint64_t>(episodes_done[k], kRecent);
    double sum = 0;
    for (size_t i = 0; i < n; ++i) sum += recent[k * kRecent + i];
    result.mean_return_last_100.push_back(n == 0 ? 0.0 : sum / static_cast<double>(n));
    if (!is_prediction(method))
      for (size_t x = 0; x < S; ++x) {
        const double* qs = &result.q[(k * S + x) * A];
        result.v[k * S + x] = *std::max_element(qs, qs + A);
      }
  }
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time - observer_time)
          .count();
  return result;
}

GreedyPathFinder::GreedyPathFinder(const TabularConfig& config) : config_(config) {
  VectorEnvOptions options;
  options.obstacles = config.obstacles;
  env_ = envs::make_vector_env(config.env_id, options, pool_);
}

GreedyPathFinder::~GreedyPathFinder() = default;

GreedyPath GreedyPathFinder::operator()(const TabularResult& result, size_t agent,
                                        size_t max_moves) {
  env_->reset(config_.seed);
  const size_t S = result.num_states, A = result.num_actions;
  GreedyPath path;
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
    else if (!result.q.empty())
      a = static_cast<int32_t>(
          greedy(&result.q[(agent * S + static_cast<size_t>(cell)) * A], A, rng));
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
