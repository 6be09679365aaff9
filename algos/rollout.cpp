#include "algos/rollout.h"

#include <cmath>

namespace lockstep::algos {

// --- Rollout and GAE -----------------------------------------------------------------------

Rollout::Rollout(size_t steps_, size_t envs_, size_t obs_dim_, size_t action_dim_, bool discrete)
    : steps(steps_),
      envs(envs_),
      obs_dim(obs_dim_),
      action_dim(action_dim_),
      obs(steps_ * envs_ * obs_dim_),
      log_probs(steps_ * envs_),
      values(steps_ * envs_),
      rewards(steps_ * envs_),
      dones(steps_ * envs_),
      last_values(envs_),
      advantages(steps_ * envs_),
      returns(steps_ * envs_) {
  if (discrete)
    int_actions.resize(steps_ * envs_);
  else
    float_actions.resize(steps_ * envs_ * action_dim_);
}

void compute_gae(Rollout& r, double gamma, double lambda, ThreadPool& pool, size_t shard_size) {
  const auto g = static_cast<float>(gamma), gl = static_cast<float>(gamma * lambda);
  const size_t n = r.envs;
  pool.for_each_shard(n, shard_size, [&](size_t, size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      float advantage = 0.0f;
      for (size_t t = r.steps; t-- > 0;) {
        const size_t k = t * n + i;
        const float next_value = t + 1 == r.steps ? r.last_values[i] : r.values[k + n];
        const float nonterminal = r.dones[k] ? 0.0f : 1.0f;
        const float delta = r.rewards[k] + g * next_value * nonterminal - r.values[k];
        advantage = delta + gl * nonterminal * advantage;
        r.advantages[k] = advantage;
        r.returns[k] = advantage + r.values[k];
      }
    }
  });
}

void normalize_advantages(float* values, size_t n) {
  double mean = 0, var = 0;
  for (size_t k = 0; k < n; ++k) mean += values[k];
  mean /= static_cast<double>(n);
  for (size_t k = 0; k < n; ++k) var += (values[k] - mean) * (values[k] - mean);
  const double std = std::sqrt(var / static_cast<double>(n > 1 ? n - 1 : 1));
  for (size_t k = 0; k < n; ++k) values[k] = static_cast<float>((values[k] - mean) / (std + 1e-8));
}

}  // namespace lockstep::algos
