#pragma once
// What the continuous-control learners (DDPG and TD3: algos/ddpg.cpp,
// algos/td3.cpp; SAC: algos/sac.cpp) share: their [net] keys and net
// builder, the config checks, the action bounds
// and the replay's side of a vector step.
#include <algorithm>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "algos/env_pipeline.h"
#include "algos/optimizer.h"
#include "algos/replay_loop.h"
#include "engine/config_fields.h"
#include "engine/replay.h"
#include "kernels/network.h"

namespace lockstep::algos {

// [net]: CleanRL's and SB3's 256-256 ReLU nets with nn.Linear's
// initialisation ("torch"), or the DDPG paper's and the book's ("book":
// Xavier weights, biases 0.01, the last layers U(-3e-3, 3e-3)).
struct ContinuousNets {
  std::vector<size_t> actor_hidden{256, 256}, critic_hidden{256, 256};
  std::string activation = "relu";
  std::string init = "torch";
};

template <class V>
void visit_fields(V& v, ContinuousNets& c) {
  using namespace config;
  v("net.actor_hidden", c.actor_hidden, "the actor's hidden layers");
  v("net.critic_hidden", c.critic_hidden, "the critic's hidden layers (on observation + action)");
  v("net.activation", c.activation, "hidden activation",
    OneOf{"relu", "tanh", "elu", "sigmoid", "softplus"});
  v("net.init", c.init,
    "torch (nn.Linear's default) or book (Xavier, biases 0.01, last layers U(-3e-3, 3e-3))",
    OneOf{"torch", "book"});
}

// Adam as torch.optim.Adam (eps 1e-8), constant lr, no clipping.
OptimizerConfig off_policy_optim(double lr);

// inputs -> hidden layers -> `outputs` with `output_activation`, initialised
// as nets.init says.
kernels::NetSpec continuous_mlp(const ContinuousNets& nets, std::string name, size_t inputs,
                                const std::vector<size_t>& hidden, size_t outputs,
                                kernels::Activation output_activation);

// The replay of float observations and continuous actions.
ReplaySpec continuous_replay_spec(const EnvConfig& env, const EnvSpec& spec,
                                  const ReplayLoopConfig& loop);

// InputError naming the key for what `name` (DDPG, TD3, SAC) cannot train:
// discrete or unbounded actions, non-float observations, normalisation, a
// replay too small for its batch, a warm-up without a complete row, no update.
void validate_continuous(const std::string& name, const std::string& table, const EnvConfig& env,
                         const ReplayLoopConfig& loop, uint64_t total_steps);

// a = scale * y + bias maps y in [-1, 1] to the action box.
struct ActionBounds {
  std::vector<float> scale, bias;
  explicit ActionBounds(const Space& box);
};

// Words of an instance's exploration stream (seed, Explore, instance) per
// vector step: a uniform or a normal draw (two doubles: four words) for each
// action dimension.
inline uint64_t explore_words(size_t action_dim) {
  return 4 * static_cast<uint64_t>(action_dim);
}

// The warm-up's uniform random actions: instance i's from its exploration
// stream at the vector step.
void uniform_random_actions(uint64_t seed, uint64_t vector_step, const Space& box,
                            std::span<float> actions);

// The replay's side of one vector step, after env.step(): every instance's
// row, a time limit bootstrapped from its final observation unless
// env.bootstrap_truncated is off. `terminal` is N scratch.
void store_vector_step(const EnvConfig& config, WrappedVectorEnv& env,
                       std::span<const float> obs_before, std::span<uint8_t> terminal,
                       ReplayBuffer& replay);

// The critic updates due in the vector step whose first environment step is
// first_step (num_envs steps): gradient_steps at every train_every-th step
// from learning_starts on.
uint64_t updates_due(const ReplayLoopConfig& loop, uint64_t first_step, size_t num_envs);

// What updates_due adds up to over the environment steps [0, total_steps):
// the critic updates of a whole run, and the actor updates (every
// policy_every-th critic update, the first included). The length of an
// annealed learning rate's schedule ([actor] / [critic] anneal_lr).
struct PlannedUpdates {
  uint64_t critic = 0, actor = 0;
};
PlannedUpdates planned_updates(const ReplayLoopConfig& loop, uint64_t total_steps);

// A network's parameters as checkpoint state, and an optimiser's state
// buffers under a prefix.
BufferView parameters_state(const char* name, kernels::Network& net);
// The checkpoint buffer an acting actor (eval, render, export) loads: the
// trainer's "actor_params", or with eval_average_tau their average.
BufferView evaluated_actor_state(kernels::Network& actor, const ReplayLoopConfig& loop);
void add_optimizer_state(std::vector<BufferView>& state, const std::string& prefix,
                         BlockOptimizer& optimizer);

}  // namespace lockstep::algos
