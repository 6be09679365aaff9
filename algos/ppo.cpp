// PPO, read top to bottom: validate the config, build the env pipeline and
// the actor-critic, then loop: collect T steps on N instances -> GAE ->
// `epochs` passes of shuffled minibatch updates of the clipped surrogate.
#include "algos/ppo.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "engine/error.h"

namespace lockstep::algos {

void validate(const PpoConfig& c) {
  PpoConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  validate(static_cast<const OnPolicyConfig&>(c), "ppo", c.steps_per_update() / c.minibatches);
  if (c.steps_per_update() % c.minibatches != 0)
    throw InputError("keys 'ppo.rollout_steps' x 'num_envs' (" +
                     std::to_string(c.steps_per_update()) + ") must be a multiple of " +
                     "'ppo.minibatches' (" + std::to_string(c.minibatches) + ")");
}

namespace {
const PpoConfig& checked(const PpoConfig& c) {
  validate(c);
  return c;
}
}  // namespace

Ppo::Ppo(const PpoConfig& config, ThreadPool& pool)
    : config_(checked(config)),
      minibatch_(config.steps_per_update() / config.minibatches),
      run_(config, pool, std::max(config.env.num_envs, minibatch_)),
      order_(config.steps_per_update()),
      mb_obs_(minibatch_ * run_.rollout.obs_dim),
      mb_advantages_(minibatch_),
      shard_stats_(ThreadPool::shard_count(minibatch_, config.env.shard_size)) {}

void Ppo::train(TrainObserver* observer, uint64_t until_steps) {
  while (run_.more(until_steps) && !(observer && observer->stop_requested())) {
    const UpdateStats stats = iterate();
    if (observer) observer->on_update(stats, run_.episodes, run_.times);
  }
}

UpdateStats Ppo::iterate() {
  run_.collect();                 // 1. rollout of T steps on N instances, then GAE
  return run_.count(optimise());  // 2. epochs of minibatch updates
}

UpdateStats Ppo::optimise() {
  const Rollout& r = run_.rollout;
  ActorCritic& agent = run_.agent;
  ThreadPool& pool = run_.pool;
  PhaseTimes& times = run_.times;
  const size_t batch = config_.steps_per_update(), m = minibatch_, d = r.obs_dim, ad = r.action_dim;
  const size_t shard = config_.env.shard_size;
  const auto clip = static_cast<float>(config_.clip);
  const float inv_m = 1.0f / static_cast<float>(m);
  UpdateStats stats;
  stats.lr = run_.optimizer.lr_at(run_.update());
  size_t minibatches_done = 0;
  RngStream shuffle(config_.seed, StreamPurpose::Shuffle, static_cast<uint32_t>(run_.update()));
  for (size_t epoch = 0; epoch < config_.epochs; ++epoch) {
    {
      PhaseTimer timer(times.shuffle);
      std::iota(order_.begin(), order_.end(), 0u);
      for (size_t i = batch - 1; i > 0; --i)  // Fisher-Yates from the Philox stream
        std::swap(order_[i], order_[shuffle.uniform_int(static_cast<uint32_t>(i + 1))]);
    }
    double epoch_kl = 0;
    for (size_t mb = 0; mb < config_.minibatches; ++mb) {
      const uint32_t* rows = &order_[mb * m];
      {
        PhaseTimer timer(times.shuffle);
        for (size_t k = 0; k < m; ++k) {
          std::copy_n(&r.obs[rows[k] * d], d, &mb_obs_[k * d]);
          mb_advantages_[k] = r.advantages[rows[k]];
        }
        if (config_.norm_adv) normalize_advantages(mb_advantages_.data(), m);
      }
      {
        PhaseTimer timer(times.forward);
        agent.forward(pool, mb_obs_.data(), m);
      }
      {
        // Per-sample loss gradients, one shard at a time; statistics summed per
        // shard, then over shards in order.
        PhaseTimer timer(times.loss);
        agent.zero_policy_grads(m);
        const auto values = agent.values();
        const auto value_grads = agent.value_grads();
        pool.for_each_shard(m, shard, [&](size_t s, size_t begin, size_t end) {
          ShardStats st{};
          for (size_t k = begin; k < end; ++k) {
            const uint32_t row = rows[k];
            const float advantage = mb_advantages_[k];
            auto coefficients = [&](float log_prob, float entropy) {
              const float log_ratio = log_prob - r.log_probs[row];
              const float ratio = std::exp(log_ratio);
              const float unclipped = -advantage * ratio;
              const float clipped = -advantage * std::clamp(ratio, 1.0f - clip, 1.0f + clip);
              st.policy_loss += std::max(unclipped, clipped);
              st.entropy += entropy;
              st.approx_kl += (ratio - 1.0f) - log_ratio;
              st.clipped += std::fabs(ratio - 1.0f) > clip ? 1.0 : 0.0;
              // d max(unclipped, clipped) / d log_prob: the clipped branch is flat.
              const float d_log_prob = unclipped >= clipped ? -advantage * ratio : 0.0f;
              return std::pair<float, float>{d_log_prob * inv_m,
                                             -static_cast<float>(config_.ent_coef) * inv_m};
            };
            if (agent.discrete())
              agent.policy_loss_row(k, &r.int_actions[row], coefficients);
            else
              agent.policy_loss_row(k, &r.float_actions[row * ad], coefficients);
            // Value loss 0.5 (V - R)^2, optionally clipped around the old value.
            const float v = values[k], target = r.returns[row], old = r.values[row];
            const float err = v - target;
            float d_value = err;
            double loss = 0.5 * err * err;
            if (config_.clip_value_loss) {
              const float v_clipped = old + std::clamp(v - old, -clip, clip);
              const float err_clipped = v_clipped - target;
              if (err_clipped * err_clipped > err * err) {
                loss = 0.5 * err_clipped * err_clipped;
                d_value = std::fabs(v - old) < clip ? err_clipped : 0.0f;
              }
            }
            st.value_loss += loss;
            value_grads[k] = static_cast<float>(config_.vf_coef) * d_value * inv_m;
          }
          shard_stats_[s] = st;
        });
        ShardStats sum{};
        for (size_t s = 0; s < ThreadPool::shard_count(m, shard); ++s) {
          sum.policy_loss += shard_stats_[s].policy_loss;
          sum.value_loss += shard_stats_[s].value_loss;
          sum.entropy += shard_stats_[s].entropy;
          sum.approx_kl += shard_stats_[s].approx_kl;
          sum.clipped += shard_stats_[s].clipped;
        }
        const double dm = static_cast<double>(m);
        stats.policy_loss += sum.policy_loss / dm;
        stats.value_loss += sum.value_loss / dm;
        stats.entropy += sum.entropy / dm;
        stats.approx_kl += sum.approx_kl / dm;
        stats.clip_fraction += sum.clipped / dm;
        epoch_kl += sum.approx_kl / dm;
      }
      {
        PhaseTimer timer(times.backward);
        agent.backward(pool);
      }
      {
        PhaseTimer timer(times.optimizer);
        stats.grad_norm += run_.optimizer.step(run_.params, run_.grads, run_.update());
      }
      ++minibatches_done;
    }
    if (config_.target_kl > 0 &&
        epoch_kl / static_cast<double>(config_.minibatches) > config_.target_kl)
      break;
  }
  const double n = static_cast<double>(minibatches_done);
  stats.policy_loss /= n;
  stats.value_loss /= n;
  stats.entropy /= n;
  stats.approx_kl /= n;
  stats.clip_fraction /= n;
  stats.grad_norm /= n;
  return stats;
}

}  // namespace lockstep::algos
