#pragma once
// The environment pipeline a learner sees: the registered environment, its
// wrappers ([wrappers]), Gymnasium's observation and reward normalisers
// ([env]; their statistics are training state) and the current observation,
// with rollout collection and acting for the actor-critic.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "algos/actor_critic.h"
#include "algos/rollout.h"
#include "algos/train_log.h"
#include "engine/config_fields.h"
#include "engine/pixels.h"
#include "engine/running_stats.h"
#include "engine/thread_pool.h"
#include "engine/wrappers.h"

namespace lockstep::algos {

// The environment and its pipeline: [env], [wrappers] and the normalisers.
struct EnvConfig {
  std::string env_id = "CartPole-v1";
  size_t num_envs = 8;
  size_t shard_size = 256;          // env instances and samples per shard (never from --threads)
  std::string physics = "exact";    // or "fast"
  int max_episode_steps = -1;       // -1: the env's own limit
  double sticky_action_prob = 0.1;  // MinAtar: MinAtar's default
  bool difficulty_ramping = true;   // MinAtar Space Invaders: MinAtar's default
  // LunarLander: Gymnasium's defaults.
  double gravity = -10.0;
  bool enable_wind = false;
  double wind_power = 15.0;
  double turbulence_power = 1.5;
  // The book's pixel pipeline on a grid env (engine/pixels.h).
  bool pixels = false;
  size_t pixel_size = 84;
  size_t frame_stack = 4;
  int action_every = 1;       // wrappers.action_every
  double action_noise = 0.0;  // wrappers.action_noise
  bool clip_actions = false;  // wrappers.clip_actions (CleanRL's ClipAction)
  double reward_scale = 1.0;  // wrappers.reward_scale
  std::string reward_shaping = "none";
  std::string episode_schedule = "none";  // wrappers.episode_schedule (training only)
  // CleanRL's continuous-control normalisers (Gymnasium's NormalizeObservation
  // and NormalizeReward, then clipping); their statistics are training state.
  bool normalize_obs = false;
  bool normalize_reward = false;
  double obs_clip = 10.0;
  double reward_clip = 10.0;
  // Truncated episodes: add gamma * V(final observation) to the last reward
  // (true), or treat the time limit as termination (false: CleanRL).
  bool bootstrap_truncated = true;
};
// Every key of the environment pipeline, declared once (engine/config_fields.h).
template <class V>
void visit_fields(V& v, EnvConfig& c) {
  using namespace config;
  constexpr double kMaxCount = 1 << 24;
  v("env_id", c.env_id, "the environment (`lockstep envs` lists the ids)");
  v("num_envs", c.num_envs, "instances stepped in lockstep", between(1, kMaxCount));
  v("shard_size", c.shard_size,
    "instances and samples per shard: fixed by the config, never by --threads",
    between(1, kMaxCount));
  v("env.physics", c.physics, "exact: Gymnasium's bits; fast: vector sin/cos within a tolerance",
    OneOf{"exact", "fast"});
  v("env.max_episode_steps", c.max_episode_steps, "time limit; -1: the environment's own",
    at_least(-1));
  v("env.sticky_action_prob", c.sticky_action_prob,
    "MinAtar: probability that the previous action repeats instead of the agent's", between(0, 1));
  v("env.difficulty_ramping", c.difficulty_ramping,
    "MinAtar: each cleared wave of Space Invaders marches faster");
  v("env.gravity", c.gravity, "LunarLander: the world's gravity, in (-12, 0)");
  v("env.enable_wind", c.enable_wind, "LunarLander: wind and turbulence while no leg touches");
  v("env.wind_power", c.wind_power, "LunarLander: the wind's largest force", non_negative);
  v("env.turbulence_power", c.turbulence_power, "LunarLander: the turbulence's largest torque",
    non_negative);
  v("env.pixels", c.pixels,
    "the book's pixel pipeline on a grid env: size x size grayscale frames, stacked");
  v("env.pixel_size", c.pixel_size, "pixels: the frames' height and width", between(1, 1024));
  v("env.frame_stack", c.frame_stack, "pixels: frames an observation stacks", between(1, 16));
  v("env.normalize_obs", c.normalize_obs, "Gymnasium's NormalizeObservation (training state)");
  v("env.normalize_reward", c.normalize_reward, "Gymnasium's NormalizeReward (training state)");
  v("env.obs_clip", c.obs_clip, "normalised observations are clipped to +-this", positive);
  v("env.reward_clip", c.reward_clip, "normalised rewards are clipped to +-this", positive);
  v("env.bootstrap_truncated", c.bootstrap_truncated,
    "bootstrap a time limit from the final observation (false: a termination, as CleanRL's PPO)");
  v("wrappers.action_every", c.action_every, "hold each action for this many steps", at_least(1));
  v("wrappers.action_noise", c.action_noise, "the book's random-walk noise added to actions",
    non_negative);
  v("wrappers.clip_actions", c.clip_actions, "clip actions to the space (CleanRL's ClipAction)");
  v("wrappers.reward_scale", c.reward_scale, "training rewards are multiplied by this");
  v("wrappers.reward_shaping", c.reward_shaping,
    "none, book_mountain_car or book_lunar_lander (training only)");
  v("wrappers.episode_schedule", c.episode_schedule,
    "episode-length curriculum: none or book_racing (chapter 8; training only)",
    OneOf{"none", "book_racing"});
}
// What the declared checks cannot say: fast physics, noise and clipping need
// the environment's kind; the shaping must exist. `env_id` must be registered.
void validate(const EnvConfig& config);

// The pixel pipeline's options, and the spec learners see (with env.pixels,
// the pixel frames').
PixelOptions pixel_options(const EnvConfig& config);
EnvSpec observed_spec(const EnvConfig& config);

// The config with `instances` environments (an actor's: eval, export).
inline EnvConfig with_instances(EnvConfig c, size_t instances) {
  c.num_envs = instances;
  return c;
}

// Builds the wrapper options of a config (reward shaping only when training).
WrapperOptions wrapper_options(const EnvConfig& config, uint64_t seed, bool training);

// The environment, its wrappers and normalisers, and the current observation.
class OnPolicyEnv {
 public:
  // `reset` and `act`: the purposes of the reset streams and of draw_actions'
  // sampling streams (training's by default; evaluation and export have their
  // own, so that with the run's own seed they never meet training's streams).
  OnPolicyEnv(const EnvConfig& config, ThreadPool& pool, uint64_t seed, bool training,
              StreamPurpose reset = StreamPurpose::EnvReset,
              StreamPurpose act = StreamPurpose::Evaluation);
  const EnvSpec& spec() const { return env_->spec(); }
  size_t num_envs() const { return env_->num_envs(); }
  void reset();
  // Collects rollout.steps steps with the policy; `first_step` numbers the
  // environment steps taken so far (the sampling streams' position). Finished
  // episodes are appended to `episodes`.
  void collect(ThreadPool& pool, ActorCritic& agent, Rollout& rollout, uint64_t first_step,
               double gamma, std::vector<EpisodeRecord>& episodes, PhaseTimes& times);
  // One step of the policy without learning (evaluation): forward, sample (or
  // the mode), step; finished episodes are appended. Sampling streams:
  // (seed, the act purpose, instance) at vector_step.
  void act(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step, bool deterministic,
           std::vector<EpisodeRecord>& episodes);
  // Draws the agent's actions for the current observations into `int_actions`
  // or `float_actions` (sized for this env), without stepping.
  void draw_actions(ThreadPool& pool, ActorCritic& agent, uint64_t vector_step, bool deterministic,
                    std::span<int32_t> int_actions, std::span<float> float_actions);
  // Steps with given actions and observes the result (no learning).
  void step(std::span<const int32_t> actions);
  void step(std::span<const float> actions);
  std::vector<BufferView> state_buffers();
  // Observation statistics, for evaluation with a frozen copy.
  RunningMeanStd& obs_stats() { return obs_stats_; }
  // A3C's workers: the statistics come from outside (use_obs_stats, which
  // also normalises the current observation again with them) and stay fixed;
  // the raw observations seen are gathered into gathered_obs_stats() instead,
  // for the owner to merge and clear.
  void freeze_obs_stats();
  void use_obs_stats(const RunningMeanStd& stats);
  RunningMeanStd& gathered_obs_stats() { return gathered_obs_stats_; }
  WrappedVectorEnv& env() { return *env_; }
  std::span<const float> observations() const { return obs_; }  // normalised current obs

 private:
  void observe(std::span<const float> raw, bool update_stats);

  EnvConfig config_;
  uint64_t seed_;
  StreamPurpose act_purpose_;
  bool training_;
  std::unique_ptr<WrappedVectorEnv> env_;
  RunningMeanStd obs_stats_, return_stats_;
  bool frozen_obs_stats_ = false;
  RunningMeanStd gathered_obs_stats_;      // with frozen statistics: the moments seen since cleared
  std::vector<double> discounted_return_;  // NormalizeReward's running return per instance
  std::vector<float> obs_;                 // N x obs_dim, normalised
  std::vector<float> final_obs_;           // scratch: bootstrapped final observations
  std::vector<uint32_t> final_rows_;
  std::vector<int32_t> int_actions_;
  std::vector<float> float_actions_;
};

}  // namespace lockstep::algos
