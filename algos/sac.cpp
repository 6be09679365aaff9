// SAC, top to bottom: the config's checks, the nets, the squashed Gaussian
// head, the soft twin target, the temperature's gradient, the actor's
// gradient, the trainer (act by sampling the policy, store, then per update:
// the soft target, a step of both critics, an actor and a temperature step,
// the targets' Polyak step), the acting policy for eval and export, and the
// registry's entry.
//
// Determinism: random actions and the policy's noise when acting come from
// (seed, Explore, instance) at the vector step; replay batches from (seed,
// ReplaySample, update); the update's noise (the next actions', then the
// actor's) from (seed, PolicyNoise, update). Networks cut batches into
// shards fixed by the config (env.shard_size). Nothing depends on --threads.
#include "algos/sac.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "engine/error.h"
#include "engine/rng.h"
#include "kernels/distributions.h"
#include "kernels/losses.h"
#include "kernels/params.h"

namespace lockstep::algos {
namespace {

// The update's noise stream: 2^32 words of its own.
RngStream update_noise(uint64_t seed, uint64_t update) {
  return RngStream(seed, StreamPurpose::PolicyNoise, static_cast<uint32_t>(update >> 32),
                   (update & 0xFFFFFFFFull) << 32);
}

void fill_normal(RngStream& rng, std::span<float> out) {
  for (float& x : out) x = rng.normal_float();
}

}  // namespace

void validate(const SacConfig& c) {
  SacConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  validate_continuous("SAC", "sac", c.env, c.loop, c.total_steps);
  if (!(c.log_std_min < c.log_std_max)) {
    char text[128];
    std::snprintf(text, sizeof text, "sac.log_std_min: %g is not below sac.log_std_max %g",
                  c.log_std_min, c.log_std_max);
    throw InputError(text);
  }
}

kernels::NetSpec sac_actor_spec(const SacConfig& c, size_t obs_dim, size_t action_dim) {
  return continuous_mlp(c.net, "actor", obs_dim, c.net.actor_hidden, 2 * action_dim,
                        kernels::Activation::Identity);
}

kernels::NetSpec sac_critic_spec(const SacConfig& c, size_t obs_dim, size_t action_dim,
                                 std::string name) {
  return continuous_mlp(c.net, std::move(name), obs_dim + action_dim, c.net.critic_hidden, 1,
                        kernels::Activation::Identity);
}

void sac_policy_head(std::span<const float> raw, std::span<const float> eps, size_t ad,
                     double log_std_min, double log_std_max, std::span<float> squashed,
                     std::span<float> log_probs) {
  const auto lo = static_cast<float>(log_std_min), hi = static_cast<float>(log_std_max);
  for (size_t b = 0; b < log_probs.size(); ++b) {
    float log_prob = 0;
    for (size_t k = 0; k < ad; ++k) {
      const float mean = raw[b * 2 * ad + k];
      const float log_std = std::clamp(raw[b * 2 * ad + ad + k], lo, hi);
      log_prob += kernels::squashed_gaussian_sample(&mean, &log_std, &eps[b * ad + k], 1,
                                                    &squashed[b * ad + k]);
    }
    log_probs[b] = log_prob;
  }
}

void soft_twin_targets(std::span<const float> q1, std::span<const float> q2,
                       std::span<const float> next_log_probs, float alpha,
                       std::span<const float> returns, std::span<const float> discounts,
                       std::span<float> targets) {
  for (size_t b = 0; b < targets.size(); ++b)
    targets[b] = returns[b] + discounts[b] * (std::min(q1[b], q2[b]) - alpha * next_log_probs[b]);
}

double temperature_gradient(std::span<const float> log_probs, double target_entropy) {
  double sum = 0;
  for (float lp : log_probs) sum += lp + target_entropy;
  return -sum / static_cast<double>(log_probs.size());
}

SacPolicyScratch::SacPolicyScratch(size_t batch, size_t obs_dim, size_t action_dim)
    : critic_input(batch * (obs_dim + action_dim)),
      d_q1(batch),
      d_q2(batch),
      squashed(batch * action_dim),
      log_probs(batch),
      d_actor(batch * 2 * action_dim) {}

double sac_policy_gradient(ThreadPool& pool, const SacConfig& c, kernels::Network& actor,
                           kernels::Network& critic1, kernels::Network& critic2,
                           std::span<const float> obs, size_t batch, std::span<const float> eps,
                           const ActionBounds& bounds, float alpha, SacPolicyScratch& s,
                           double& mean_log_prob) {
  const size_t d = actor.input_size(), ad = bounds.scale.size(), width = d + ad;
  actor.forward(pool, obs.data(), batch);
  const auto raw = actor.output();
  const auto squashed = std::span(s.squashed).first(batch * ad);
  const auto log_probs = std::span(s.log_probs).first(batch);
  sac_policy_head(raw, eps, ad, c.log_std_min, c.log_std_max, squashed, log_probs);
  for (size_t b = 0; b < batch; ++b) {
    std::copy_n(&obs[b * d], d, &s.critic_input[b * width]);
    for (size_t k = 0; k < ad; ++k)
      s.critic_input[b * width + d + k] = bounds.scale[k] * squashed[b * ad + k] + bounds.bias[k];
  }
  kernels::Network* const critics[] = {&critic1, &critic2};
  kernels::forward_together(pool, critics, s.critic_input.data(), batch);
  const auto q1 = critic1.output(), q2 = critic2.output();
  // The loss's gradient reaches the smaller critic of each row (torch.min's).
  const float inv_batch = 1.0f / static_cast<float>(batch);
  double loss = 0, log_prob_sum = 0;
  for (size_t b = 0; b < batch; ++b) {
    const bool first = q1[b] <= q2[b];
    loss += static_cast<double>(alpha) * log_probs[b] - std::min(q1[b], q2[b]);
    log_prob_sum += log_probs[b];
    s.d_q1[b] = first ? -inv_batch : 0.0f;
    s.d_q2[b] = first ? 0.0f : -inv_batch;
  }
  const float* const d_outputs[] = {s.d_q1.data(), s.d_q2.data()};
  kernels::backward_together(pool, critics, d_outputs, true, false);
  const auto dq1 = critic1.input_grad(), dq2 = critic2.input_grad();
  const auto lo = static_cast<float>(c.log_std_min), hi = static_cast<float>(c.log_std_max);
  const float d_log_prob = alpha * inv_batch;
  for (size_t b = 0; b < batch; ++b)
    for (size_t k = 0; k < ad; ++k) {
      const size_t in = b * width + d + k;
      const float d_y = (dq1[in] + dq2[in]) * bounds.scale[k];
      const float raw_log_std = raw[b * 2 * ad + ad + k];
      const float log_std = std::clamp(raw_log_std, lo, hi);
      float& d_mean = s.d_actor[b * 2 * ad + k];
      float& d_log_std = s.d_actor[b * 2 * ad + ad + k];
      kernels::squashed_gaussian_backward(&log_std, &eps[b * ad + k], &squashed[b * ad + k], 1,
                                          &d_y, d_log_prob, &d_mean, &d_log_std);
      if (raw_log_std != log_std) d_log_std = 0;  // clipped: torch.clamp passes no gradient
    }
  actor.backward(pool, s.d_actor.data());
  mean_log_prob = log_prob_sum / static_cast<double>(batch);
  return loss / static_cast<double>(batch);
}

// --- The trainer -----------------------------------------------------------------------------

SacTrainer::SacTrainer(const SacConfig& c, ThreadPool& pool)
    : config_(c),
      pool_(pool),
      env_((validate(c), c.env), pool, c.seed, true),
      obs_dim_(env_.spec().observation_space.flat_size()),
      action_dim_(env_.spec().action_space.flat_size()),
      target_entropy_(c.target_entropy_per_action * static_cast<double>(action_dim_)),
      actor_(sac_actor_spec(c, obs_dim_, action_dim_), std::max(c.loop.batch_size, c.env.num_envs),
             c.env.shard_size, c.seed),
      critic_(sac_critic_spec(c, obs_dim_, action_dim_, "critic"), c.loop.batch_size,
              c.env.shard_size, c.seed),
      critic2_(sac_critic_spec(c, obs_dim_, action_dim_, "critic2"), c.loop.batch_size,
               c.env.shard_size, c.seed),
      critic_target_(sac_critic_spec(c, obs_dim_, action_dim_, "critic"), c.loop.batch_size,
                     c.env.shard_size, c.seed),
      critic2_target_(sac_critic_spec(c, obs_dim_, action_dim_, "critic2"), c.loop.batch_size,
                      c.env.shard_size, c.seed),
      log_alpha_{static_cast<float>(std::log(c.alpha))},
      actor_blocks_{actor_.params()},
      critic_blocks_{critic_.params(), critic2_.params()},
      alpha_blocks_{log_alpha_},
      actor_grads_{actor_.grads()},
      critic_grads_{critic_.grads(), critic2_.grads()},
      actor_optimizer_(c.actor_optim, actor_blocks_, planned_updates(c.loop, c.run_steps()).actor),
      critic_optimizer_(c.critic_optim, critic_blocks_,
                        planned_updates(c.loop, c.run_steps()).critic),
      alpha_optimizer_(c.alpha_optim, alpha_blocks_, planned_updates(c.loop, c.run_steps()).actor),
      actor_average_({parameters_state("actor_params", actor_)}, c.loop.eval_average_tau),
      replay_(continuous_replay_spec(c.env, env_.spec(), c.loop)),
      batch_(replay_.spec(), c.loop.batch_size),
      bounds_(env_.spec().action_space),
      policy_(c.loop.batch_size, obs_dim_, action_dim_),
      alpha_grad_(1) {
  const size_t n = c.env.num_envs, B = c.loop.batch_size, ad = action_dim_;
  alpha_grads_ = {alpha_grad_};
  std::copy(critic_.params().begin(), critic_.params().end(), critic_target_.params().begin());
  std::copy(critic2_.params().begin(), critic2_.params().end(), critic2_target_.params().begin());
  obs_before_.resize(n * obs_dim_);
  actions_.resize(n * ad);
  terminal_.resize(n);
  eps_.resize(std::max(n, B) * ad);
  squashed_.resize(n * ad);
  log_probs_.resize(n);
  next_eps_.resize(B * ad);
  next_squashed_.resize(B * ad);
  next_log_probs_.resize(B);
  critic_input_.resize(B * (obs_dim_ + ad));
  targets_.resize(B);
  d_q_.resize(B);
  d_q2_.resize(B);
  episodes_.reserve(c.steps_per_iteration());
  metrics_.assign(metric_names().size(), 0.0);
  env_.reset();
  state_ = {parameters_state("actor_params", actor_),
            parameters_state("critic_params", critic_),
            parameters_state("critic2_params", critic2_),
            parameters_state("critic_target_params", critic_target_),
            parameters_state("critic2_target_params", critic2_target_),
            view_of("log_alpha", log_alpha_, StatePart::Parameters)};
  actor_average_.append_state(state_);
  add_optimizer_state(state_, "actor_", actor_optimizer_);
  add_optimizer_state(state_, "critic_", critic_optimizer_);
  add_optimizer_state(state_, "alpha_", alpha_optimizer_);
  for (const BufferView& b : env_.state_buffers()) state_.push_back(b);
  for (const BufferView& b : replay_.state_buffers()) state_.push_back(b);
  state_.push_back(view_of("counters", counters_, StatePart::Rng));
}

SacTrainer::~SacTrainer() = default;

const std::vector<std::string>& SacTrainer::metric_names() const {
  static const std::vector<std::string> names = {"critic_loss", "actor_loss", "alpha", "entropy",
                                                 "updates"};
  return names;
}

Digest128 SacTrainer::param_digest() const {
  Hasher h;
  h.update(actor_.params());
  h.update(critic_.params());
  h.update(critic2_.params());
  return h.finish();
}

float SacTrainer::alpha() const {
  return config_.autotune ? std::exp(log_alpha_[0]) : static_cast<float>(config_.alpha);
}

bool SacTrainer::more(uint64_t until_steps) const {
  return iteration() < planned_iterations() && (until_steps == 0 || steps() < until_steps);
}

void SacTrainer::iterate() {
  episodes_.clear();
  critic_loss_sum_ = actor_loss_sum_ = log_prob_sum_ = 0;
  iteration_updates_ = iteration_actor_updates_ = 0;
  const uint64_t first = steps() / config_.env.num_envs;
  for (uint64_t t = 0; t < config_.vector_steps_per_iteration(); ++t) act(first + t);
  ++counters_[0];
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto per_actor_update = [&](double sum) {
    return iteration_actor_updates_ ? sum / static_cast<double>(iteration_actor_updates_) : nan;
  };
  metrics_ = {iteration_updates_ ? critic_loss_sum_ / static_cast<double>(iteration_updates_) : nan,
              per_actor_update(actor_loss_sum_), alpha(), -per_actor_update(log_prob_sum_),
              static_cast<double>(iteration_updates_)};
}

// One vector step: uniform random actions until learning_starts, then
// samples of the policy, y = tanh(mean + std eps) scaled to the bounds; the
// step's rows into the replay; then the training points that fall in it.
void SacTrainer::act(uint64_t vector_step) {
  const size_t n = config_.env.num_envs, ad = action_dim_;
  const uint64_t first_step = steps();
  const Space& box = env_.spec().action_space;
  const auto obs = env_.observations();
  if (first_step < config_.loop.learning_starts) {
    PhaseTimer timer(times_.sampling);
    uniform_random_actions(config_.seed, vector_step, box, actions_);
  } else {
    {
      PhaseTimer timer(times_.forward);
      actor_.forward(pool_, obs.data(), n);
    }
    PhaseTimer timer(times_.sampling);
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(config_.seed, StreamPurpose::Explore, static_cast<uint32_t>(i),
                    vector_step * explore_words(ad));
      fill_normal(rng, std::span(eps_).subspan(i * ad, ad));
    }
    sac_policy_head(actor_.output(), eps_, ad, config_.log_std_min, config_.log_std_max, squashed_,
                    log_probs_);
    for (size_t j = 0; j < n * ad; ++j) {
      const size_t k = j % ad;
      actions_[j] = std::clamp(bounds_.scale[k] * squashed_[j] + bounds_.bias[k],
                               static_cast<float>(box.low[k]), static_cast<float>(box.high[k]));
    }
  }
  std::copy(obs.begin(), obs.end(), obs_before_.begin());
  {
    PhaseTimer timer(times_.env);
    env_.step(std::span<const float>(actions_));
  }
  {
    PhaseTimer timer(times_.shuffle);  // the replay's share
    store_vector_step(config_.env, env_.env(), obs_before_, terminal_, replay_);
  }
  counters_[1] += n;
  for (const EpisodeEnd& e : env_.env().finished_episodes()) {
    episodes_.push_back({steps(), e.instance, e.length, e.episode_return, e.terminated});
    ++counters_[3];
  }
  for (uint64_t k = updates_due(config_.loop, first_step, n); k > 0; --k) update();
}

// SB3's order: the soft target and a step of both critics with the
// temperature as it stands; every policy_every updates, an actor step
// (through the updated critics) and a temperature step on that batch's
// log-probs; the targets' Polyak step.
void SacTrainer::update() {
  const uint64_t u = counters_[2];
  const size_t B = config_.loop.batch_size, d = obs_dim_, ad = action_dim_, width = d + ad;
  const float alpha = this->alpha();
  RngStream noise = update_noise(config_.seed, u);
  {
    PhaseTimer timer(times_.sampling);
    replay_.sample(config_.seed, u, B, 1.0, batch_);
    fill_normal(noise, next_eps_);
  }
  {
    // y = r + gamma (1 - terminal) (min Q'(s', a') - alpha log pi(a'|s')), a' ~ pi(s').
    PhaseTimer timer(times_.forward);
    actor_.forward(pool_, batch_.next_obs.data(), B);
    sac_policy_head(actor_.output(), next_eps_, ad, config_.log_std_min, config_.log_std_max,
                    next_squashed_, next_log_probs_);
    for (size_t b = 0; b < B; ++b) {
      std::copy_n(&batch_.next_obs[b * d], d, &critic_input_[b * width]);
      for (size_t k = 0; k < ad; ++k)
        critic_input_[b * width + d + k] =
            bounds_.scale[k] * next_squashed_[b * ad + k] + bounds_.bias[k];
    }
    kernels::Network* const target_critics[] = {&critic_target_, &critic2_target_};
    kernels::forward_together(pool_, target_critics, critic_input_.data(), B);
    soft_twin_targets(critic_target_.output(), critic2_target_.output(), next_log_probs_, alpha,
                      batch_.returns, batch_.discounts, targets_);
    for (size_t b = 0; b < B; ++b) {
      std::copy_n(&batch_.obs[b * d], d, &critic_input_[b * width]);
      std::copy_n(&batch_.float_actions[b * ad], ad, &critic_input_[b * width + d]);
    }
  }
  {
    // SB3's critic loss: 0.5 (MSE(Q1, y) + MSE(Q2, y)).
    PhaseTimer timer(times_.backward);
    kernels::Network* const critics[] = {&critic_, &critic2_};
    kernels::forward_together(pool_, critics, critic_input_.data(), B);
    critic_loss_sum_ += 0.5 * kernels::mse_loss(critic_.output(), targets_, d_q_);
    critic_loss_sum_ += 0.5 * kernels::mse_loss(critic2_.output(), targets_, d_q2_);
    for (size_t b = 0; b < B; ++b) {
      d_q_[b] *= 0.5f;
      d_q2_[b] *= 0.5f;
    }
    const float* const d_outputs[] = {d_q_.data(), d_q2_.data()};
    kernels::backward_together(pool_, critics, d_outputs, false, true);
  }
  {
    PhaseTimer timer(times_.optimizer);
    critic_optimizer_.step(critic_blocks_, critic_grads_, u);
  }
  ++iteration_updates_;
  ++counters_[2];
  if (u % config_.loop.policy_every == 0) {
    {
      PhaseTimer timer(times_.backward);
      fill_normal(noise, std::span(eps_).first(B * ad));
      double mean_log_prob = 0;
      actor_loss_sum_ += sac_policy_gradient(pool_, config_, actor_, critic_, critic2_, batch_.obs,
                                             B, std::span(eps_).first(B * ad), bounds_, alpha,
                                             policy_, mean_log_prob);
      log_prob_sum_ += mean_log_prob;
    }
    PhaseTimer timer(times_.optimizer);
    actor_optimizer_.step(actor_blocks_, actor_grads_, counters_[4]);
    actor_average_.update();
    if (config_.autotune) {
      alpha_grad_[0] = static_cast<float>(
          temperature_gradient(std::span(policy_.log_probs).first(B), target_entropy_));
      alpha_optimizer_.step(alpha_blocks_, alpha_grads_, counters_[4]);
    }
    ++iteration_actor_updates_;
    ++counters_[4];
  }
  PhaseTimer timer(times_.optimizer);
  const auto tau = static_cast<float>(config_.loop.tau);
  kernels::polyak_update(critic_.params(), critic_target_.params(), tau);
  kernels::polyak_update(critic2_.params(), critic2_target_.params(), tau);
}

// --- Acting (eval, export) -------------------------------------------------------------------

namespace {

// The trained actor on fresh environments: scale tanh(mean) + bias
// (deterministic, SB3's predict), or samples of the policy.
class SacActor final : public Actor {
 public:
  SacActor(const SacConfig& c, ThreadPool& pool, size_t instances, uint64_t seed, ActorUse use)
      : config_(c),
        pool_(pool),
        seed_(seed),
        purpose_(actor_action_purpose(use)),
        env_(with_instances(c.env, instances), pool, seed, false, actor_reset_purpose(use),
             purpose_),
        actor_(sac_actor_spec(c, env_.spec().observation_space.flat_size(),
                              env_.spec().action_space.flat_size()),
               instances, c.env.shard_size, c.seed),
        bounds_(env_.spec().action_space),
        eps_(instances * env_.spec().action_space.flat_size()),
        squashed_(eps_.size()),
        log_probs_(instances) {}
  const EnvSpec& env_spec() const override { return env_.spec(); }
  std::vector<BufferView> checkpoint_buffers() override {
    return {evaluated_actor_state(actor_, config_.loop)};
  }
  void reset() override { env_.reset(); }
  void draw_actions(uint64_t vector_step, bool deterministic, std::span<int32_t>,
                    std::span<float> actions) override {
    const Space& box = env_.spec().action_space;
    const size_t ad = box.flat_size(), n = actions.size() / ad;
    actor_.forward(pool_, env_.observations().data(), n);
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(seed_, purpose_, static_cast<uint32_t>(i), vector_step * explore_words(ad));
      for (size_t k = 0; k < ad; ++k) eps_[i * ad + k] = deterministic ? 0.0f : rng.normal_float();
    }
    // eps = 0 gives tanh(mean): the deterministic action.
    sac_policy_head(actor_.output(), eps_, ad, config_.log_std_min, config_.log_std_max,
                    std::span(squashed_).first(n * ad), std::span(log_probs_).first(n));
    for (size_t j = 0; j < n * ad; ++j) {
      const size_t k = j % ad;
      actions[j] = std::clamp(bounds_.scale[k] * squashed_[j] + bounds_.bias[k],
                              static_cast<float>(box.low[k]), static_cast<float>(box.high[k]));
    }
  }
  void step(std::span<const int32_t>) override {
    throw InputError(config_.env.env_id + ": SAC acts in continuous action spaces");
  }
  void step(std::span<const float> actions) override { env_.step(actions); }
  WrappedVectorEnv& env() override { return env_.env(); }

 private:
  const SacConfig config_;
  ThreadPool& pool_;
  uint64_t seed_;
  StreamPurpose purpose_;
  OnPolicyEnv env_;
  kernels::Network actor_;
  ActionBounds bounds_;
  std::vector<float> eps_, squashed_, log_probs_;
};

}  // namespace

std::unique_ptr<AlgorithmConfig> new_sac_config() {
  return std::make_unique<ConfigOf<SacConfig, SacTrainer, SacActor>>();
}

}  // namespace lockstep::algos
