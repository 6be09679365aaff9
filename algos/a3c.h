#pragma once
// A3C (Mnih et al. 2016; the book's chapter 6) with its asynchrony made a
// schedule, so that its bits do not depend on threads or timing.
//
// W workers, each with its own instances and its own copy of the network.
// Gradients reach the global network in (round, worker) order: application
// j = k W + w is worker w's in round k. That worker's rollout read the global
// parameters as they were after max(0, j - S) applications: S = 0 is serial
// A3C (every worker sees every earlier gradient), S = W - 1 one round of full
// asynchrony (every worker of a round reads before any of the round's
// gradients lands). The last S + 1 parameter versions are training state.
// Rollouts whose versions exist already run side by side (S + 1 at a time);
// which thread runs which changes nothing.
#include <cstdint>
#include <memory>
#include <vector>

#include "algos/a2c.h"
#include "algos/algorithm.h"
#include "algos/on_policy.h"

namespace lockstep::algos {

// [a3c], besides the shared keys of OnPolicyConfig; the defaults are the
// book's: a shared trunk fc 256 - fc 128 ELU (Xavier, bias 0.05), 25-step
// rollouts with n-step returns, summed losses (0.5 x value L2, -log pi A,
// entropy 0.005), Adam 2e-4 with L2 5e-4 and global-norm clipping at 40.
struct A3cConfig : OnPolicyConfig {
  size_t workers = 4;      // W; num_envs is split evenly among them
  size_t staleness = 0;    // S in [0, W - 1]: how many gradients a rollout may miss
  bool sum_losses = true;  // the book's A3C; false: the mean over the rollout
  A3cConfig() {
    env.num_envs = 4;  // one instance a worker, as the book
    net.trunk = {256, 128};
    net.actor_hidden = {};
    net.critic_hidden = {};
    net.activation = "elu";
    net.init = "xavier";
    net.bias = 0.05;
    net.actor_out_gain = 1.0;
    net.critic_out_uniform = 3e-3;
    optim.lr = 2e-4;
    optim.anneal_lr = false;
    optim.adam_eps = 1e-8;  // TensorFlow's Adam
    optim.weight_decay = 5e-4;
    optim.max_grad_norm = 40.0;
    rollout_steps = 25;
    gae_lambda = 1.0;  // n-step discounted returns
    vf_coef = 0.5;
    ent_coef = 0.005;
    norm_adv = false;
  }
};
template <class V>
void visit_fields(V& v, A3cConfig& c) {
  using namespace config;
  visit_fields(v, static_cast<OnPolicyConfig&>(c), "a3c");
  v("a3c.workers", c.workers, "W: workers, each with num_envs / W instances and its own network",
    between(1, 4096));
  v("a3c.staleness", c.staleness,
    "S: a rollout reads the global network S gradients behind (0: serial; at most workers - 1)",
    between(0, 4095));
  v("a3c.sum_losses", c.sum_losses, "sum the losses over a rollout (the book) instead of the mean");
}
// Every declared check, then: S below W, num_envs a multiple of W, naming
// the key.
void validate(const A3cConfig& config);

class A3c {
 public:
  A3c(const A3cConfig& config, ThreadPool& pool);
  A3c(const A3c&) = delete;
  A3c& operator=(const A3c&) = delete;
  ~A3c();

  bool more(uint64_t until_steps) const;
  // One round: W rollouts and W gradient applications, in order; its stats
  // (the means over the round's W gradients).
  UpdateStats iterate();
  uint64_t round() const { return counters_[0]; }
  uint64_t steps() const { return counters_[1]; }
  uint64_t episodes_done() const { return counters_[2]; }
  uint64_t total_rounds() const { return total_rounds_; }
  const A3cConfig& config() const { return config_; }
  const EnvSpec& env_spec() const;
  ActorCritic& global() { return global_; }
  std::span<const EpisodeRecord> episodes() const { return episodes_; }  // of the last round
  const PhaseTimes& times() const { return times_; }
  double network_flops_done() const;  // the global network's and every worker's
  // The global network (and its average), its optimiser, the version ring (with the
  // observation statistics), every worker's environments and the counters.
  std::vector<BufferView> state_buffers();
  StateDigest state_digest();

 private:
  struct Worker;
  // Worker w's part of application j: load version max(0, j - S), collect,
  // the loss's gradient into its own network.
  void compute(size_t w, uint64_t application);
  void apply(size_t w, uint64_t application);  // the gradient, then the new version

  A3cConfig config_;
  ThreadPool& pool_;
  uint64_t total_rounds_;
  ActorCritic global_;
  ParameterAverage average_;  // of the global network, once a round (eval_average_tau > 0)
  std::vector<std::span<float>> global_params_;
  BlockOptimizer optimizer_;
  size_t param_count_;
  std::vector<float> versions_;  // (S + 1) x param_count_: version v in slot v mod (S + 1)
  // With env.normalize_obs: the global observation statistics, which each
  // application merges its rollout's raw observations into, versioned with
  // the parameters (version v's in slot v mod (S + 1)).
  RunningMeanStd obs_stats_;
  std::vector<RunningMeanStd> obs_stats_versions_;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::vector<EpisodeRecord> episodes_;
  PhaseTimes times_;
  std::vector<uint64_t> counters_{0, 0, 0};  // {round, steps, episodes}
  std::vector<BufferView> digest_views_;
};

std::unique_ptr<AlgorithmConfig> new_a3c_config();

}  // namespace lockstep::algos
