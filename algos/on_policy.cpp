#include "algos/on_policy.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "engine/error.h"
#include "engine/memory.h"
#include "envs/registry.h"
#include "kernels/params.h"

namespace lockstep::algos {

// --- The shared half of an on-policy update ------------------------------------------------

namespace {

// Sizes beyond these are typos, not experiments; within them the memory
// budget below decides.
constexpr uint64_t kMaxWidth = uint64_t{1} << 16;  // units in one hidden layer

void check_layers(const std::string& key, const std::vector<size_t>& widths) {
  if (widths.size() > 64) throw InputError("key '" + key + "' has more than 64 layers");
  for (size_t w : widths) {
    if (w < 1) throw InputError("key '" + key + "': every layer needs at least one unit");
    if (w > kMaxWidth)
      throw InputError("key '" + key + "' must be at most " + std::to_string(kMaxWidth) +
                       " units a layer, got " + std::to_string(w));
  }
}

// Parameters of a stack of dense layers from `in` inputs to `out` outputs.
long double dense_params(long double in, const std::vector<size_t>& hidden, long double out,
                         long double& widths) {
  long double params = 0;
  for (size_t h : hidden) {
    params += (in + 1) * static_cast<long double>(h);
    widths += static_cast<long double>(h);
    in = static_cast<long double>(h);
  }
  widths += out;
  return params + (in + 1) * out;
}

}  // namespace

void validate(const OnPolicyConfig& c, const std::string& t, uint64_t max_batch) {
  check_layers("net.trunk", c.net.trunk);
  check_layers("net.actor_hidden", c.net.actor_hidden);
  check_layers("net.critic_hidden", c.net.critic_hidden);
  validate(c.env);
  // What the run allocates, before it does: rollout, networks with their
  // gradients, Adam moments and per-shard partials, activations, the
  // environments and the update log.
  const EnvSpec spec = observed_spec(c.env);
  const long double obs = static_cast<long double>(spec.observation_space.flat_size());
  const long double actions = spec.action_space.is_discrete()
                                  ? static_cast<long double>(spec.action_space.n)
                                  : 2.0L * static_cast<long double>(spec.action_space.flat_size());
  long double widths = 0, params = 0;
  long double in = obs;
  if (!c.net.trunk.empty()) {
    params += dense_params(obs, {c.net.trunk.begin(), c.net.trunk.end() - 1},
                           static_cast<long double>(c.net.trunk.back()), widths);
    in = static_cast<long double>(c.net.trunk.back());
  }
  params += dense_params(in, c.net.actor_hidden, actions, widths) +
            dense_params(in, c.net.critic_hidden, 1, widths);
  const long double batch = static_cast<long double>(max_batch ? max_batch : c.steps_per_update());
  const long double shards =
      std::ceil(batch / static_cast<long double>(std::max<size_t>(c.env.shard_size, 1)));
  const long double envs = static_cast<long double>(c.env.num_envs);
  MemoryBudget()
      .add("the rollout", {static_cast<long double>(c.rollout_steps), envs, obs + actions + 8, 4})
      .add("the networks", {params, 4, 5 + shards})
      .add("their activations", {batch, widths + obs, 4, 3})
      .add("the environments", {envs, obs * 16 + 256})
      .add("the update log",
           {static_cast<long double>(c.total_steps) /
                static_cast<long double>(std::max<uint64_t>(c.steps_per_update(), 1)),
            200, 3})
      .check("this config");
  if (c.total_steps < c.steps_per_update())
    throw InputError("key 'total_steps' (" + std::to_string(c.total_steps) +
                     ") must be at least one rollout, '" + t +
                     ".rollout_steps' x 'num_envs' = " + std::to_string(c.steps_per_update()));
}

OnPolicyRun::OnPolicyRun(const OnPolicyConfig& c, ThreadPool& pool_, size_t max_batch,
                         Optimised optimised)
    : config(c),
      pool(pool_),
      total_updates(c.total_steps / c.steps_per_update()),
      env(c.env, pool_, c.seed, true),
      agent(c.net, env.spec(), max_batch, c.env.shard_size, c.seed),
      average(agent.state_buffers(), c.eval_average_tau),
      optimizer(c.optim,
                optimised == Optimised::CriticOnly ? std::vector{agent.critic_params()}
                                                   : agent.param_blocks(),
                total_updates),
      rollout(c.rollout_steps, c.env.num_envs, env.spec().observation_space.flat_size(),
              agent.action_dim(), agent.discrete()),
      params(optimised == Optimised::CriticOnly ? std::vector{agent.critic_params()}
                                                : agent.param_blocks()),
      grads(optimised == Optimised::CriticOnly ? std::vector{agent.critic_grads()}
                                               : agent.grad_blocks()) {
  episodes.reserve(c.steps_per_update());  // at most one episode per step: never reallocates
  env.reset();
}

bool OnPolicyRun::more(uint64_t until_steps) const {
  return update() < total_updates && (until_steps == 0 || steps() < until_steps) &&
         (config.total_episodes == 0 || episodes_done() < config.total_episodes);
}

void OnPolicyRun::collect() {
  episodes.clear();
  env.collect(pool, agent, rollout, steps() / config.env.num_envs, config.gamma, episodes, times);
  counters[1] += config.steps_per_update();
  counters[2] += episodes.size();
  PhaseTimer timer(times.advantages);
  compute_gae(rollout, config.gamma, config.gae_lambda, pool, config.env.shard_size);
}

UpdateStats OnPolicyRun::count(UpdateStats stats) {
  average.update();
  stats.update = ++counters[0];
  stats.steps = steps();
  stats.digest = state_digest();
  return stats;
}

std::vector<BufferView> OnPolicyRun::state_buffers() {
  std::vector<BufferView> views = agent.state_buffers();
  average.append_state(views);
  for (const BufferView& v : optimizer.state_buffers()) views.push_back(v);
  for (const BufferView& v : env.state_buffers()) views.push_back(v);
  views.push_back(view_of("counters", counters, StatePart::Rng));
  return views;
}

StateDigest OnPolicyRun::state_digest() {
  if (digest_views_.empty()) {  // once: the buffers never move after construction
    digest_views_ = state_buffers();
  }
  return digest_of(digest_views_);
}

StateDigest digest_of(const std::vector<BufferView>& state) {
  Hasher total, parts[4];  // parameters, optimiser, environment, rng
  for (const BufferView& b : state) {
    const void* data = b.running_digest ? static_cast<const void*>(b.running_digest) : b.data;
    const size_t bytes = b.running_digest ? 2 * sizeof(uint64_t) : b.count * dtype_size(b.dtype);
    total.update(data, bytes);
    if (b.part != StatePart::Replay) parts[static_cast<int>(b.part) - 1].update(data, bytes);
  }
  return {total.finish(), parts[0].finish(), parts[1].finish(), parts[2].finish(),
          parts[3].finish()};
}

}  // namespace lockstep::algos
