#pragma once
// What the on-policy algorithms (PPO, A2C) share: the optimiser over the
// actor-critic's blocks, the shared config keys, and the run (environments,
// agent, optimiser, rollout, counters) with the half of each update they
// share: collect a rollout, then its advantages. Each algorithm file holds
// only its own keys and its update.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "algos/actor_critic.h"
#include "algos/env_pipeline.h"
#include "algos/rollout.h"
#include "algos/train_log.h"
#include "engine/config_fields.h"
#include "engine/thread_pool.h"
#include "kernels/optim.h"

namespace lockstep::algos {

// One optimiser over several parameter blocks (elementwise, so one instance
// per block is exactly the joint optimiser), with global-norm clipping across
// all blocks as torch.nn.utils.clip_grad_norm_ over model.parameters().
struct OptimizerConfig {
  std::string kind = "adam";  // adam, or rmsprop (torch style)
  double lr = 2.5e-4;
  double final_lr = 0.0;  // with anneal_lr
  bool anneal_lr = true;  // linear from lr to final_lr over the run (CleanRL)
  double adam_eps = 1e-5;
  double beta1 = 0.9, beta2 = 0.999;
  double rmsprop_alpha = 0.99, rmsprop_eps = 1e-5;
  double weight_decay = 0.0;   // L2 on the gradient (the book's 5e-4)
  double max_grad_norm = 0.5;  // <= 0: no clipping
};
template <class V>
void visit_fields(V& v, OptimizerConfig& c, const std::string& t) {
  using namespace config;
  v(t + ".optimizer", c.kind, "adam, or rmsprop (torch's)", OneOf{"adam", "rmsprop"});
  v(t + ".lr", c.lr, "step size", positive);
  v(t + ".final_lr", c.final_lr, "the step size at the end, with anneal_lr", non_negative);
  v(t + ".anneal_lr", c.anneal_lr, "linear from lr to final_lr over the run (CleanRL)");
  v(t + ".adam_eps", c.adam_eps, "Adam's epsilon", positive);
  v(t + ".beta1", c.beta1, "Adam's first-moment decay", fraction);
  v(t + ".beta2", c.beta2, "Adam's second-moment decay", fraction);
  v(t + ".rmsprop_alpha", c.rmsprop_alpha, "RMSprop's decay", fraction);
  v(t + ".rmsprop_eps", c.rmsprop_eps, "RMSprop's epsilon", positive);
  v(t + ".weight_decay", c.weight_decay, "L2 added to the gradient (the book's 5e-4)",
    non_negative);
  v(t + ".max_grad_norm", c.max_grad_norm, "global-norm clipping; <= 0: none");
}

class BlockOptimizer {
 public:
  BlockOptimizer(const OptimizerConfig& config, const std::vector<std::span<float>>& blocks,
                 uint64_t total_updates);
  // Clips (if configured) and steps; returns the gradient norm before clipping.
  double step(const std::vector<std::span<float>>& params,
              const std::vector<std::span<float>>& grads, uint64_t update);
  double lr_at(uint64_t update) const { return schedule_.at(update); }
  std::vector<BufferView> state_buffers();

 private:
  OptimizerConfig config_;
  kernels::LrSchedule schedule_;
  std::vector<kernels::Adam> adam_;
  std::vector<kernels::RmsProp> rmsprop_;
};

// What the PPO and A2C configs share: the top level, [env], [wrappers], [net]
// and the common keys of the algorithm's table.
struct OnPolicyConfig {
  EnvConfig env;
  NetConfig net;
  OptimizerConfig optim;           // in the algorithm's table: lr, anneal_lr, ...
  uint64_t total_steps = 500'000;  // environment steps over all instances
  // > 0: also stop after the update in which this many training episodes
  // have ended (the book's budgets are counted in episodes).
  uint64_t total_episodes = 0;
  uint64_t seed = 1;
  size_t rollout_steps = 128;  // T: steps per instance per update
  double gamma = 0.99;
  double gae_lambda = 0.95;  // 1: n-step discounted returns
  double vf_coef = 0.5;      // weight of 0.5 (V - R)^2
  double ent_coef = 0.01;    // entropy bonus
  bool norm_adv = true;      // normalise advantages (PPO: per minibatch)
  uint64_t steps_per_update() const { return rollout_steps * env.num_envs; }
};

// The keys PPO and A2C share; `t` is the algorithm's table ("ppo", "a2c").
template <class V>
void visit_fields(V& v, OnPolicyConfig& c, const std::string& t) {
  using namespace config;
  visit_fields(v, c.env);
  v("total_steps", c.total_steps, "environment steps over all instances",
    between(1, static_cast<double>(uint64_t{1} << 50)));
  v("total_episodes", c.total_episodes,
    "> 0: also stop after the update in which this many episodes ended");
  v("seed", c.seed, "every random stream's seed");
  visit_fields(v, c.net);
  visit_fields(v, c.optim, t);
  v(t + ".rollout_steps", c.rollout_steps, "steps per instance per update", between(1, 1 << 24));
  v(t + ".gamma", c.gamma, "discount", unit_interval);
  v(t + ".gae_lambda", c.gae_lambda, "GAE's lambda; 1: n-step returns", unit_interval);
  v(t + ".vf_coef", c.vf_coef, "weight of the value loss 0.5 (V - R)^2", non_negative);
  v(t + ".ent_coef", c.ent_coef, "entropy bonus", non_negative);
  v(t + ".norm_adv", c.norm_adv, "normalise advantages (PPO: per minibatch)");
}
// What the declared checks (visit_fields) cannot say, naming the key
// (`table`: "ppo" or "a2c"): layer shapes, total_steps against one rollout,
// the environment's kind, and buffers that would not fit this machine's
// memory (`max_batch`: the samples of one gradient step; 0: the whole rollout).
void validate(const OnPolicyConfig& config, const std::string& table, uint64_t max_batch = 0);

// The state of an on-policy run and the half of each update that PPO and A2C
// share: collect a rollout with the current policy, then its advantages.
struct OnPolicyRun {
  OnPolicyRun(const OnPolicyConfig& config, ThreadPool& pool, size_t max_batch);
  // Another update to run before total_steps (or until_steps, if non-zero)
  // and total_episodes (if non-zero)?
  bool more(uint64_t until_steps) const;
  // T steps on N instances, then GAE; `episodes` holds the episodes that ended.
  void collect();
  // Counts the update; its stats with the update number, steps and state digest.
  UpdateStats count(UpdateStats stats);
  uint64_t update() const { return counters[0]; }  // updates done
  uint64_t steps() const { return counters[1]; }   // environment steps done
  uint64_t episodes_done() const { return counters[2]; }
  // Everything needed to continue exactly: parameters, optimiser, environments,
  // normalisers, counters.
  std::vector<BufferView> state_buffers();
  // Its digest, whole and by part (each buffer's StatePart tag).
  StateDigest state_digest();

  const OnPolicyConfig config;
  ThreadPool& pool;
  const uint64_t total_updates;
  OnPolicyEnv env;
  ActorCritic agent;
  BlockOptimizer optimizer;
  Rollout rollout;
  std::vector<std::span<float>> params, grads;  // the agent's blocks
  std::vector<EpisodeRecord> episodes;          // of the current update
  PhaseTimes times;
  std::vector<uint64_t> counters{0, 0, 0};  // {update, steps, episodes}: a buffer, for checkpoints

 private:
  std::vector<BufferView> digest_views_;
};

}  // namespace lockstep::algos
