#pragma once
// Proximal Policy Optimization (Schulman et al. 2017) with CleanRL's ppo.py /
// ppo_continuous_action.py semantics as the defaults.
#include <cstdint>
#include <vector>

#include "algos/actor_critic.h"

namespace lockstep::algos {

struct PpoConfig {
  EnvConfig env;                   // env_id, num_envs, [env], [wrappers]
  NetConfig net;                   // [net]
  OptimizerConfig optim;           // [ppo]: lr, anneal_lr, adam_eps, max_grad_norm, ...
  uint64_t total_steps = 500'000;  // environment steps over all instances
  uint64_t seed = 1;
  size_t rollout_steps = 128;  // T: steps per instance per update
  size_t epochs = 4;           // passes over the rollout per update
  size_t minibatches = 4;      // per epoch; T * N must divide evenly
  double gamma = 0.99;
  double gae_lambda = 0.95;
  double clip = 0.2;            // surrogate clipping epsilon
  bool clip_value_loss = true;  // value clipping with the same epsilon
  double vf_coef = 0.5;         // weight of 0.5 * (V - R)^2
  double ent_coef = 0.01;       // entropy bonus
  bool norm_adv = true;         // normalise advantages per minibatch
  double target_kl = 0.0;       // > 0: stop the epochs once approx KL exceeds it
};
// Rejects out-of-range values, naming the key.
void validate(const PpoConfig& config);

class Ppo {
 public:
  Ppo(const PpoConfig& config, ThreadPool& pool);

  // Runs updates until total_steps (or until `until_steps`, if non-zero),
  // reporting each to the observer (may be null).
  void train(TrainObserver* observer, uint64_t until_steps = 0);

  uint64_t steps() const { return steps_; }
  uint64_t updates() const { return update_; }
  uint64_t total_updates() const { return total_updates_; }
  uint64_t steps_per_update() const { return config_.rollout_steps * config_.env.num_envs; }
  ActorCritic& agent() { return agent_; }
  OnPolicyEnv& env() { return env_; }
  const PhaseTimes& times() const { return times_; }
  // Everything needed to continue exactly: parameters, optimiser, environments,
  // normalisers, counters.
  std::vector<BufferView> state_buffers();

 private:
  UpdateStats optimise();

  PpoConfig config_;
  ThreadPool& pool_;
  uint64_t total_updates_;
  size_t minibatch_;
  OnPolicyEnv env_;
  ActorCritic agent_;
  BlockOptimizer optimizer_;
  Rollout rollout_;
  std::vector<std::span<float>> params_, grads_;  // the agent's blocks
  std::vector<uint64_t> counters_;                // {update, steps}: state for checkpoints
  uint64_t& update_;
  uint64_t& steps_;
  // Preallocated minibatch buffers.
  std::vector<uint32_t> order_;
  std::vector<float> mb_obs_, mb_advantages_;
  struct ShardStats {
    double policy_loss, value_loss, entropy, approx_kl, clipped;
  };
  std::vector<ShardStats> shard_stats_;
  std::vector<EpisodeRecord> episodes_;
  PhaseTimes times_;
};

}  // namespace lockstep::algos
