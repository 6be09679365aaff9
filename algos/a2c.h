#pragma once
// Synchronous advantage actor-critic (A2C): every instance collects an n-step
// rollout, then one gradient step on the whole batch (the book's A3C made
// synchronous; SB3's A2C defaults).
#include <cstdint>
#include <vector>

#include "algos/on_policy.h"

namespace lockstep::algos {

// [a2c], besides the shared keys of OnPolicyConfig; the defaults are SB3's:
// RMSprop(alpha 0.99, eps 1e-5) at lr 7e-4, 5-step returns, no entropy bonus.
struct A2cConfig : OnPolicyConfig {
  // Sum the losses over the batch instead of averaging (the book's A3C).
  bool sum_losses = false;
  A2cConfig() {
    optim.kind = "rmsprop";
    optim.lr = 7e-4;
    optim.anneal_lr = false;
    optim.max_grad_norm = 0.5;
    rollout_steps = 5;
    gae_lambda = 1.0;
    ent_coef = 0.0;
    norm_adv = false;
  }
};
template <class V>
void visit_fields(V& v, A2cConfig& c) {
  visit_fields(v, static_cast<OnPolicyConfig&>(c), "a2c");
  v("a2c.sum_losses", c.sum_losses, "sum the losses over the batch (the book's A3C)");
}
void validate(const A2cConfig& config);

// The actor-critic loss on a whole rollout, A2C's and A3C's: policy
// -A log pi, value vf_coef x 0.5 (V - R)^2 and the entropy bonus, summed
// (the book) or averaged over the batch, advantages normalised first if the
// config says so. Its gradient goes into the agent's grad blocks, its means
// into stats' policy_loss, value_loss and entropy; `shard_stats` has one
// entry per shard of the batch.
struct ActorCriticShardStats {
  double policy_loss, value_loss, entropy;
};
void actor_critic_gradient(ActorCritic& agent, Rollout& rollout, const OnPolicyConfig& config,
                           bool sum_losses, ThreadPool& pool, PhaseTimes& times,
                           std::vector<ActorCriticShardStats>& shard_stats, UpdateStats& stats);

class A2c {
 public:
  A2c(const A2cConfig& config, ThreadPool& pool);
  void train(TrainObserver* observer, uint64_t until_steps = 0);
  // One update (a rollout, then the optimisation), counted; its stats.
  UpdateStats iterate();

  // The run's state: environments, agent, optimiser, counters, timings.
  OnPolicyRun& run() { return run_; }

 private:
  UpdateStats optimise();

  A2cConfig config_;
  OnPolicyRun run_;
  std::vector<ActorCriticShardStats> shard_stats_;
};

}  // namespace lockstep::algos
