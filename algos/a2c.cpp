// A2C, read top to bottom: collect n steps on N instances -> n-step returns
// (or GAE) -> one gradient step on policy loss -A log pi, value loss and the
// entropy bonus over the whole batch.
#include "algos/a2c.h"

#include <algorithm>
#include <cmath>

#include "engine/error.h"

namespace lockstep::algos {

void validate(const A2cConfig& c) {
  validate(c.env);
  validate(c.optim, "a2c");
  if (c.rollout_steps < 1) throw InputError("key 'a2c.rollout_steps' must be at least 1");
  const uint64_t batch = c.rollout_steps * c.env.num_envs;
  if (c.total_steps < batch)
    throw InputError("key 'total_steps' (" + std::to_string(c.total_steps) +
                     ") must be at least one rollout, 'a2c.rollout_steps' x 'num_envs' = " +
                     std::to_string(batch));
  if (!(c.gamma >= 0 && c.gamma <= 1)) throw InputError("key 'a2c.gamma' must be in [0, 1]");
  if (!(c.gae_lambda >= 0 && c.gae_lambda <= 1))
    throw InputError("key 'a2c.gae_lambda' must be in [0, 1]");
  if (!(c.vf_coef >= 0)) throw InputError("key 'a2c.vf_coef' must be >= 0");
  if (!(c.ent_coef >= 0)) throw InputError("key 'a2c.ent_coef' must be >= 0");
}

namespace {
const A2cConfig& checked(const A2cConfig& c) {
  validate(c);
  return c;
}
}  // namespace

A2c::A2c(const A2cConfig& config, ThreadPool& pool)
    : config_(checked(config)),
      pool_(pool),
      total_updates_(config.total_steps / steps_per_update()),
      env_(config.env, pool, config.seed, true),
      agent_(config.net, env_.spec(), steps_per_update(), config.env.shard_size, config.seed),
      optimizer_(config.optim, agent_.param_blocks(), total_updates_),
      rollout_(config.rollout_steps, config.env.num_envs, env_.spec().observation_space.flat_size(),
               agent_.action_dim(), agent_.discrete()),
      params_(agent_.param_blocks()),
      grads_(agent_.grad_blocks()),
      counters_{0, 0},
      update_(counters_[0]),
      steps_(counters_[1]),
      shard_stats_(ThreadPool::shard_count(steps_per_update(), config.env.shard_size)) {
  episodes_.reserve(steps_per_update());
  env_.reset();
}

void A2c::train(TrainObserver* observer, uint64_t until_steps) {
  while (update_ < total_updates_ && (until_steps == 0 || steps_ < until_steps)) {
    episodes_.clear();
    env_.collect(pool_, agent_, rollout_, steps_ / config_.env.num_envs, config_.gamma, episodes_,
                 times_);
    steps_ += steps_per_update();
    {
      PhaseTimer timer(times_.advantages);
      compute_gae(rollout_, config_.gamma, config_.gae_lambda, pool_, config_.env.shard_size);
    }
    UpdateStats stats = optimise();
    ++update_;
    stats.update = update_;
    stats.steps = steps_;
    if (observer) observer->on_update(stats, episodes_, times_);
  }
}

UpdateStats A2c::optimise() {
  Rollout& r = rollout_;
  const size_t batch = steps_per_update(), shard = config_.env.shard_size, ad = r.action_dim;
  const float scale = config_.sum_losses ? 1.0f : 1.0f / static_cast<float>(batch);
  UpdateStats stats;
  stats.lr = optimizer_.lr_at(update_);
  {
    PhaseTimer timer(times_.advantages);
    if (config_.norm_adv) {
      double mean = 0, var = 0;
      for (float a : r.advantages) mean += a;
      mean /= static_cast<double>(batch);
      for (float a : r.advantages) var += (a - mean) * (a - mean);
      const double std = std::sqrt(var / static_cast<double>(batch > 1 ? batch - 1 : 1));
      for (float& a : r.advantages) a = static_cast<float>((a - mean) / (std + 1e-8));
    }
  }
  {
    PhaseTimer timer(times_.forward);
    agent_.forward(pool_, r.obs.data(), batch);  // the rollout is the batch: no gather
  }
  {
    PhaseTimer timer(times_.loss);
    agent_.zero_policy_grads(batch);
    const auto values = agent_.values();
    const auto value_grads = agent_.value_grads();
    pool_.for_each_shard(batch, shard, [&](size_t s, size_t begin, size_t end) {
      ShardStats st{};
      for (size_t k = begin; k < end; ++k) {
        const float advantage = r.advantages[k];
        auto coefficients = [&](float log_prob, float entropy) {
          st.policy_loss += -advantage * log_prob;
          st.entropy += entropy;
          return std::pair<float, float>{-advantage * scale,
                                         -static_cast<float>(config_.ent_coef) * scale};
        };
        if (agent_.discrete())
          agent_.policy_loss_row(k, &r.int_actions[k], coefficients);
        else
          agent_.policy_loss_row(k, &r.float_actions[k * ad], coefficients);
        const float err = values[k] - r.returns[k];
        st.value_loss += 0.5 * err * err;
        value_grads[k] = static_cast<float>(config_.vf_coef) * err * scale;
      }
      shard_stats_[s] = st;
    });
    for (size_t s = 0; s < ThreadPool::shard_count(batch, shard); ++s) {
      stats.policy_loss += shard_stats_[s].policy_loss;
      stats.value_loss += shard_stats_[s].value_loss;
      stats.entropy += shard_stats_[s].entropy;
    }
    const double n = static_cast<double>(batch);
    stats.policy_loss /= n;
    stats.value_loss /= n;
    stats.entropy /= n;
  }
  {
    PhaseTimer timer(times_.backward);
    agent_.backward(pool_);
  }
  {
    PhaseTimer timer(times_.optimizer);
    stats.grad_norm = optimizer_.step(params_, grads_, update_);
  }
  return stats;
}

std::vector<BufferView> A2c::state_buffers() {
  std::vector<BufferView> views = agent_.state_buffers();
  for (const BufferView& v : optimizer_.state_buffers()) views.push_back(v);
  for (const BufferView& v : env_.state_buffers()) views.push_back(v);
  views.push_back(view_of("counters", counters_));
  return views;
}

}  // namespace lockstep::algos
