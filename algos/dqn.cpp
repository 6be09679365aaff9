// Batched DQN, top to bottom: the config's checks, the trainer (act, store,
// train, track the target), the acting policy for eval and export, and the
// registry's entry.
//
// Determinism: exploration draws come from (seed, Explore, instance) at the
// vector step, replay batches from (seed, ReplaySample, update); networks cut
// batches into shards fixed by the config. Nothing depends on --threads.
#include "algos/dqn.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/error.h"
#include "engine/memory.h"
#include "engine/rng.h"
#include "envs/registry.h"
#include "kernels/losses.h"

namespace lockstep::algos {
namespace {

// Words of an instance's exploration stream per vector step (a draw, and an
// action drawn with rejection: far fewer are ever used).
constexpr uint64_t kExploreWords = 64;
// The acting policy's noise stream (noisy nets) beside the instances' ones.
constexpr uint32_t kNoiseIndex = 0xFFFFFFFEu;

// The first action of the largest Q (torch.argmax's tie rule).
int32_t greedy(const float* q, size_t actions) {
  size_t best = 0;
  for (size_t a = 1; a < actions; ++a)
    if (q[a] > q[best]) best = a;
  return static_cast<int32_t>(best);
}

// CleanRL's linear_schedule: slope t + start, never past the end value.
double linear(double from, double to, uint64_t step, uint64_t steps) {
  const double slope = (to - from) / static_cast<double>(steps);
  const double value = slope * static_cast<double>(step) + from;
  return to < from ? std::max(value, to) : std::min(value, to);
}

ReplaySpec replay_spec(const DqnConfig& c, const EnvSpec& spec) {
  ReplaySpec r;
  r.instances = c.env.num_envs;
  r.capacity = c.loop.buffer_size;
  r.obs_dim = spec.observation_space.flat_size();
  r.storage =
      replay_storage_for(spec.observation_space.dtype, spec.observation_space.largest_high());
  // uint8 rows decode to what the env's float copy holds.
  if (r.storage != ReplaySpec::Storage::Float32)
    r.byte_scale = byte_float_scale(spec.observation_space);
  r.max_episode_steps =
      c.env.max_episode_steps >= 0 ? c.env.max_episode_steps : spec.max_episode_steps;
  r.frame_stack = spec.frame_stack;
  r.action_dim = 1;
  r.discrete = true;
  r.n_step = c.n_step;
  r.gamma = c.loop.gamma;
  r.prioritized = c.prioritized;
  r.alpha = c.per_alpha;
  r.priority_eps = c.per_eps;
  r.keep_end_obs = c.loop.keep_end_obs;
  return r;
}

QNetSpec net_spec(const DqnConfig& c, const EnvSpec& spec) {
  QNetSpec q = c.net;
  q.inputs = spec.observation_space.flat_size();
  q.input_shape = spec.observation_space.shape;
  q.actions = static_cast<size_t>(spec.action_space.n);
  q.atoms = c.distributional ? c.atoms : 1;
  return q;
}

std::vector<float> support_of(const DqnConfig& c) {
  std::vector<float> z(c.distributional ? c.atoms : 0);
  for (size_t k = 0; k < z.size(); ++k)
    z[k] = static_cast<float>(c.v_min + (c.v_max - c.v_min) * static_cast<double>(k) /
                                            static_cast<double>(c.atoms - 1));
  return z;
}

}  // namespace

// Gradient steps over the run (the learning-rate and beta schedules' length):
// act() trains at the global steps g < steps with g > learning_starts and
// g % train_every == 0.
uint64_t DqnConfig::planned_updates() const {
  const uint64_t steps = iterations() * steps_per_iteration();
  if (steps <= loop.learning_starts + 1) return 1;
  const uint64_t training_points =
      (steps - 1) / loop.train_every - loop.learning_starts / loop.train_every;
  return std::max<uint64_t>(1, training_points * loop.gradient_steps);
}

double DqnConfig::epsilon_at(uint64_t step) const {
  if (epsilon_decay2_steps == 0)
    return linear(epsilon_start, epsilon_end, step, epsilon_decay_steps);
  if (step < epsilon_decay_steps)
    return linear(epsilon_start, epsilon_mid, step, epsilon_decay_steps);
  return linear(epsilon_mid, epsilon_end, step - epsilon_decay_steps, epsilon_decay2_steps);
}

void validate(const DqnConfig& c) {
  DqnConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  validate(c.env);
  const EnvSpec spec = observed_spec(c.env);
  if (!spec.action_space.is_discrete())
    throw InputError("env_id: DQN needs discrete actions; " + c.env.env_id + " has " +
                     spec.action_space.describe());
  if (spec.observation_space.is_discrete())
    throw InputError("env_id: DQN's network needs Box observations; " + c.env.env_id + " has " +
                     spec.observation_space.describe());
  if (c.env.normalize_obs || c.env.normalize_reward)
    throw InputError("env.normalize_obs / env.normalize_reward: not supported by dqn");
  c.net.conv.validate(spec.observation_space.shape, c.env.env_id);
  if (c.net.hidden.empty() && c.net.conv.empty() && c.net.dueling)
    throw InputError("net.hidden: a dueling net needs at least one trunk layer");
  const uint64_t slots = c.loop.buffer_size / c.env.num_envs;
  const uint64_t window = c.n_step + spec.frame_stack;  // a row's steps, the next one, its stack
  if (slots < window)
    throw InputError("dqn.buffer_size: " + std::to_string(c.loop.buffer_size) +
                     " rows hold fewer than n_step + frame_stack = " + std::to_string(window) +
                     " steps of " + std::to_string(c.env.num_envs) + " instances");
  if (c.distributional && !(c.v_min < c.v_max))
    throw InputError("dqn.v_min: " + std::to_string(c.v_min) + " is not below dqn.v_max " +
                     std::to_string(c.v_max));
  validate_loop("dqn", c.loop, c.total_steps);
  // The replay's rows must be in the buffer before a batch is drawn from it.
  if (c.loop.learning_starts < c.loop.batch_size)
    throw InputError("dqn.learning_starts: " + std::to_string(c.loop.learning_starts) +
                     " steps are fewer than one batch (dqn.batch_size " +
                     std::to_string(c.loop.batch_size) + ")");
  // The first update samples rows whose n steps and the observation after them are stored.
  if (c.loop.learning_starts < (c.n_step + 1) * c.env.num_envs)
    throw InputError(
        "dqn.learning_starts: " + std::to_string(c.loop.learning_starts) +
        " steps do not complete a row of n_step + 1 = " + std::to_string(c.n_step + 1) +
        " steps of " + std::to_string(c.env.num_envs) + " instances");
  const auto rows = static_cast<long double>(slots * c.env.num_envs);
  MemoryBudget()
      .add("the replay", {rows, static_cast<long double>(replay_spec(c, spec).bytes_per_row())})
      .check("this config (dqn.buffer_size)");
}

void c51_project(std::span<const float> next_probs, std::span<const float> support,
                 std::span<const float> returns, std::span<const float> discounts,
                 std::span<float> target) {
  const size_t Z = support.size();
  const double lo = support[0], hi = support[Z - 1], dz = (hi - lo) / static_cast<double>(Z - 1);
  std::fill(target.begin(), target.end(), 0.0f);
  for (size_t b = 0; b < returns.size(); ++b) {
    float* m = &target[b * Z];
    for (size_t j = 0; j < Z; ++j) {
      const double tz =
          std::clamp(returns[b] + static_cast<double>(discounts[b]) * support[j], lo, hi);
      const double pos = (tz - lo) / dz;
      const auto l = static_cast<size_t>(std::floor(pos)), u = static_cast<size_t>(std::ceil(pos));
      const double p = next_probs[b * Z + j];
      if (l == u) {
        m[l] += static_cast<float>(p);
      } else {
        m[l] += static_cast<float>(p * (static_cast<double>(u) - pos));
        m[u] += static_cast<float>(p * (pos - static_cast<double>(l)));
      }
    }
  }
}

namespace {

// One row's softmax into `probs` (exp in float: one call per atom, the
// largest logit subtracted first); returns the row's log-sum-exp.
double softmax_row(const float* x, size_t atoms, float* probs) {
  const float top = *std::max_element(x, x + atoms);
  double sum = 0;
  for (size_t z = 0; z < atoms; ++z) {
    probs[z] = std::exp(x[z] - top);
    sum += probs[z];
  }
  for (size_t z = 0; z < atoms; ++z) probs[z] = static_cast<float>(probs[z] / sum);
  return std::log(sum) + top;
}

}  // namespace

void softmax_rows(std::span<const float> logits, size_t atoms, std::span<float> probs) {
  for (size_t r = 0; r * atoms < logits.size(); ++r)
    softmax_row(&logits[r * atoms], atoms, &probs[r * atoms]);
}

void expected_values(std::span<const float> logits, std::span<const float> support,
                     std::span<float> values) {
  const size_t Z = support.size();
  for (size_t r = 0; r < values.size(); ++r) {
    const float* x = &logits[r * Z];
    const float top = *std::max_element(x, x + Z);
    double sum = 0, weighted = 0;
    for (size_t z = 0; z < Z; ++z) {
      const float e = std::exp(x[z] - top);
      sum += e;
      weighted += static_cast<double>(e) * support[z];
    }
    values[r] = static_cast<float>(weighted / sum);
  }
}

void q_targets(std::span<const float> target_next, std::span<const float> online_next,
               size_t actions, std::span<const float> returns, std::span<const float> discounts,
               std::span<float> targets) {
  for (size_t b = 0; b < targets.size(); ++b) {
    const float* row = &target_next[b * actions];
    const float next = online_next.empty()
                           ? *std::max_element(row, row + actions)
                           : row[static_cast<size_t>(greedy(&online_next[b * actions], actions))];
    targets[b] = returns[b] + discounts[b] * next;
  }
}

// --- The trainer -----------------------------------------------------------------------------

DqnTrainer::DqnTrainer(const DqnConfig& c, ThreadPool& pool)
    : config_(c),
      pool_(pool),
      env_((validate(c), c.env), pool, c.seed, true),
      online_(net_spec(c, env_.spec()), std::max(c.loop.batch_size, c.env.num_envs),
              c.env.shard_size, c.seed, "q"),
      target_(net_spec(c, env_.spec()), c.loop.batch_size, c.env.shard_size, c.seed, "q"),
      optimizer_(c.optim, online_.params(), c.planned_updates()),
      replay_(replay_spec(c, env_.spec())),
      batch_(replay_.spec(), c.loop.batch_size) {
  const size_t n = c.env.num_envs, d = env_.spec().observation_space.flat_size(),
               A = online_.actions(), B = c.loop.batch_size;
  target_.track(online_, 1.0f);
  params_ = online_.params();  // spans into buffers that never move
  grads_ = online_.grads();
  if (env_.env().observation_dtype() == Dtype::UInt8)
    obs_before_u8_.resize(n * d);
  else
    obs_before_.resize(n * d);
  actions_.resize(n);
  terminal_.resize(n);
  online_next_.resize(B * online_.outputs());
  support_ = support_of(c);
  if (c.distributional) {
    values_.resize(std::max(B, n) * A);
    probs_.resize(B * c.atoms);
    target_probs_.resize(B * c.atoms);
  }
  targets_.resize(B);
  chosen_.resize(B);
  td_.resize(B);
  d_q_.assign(B * online_.outputs(), 0.0f);
  episodes_.reserve(c.steps_per_iteration());
  metrics_.assign(metric_names().size(), 0.0);
  env_.reset();
  state_ = online_.state_buffers("q");
  for (const BufferView& b : target_.state_buffers("target")) state_.push_back(b);
  for (const BufferView& b : optimizer_.state_buffers()) state_.push_back(b);
  for (const BufferView& b : env_.state_buffers()) state_.push_back(b);
  for (const BufferView& b : replay_.state_buffers()) state_.push_back(b);
  state_.push_back(view_of("counters", counters_, StatePart::Rng));
}

DqnTrainer::~DqnTrainer() = default;

const std::vector<std::string>& DqnTrainer::metric_names() const {
  static const std::vector<std::string> names = {"epsilon", "loss",      "q_mean",
                                                 "updates", "grad_norm", "lr"};
  return names;
}

bool DqnTrainer::more(uint64_t until_steps) const {
  return iteration() < planned_iterations() && (until_steps == 0 || steps() < until_steps);
}

void DqnTrainer::iterate() {
  episodes_.clear();
  loss_sum_ = q_sum_ = 0;
  iteration_updates_ = 0;
  const uint64_t first = steps() / config_.env.num_envs;
  for (uint64_t t = 0; t < config_.vector_steps_per_iteration(); ++t) act(first + t);
  ++counters_[0];
  const double updates = static_cast<double>(iteration_updates_);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  metrics_ = {config_.epsilon_at(steps()),
              iteration_updates_ ? loss_sum_ / updates : nan,
              iteration_updates_ ? q_sum_ / updates : nan,
              updates,
              grad_norm_,
              optimizer_.lr_at(counters_[2])};
}

// One vector step: epsilon-greedy actions, the environments' step, its rows
// into the replay, then the training points and target updates that fall in it.
void DqnTrainer::act(uint64_t vector_step) {
  const size_t n = config_.env.num_envs, A = online_.actions();
  const uint64_t first_step = steps();  // the global index of instance 0's step (CleanRL's)
  const double epsilon = config_.epsilon_at(first_step);
  bool any_greedy = false;
  {
    PhaseTimer timer(times_.sampling);
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(config_.seed, StreamPurpose::Explore, static_cast<uint32_t>(i),
                    vector_step * kExploreWords);
      if (rng.uniform_double() < epsilon) {
        actions_[i] = static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(A)));
      } else {
        actions_[i] = -1;  // greedy: after the forward pass below
        any_greedy = true;
      }
    }
  }
  const auto obs = env_.observations();
  if (any_greedy) {
    PhaseTimer timer(times_.forward);
    if (config_.net.noisy) {  // a fresh draw for every vector step
      RngStream noise(config_.seed, StreamPurpose::NoisyNet, 0,
                      vector_step * online_.noise_words());
      online_.draw_noise(noise);
    }
    online_.forward(pool_, obs.data(), n);
    std::span<const float> q = online_.q();
    if (config_.distributional) {
      expected_values(q, support_, std::span<float>(values_).first(n * A));
      q = values_;
    }
    for (size_t i = 0; i < n; ++i)
      if (actions_[i] < 0) actions_[i] = greedy(&q[i * A], A);
  }
  // The observation before the step, in the replay's dtype.
  const auto obs_u8 = env_.env().observations_u8();
  if (obs_u8.empty())
    std::copy(obs.begin(), obs.end(), obs_before_.begin());
  else
    std::copy(obs_u8.begin(), obs_u8.end(), obs_before_u8_.begin());
  {
    PhaseTimer timer(times_.env);
    env_.step(std::span<const int32_t>(actions_));
  }
  WrappedVectorEnv& env = env_.env();
  const auto terminated = env.terminated(), truncated = env.truncated();
  for (size_t i = 0; i < n; ++i) {
    // A time limit is bootstrapped from its final observation (CleanRL's
    // real_next_obs), unless the config treats it as a termination.
    terminal_[i] = terminated[i] || (truncated[i] && !config_.env.bootstrap_truncated);
  }
  {
    PhaseTimer timer(times_.shuffle);  // the replay's share
    replay_.add(ObsRows{obs_before_, obs_before_u8_},
                std::span<const int32_t>(env.executed_int_actions()), env.rewards(), terminal_,
                truncated, ObsRows{env.final_observations(), env.final_observations_u8()});
  }
  counters_[1] += n;
  for (const EpisodeEnd& e : env.finished_episodes()) {
    episodes_.push_back({steps(), e.instance, e.length, e.episode_return, e.terminated});
    ++counters_[3];
  }
  // CleanRL's schedule, per global step g of this vector step: after
  // learning_starts, train when g % train_every == 0, then update the target
  // when g % target_every == 0.
  for (uint64_t g = first_step; g < first_step + n; ++g) {
    if (g <= config_.loop.learning_starts) continue;
    if (g % config_.loop.train_every == 0)
      for (size_t k = 0; k < config_.loop.gradient_steps; ++k) update();
    if (g % config_.target_every == 0) target_.track(online_, static_cast<float>(config_.loop.tau));
  }
}

// One gradient step on a sampled batch.
void DqnTrainer::update() {
  const uint64_t u = counters_[2];
  const size_t B = config_.loop.batch_size;
  const double beta =
      config_.per_beta +
      (config_.per_beta_final - config_.per_beta) *
          std::min(1.0, static_cast<double>(u) / static_cast<double>(config_.planned_updates()));
  {
    PhaseTimer timer(times_.sampling);
    replay_.sample(config_.seed, u, B, beta, batch_);
    if (config_.net.noisy) {  // one draw per net and update (as Rainbow's reset_noise)
      RngStream online_noise(config_.seed, StreamPurpose::NoisyNet, 1, u * online_.noise_words());
      RngStream target_noise(config_.seed, StreamPurpose::NoisyNet, 2, u * target_.noise_words());
      online_.draw_noise(online_noise);
      target_.draw_noise(target_noise);
    }
  }
  const double loss = config_.distributional ? c51_loss() : td_loss();
  {
    PhaseTimer timer(times_.backward);
    online_.backward(pool_, d_q_.data());
  }
  {
    PhaseTimer timer(times_.optimizer);
    grad_norm_ = optimizer_.step(params_, grads_, u);
  }
  if (config_.prioritized) replay_.update_priorities(batch_.rows, td_);
  double q_sum = 0;
  for (size_t b = 0; b < B; ++b) q_sum += chosen_[b];
  loss_sum_ += loss;
  q_sum_ += q_sum / static_cast<double>(B);
  ++iteration_updates_;
  ++counters_[2];
}

// y = R + gamma^n (1 - terminal) Q_target(s', a'), a' the target net's
// argmax, or the online net's (Double DQN); MSE or Huber on Q(s, a).
double DqnTrainer::td_loss() {
  const size_t B = config_.loop.batch_size, A = online_.actions();
  {
    PhaseTimer timer(times_.forward);
    if (config_.double_q) {
      online_.forward(pool_, batch_.next_obs.data(), B);
      std::copy(online_.q().begin(), online_.q().end(), online_next_.begin());
    }
    QNetwork::forward_pair(pool_, target_, batch_.next_obs.data(), online_, batch_.obs.data(), B);
    q_targets(target_.q(),
              config_.double_q ? std::span<const float>(online_next_) : std::span<const float>(), A,
              batch_.returns, batch_.discounts, targets_);
  }
  PhaseTimer timer(times_.loss);
  const auto q = online_.q();
  for (size_t b = 0; b < B; ++b) chosen_[b] = q[b * A + static_cast<size_t>(batch_.actions[b])];
  const std::span<const float> weights =
      config_.prioritized ? std::span<const float>(batch_.weights) : std::span<const float>();
  const double loss = config_.loss == "huber" ? kernels::huber_loss(chosen_, targets_, td_, weights)
                                              : kernels::mse_loss(chosen_, targets_, td_, weights);
  std::fill(d_q_.begin(), d_q_.end(), 0.0f);
  for (size_t b = 0; b < B; ++b) {
    d_q_[b * A + static_cast<size_t>(batch_.actions[b])] = td_[b];
    td_[b] = chosen_[b] - targets_[b];  // the priority's TD error
  }
  return loss;
}

// C51: the target net's distribution at (s', a') projected onto the support
// after R + gamma^n z; cross-entropy of the online net's distribution at
// (s, a) to it, which is also the priority (Rainbow's).
double DqnTrainer::c51_loss() {
  const size_t B = config_.loop.batch_size, A = online_.actions(), Z = config_.atoms;
  const std::span<float> values = std::span<float>(values_).first(B * A);
  {
    PhaseTimer timer(times_.forward);
    if (config_.double_q) {
      online_.forward(pool_, batch_.next_obs.data(), B);
      expected_values(online_.q(), support_, values);
    }
    QNetwork::forward_pair(pool_, target_, batch_.next_obs.data(), online_, batch_.obs.data(), B);
    if (!config_.double_q) expected_values(target_.q(), support_, values);
    const auto logits = target_.q();
    for (size_t b = 0; b < B; ++b) {
      const auto next = static_cast<size_t>(greedy(&values[b * A], A));
      softmax_rows(logits.subspan((b * A + next) * Z, Z), Z,
                   std::span<float>(probs_).subspan(b * Z, Z));
    }
    c51_project(probs_, support_, batch_.returns, batch_.discounts, target_probs_);
  }
  PhaseTimer timer(times_.loss);
  const auto logits = online_.q();
  std::fill(d_q_.begin(), d_q_.end(), 0.0f);
  double loss = 0;
  for (size_t b = 0; b < B; ++b) {
    const size_t row = b * A + static_cast<size_t>(batch_.actions[b]);
    const std::span<const float> x = logits.subspan(row * Z, Z);
    const double log_sum = softmax_row(x.data(), Z, &probs_[b * Z]);
    double ce = 0, q = 0;
    for (size_t z = 0; z < Z; ++z) {
      ce -= static_cast<double>(target_probs_[b * Z + z]) * (x[z] - log_sum);
      q += static_cast<double>(probs_[b * Z + z]) * support_[z];
    }
    const double w = config_.prioritized ? batch_.weights[b] : 1.0;
    loss += w * ce;
    for (size_t z = 0; z < Z; ++z)
      d_q_[row * Z + z] = static_cast<float>(w * (probs_[b * Z + z] - target_probs_[b * Z + z]) /
                                             static_cast<double>(B));
    chosen_[b] = static_cast<float>(q);
    td_[b] = static_cast<float>(ce);
  }
  return loss / static_cast<double>(B);
}

// --- Acting (eval, export) -------------------------------------------------------------------

namespace {

// The trained Q net on fresh environments: greedy (deterministic), or
// epsilon-greedy at the schedule's final rate.
class DqnActor final : public Actor {
 public:
  DqnActor(const DqnConfig& c, ThreadPool& pool, size_t instances, uint64_t seed, ActorUse use)
      : config_(c),
        pool_(pool),
        seed_(seed),
        purpose_(actor_action_purpose(use)),
        env_(with_instances(c.env, instances), pool, seed, false, actor_reset_purpose(use),
             purpose_),
        online_(net_spec(c, env_.spec()), instances, c.env.shard_size, c.seed, "q"),
        support_(support_of(c)) {}
  const EnvSpec& env_spec() const override { return env_.spec(); }
  std::vector<BufferView> checkpoint_buffers() override { return online_.state_buffers("q"); }
  void reset() override { env_.reset(); }
  void draw_actions(uint64_t vector_step, bool deterministic, std::span<int32_t> actions,
                    std::span<float>) override {
    const size_t n = actions.size(), A = online_.actions();
    if (config_.net.noisy) {  // deterministic: the noise-free weights
      RngStream noise(seed_, purpose_, kNoiseIndex, vector_step * online_.noise_words());
      if (deterministic)
        online_.mean_weights();
      else
        online_.draw_noise(noise);
    }
    online_.forward(pool_, env_.observations().data(), n);
    std::span<const float> q = online_.q();
    if (config_.distributional) {
      values_.resize(n * A);
      expected_values(q, support_, values_);
      q = values_;
    }
    const double epsilon = deterministic ? 0.0 : config_.epsilon_end;
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(seed_, purpose_, static_cast<uint32_t>(i), vector_step * kExploreWords);
      actions[i] = rng.uniform_double() < epsilon
                       ? static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(A)))
                       : greedy(&q[i * A], A);
    }
  }
  void step(std::span<const int32_t> actions) override { env_.step(actions); }
  void step(std::span<const float>) override {
    throw InputError(config_.env.env_id + ": DQN acts in discrete action spaces");
  }
  WrappedVectorEnv& env() override { return env_.env(); }

 private:
  const DqnConfig config_;
  ThreadPool& pool_;
  uint64_t seed_;
  StreamPurpose purpose_;
  OnPolicyEnv env_;
  QNetwork online_;
  std::vector<float> support_, values_;
};

}  // namespace

std::unique_ptr<AlgorithmConfig> new_dqn_config() {
  return std::make_unique<ConfigOf<DqnConfig, DqnTrainer, DqnActor>>();
}

}  // namespace lockstep::algos
