#include "algos/env_pipeline.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "engine/error.h"
#include "envs/registry.h"
#include "envs/shaping.h"

namespace lockstep::algos {

// --- Configs -------------------------------------------------------------------------------

void validate(const EnvConfig& c) {
  const envs::EnvInfo& info = envs::find_env(c.env_id);
  if (c.physics == "fast" && !info.has_fast_physics)
    throw InputError("key 'env.physics': " + c.env_id + " has no fast physics");
  if (c.action_noise > 0 && info.spec.action_space.is_discrete())
    throw InputError("key 'wrappers.action_noise' needs continuous actions; " + c.env_id +
                     " is discrete");
  if (c.clip_actions && info.spec.action_space.is_discrete())
    throw InputError("key 'wrappers.clip_actions' needs continuous actions; " + c.env_id +
                     " is discrete");
  if (!std::isfinite(c.reward_scale) || c.reward_scale == 0)
    throw InputError("key 'wrappers.reward_scale' must be a finite non-zero number");
  if (!(c.gravity > -12.0 && c.gravity < 0.0))
    throw InputError("key 'env.gravity' must be in (-12, 0) (Gymnasium's LunarLander), got " +
                     std::to_string(c.gravity));
  envs::find_reward_shaping(c.reward_shaping, c.env_id);
  if (c.pixels) observed_spec(c);  // a grid env, sizes in range
}

PixelOptions pixel_options(const EnvConfig& c) {
  PixelOptions o;
  o.size = c.pixel_size;
  o.frame_stack = c.frame_stack;
  return o;
}

EnvSpec observed_spec(const EnvConfig& c) {
  const EnvSpec& spec = envs::find_env(c.env_id).spec;
  return c.pixels ? pixel_spec(spec, pixel_options(c)) : spec;
}

WrapperOptions wrapper_options(const EnvConfig& c, uint64_t seed, bool training) {
  WrapperOptions w;
  w.action_every = c.action_every;
  w.action_noise = training ? c.action_noise : 0.0;
  w.clip_actions = c.clip_actions;
  w.reward_scale = training ? c.reward_scale : 1.0;
  w.shaping = training ? envs::find_reward_shaping(c.reward_shaping, c.env_id) : nullptr;
  w.episode_limit = training ? envs::find_episode_schedule(c.episode_schedule) : nullptr;
  w.noise_seed = seed;
  return w;
}

// --- OnPolicyEnv ---------------------------------------------------------------------------

OnPolicyEnv::OnPolicyEnv(const EnvConfig& c, ThreadPool& pool, uint64_t seed, bool training,
                         StreamPurpose reset, StreamPurpose act)
    : config_(c), seed_(seed), act_purpose_(act), training_(training) {
  validate(c);
  VectorEnvOptions options;
  options.reset_purpose = reset;
  options.num_envs = c.num_envs;
  options.shard_size = c.shard_size;
  options.physics = c.physics == "fast" ? Physics::Fast : Physics::Exact;
  options.max_episode_steps = c.max_episode_steps;
  options.sticky_action_prob = c.sticky_action_prob;
  options.difficulty_ramping = c.difficulty_ramping;
  options.gravity = c.gravity;
  options.enable_wind = c.enable_wind;
  options.wind_power = c.wind_power;
  options.turbulence_power = c.turbulence_power;
  std::unique_ptr<VectorEnv> env = envs::make_vector_env(c.env_id, options, pool);
  if (c.pixels) env = std::make_unique<PixelFrames>(std::move(env), pixel_options(c));
  env_ = std::make_unique<WrappedVectorEnv>(std::move(env), wrapper_options(c, seed, training));
  const size_t n = env_->num_envs(), d = env_->obs_dim();
  if (c.normalize_obs) obs_stats_ = RunningMeanStd(d);
  if (c.normalize_reward) return_stats_ = RunningMeanStd(1);
  discounted_return_.assign(n, 0.0);
  obs_.resize(n * d);
  final_obs_.resize(n * d);
  final_rows_.reserve(n);
  if (env_->spec().action_space.is_discrete())
    int_actions_.resize(n);
  else
    float_actions_.resize(n * env_->action_dim());
}

void OnPolicyEnv::observe(std::span<const float> raw, bool update_stats) {
  std::copy(raw.begin(), raw.end(), obs_.begin());
  if (!config_.normalize_obs) return;
  if (update_stats)
    (frozen_obs_stats_ ? gathered_obs_stats_ : obs_stats_).update(raw.data(), num_envs());
  obs_stats_.normalize(obs_.data(), num_envs(), config_.obs_clip);
}

void OnPolicyEnv::freeze_obs_stats() {
  if (!config_.normalize_obs || frozen_obs_stats_) return;
  frozen_obs_stats_ = true;
  gathered_obs_stats_ = RunningMeanStd(obs_stats_.dim());
  gathered_obs_stats_.clear();
}

void OnPolicyEnv::use_obs_stats(const RunningMeanStd& stats) {
  if (!config_.normalize_obs) return;
  obs_stats_.assign(stats);
  // The env's raw observations are the wrapper's pass-through of the inner
  // env's, which a checkpoint restores.
  const auto raw = env_->observations();
  std::copy(raw.begin(), raw.end(), obs_.begin());
  obs_stats_.normalize(obs_.data(), num_envs(), config_.obs_clip);
}

void OnPolicyEnv::reset() {
  env_->reset(seed_);
  std::fill(discounted_return_.begin(), discounted_return_.end(), 0.0);
  observe(env_->observations(), training_);
}

void OnPolicyEnv::collect(ThreadPool& pool, ActorCritic& agent, Rollout& r,
                          uint64_t first_vector_step, double gamma,
                          std::vector<EpisodeRecord>& episodes, PhaseTimes& times) {
  const size_t n = num_envs(), d = env_->obs_dim(), ad = env_->action_dim();
  const bool discrete = agent.discrete();
  const bool wrapped = env_->changes_actions();
  for (size_t t = 0; t < r.steps; ++t) {
    const uint64_t vector_step = first_vector_step + t;
    float* obs_t = &r.obs[t * n * d];
    std::copy(obs_.begin(), obs_.end(), obs_t);
    {
      PhaseTimer timer(times.forward);
      agent.forward_policy(pool, obs_t, n);
    }
    {
      PhaseTimer timer(times.sampling);
      // Each instance draws from its own stream into its own slots: shards in any order.
      pool.for_each_shard(n, config_.shard_size, [&](size_t, size_t begin, size_t end) {
        for (size_t i = begin; i < end; ++i) {
          RngStream rng(seed_, StreamPurpose::Sample, static_cast<uint32_t>(i),
                        agent.sample_position(vector_step));
          r.log_probs[t * n + i] = discrete ? agent.sample(i, rng, false, &int_actions_[i])
                                            : agent.sample(i, rng, false, &float_actions_[i * ad]);
        }
      });
    }
    {
      PhaseTimer timer(times.env);
      if (discrete)
        env_->step(std::span<const int32_t>(int_actions_));
      else
        env_->step(std::span<const float>(float_actions_));
    }
    PhaseTimer timer(times.sampling);
    // The executed actions go into the rollout, with their log-probabilities
    // when a wrapper changed them.
    if (discrete) {
      std::copy_n(env_->executed_int_actions().begin(), n, &r.int_actions[t * n]);
      if (wrapped)
        for (size_t i = 0; i < n; ++i)
          r.log_probs[t * n + i] = agent.log_prob(i, &r.int_actions[t * n + i]);
    } else {
      std::copy_n(env_->executed_float_actions().begin(), n * ad, &r.float_actions[t * n * ad]);
      if (wrapped)
        for (size_t i = 0; i < n; ++i)
          r.log_probs[t * n + i] = agent.log_prob(i, &r.float_actions[(t * n + i) * ad]);
    }
    const auto rewards = env_->rewards();
    const auto terminated = env_->terminated(), truncated = env_->truncated();
    if (config_.normalize_reward) {
      for (size_t i = 0; i < n; ++i)
        discounted_return_[i] =
            discounted_return_[i] * gamma * (terminated[i] ? 0.0 : 1.0) + rewards[i];
      return_stats_.update(discounted_return_.data(), n);
    }
    const double reward_scale =
        config_.normalize_reward ? 1.0 / std::sqrt(return_stats_.var()[0] + 1e-8) : 1.0;
    for (size_t i = 0; i < n; ++i) {
      double reward = rewards[i] * reward_scale;
      if (config_.normalize_reward)
        reward = std::clamp(reward, -config_.reward_clip, config_.reward_clip);
      r.rewards[t * n + i] = static_cast<float>(reward);
      r.dones[t * n + i] = terminated[i] || truncated[i];
    }
    // Time-limit truncation: bootstrap from the final observation.
    final_rows_.clear();
    if (config_.bootstrap_truncated)
      for (size_t i = 0; i < n; ++i)
        if (truncated[i] && !terminated[i]) final_rows_.push_back(static_cast<uint32_t>(i));
    if (!final_rows_.empty()) {
      const auto final_obs = env_->final_observations();
      for (size_t k = 0; k < final_rows_.size(); ++k)
        std::memcpy(&final_obs_[k * d], &final_obs[final_rows_[k] * d], d * sizeof(float));
      if (config_.normalize_obs)
        obs_stats_.normalize(final_obs_.data(), final_rows_.size(), config_.obs_clip);
      agent.forward_value(pool, final_obs_.data(), final_rows_.size());
      const auto v = agent.values();
      for (size_t k = 0; k < final_rows_.size(); ++k)
        r.rewards[t * n + final_rows_[k]] += static_cast<float>(gamma) * v[k];
    }
    for (const EpisodeEnd& e : env_->finished_episodes())
      episodes.push_back(
          {(vector_step + 1) * n, e.instance, e.length, e.episode_return, e.terminated});
    observe(env_->observations(), training_);
  }
  // V of every rollout observation, in batches as large as the agent takes
  // (the critic is unchanged during collection), then of the next observation.
  PhaseTimer timer(times.forward);
  const size_t rows = r.steps * n, chunk = agent.max_batch();
  for (size_t begin = 0; begin < rows; begin += chunk) {
    const size_t count = std::min(chunk, rows - begin);
    agent.forward_value(pool, &r.obs[begin * d], count);
    std::copy_n(agent.values().begin(), count, &r.values[begin]);
  }
  agent.forward_value(pool, obs_.data(), n);
  std::copy_n(agent.values().begin(), n, r.last_values.begin());
}

void OnPolicyEnv::draw_actions(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step,
                               bool deterministic, std::span<int32_t> int_actions,
                               std::span<float> float_actions) {
  const size_t n = num_envs(), ad = env_->action_dim();
  // One parallel region: each shard's rows go through the actor, then draw
  // their actions while the outputs are in cache (the agent's shards must be
  // the env's, as forward_policy would cut them).
  if (agent.shard_size() != config_.shard_size)
    throw std::logic_error("draw_actions: the agent's shard size is not the env's");
  agent.begin_policy(obs_.data(), n);
  pool.for_each_shard(n, config_.shard_size, [&](size_t, size_t begin, size_t end) {
    agent.policy_rows(begin, end);
    for (size_t i = begin; i < end; ++i) {
      RngStream rng(seed_, act_purpose_, static_cast<uint32_t>(i),
                    agent.sample_position(vector_step));
      if (agent.discrete())
        agent.sample(i, rng, deterministic, &int_actions[i]);
      else
        agent.sample(i, rng, deterministic, &float_actions[i * ad]);
    }
  });
}

void OnPolicyEnv::step(std::span<const int32_t> actions) {
  env_->step(actions);
  observe(env_->observations(), training_);
}
void OnPolicyEnv::step(std::span<const float> actions) {
  env_->step(actions);
  observe(env_->observations(), training_);
}

void OnPolicyEnv::act(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step,
                      bool deterministic, std::vector<EpisodeRecord>& episodes) {
  draw_actions(pool, agent, vector_step, deterministic, int_actions_, float_actions_);
  if (agent.discrete())
    step(std::span<const int32_t>(int_actions_));
  else
    step(std::span<const float>(float_actions_));
  const size_t n = num_envs();
  for (const EpisodeEnd& e : env_->finished_episodes())
    episodes.push_back(
        {(vector_step + 1) * n, e.instance, e.length, e.episode_return, e.terminated});
}

std::vector<BufferView> OnPolicyEnv::state_buffers() {
  std::vector<BufferView> views = env_->state_buffers();
  if (config_.normalize_obs) obs_stats_.append_state("obs_stats", views);
  if (frozen_obs_stats_) gathered_obs_stats_.append_state("gathered_obs_stats", views);
  if (config_.normalize_reward) return_stats_.append_state("return_stats", views);
  views.push_back(view_of("discounted_return", discounted_return_, StatePart::Environment));
  views.push_back(view_of("current_obs", obs_, StatePart::Environment));
  return views;
}

}  // namespace lockstep::algos
