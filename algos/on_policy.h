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
#include "algos/optimizer.h"
#include "algos/parameter_average.h"
#include "algos/rollout.h"
#include "algos/train_log.h"
#include "engine/config_fields.h"
#include "engine/thread_pool.h"

namespace lockstep::algos {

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
  // > 0: evaluation, render and export act with a moving average of the
  // parameters (ParameterAverage: weight tau an update, the plain mean of the
  // first 1/tau updates); 0: with the last parameters.
  double eval_average_tau = 0.0;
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
  v(t + ".eval_average_tau", c.eval_average_tau,
    "> 0: eval, render and export act with a moving average of the parameters, weight tau an "
    "update (the plain mean of the first 1/tau updates); 0: the last parameters",
    unit_interval);
}
// What the declared checks (visit_fields) cannot say, naming the key
// (`table`: "ppo" or "a2c"): layer shapes, total_steps against one rollout,
// the environment's kind, and buffers that would not fit this machine's
// memory (`max_batch`: the samples of one gradient step; 0: the whole rollout).
void validate(const OnPolicyConfig& config, const std::string& table, uint64_t max_batch = 0);

// The state of an on-policy run and the half of each update that PPO and A2C
// share: collect a rollout with the current policy, then its advantages.
struct OnPolicyRun {
  // Which of the agent's blocks the optimiser steps: all of them (PPO, A2C),
  // or the critic alone (TRPO, whose policy moves by its own natural step).
  enum class Optimised { AllBlocks, CriticOnly };
  OnPolicyRun(const OnPolicyConfig& config, ThreadPool& pool, size_t max_batch,
              Optimised optimised = Optimised::AllBlocks);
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
  ParameterAverage average;  // the evaluated policy, with eval_average_tau > 0
  BlockOptimizer optimizer;
  Rollout rollout;
  std::vector<std::span<float>> params, grads;  // the optimised blocks
  std::vector<EpisodeRecord> episodes;          // of the current update
  PhaseTimes times;
  std::vector<uint64_t> counters{0, 0, 0};  // {update, steps, episodes}: a buffer, for checkpoints

 private:
  std::vector<BufferView> digest_views_;
};

}  // namespace lockstep::algos
