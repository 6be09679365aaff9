#pragma once
// DDPG (Lillicrap et al. 2016; the book's chapters 5 and 8; CleanRL's
// ddpg_continuous_action.py semantics): a deterministic actor mu(s) with a
// tanh output scaled to the action bounds, a critic Q(s, a) on the
// concatenation of observation and action, target copies of both that
// follow by Polyak averaging, and exploration noise on the executed action
// (Gaussian, Ornstein-Uhlenbeck per instance, or none: the book's listing).
// N instances step in lockstep into the shared replay (engine/replay.h).
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "algos/algorithm.h"
#include "algos/continuous_control.h"
#include "algos/env_pipeline.h"
#include "algos/optimizer.h"
#include "algos/parameter_average.h"
#include "engine/config_fields.h"
#include "engine/replay.h"
#include "kernels/network.h"

namespace lockstep::algos {

// TD3 (Fujimoto et al. 2018) is this trainer with its three changes on:
// twin critics (the target takes the smaller), target policy smoothing
// (clipped noise on the target action) and delayed actor updates
// (policy_every 2); algos/td3.cpp has its defaults and its target.
struct DdpgConfig {
  std::string table = "ddpg";  // the keys' table: ddpg or td3
  EnvConfig env;               // num_envs instances; the same [env] and [wrappers] keys as PPO's
  uint64_t total_steps = 1'000'000;  // environment steps over all instances
  uint64_t seed = 1;
  ContinuousNets net;                                     // [net]
  OptimizerConfig actor_optim = off_policy_optim(3e-4);   // [actor]
  OptimizerConfig critic_optim = off_policy_optim(3e-4);  // [critic]
  ReplayLoopConfig loop;           // buffer, batch, warm-up, replay ratio, tau, gamma (CleanRL's)
  bool twin_critics = false;       // TD3: two critics, the target takes their minimum
  double target_noise = 0.0;       // TD3: N(0, this) on the target action, in half ranges
  double target_noise_clip = 0.5;  // ... clipped to +- this
  // Exploration on the executed action, in units of the action's half range:
  // gaussian N(0, noise_scale), ou (Ornstein-Uhlenbeck, sigma = noise_scale,
  // per instance and action, restarted at 0 each episode) or none.
  std::string noise = "gaussian";
  double noise_scale = 0.1;
  double ou_theta = 0.15, ou_dt = 1e-2;
  // The book's racing start: each instance's first scripted_episodes
  // episodes act with scripted_action (full throttle: steer 0, accel 1,
  // brake 0), neither the warm-up's random actions nor the actor's.
  uint64_t scripted_episodes = 0;
  std::vector<double> scripted_action;

  uint64_t vector_steps_per_iteration() const {
    return algos::vector_steps_per_iteration(loop, env.num_envs);
  }
  uint64_t steps_per_iteration() const { return vector_steps_per_iteration() * env.num_envs; }
  uint64_t iterations() const {
    return (total_steps + steps_per_iteration() - 1) / steps_per_iteration();
  }
  // The environment steps the run takes: whole iterations.
  uint64_t run_steps() const { return iterations() * steps_per_iteration(); }
};

template <class V>
void visit_fields(V& v, DdpgConfig& c) {
  using namespace config;
  const std::string t = c.table;
  visit_fields(v, c.env);
  v("total_steps", c.total_steps, "environment steps over all instances",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("seed", c.seed, "every random stream's seed");
  visit_fields(v, c.net);
  visit_fields(v, c.actor_optim, "actor");
  visit_fields(v, c.critic_optim, "critic");
  visit_fields(v, c.loop, t, true);
  v(t + ".twin_critics", c.twin_critics, "two critics; targets take the smaller (TD3)");
  v(t + ".target_noise", c.target_noise,
    "N(0, this) on the target action, in half ranges (TD3's smoothing; 0: none)", non_negative);
  v(t + ".target_noise_clip", c.target_noise_clip, "... clipped to +- this", non_negative);
  v(t + ".noise", c.noise, "exploration noise: gaussian, ou (Ornstein-Uhlenbeck) or none",
    OneOf{"gaussian", "ou", "none"});
  v(t + ".noise_scale", c.noise_scale,
    "the noise's standard deviation (OU: sigma), in half ranges of the action", non_negative);
  v(t + ".ou_theta", c.ou_theta, "OU: the pull towards 0", positive);
  v(t + ".ou_dt", c.ou_dt, "OU: the time step", positive);
  v(t + ".scripted_episodes", c.scripted_episodes,
    "each instance's first episodes act with scripted_action (the book's full throttle)");
  v(t + ".scripted_action", c.scripted_action,
    "the scripted episodes' action, one value per action dimension");
}

// What the declared checks cannot say, naming the key.
void validate(const DdpgConfig& config);

// The nets: the actor on obs_dim inputs to action_dim tanh outputs, the
// critic on obs_dim + action_dim inputs to one value.
kernels::NetSpec ddpg_actor_spec(const DdpgConfig& c, size_t obs_dim, size_t action_dim);
kernels::NetSpec ddpg_critic_spec(const DdpgConfig& c, size_t obs_dim, size_t action_dim,
                                  std::string name = "critic");

// The deterministic policy gradient (Silver et al. 2014) of a batch of B
// observations: the actor's parameter gradient of -mean_b Q(s_b, mu(s_b)),
// mu = scale x tanh-output + bias, into actor.grads(). `critic_input` is
// B x (obs_dim + action_dim) scratch; the critic's grads are untouched.
// Returns mean_b Q(s_b, mu(s_b)).
double policy_gradient(ThreadPool& pool, kernels::Network& actor, kernels::Network& critic,
                       std::span<const float> obs, size_t batch, std::span<const float> scale,
                       std::span<const float> bias, std::span<float> critic_input,
                       std::span<float> d_actor);

// One Ornstein-Uhlenbeck step of x (in place): x + theta (0 - x) dt + sigma sqrt(dt) N(0, 1).
void ou_step(std::span<double> x, double theta, double sigma, double dt, RngStream& rng);

class DdpgTrainer final : public Trainer {
 public:
  DdpgTrainer(const DdpgConfig& config, ThreadPool& pool);
  ~DdpgTrainer() override;

  const EnvSpec& env_spec() const override { return env_.spec(); }
  bool more(uint64_t until_steps) const override;
  void iterate() override;
  uint64_t iteration() const override { return counters_[0]; }
  uint64_t steps() const override { return counters_[1]; }
  uint64_t planned_iterations() const override { return config_.iterations(); }
  uint64_t steps_per_iteration() const override { return config_.steps_per_iteration(); }
  uint64_t episodes_done() const override { return counters_[3]; }
  std::span<const EpisodeRecord> episodes() const override { return episodes_; }
  const std::vector<std::string>& metric_names() const override;
  std::span<const double> metrics() const override { return metrics_; }
  StateDigest digest() override { return digest_of(state_); }
  std::vector<BufferView> state() override { return state_; }
  Digest128 param_digest() const override;
  const PhaseTimes& times() const override { return times_; }
  double network_flops_done() const override {
    return actor_.flops_done() + critic_.flops_done() + actor_target_.flops_done() +
           critic_target_.flops_done() + critic2_.flops_done() + critic2_target_.flops_done();
  }
  const ReplayBuffer* replay() const override { return &replay_; }

 private:
  void act(uint64_t vector_step);
  void update();

  const DdpgConfig config_;
  ThreadPool& pool_;
  OnPolicyEnv env_;
  bool gaussian_noise_, ou_noise_;  // config_.noise, read once (not per step)
  size_t obs_dim_, action_dim_;
  kernels::Network actor_, critic_, actor_target_, critic_target_;
  kernels::Network critic2_, critic2_target_;  // TD3's second critic (one unit wide otherwise)
  // The optimisers' blocks (spans into buffers that never move).
  std::vector<std::span<float>> actor_blocks_, critic_blocks_, actor_grads_, critic_grads_;
  std::vector<std::span<float>> critic2_blocks_, critic2_grads_;
  BlockOptimizer actor_optimizer_, critic_optimizer_, critic2_optimizer_;
  ParameterAverage actor_average_;  // the evaluated actor, with eval_average_tau > 0
  ReplayBuffer replay_;
  ReplayBatch batch_;
  ActionBounds bounds_;  // the tanh output to the action box
  // {iteration, environment steps, critic updates, episodes, actor updates}
  std::vector<uint64_t> counters_{0, 0, 0, 0, 0};
  std::vector<double> ou_;             // N x action_dim: each instance's OU state
  std::vector<uint64_t> episodes_of_;  // with scripted episodes: each instance's episode count
  std::vector<BufferView> state_;
  // Scratch, preallocated.
  std::vector<float> obs_before_, actions_, critic_input_, targets_, d_q_, d_actor_;
  std::vector<float> next_actions_, d_q2_;  // the target action; the second critic's loss gradient
  std::vector<uint8_t> terminal_;  // terminated (or truncated, without bootstrap_truncated)
  std::vector<EpisodeRecord> episodes_;
  std::vector<double> metrics_;
  double critic_loss_sum_ = 0, q_sum_ = 0;
  uint64_t iteration_updates_ = 0, iteration_actor_updates_ = 0;
  PhaseTimes times_;
};

// The registry's entry: DDPG's defaults, or another algorithm's (TD3's).
std::unique_ptr<AlgorithmConfig> new_ddpg_config(DdpgConfig defaults = {});

// TD3's parts (algos/td3.cpp).
DdpgConfig td3_defaults();
// The target actions a' = clip(mu'(s') + clip(N(0, sigma), -c, c), bounds):
// mu' from the target actor's tanh outputs `raw` (B x action_dim), the noise
// in half ranges from (seed, TargetNoise, update).
void smoothed_target_actions(std::span<const float> raw, std::span<const float> scale,
                             std::span<const float> bias, const Space& box, double sigma,
                             double clip, uint64_t seed, uint64_t update, std::span<float> actions);
// y_b = returns_b + discounts_b min(q1_b, q2_b).
void twin_targets(std::span<const float> q1, std::span<const float> q2,
                  std::span<const float> returns, std::span<const float> discounts,
                  std::span<float> targets);
std::unique_ptr<AlgorithmConfig> new_td3_config();

}  // namespace lockstep::algos
