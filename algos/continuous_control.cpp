#include "algos/continuous_control.h"

#include <algorithm>
#include <cmath>

#include "algos/parameter_average.h"
#include "engine/error.h"
#include "engine/memory.h"
#include "engine/rng.h"

namespace lockstep::algos {

OptimizerConfig off_policy_optim(double lr) {
  OptimizerConfig o;
  o.lr = lr;
  o.anneal_lr = false;
  o.adam_eps = 1e-8;  // torch.optim.Adam's default (CleanRL, SB3)
  o.max_grad_norm = 0;
  return o;
}

kernels::NetSpec continuous_mlp(const ContinuousNets& nets, std::string name, size_t inputs,
                                const std::vector<size_t>& hidden, size_t outputs,
                                kernels::Activation output_activation) {
  kernels::NetSpec net;
  net.name = std::move(name);
  net.input_shape = {inputs};
  const kernels::Activation act = kernels::parse_activation(nets.activation);
  size_t fan_in = inputs;
  const auto add = [&](size_t units, kernels::Activation activation, bool last) {
    kernels::LayerSpec layer = kernels::dense(units, activation);
    const auto bound = static_cast<float>(1.0 / std::sqrt(static_cast<double>(fan_in)));
    if (nets.init == "book") {
      layer.weight_init = last ? kernels::InitSpec{kernels::Init::Uniform, 1.0f, -3e-3f, 3e-3f}
                               : kernels::InitSpec{kernels::Init::XavierUniform, 1.0f, 0, 0};
      layer.bias_init = last ? kernels::InitSpec{kernels::Init::Uniform, 1.0f, -3e-3f, 3e-3f}
                             : kernels::InitSpec{kernels::Init::Constant, 1.0f, 0.01f, 0};
    } else {  // nn.Linear: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and biases
      layer.weight_init = {kernels::Init::Uniform, 1.0f, -bound, bound};
      layer.bias_init = {kernels::Init::Uniform, 1.0f, -bound, bound};
    }
    net.layers.push_back(layer);
    fan_in = units;
  };
  for (size_t units : hidden) add(units, act, false);
  add(outputs, output_activation, true);
  return net;
}

ReplaySpec continuous_replay_spec(const EnvConfig& env, const EnvSpec& spec,
                                  const ReplayLoopConfig& loop) {
  ReplaySpec r;
  r.instances = env.num_envs;
  r.capacity = loop.buffer_size;
  r.obs_dim = spec.observation_space.flat_size();
  r.max_episode_steps = env.max_episode_steps >= 0 ? env.max_episode_steps : spec.max_episode_steps;
  r.action_dim = spec.action_space.flat_size();
  r.discrete = false;
  r.gamma = loop.gamma;
  r.keep_end_obs = loop.keep_end_obs;
  return r;
}

void validate_continuous(const std::string& name, const std::string& t, const EnvConfig& env,
                         const ReplayLoopConfig& loop, uint64_t total_steps) {
  validate(env);
  const EnvSpec spec = observed_spec(env);
  if (spec.action_space.is_discrete())
    throw InputError("env_id: " + name + " needs continuous (Box) actions; " + env.env_id +
                     " has " + spec.action_space.describe());
  if (spec.observation_space.is_discrete() || spec.observation_space.dtype != Dtype::Float32)
    throw InputError("env_id: " + name + "'s networks need float Box observations; " + env.env_id +
                     " has " + spec.observation_space.describe());
  for (size_t k = 0; k < spec.action_space.flat_size(); ++k)
    if (!std::isfinite(spec.action_space.low[k]) || !std::isfinite(spec.action_space.high[k]))
      throw InputError("env_id: " + name + " scales its tanh output to the action bounds; " +
                       env.env_id + "'s action " + std::to_string(k) + " is unbounded");
  if (env.normalize_obs || env.normalize_reward)
    throw InputError("env.normalize_obs / env.normalize_reward: not supported by " + t);
  if (loop.buffer_size / env.num_envs < 2)
    throw InputError(t + ".buffer_size: " + std::to_string(loop.buffer_size) +
                     " rows hold fewer than two steps of " + std::to_string(env.num_envs) +
                     " instances");
  validate_loop(t, loop, total_steps);
  // Batches sample rows with replacement (as SB3's), so a batch may be larger
  // than the rows stored; one complete row per instance is the least.
  if (loop.learning_starts < 2 * env.num_envs)
    throw InputError(t + ".learning_starts: " + std::to_string(loop.learning_starts) +
                     " steps do not complete a row of each of " + std::to_string(env.num_envs) +
                     " instances (at least " + std::to_string(2 * env.num_envs) + ")");
  const auto rows = static_cast<long double>(loop.buffer_size / env.num_envs * env.num_envs);
  MemoryBudget()
      .add(
          "the replay",
          {rows, static_cast<long double>(continuous_replay_spec(env, spec, loop).bytes_per_row())})
      .check("this config (" + t + ".buffer_size)");
}

ActionBounds::ActionBounds(const Space& box) {
  for (size_t k = 0; k < box.flat_size(); ++k) {
    scale.push_back(static_cast<float>((box.high[k] - box.low[k]) / 2));
    bias.push_back(static_cast<float>((box.high[k] + box.low[k]) / 2));
  }
}

void store_vector_step(const EnvConfig& config, WrappedVectorEnv& env,
                       std::span<const float> obs_before, std::span<uint8_t> terminal,
                       ReplayBuffer& replay) {
  const auto terminated = env.terminated(), truncated = env.truncated();
  for (size_t i = 0; i < terminal.size(); ++i)
    terminal[i] = terminated[i] || (truncated[i] && !config.bootstrap_truncated);
  replay.add(obs_before, env.executed_float_actions(), env.rewards(), terminal, truncated,
             env.final_observations());
}

void uniform_random_actions(uint64_t seed, uint64_t vector_step, const Space& box,
                            std::span<float> actions) {
  const size_t ad = box.flat_size();
  for (size_t i = 0; i < actions.size() / ad; ++i) {
    RngStream rng(seed, StreamPurpose::Explore, static_cast<uint32_t>(i),
                  vector_step * explore_words(ad));
    for (size_t k = 0; k < ad; ++k)
      actions[i * ad + k] = static_cast<float>(rng.uniform(box.low[k], box.high[k]));
  }
}

uint64_t updates_due(const ReplayLoopConfig& loop, uint64_t first_step, size_t num_envs) {
  uint64_t due = 0;
  for (uint64_t g = first_step; g < first_step + num_envs; ++g)
    if (g >= loop.learning_starts && g % loop.train_every == 0) due += loop.gradient_steps;
  return due;
}

PlannedUpdates planned_updates(const ReplayLoopConfig& loop, uint64_t total_steps) {
  // Multiples of train_every in [learning_starts, total_steps).
  const auto multiples_below = [&](uint64_t end) {
    return (end + loop.train_every - 1) / loop.train_every;
  };
  PlannedUpdates p;
  if (total_steps > loop.learning_starts)
    p.critic = (multiples_below(total_steps) - multiples_below(loop.learning_starts)) *
               loop.gradient_steps;
  p.actor = (p.critic + loop.policy_every - 1) / loop.policy_every;
  return p;
}

BufferView parameters_state(const char* name, kernels::Network& net) {
  return BufferView{name, Dtype::Float32, net.params().data(), net.params().size(),
                    StatePart::Parameters};
}

BufferView evaluated_actor_state(kernels::Network& actor, const ReplayLoopConfig& loop) {
  BufferView view = parameters_state("actor_params", actor);
  if (loop.eval_average_tau > 0.0) view.name = ParameterAverage::name_of(view.name);
  return view;
}

void add_optimizer_state(std::vector<BufferView>& state, const std::string& prefix,
                         BlockOptimizer& optimizer) {
  for (BufferView b : optimizer.state_buffers()) {
    b.name = prefix + b.name;
    state.push_back(b);
  }
}

}  // namespace lockstep::algos
