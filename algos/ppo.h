#pragma once
// Proximal Policy Optimization (Schulman et al. 2017) with CleanRL's ppo.py /
// ppo_continuous_action.py semantics as the defaults.
#include <cstdint>
#include <vector>

#include "algos/on_policy.h"

namespace lockstep::algos {

// [ppo], besides the shared keys of OnPolicyConfig (CleanRL's defaults:
// lr 2.5e-4 annealed, 128 steps, GAE(0.99, 0.95), entropy 0.01).
struct PpoConfig : OnPolicyConfig {
  size_t epochs = 4;            // passes over the rollout per update
  size_t minibatches = 4;       // per epoch; T * N must divide evenly
  double clip = 0.2;            // surrogate clipping epsilon
  bool clip_value_loss = true;  // value clipping with the same epsilon
  double target_kl = 0.0;       // > 0: stop the epochs once approx KL exceeds it
};
template <class V>
void visit_fields(V& v, PpoConfig& c) {
  using namespace config;
  visit_fields(v, static_cast<OnPolicyConfig&>(c), "ppo");
  v("ppo.epochs", c.epochs, "passes over the rollout per update", between(1, 100000));
  v("ppo.minibatches", c.minibatches, "per epoch; rollout_steps x num_envs must divide evenly",
    at_least(1));
  v("ppo.clip", c.clip, "the surrogate's clipping epsilon", positive);
  v("ppo.clip_value_loss", c.clip_value_loss, "clip the value loss with the same epsilon");
  v("ppo.target_kl", c.target_kl, "> 0: stop the epochs once approx KL exceeds it", non_negative);
}
// Every declared check, then what they cannot say (the memory budget, the
// minibatches dividing the batch, ...), naming the key.
void validate(const PpoConfig& config);

class Ppo {
 public:
  Ppo(const PpoConfig& config, ThreadPool& pool);

  // Runs updates until total_steps (or until `until_steps`, if non-zero),
  // reporting each to the observer (may be null).
  void train(TrainObserver* observer, uint64_t until_steps = 0);
  // One update (a rollout, then the optimisation), counted; its stats.
  UpdateStats iterate();

  // The run's state: environments, agent, optimiser, counters, timings.
  OnPolicyRun& run() { return run_; }

 private:
  UpdateStats optimise();

  PpoConfig config_;
  size_t minibatch_;
  OnPolicyRun run_;
  // Preallocated minibatch buffers.
  std::vector<uint32_t> order_;
  std::vector<float> mb_obs_, mb_advantages_;
  struct ShardStats {
    double policy_loss, value_loss, entropy, approx_kl, clipped;
  };
  std::vector<ShardStats> shard_stats_;
};

}  // namespace lockstep::algos
