#pragma once
// The off-policy loop's keys, shared by DQN (algos/dqn.cpp) and the
// continuous-control learners (DDPG, TD3, SAC): N instances step in
// lockstep and each step adds N rows to one replay; after learning_starts
// environment steps, every train_every steps run gradient_steps updates on
// sampled batches, and the targets follow by a copy or a Polyak step.
#include <algorithm>
#include <cstdint>
#include <string>

#include "engine/config_fields.h"

namespace lockstep::algos {

// The defaults are CleanRL's TD3/DDPG; DQN and SAC start from their own.
struct ReplayLoopConfig {
  size_t buffer_size = 1'000'000;     // replay rows over all instances
  bool keep_end_obs = false;          // replay: also keep terminations' final observations (export)
  size_t batch_size = 256;            // rows per gradient step
  uint64_t learning_starts = 25'000;  // environment steps before the first update
  uint64_t train_every = 1;           // environment steps between training points
  size_t gradient_steps = 1;          // updates (of the critics) per training point
  // Actor-critic learners: critic updates per actor update (CleanRL's
  // policy_frequency); DQN has no actor and does not declare the key.
  uint64_t policy_every = 2;
  // Actor-critic learners, > 0: evaluation, render and export act with a
  // moving average of the actor's parameters (ParameterAverage: weight this
  // an actor update, the plain mean of the first 1/tau); 0: the last ones.
  double eval_average_tau = 0.0;
  double tau = 0.005;  // the target update: 1 copies, below 1 a Polyak step
  double gamma = 0.99;
  uint64_t iteration_steps = 1000;  // environment steps per iteration (a log row)
};

// The keys in table t; `actor_critic` adds policy_every.
template <class V>
void visit_fields(V& v, ReplayLoopConfig& c, const std::string& t, bool actor_critic) {
  using namespace config;
  v(t + ".buffer_size", c.buffer_size, "replay rows over all instances",
    between(1, static_cast<double>(uint64_t{1} << 32)));
  v(t + ".keep_end_obs", c.keep_end_obs,
    "replay: also keep the observation after every episode's last step (a termination's too), so "
    "`lockstep export RUN --source replay` can write whole episodes; one more observation of "
    "memory per row");
  v(t + ".batch_size", c.batch_size, "rows per gradient step", between(1, 1 << 20));
  v(t + ".learning_starts", c.learning_starts,
    actor_critic ? "environment steps of uniform random actions before the first update"
                 : "environment steps before the first update");
  v(t + ".train_every", c.train_every, "environment steps between training points",
    between(1, static_cast<double>(uint64_t{1} << 40)));
  v(t + ".gradient_steps", c.gradient_steps,
    actor_critic ? "critic updates per training point" : "updates per training point",
    between(1, 1 << 16));
  if (actor_critic)
    v(t + ".policy_every", c.policy_every,
      "critic updates per actor update (DDPG, TD3: and per target update; SAC's targets follow "
      "every critic update)",
      between(1, 1 << 16));
  if (actor_critic)
    v(t + ".eval_average_tau", c.eval_average_tau,
      "> 0: eval, render and export act with a moving average of the actor's parameters, weight "
      "tau an actor update (the plain mean of the first 1/tau updates); 0: the last parameters",
      unit_interval);
  v(t + ".tau", c.tau, "the target update: 1 copies, below 1 a Polyak step", step_size);
  v(t + ".gamma", c.gamma, "discount", unit_interval);
  v(t + ".iteration_steps", c.iteration_steps, "environment steps per iteration (a log row)",
    between(1, static_cast<double>(uint64_t{1} << 32)));
}

// Iterations of the loop: whole vector steps of num_envs instances.
inline uint64_t vector_steps_per_iteration(const ReplayLoopConfig& c, size_t num_envs) {
  return std::max<uint64_t>(1, (c.iteration_steps + num_envs - 1) / num_envs);
}

// What every learner of the loop refuses, naming the key in table t: a batch
// larger than the replay, no update before total_steps.
void validate_loop(const std::string& t, const ReplayLoopConfig& loop, uint64_t total_steps);

}  // namespace lockstep::algos
