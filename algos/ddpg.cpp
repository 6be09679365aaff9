// DDPG, top to bottom: the config's checks, the nets, the deterministic
// policy gradient, the trainer (act with noise, store, update the critic,
// then every policy_every updates the actor and the targets), the acting
// policy for eval and export, and the registry's entry.
//
// Determinism: random actions and noise come from (seed, Explore, instance)
// at the vector step, replay batches from (seed, ReplaySample, update);
// networks cut batches into shards fixed by the config (env.shard_size).
// Nothing depends on --threads.
#include "algos/ddpg.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/error.h"
#include "engine/memory.h"
#include "engine/rng.h"
#include "kernels/losses.h"
#include "kernels/params.h"

namespace lockstep::algos {
kernels::NetSpec ddpg_actor_spec(const DdpgConfig& c, size_t obs_dim, size_t action_dim) {
  return continuous_mlp(c.net, "actor", obs_dim, c.net.actor_hidden, action_dim,
                        kernels::Activation::Tanh);
}

kernels::NetSpec ddpg_critic_spec(const DdpgConfig& c, size_t obs_dim, size_t action_dim,
                                  std::string name) {
  return continuous_mlp(c.net, std::move(name), obs_dim + action_dim, c.net.critic_hidden, 1,
                        kernels::Activation::Identity);
}

void validate(const DdpgConfig& c) {
  DdpgConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  validate_continuous(c.table == "td3" ? "TD3" : "DDPG", c.table, c.env, c.loop, c.total_steps);
  if (c.scripted_episodes == 0) return;
  const Space& box = observed_spec(c.env).action_space;
  if (c.scripted_action.size() != box.flat_size())
    throw InputError(c.table + ".scripted_action: " + std::to_string(c.scripted_action.size()) +
                     " values for " + std::to_string(box.flat_size()) + " action dimensions of " +
                     c.env.env_id);
  for (size_t k = 0; k < box.flat_size(); ++k)
    if (!(c.scripted_action[k] >= box.low[k] && c.scripted_action[k] <= box.high[k]))
      throw InputError(c.table + ".scripted_action: value " + std::to_string(k) +
                       " is outside the action space " + box.describe());
}

double policy_gradient(ThreadPool& pool, kernels::Network& actor, kernels::Network& critic,
                       std::span<const float> obs, size_t batch, std::span<const float> scale,
                       std::span<const float> bias, std::span<float> critic_input,
                       std::span<float> d_actor) {
  const size_t d = actor.input_size(), ad = actor.output_size(), width = d + ad;
  actor.forward(pool, obs.data(), batch);
  const auto raw = actor.output();  // tanh outputs
  for (size_t b = 0; b < batch; ++b) {
    std::copy_n(&obs[b * d], d, &critic_input[b * width]);
    for (size_t k = 0; k < ad; ++k)
      critic_input[b * width + d + k] = scale[k] * raw[b * ad + k] + bias[k];
  }
  critic.forward(pool, critic_input.data(), batch);
  double q_sum = 0;
  for (size_t b = 0; b < batch; ++b) q_sum += critic.output()[b];
  // d(-mean Q)/dQ_b = -1/B; through the critic to its action inputs, then
  // the scale, then the actor (whose tanh the backward pass differentiates).
  std::fill_n(d_actor.begin(), batch, -1.0f / static_cast<float>(batch));
  critic.input_gradient(pool, d_actor.data());
  const auto dq_dinput = critic.input_grad();
  for (size_t b = 0; b < batch; ++b)
    for (size_t k = 0; k < ad; ++k) d_actor[b * ad + k] = dq_dinput[b * width + d + k] * scale[k];
  actor.backward(pool, d_actor.data());
  return q_sum / static_cast<double>(batch);
}

void ou_step(std::span<double> x, double theta, double sigma, double dt, RngStream& rng) {
  const double diffusion = sigma * std::sqrt(dt);
  for (double& value : x) value += theta * (0.0 - value) * dt + diffusion * rng.normal();
}

// --- The trainer -----------------------------------------------------------------------------

DdpgTrainer::DdpgTrainer(const DdpgConfig& c, ThreadPool& pool)
    : config_(c),
      pool_(pool),
      env_((validate(c), c.env), pool, c.seed, true),
      gaussian_noise_(c.noise == "gaussian"),
      ou_noise_(c.noise == "ou"),
      obs_dim_(env_.spec().observation_space.flat_size()),
      action_dim_(env_.spec().action_space.flat_size()),
      actor_(ddpg_actor_spec(c, obs_dim_, action_dim_), std::max(c.loop.batch_size, c.env.num_envs),
             c.env.shard_size, c.seed),
      critic_(ddpg_critic_spec(c, obs_dim_, action_dim_), c.loop.batch_size, c.env.shard_size,
              c.seed),
      actor_target_(ddpg_actor_spec(c, obs_dim_, action_dim_), c.loop.batch_size, c.env.shard_size,
                    c.seed),
      critic_target_(ddpg_critic_spec(c, obs_dim_, action_dim_), c.loop.batch_size,
                     c.env.shard_size, c.seed),
      critic2_(ddpg_critic_spec(c, obs_dim_, action_dim_, "critic2"),
               c.twin_critics ? c.loop.batch_size : 1, c.env.shard_size, c.seed),
      critic2_target_(ddpg_critic_spec(c, obs_dim_, action_dim_, "critic2"),
                      c.twin_critics ? c.loop.batch_size : 1, c.env.shard_size, c.seed),
      actor_blocks_{actor_.params()},
      critic_blocks_{critic_.params()},
      actor_grads_{actor_.grads()},
      critic_grads_{critic_.grads()},
      critic2_blocks_{critic2_.params()},
      critic2_grads_{critic2_.grads()},
      actor_optimizer_(c.actor_optim, actor_blocks_, planned_updates(c.loop, c.run_steps()).actor),
      critic_optimizer_(c.critic_optim, critic_blocks_,
                        planned_updates(c.loop, c.run_steps()).critic),
      critic2_optimizer_(c.critic_optim, critic2_blocks_,
                         planned_updates(c.loop, c.run_steps()).critic),
      actor_average_({parameters_state("actor_params", actor_)}, c.loop.eval_average_tau),
      replay_(continuous_replay_spec(c.env, env_.spec(), c.loop)),
      batch_(replay_.spec(), c.loop.batch_size),
      bounds_(env_.spec().action_space) {
  const size_t n = c.env.num_envs, B = c.loop.batch_size;
  std::copy(actor_.params().begin(), actor_.params().end(), actor_target_.params().begin());
  std::copy(critic_.params().begin(), critic_.params().end(), critic_target_.params().begin());
  std::copy(critic2_.params().begin(), critic2_.params().end(), critic2_target_.params().begin());
  ou_.assign(n * action_dim_, 0.0);
  episodes_of_.assign(c.scripted_episodes > 0 ? n : 0, 0);
  obs_before_.resize(n * obs_dim_);
  actions_.resize(n * action_dim_);
  terminal_.resize(n);
  critic_input_.resize(B * (obs_dim_ + action_dim_));
  targets_.resize(B);
  next_actions_.resize(B * action_dim_);
  d_q_.resize(B);
  d_q2_.resize(c.twin_critics ? B : 0);
  d_actor_.resize(B * std::max<size_t>(action_dim_, 1));
  episodes_.reserve(c.steps_per_iteration());
  metrics_.assign(metric_names().size(), 0.0);
  env_.reset();
  state_ = {parameters_state("actor_params", actor_), parameters_state("critic_params", critic_),
            parameters_state("actor_target_params", actor_target_),
            parameters_state("critic_target_params", critic_target_)};
  actor_average_.append_state(state_);
  if (c.twin_critics) {
    state_.push_back(parameters_state("critic2_params", critic2_));
    state_.push_back(parameters_state("critic2_target_params", critic2_target_));
  }
  add_optimizer_state(state_, "actor_", actor_optimizer_);
  add_optimizer_state(state_, "critic_", critic_optimizer_);
  if (c.twin_critics) add_optimizer_state(state_, "critic2_", critic2_optimizer_);
  for (const BufferView& b : env_.state_buffers()) state_.push_back(b);
  for (const BufferView& b : replay_.state_buffers()) state_.push_back(b);
  state_.push_back(view_of("ou_noise", ou_, StatePart::Rng));
  if (!episodes_of_.empty())
    state_.push_back(view_of("scripted_episode_counts", episodes_of_, StatePart::Environment));
  state_.push_back(view_of("counters", counters_, StatePart::Rng));
}

DdpgTrainer::~DdpgTrainer() = default;

const std::vector<std::string>& DdpgTrainer::metric_names() const {
  static const std::vector<std::string> names = {"critic_loss", "q_mean", "updates",
                                                 "actor_updates"};
  return names;
}

Digest128 DdpgTrainer::param_digest() const {
  Hasher h;
  h.update(actor_.params());
  h.update(critic_.params());
  return h.finish();
}

bool DdpgTrainer::more(uint64_t until_steps) const {
  return iteration() < planned_iterations() && (until_steps == 0 || steps() < until_steps);
}

void DdpgTrainer::iterate() {
  episodes_.clear();
  critic_loss_sum_ = q_sum_ = 0;
  iteration_updates_ = iteration_actor_updates_ = 0;
  const uint64_t first = steps() / config_.env.num_envs;
  for (uint64_t t = 0; t < config_.vector_steps_per_iteration(); ++t) act(first + t);
  ++counters_[0];
  const double nan = std::numeric_limits<double>::quiet_NaN();
  metrics_ = {
      iteration_updates_ ? critic_loss_sum_ / static_cast<double>(iteration_updates_) : nan,
      iteration_actor_updates_ ? q_sum_ / static_cast<double>(iteration_actor_updates_) : nan,
      static_cast<double>(iteration_updates_), static_cast<double>(iteration_actor_updates_)};
}

// One vector step: uniform random actions until learning_starts, then the
// actor's with noise, clipped to the bounds; the step's rows into the
// replay; then the training points that fall in it.
void DdpgTrainer::act(uint64_t vector_step) {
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
    const auto raw = actor_.output();
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(config_.seed, StreamPurpose::Explore, static_cast<uint32_t>(i),
                    vector_step * explore_words(ad));
      double* ou = &ou_[i * ad];
      if (ou_noise_) ou_step({ou, ad}, config_.ou_theta, config_.noise_scale, config_.ou_dt, rng);
      for (size_t k = 0; k < ad; ++k) {
        double noise = 0;
        if (gaussian_noise_) noise = config_.noise_scale * rng.normal();
        if (ou_noise_) noise = ou[k];
        const double a = bounds_.scale[k] * (raw[i * ad + k] + noise) + bounds_.bias[k];
        actions_[i * ad + k] = static_cast<float>(std::clamp(a, box.low[k], box.high[k]));
      }
    }
  }
  for (size_t i = 0; i < episodes_of_.size(); ++i)  // the book's scripted first episodes
    if (episodes_of_[i] < config_.scripted_episodes)
      for (size_t k = 0; k < ad; ++k)
        actions_[i * ad + k] = static_cast<float>(config_.scripted_action[k]);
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
    std::fill_n(&ou_[e.instance * ad], ad, 0.0);  // a new episode's noise starts at 0
    if (!episodes_of_.empty()) ++episodes_of_[e.instance];
    ++counters_[3];
  }
  for (uint64_t k = updates_due(config_.loop, first_step, n); k > 0; --k) update();
}

// A critic step on a sampled batch; every policy_every of them, an actor
// step on the same batch and the targets' Polyak step.
void DdpgTrainer::update() {
  const uint64_t u = counters_[2];
  const size_t B = config_.loop.batch_size, d = obs_dim_, ad = action_dim_, width = d + ad;
  {
    PhaseTimer timer(times_.sampling);
    replay_.sample(config_.seed, u, B, 1.0, batch_);
  }
  {
    // y = r + gamma (1 - terminal) Q'(s', a'), a' = mu'(s') (TD3: smoothed,
    // and Q' the smaller of the two target critics').
    PhaseTimer timer(times_.forward);
    actor_target_.forward(pool_, batch_.next_obs.data(), B);
    const auto next_raw = actor_target_.output();
    if (config_.target_noise > 0) {
      smoothed_target_actions(next_raw, bounds_.scale, bounds_.bias, env_.spec().action_space,
                              config_.target_noise, config_.target_noise_clip, config_.seed, u,
                              next_actions_);
    } else {
      for (size_t j = 0; j < B * ad; ++j)
        next_actions_[j] = bounds_.scale[j % ad] * next_raw[j] + bounds_.bias[j % ad];
    }
    for (size_t b = 0; b < B; ++b) {
      std::copy_n(&batch_.next_obs[b * d], d, &critic_input_[b * width]);
      std::copy_n(&next_actions_[b * ad], ad, &critic_input_[b * width + d]);
    }
    // TD3's two critics run side by side (one parallel region a pass).
    kernels::Network* const all_targets[] = {&critic_target_, &critic2_target_};
    const std::span<kernels::Network* const> targets(all_targets, config_.twin_critics ? 2 : 1);
    kernels::forward_together(pool_, targets, critic_input_.data(), B);
    if (config_.twin_critics) {
      twin_targets(critic_target_.output(), critic2_target_.output(), batch_.returns,
                   batch_.discounts, targets_);
    } else {
      for (size_t b = 0; b < B; ++b)
        targets_[b] = batch_.returns[b] + batch_.discounts[b] * critic_target_.output()[b];
    }
    for (size_t b = 0; b < B; ++b) {
      std::copy_n(&batch_.obs[b * d], d, &critic_input_[b * width]);
      std::copy_n(&batch_.float_actions[b * ad], ad, &critic_input_[b * width + d]);
    }
  }
  kernels::Network* const all_critics[] = {&critic_, &critic2_};
  const std::span<kernels::Network* const> critics(all_critics, config_.twin_critics ? 2 : 1);
  {
    PhaseTimer timer(times_.backward);
    kernels::forward_together(pool_, critics, critic_input_.data(), B);
    critic_loss_sum_ += kernels::mse_loss(critic_.output(), targets_, d_q_);
    if (config_.twin_critics)  // the second critic on the same inputs and targets
      critic_loss_sum_ += kernels::mse_loss(critic2_.output(), targets_, d_q2_);
    const float* const d_outputs[] = {d_q_.data(), d_q2_.data()};
    kernels::backward_together(pool_, critics, d_outputs, false, true);
  }
  {
    PhaseTimer timer(times_.optimizer);
    critic_optimizer_.step(critic_blocks_, critic_grads_, u);
    if (config_.twin_critics) critic2_optimizer_.step(critic2_blocks_, critic2_grads_, u);
  }
  ++iteration_updates_;
  ++counters_[2];
  if (u % config_.loop.policy_every != 0) return;
  {
    PhaseTimer timer(times_.backward);
    q_sum_ += policy_gradient(pool_, actor_, critic_, batch_.obs, B, bounds_.scale, bounds_.bias,
                              critic_input_, d_actor_);
  }
  {
    PhaseTimer timer(times_.optimizer);
    actor_optimizer_.step(actor_blocks_, actor_grads_, counters_[4]);
    actor_average_.update();
    const auto tau = static_cast<float>(config_.loop.tau);
    kernels::polyak_update(actor_.params(), actor_target_.params(), tau);
    kernels::polyak_update(critic_.params(), critic_target_.params(), tau);
    if (config_.twin_critics)
      kernels::polyak_update(critic2_.params(), critic2_target_.params(), tau);
  }
  ++iteration_actor_updates_;
  ++counters_[4];
}

// --- Acting (eval, export) -------------------------------------------------------------------

namespace {

// The trained actor on fresh environments: mu(s) (deterministic), or with
// the training's Gaussian noise.
class DdpgActor final : public Actor {
 public:
  DdpgActor(const DdpgConfig& c, ThreadPool& pool, size_t instances, uint64_t seed, ActorUse use)
      : config_(c),
        pool_(pool),
        seed_(seed),
        purpose_(actor_action_purpose(use)),
        env_(with_instances(c.env, instances), pool, seed, false, actor_reset_purpose(use),
             purpose_),
        actor_(ddpg_actor_spec(c, env_.spec().observation_space.flat_size(),
                               env_.spec().action_space.flat_size()),
               instances, c.env.shard_size, c.seed) {}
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
    const auto raw = actor_.output();
    const double noise_scale = deterministic || config_.noise == "none" ? 0.0 : config_.noise_scale;
    for (size_t i = 0; i < n; ++i) {
      RngStream rng(seed_, purpose_, static_cast<uint32_t>(i), vector_step * explore_words(ad));
      for (size_t k = 0; k < ad; ++k) {
        const double half = (box.high[k] - box.low[k]) / 2, centre = (box.high[k] + box.low[k]) / 2;
        const double noise = noise_scale > 0 ? noise_scale * rng.normal() : 0.0;
        actions[i * ad + k] = static_cast<float>(
            std::clamp(half * (raw[i * ad + k] + noise) + centre, box.low[k], box.high[k]));
      }
    }
  }
  void step(std::span<const int32_t>) override {
    throw InputError(config_.env.env_id + ": DDPG acts in continuous action spaces");
  }
  void step(std::span<const float> actions) override { env_.step(actions); }
  WrappedVectorEnv& env() override { return env_.env(); }

 private:
  const DdpgConfig config_;
  ThreadPool& pool_;
  uint64_t seed_;
  StreamPurpose purpose_;
  OnPolicyEnv env_;
  kernels::Network actor_;
};

}  // namespace

std::unique_ptr<AlgorithmConfig> new_ddpg_config(DdpgConfig defaults) {
  return std::make_unique<ConfigOf<DdpgConfig, DdpgTrainer, DdpgActor>>(std::move(defaults));
}

}  // namespace lockstep::algos
