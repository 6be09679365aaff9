// A2C, read top to bottom: collect n steps on N instances -> n-step returns
// (or GAE) -> one gradient step on policy loss -A log pi, value loss and the
// entropy bonus over the whole batch.
#include "algos/a2c.h"

#include <algorithm>
#include <cmath>

#include "engine/error.h"

namespace lockstep::algos {

void validate(const A2cConfig& c) {
  A2cConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  validate(static_cast<const OnPolicyConfig&>(c), "a2c");
}

namespace {
const A2cConfig& checked(const A2cConfig& c) {
  validate(c);
  return c;
}
}  // namespace

A2c::A2c(const A2cConfig& config, ThreadPool& pool)
    : config_(checked(config)),
      run_(config, pool, config.steps_per_update()),  // the whole rollout is one batch
      shard_stats_(ThreadPool::shard_count(config.steps_per_update(), config.env.shard_size)) {}

void A2c::train(TrainObserver* observer, uint64_t until_steps) {
  while (run_.more(until_steps) && !(observer && observer->stop_requested())) {
    const UpdateStats stats = iterate();
    if (observer) observer->on_update(stats, run_.episodes, run_.times);
  }
}

UpdateStats A2c::iterate() {
  run_.collect();                 // n steps on N instances, then returns / GAE
  return run_.count(optimise());  // one gradient step on the whole batch
}

UpdateStats A2c::optimise() {
  UpdateStats stats;
  stats.lr = run_.optimizer.lr_at(run_.update());
  actor_critic_gradient(run_.agent, run_.rollout, config_, config_.sum_losses, run_.pool,
                        run_.times, shard_stats_, stats);
  PhaseTimer timer(run_.times.optimizer);
  stats.grad_norm = run_.optimizer.step(run_.params, run_.grads, run_.update());
  return stats;
}

void actor_critic_gradient(ActorCritic& agent, Rollout& r, const OnPolicyConfig& config,
                           bool sum_losses, ThreadPool& pool, PhaseTimes& times,
                           std::vector<ActorCriticShardStats>& shard_stats, UpdateStats& stats) {
  const size_t batch = r.steps * r.envs, shard = config.env.shard_size, ad = r.action_dim;
  const float scale = sum_losses ? 1.0f : 1.0f / static_cast<float>(batch);
  {
    PhaseTimer timer(times.advantages);
    if (config.norm_adv) normalize_advantages(r.advantages.data(), batch);
  }
  {
    PhaseTimer timer(times.forward);
    agent.forward(pool, r.obs.data(), batch);  // the rollout is the batch: no gather
  }
  {
    PhaseTimer timer(times.loss);
    agent.zero_policy_grads(batch);
    const auto values = agent.values();
    const auto value_grads = agent.value_grads();
    pool.for_each_shard(batch, shard, [&](size_t s, size_t begin, size_t end) {
      ActorCriticShardStats st{};
      for (size_t k = begin; k < end; ++k) {
        const float advantage = r.advantages[k];
        auto coefficients = [&](float log_prob, float entropy) {
          st.policy_loss += -advantage * log_prob;
          st.entropy += entropy;
          return std::pair<float, float>{-advantage * scale,
                                         -static_cast<float>(config.ent_coef) * scale};
        };
        if (agent.discrete())
          agent.policy_loss_row(k, &r.int_actions[k], coefficients);
        else
          agent.policy_loss_row(k, &r.float_actions[k * ad], coefficients);
        const float err = values[k] - r.returns[k];
        st.value_loss += 0.5 * err * err;
        value_grads[k] = static_cast<float>(config.vf_coef) * err * scale;
      }
      shard_stats[s] = st;
    });
    for (size_t s = 0; s < ThreadPool::shard_count(batch, shard); ++s) {
      stats.policy_loss += shard_stats[s].policy_loss;
      stats.value_loss += shard_stats[s].value_loss;
      stats.entropy += shard_stats[s].entropy;
    }
    const double n = static_cast<double>(batch);
    stats.policy_loss /= n;
    stats.value_loss /= n;
    stats.entropy /= n;
  }
  PhaseTimer timer(times.backward);
  agent.backward(pool);
}

}  // namespace lockstep::algos
