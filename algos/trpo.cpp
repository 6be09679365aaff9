// TRPO, read top to bottom: collect T steps on N instances -> GAE -> the
// policy's step: the surrogate's gradient g, the natural direction
// x = (F + damping I)^-1 g by conjugate gradient on exact Fisher-vector
// products, the largest step along x inside the trust region,
// sqrt(2 delta / x^T F x), then backtracking until the mean KL(old || new) is
// below delta and the surrogate improved (no step at all if no size does) ->
// the value function fitted by Adam on shuffled minibatches.
//
// Determinism: every reduction is per shard (fixed size), then over shards
// in order; the CG's dot products run serially in double.
#include "algos/trpo.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "engine/error.h"

namespace lockstep::algos {

void validate(const TrpoConfig& c) {
  TrpoConfig declared = c;
  config::RangeCheck range_check;
  visit_fields(range_check, declared);
  if (!c.net.trunk.empty() || !c.net.conv.empty())
    throw InputError(std::string("key '") +
                     (c.net.trunk.empty() ? "net.conv_filters" : "net.trunk") +
                     "': TRPO needs separate actor and critic networks (a shared trunk would "
                     "move the critic with the policy's trust-region step)");
  validate(static_cast<const OnPolicyConfig&>(c), "trpo");
  if (c.critic_minibatch > c.steps_per_update())
    throw InputError("key 'trpo.critic_minibatch' (" + std::to_string(c.critic_minibatch) +
                     ") must be at most 'trpo.rollout_steps' x 'num_envs' (" +
                     std::to_string(c.steps_per_update()) + ")");
}

namespace {
const TrpoConfig& checked(const TrpoConfig& c) {
  validate(c);
  return c;
}
}  // namespace

Trpo::Trpo(const TrpoConfig& config, ThreadPool& pool)
    : config_(checked(config)),
      run_(config, pool, config.steps_per_update(), OnPolicyRun::Optimised::CriticOnly),
      batch_(config.steps_per_update()),
      old_distributions_(batch_ * run_.agent.distribution_width()),
      order_(batch_),
      mb_obs_(config.critic_minibatch * run_.rollout.obs_dim),
      shard_sums_(ThreadPool::shard_count(batch_, config.env.shard_size)),
      shard_loss_(ThreadPool::shard_count(config.critic_minibatch, config.env.shard_size)) {
  const size_t n = run_.agent.policy_param_count();
  for (auto* v : {&gradient_, &direction_, &product_, &old_params_, &trial_}) v->resize(n);
  cg_.resize(n);
}

UpdateStats Trpo::iterate() {
  run_.collect();  // 1. T steps on N instances, then GAE
  UpdateStats stats;
  stats.lr = run_.optimizer.lr_at(run_.update());
  {
    PhaseTimer timer(run_.times.advantages);
    if (config_.norm_adv) normalize_advantages(run_.rollout.advantages.data(), batch_);
  }
  policy_step(stats);  // 2. the natural-gradient step in the trust region
  fit_value(stats);    // 3. the critic
  return run_.count(stats);
}

Surrogate Trpo::evaluate() {
  const Rollout& r = run_.rollout;
  const ActorCritic& agent = run_.agent;
  const size_t width = agent.distribution_width(), ad = r.action_dim;
  const auto ent_coef = config_.ent_coef;
  run_.pool.for_each_shard(batch_, config_.env.shard_size, [&](size_t s, size_t begin, size_t end) {
    Surrogate sum;
    for (size_t k = begin; k < end; ++k) {
      const float log_prob = agent.discrete() ? agent.log_prob(k, &r.int_actions[k])
                                              : agent.log_prob(k, &r.float_actions[k * ad]);
      const float entropy = agent.entropy(k);
      sum.objective += static_cast<double>(std::exp(log_prob - r.log_probs[k])) * r.advantages[k] +
                       ent_coef * entropy;
      sum.entropy += entropy;
      sum.kl += agent.kl_from(k, &old_distributions_[k * width]);
    }
    shard_sums_[s] = sum;
  });
  Surrogate total;
  for (const Surrogate& s : shard_sums_) {
    total.objective += s.objective;
    total.kl += s.kl;
    total.entropy += s.entropy;
  }
  const double n = static_cast<double>(batch_);
  return {total.objective / n, total.kl / n, total.entropy / n};
}

void Trpo::damped_fisher(std::span<const float> v, std::span<float> out) {
  run_.agent.fisher_vector_product(run_.pool, v, out);
  const auto damping = static_cast<float>(config_.cg_damping);
  for (size_t i = 0; i < v.size(); ++i) out[i] += damping * v[i];
}

void Trpo::policy_step(UpdateStats& stats) {
  const Rollout& r = run_.rollout;
  ActorCritic& agent = run_.agent;
  ThreadPool& pool = run_.pool;
  PhaseTimes& times = run_.times;
  const size_t ad = r.action_dim;
  const float inv_batch = 1.0f / static_cast<float>(batch_);
  const auto ent_coef = static_cast<float>(config_.ent_coef);
  {
    // The old policy: its distribution on every row, kept for the KL.
    PhaseTimer timer(times.forward);
    agent.forward_policy(pool, r.obs.data(), batch_);
    const size_t width = agent.distribution_width();
    pool.for_each_shard(batch_, config_.env.shard_size, [&](size_t, size_t begin, size_t end) {
      for (size_t k = begin; k < end; ++k) agent.distribution(k, &old_distributions_[k * width]);
    });
    agent.get_policy_params(old_params_);
  }
  {
    // g = d/dtheta (E[ratio A] + ent_coef E[H]): the loss's gradient, negated.
    PhaseTimer timer(times.loss);
    agent.zero_policy_grads(batch_);
    pool.for_each_shard(batch_, config_.env.shard_size, [&](size_t, size_t begin, size_t end) {
      for (size_t k = begin; k < end; ++k) {
        const float advantage = r.advantages[k];
        auto coefficients = [&](float log_prob, float) {
          const float ratio = std::exp(log_prob - r.log_probs[k]);
          return std::pair<float, float>{-advantage * ratio * inv_batch, -ent_coef * inv_batch};
        };
        if (agent.discrete())
          agent.policy_loss_row(k, &r.int_actions[k], coefficients);
        else
          agent.policy_loss_row(k, &r.float_actions[k * ad], coefficients);
      }
    });
  }
  {
    PhaseTimer timer(times.backward);
    agent.policy_backward(pool, gradient_);
    for (float& v : gradient_) v = -v;
  }
  const Surrogate before = evaluate();  // at the old parameters (ratio ~ 1, KL 0)
  stats.surrogate = before.objective;
  stats.entropy = before.entropy;
  stats.grad_norm = std::sqrt(kernels::dot(gradient_, gradient_));
  PhaseTimer timer(times.optimizer);
  kernels::conjugate_gradient(
      [&](std::span<const float> v, std::span<float> out) { damped_fisher(v, out); }, gradient_,
      direction_, config_.cg_iterations, config_.cg_residual_tol, cg_);
  damped_fisher(direction_, product_);
  const double curvature = kernels::dot(direction_, product_);  // x^T (F + damping I) x
  stats.backtracks = static_cast<double>(config_.line_search_steps);
  if (!(curvature > 0)) return;  // a zero gradient: nothing to step along
  const auto try_step = [&](double size) {
    const auto scale = static_cast<float>(size);
    for (size_t i = 0; i < trial_.size(); ++i) trial_[i] = old_params_[i] + scale * direction_[i];
    agent.set_policy_params(trial_);
    agent.forward_policy(pool, r.obs.data(), batch_);
    return evaluate();
  };
  Surrogate after;
  const size_t k = backtracking_line_search(
      try_step, before, std::sqrt(2.0 * config_.target_kl / curvature), config_, after);
  stats.backtracks = static_cast<double>(k);
  if (k == config_.line_search_steps) {
    agent.set_policy_params(old_params_);  // no size kept the bound and improved: no step
    return;
  }
  stats.improvement = after.objective - before.objective;
  stats.approx_kl = after.kl;
}

void Trpo::fit_value(UpdateStats& stats) {
  const Rollout& r = run_.rollout;
  ActorCritic& agent = run_.agent;
  ThreadPool& pool = run_.pool;
  PhaseTimes& times = run_.times;
  const size_t d = r.obs_dim, m = config_.critic_minibatch, shard = config_.env.shard_size;
  const auto vf_coef = static_cast<float>(config_.vf_coef);
  RngStream shuffle(config_.seed, StreamPurpose::Shuffle, static_cast<uint32_t>(run_.update()));
  double loss_sum = 0;
  size_t steps = 0;
  for (size_t epoch = 0; epoch < config_.critic_epochs; ++epoch) {
    {
      PhaseTimer timer(times.shuffle);
      std::iota(order_.begin(), order_.end(), 0u);
      for (size_t i = batch_ - 1; i > 0; --i)  // Fisher-Yates from the Philox stream
        std::swap(order_[i], order_[shuffle.uniform_int(static_cast<uint32_t>(i + 1))]);
    }
    for (size_t start = 0; start < batch_; start += m) {
      const size_t rows = std::min(m, batch_ - start);  // the last minibatch may be short
      const uint32_t* picked = &order_[start];
      {
        PhaseTimer timer(times.shuffle);
        for (size_t k = 0; k < rows; ++k) std::copy_n(&r.obs[picked[k] * d], d, &mb_obs_[k * d]);
      }
      {
        PhaseTimer timer(times.forward);
        agent.forward_value(pool, mb_obs_.data(), rows);
      }
      {
        PhaseTimer timer(times.loss);
        const auto values = agent.values();
        const auto value_grads = agent.value_grads();
        const float inv_rows = 1.0f / static_cast<float>(rows);
        pool.for_each_shard(rows, shard, [&](size_t s, size_t begin, size_t end) {
          double loss = 0;
          for (size_t k = begin; k < end; ++k) {
            const float err = values[k] - r.returns[picked[k]];
            loss += 0.5 * err * err;
            value_grads[k] = vf_coef * err * inv_rows;
          }
          shard_loss_[s] = loss;
        });
        double loss = 0;
        for (size_t s = 0; s < ThreadPool::shard_count(rows, shard); ++s) loss += shard_loss_[s];
        loss_sum += loss / static_cast<double>(rows);
      }
      {
        PhaseTimer timer(times.backward);
        agent.value_backward(pool);
      }
      {
        PhaseTimer timer(times.optimizer);
        run_.optimizer.step(run_.params, run_.grads, run_.update());
      }
      ++steps;
    }
  }
  stats.value_loss = loss_sum / static_cast<double>(steps);
}

}  // namespace lockstep::algos
