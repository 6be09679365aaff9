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
  struct ShardStats {
    double policy_loss, value_loss, entropy;
  };
  std::vector<ShardStats> shard_stats_;
};

}  // namespace lockstep::algos
