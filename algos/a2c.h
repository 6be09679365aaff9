#pragma once
// Synchronous advantage actor-critic (A2C): every instance collects an n-step
// rollout, then one gradient step on the whole batch (the book's A3C made
// synchronous; SB3's A2C defaults).
#include <cstdint>
#include <vector>

#include "algos/actor_critic.h"

namespace lockstep::algos {

struct A2cConfig {
  EnvConfig env;
  NetConfig net;
  OptimizerConfig optim = [] {  // [a2c]: SB3's RMSprop(alpha 0.99, eps 1e-5), lr 7e-4
    OptimizerConfig o;
    o.kind = "rmsprop";
    o.lr = 7e-4;
    o.anneal_lr = false;
    o.max_grad_norm = 0.5;
    return o;
  }();
  uint64_t total_steps = 500'000;
  uint64_t seed = 1;
  size_t rollout_steps = 5;  // n of the n-step returns
  double gamma = 0.99;
  double gae_lambda = 1.0;  // 1: plain n-step returns; < 1: GAE
  double vf_coef = 0.5;     // weight of 0.5 * (V - R)^2
  double ent_coef = 0.0;
  bool norm_adv = false;
  // Sum the losses over the batch instead of averaging (the book's A3C).
  bool sum_losses = false;
};
void validate(const A2cConfig& config);

class A2c {
 public:
  A2c(const A2cConfig& config, ThreadPool& pool);
  void train(TrainObserver* observer, uint64_t until_steps = 0);

  uint64_t steps() const { return steps_; }
  uint64_t updates() const { return update_; }
  uint64_t total_updates() const { return total_updates_; }
  uint64_t steps_per_update() const { return config_.rollout_steps * config_.env.num_envs; }
  ActorCritic& agent() { return agent_; }
  OnPolicyEnv& env() { return env_; }
  const PhaseTimes& times() const { return times_; }
  std::vector<BufferView> state_buffers();

 private:
  UpdateStats optimise();

  A2cConfig config_;
  ThreadPool& pool_;
  uint64_t total_updates_;
  OnPolicyEnv env_;
  ActorCritic agent_;
  BlockOptimizer optimizer_;
  Rollout rollout_;
  std::vector<std::span<float>> params_, grads_;
  std::vector<uint64_t> counters_;  // {update, steps}
  uint64_t& update_;
  uint64_t& steps_;
  struct ShardStats {
    double policy_loss, value_loss, entropy;
  };
  std::vector<ShardStats> shard_stats_;
  std::vector<EpisodeRecord> episodes_;
  PhaseTimes times_;
};

}  // namespace lockstep::algos
