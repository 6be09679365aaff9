#pragma once
// SAC (Haarnoja et al. 2018, with the automatic temperature of "Soft
// Actor-Critic Algorithms and Applications"; SB3's sac.py semantics, which
// RL Zoo's figures come from): a tanh-squashed Gaussian actor, twin Q
// critics on concat(s, a) with Polyak targets, the soft target
// r + gamma (min Q'(s', a') - alpha log pi(a'|s')) with a' ~ pi(s'), and the
// temperature alpha tuned so that the policy's entropy tracks a target.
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

struct SacConfig {
  EnvConfig env;  // num_envs instances; the same [env] and [wrappers] keys as PPO's
  uint64_t total_steps = 1'000'000;  // environment steps over all instances
  uint64_t seed = 1;
  ContinuousNets net;                                     // [net]: SB3's 256-256 ReLU
  OptimizerConfig actor_optim = off_policy_optim(3e-4);   // [actor]
  OptimizerConfig critic_optim = off_policy_optim(3e-4);  // [critic]: both critics
  OptimizerConfig alpha_optim = off_policy_optim(3e-4);   // [alpha]: the log temperature
  ReplayLoopConfig loop = sac_loop();  // SB3's: 100 random steps, an actor step every step
  bool autotune = true;                // tune the temperature (SB3's ent_coef "auto")
  double alpha = 1.0;  // the temperature: fixed, or autotune's start (SB3's "auto": 1)
  double target_entropy_per_action = -1.0;    // the entropy target is this x action_dim
  double log_std_min = -20, log_std_max = 2;  // the log-std head clipped to this range

  static ReplayLoopConfig sac_loop() {
    ReplayLoopConfig l;
    l.learning_starts = 100;
    l.policy_every = 1;
    return l;
  }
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
void visit_fields(V& v, SacConfig& c) {
  using namespace config;
  visit_fields(v, c.env);
  v("total_steps", c.total_steps, "environment steps over all instances",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("seed", c.seed, "every random stream's seed");
  visit_fields(v, c.net);
  visit_fields(v, c.actor_optim, "actor");
  visit_fields(v, c.critic_optim, "critic");
  visit_fields(v, c.alpha_optim, "alpha");
  visit_fields(v, c.loop, "sac", true);
  v("sac.autotune", c.autotune, "tune the temperature towards the entropy target");
  v("sac.alpha", c.alpha, "the entropy temperature: fixed, or autotune's start", positive);
  v("sac.target_entropy_per_action", c.target_entropy_per_action,
    "the entropy target, per action dimension (SB3: -1)");
  v("sac.log_std_min", c.log_std_min, "the log-std head's lower clip");
  v("sac.log_std_max", c.log_std_max, "the log-std head's upper clip");
}

// What the declared checks cannot say, naming the key.
void validate(const SacConfig& config);

// The actor: obs_dim inputs to 2 x action_dim linear outputs, the means and
// then the (unclipped) log-stds; the critics: obs_dim + action_dim inputs to one value.
kernels::NetSpec sac_actor_spec(const SacConfig& c, size_t obs_dim, size_t action_dim);
kernels::NetSpec sac_critic_spec(const SacConfig& c, size_t obs_dim, size_t action_dim,
                                 std::string name);

// The policy's head on B rows of actor outputs `raw` (B x 2 action_dim)
// with the noise `eps` (B x action_dim): y = tanh(mean + std eps) into
// `squashed`, log pi(y) into `log_probs` (B).
void sac_policy_head(std::span<const float> raw, std::span<const float> eps, size_t action_dim,
                     double log_std_min, double log_std_max, std::span<float> squashed,
                     std::span<float> log_probs);

// y_b = returns_b + discounts_b (min(q1_b, q2_b) - alpha next_log_probs_b).
void soft_twin_targets(std::span<const float> q1, std::span<const float> q2,
                       std::span<const float> next_log_probs, float alpha,
                       std::span<const float> returns, std::span<const float> discounts,
                       std::span<float> targets);

// The gradient with respect to log alpha of SB3's temperature loss
// -mean_b log_alpha (log_probs_b + target_entropy): -mean_b (log_probs_b + target).
double temperature_gradient(std::span<const float> log_probs, double target_entropy);

// Scratch of the actor's gradient: the critics' input rows, the gradients
// of their outputs, the squashed actions and log-probs, the actor's output gradient.
struct SacPolicyScratch {
  SacPolicyScratch(size_t batch, size_t obs_dim, size_t action_dim);
  std::vector<float> critic_input, d_q1, d_q2, squashed, log_probs, d_actor;
};

// The actor's gradient (into actor.grads()) of SB3's policy loss
//   mean_b [alpha log pi(a_b|s_b) - min(Q1(s_b, a_b), Q2(s_b, a_b))],
// a_b = scale tanh(mean + std eps_b) + bias, eps held fixed (B x action_dim),
// through whichever critic is the smaller on each row. The critics' grads
// are untouched. Returns the loss; the mean log-prob into mean_log_prob
// and the log-probs into scratch.log_probs.
double sac_policy_gradient(ThreadPool& pool, const SacConfig& c, kernels::Network& actor,
                           kernels::Network& critic1, kernels::Network& critic2,
                           std::span<const float> obs, size_t batch, std::span<const float> eps,
                           const ActionBounds& bounds, float alpha, SacPolicyScratch& scratch,
                           double& mean_log_prob);

class SacTrainer final : public Trainer {
 public:
  SacTrainer(const SacConfig& config, ThreadPool& pool);
  ~SacTrainer() override;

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
    return actor_.flops_done() + critic_.flops_done() + critic2_.flops_done() +
           critic_target_.flops_done() + critic2_target_.flops_done();
  }
  const ReplayBuffer* replay() const override { return &replay_; }

 private:
  void act(uint64_t vector_step);
  void update();
  float alpha() const;

  const SacConfig config_;
  ThreadPool& pool_;
  OnPolicyEnv env_;
  size_t obs_dim_, action_dim_;
  double target_entropy_;
  kernels::Network actor_, critic_, critic2_, critic_target_, critic2_target_;
  std::vector<float> log_alpha_;  // one value: the temperature's log
  // The optimisers' blocks (spans into buffers that never move).
  std::vector<std::span<float>> actor_blocks_, critic_blocks_, alpha_blocks_;
  std::vector<std::span<float>> actor_grads_, critic_grads_, alpha_grads_;
  BlockOptimizer actor_optimizer_, critic_optimizer_, alpha_optimizer_;
  ParameterAverage actor_average_;  // the evaluated actor, with eval_average_tau > 0
  ReplayBuffer replay_;
  ReplayBatch batch_;
  ActionBounds bounds_;
  // {iteration, environment steps, critic updates, episodes, actor updates}
  std::vector<uint64_t> counters_{0, 0, 0, 0, 0};
  std::vector<BufferView> state_;
  // Scratch, preallocated.
  SacPolicyScratch policy_;
  std::vector<float> alpha_grad_;  // one value
  std::vector<float> obs_before_, actions_, eps_, next_eps_, next_squashed_, next_log_probs_;
  std::vector<float> critic_input_, targets_, d_q_, d_q2_, squashed_, log_probs_;
  std::vector<uint8_t> terminal_;
  std::vector<EpisodeRecord> episodes_;
  std::vector<double> metrics_;
  double critic_loss_sum_ = 0, actor_loss_sum_ = 0, log_prob_sum_ = 0;
  uint64_t iteration_updates_ = 0, iteration_actor_updates_ = 0;
  PhaseTimes times_;
};

std::unique_ptr<AlgorithmConfig> new_sac_config();

}  // namespace lockstep::algos
