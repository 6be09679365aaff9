#pragma once
// On-policy rollout storage and what is computed over it: GAE and advantage
// normalisation.
#include <cstdint>
#include <vector>

#include "engine/thread_pool.h"

namespace lockstep::algos {

// T steps x N instances, time-major: index [t * N + i].
struct Rollout {
  size_t steps = 0, envs = 0, obs_dim = 0, action_dim = 0;
  std::vector<float> obs;            // as the policy saw them (normalised)
  std::vector<int32_t> int_actions;  // discrete: [T][N]
  std::vector<float> float_actions;  // continuous: [T][N][action_dim]
  std::vector<float> log_probs;      // of the executed actions, at collection
  std::vector<float> values;         // V(obs) at collection
  std::vector<float> rewards;        // training rewards (+ gamma V(final) where bootstrapped)
  std::vector<uint8_t> dones;        // the episode ended at this step
  std::vector<float> last_values;    // [N]: V of the observation after the last step
  std::vector<float> advantages, returns;
  Rollout(size_t steps, size_t envs, size_t obs_dim, size_t action_dim, bool discrete);
};

// GAE(gamma, lambda) per instance, backwards in time; returns = A + V.
// lambda = 1 gives n-step discounted returns bootstrapped from last_values.
void compute_gae(Rollout& rollout, double gamma, double lambda, ThreadPool& pool,
                 size_t shard_size);

// (x - mean) / (std + 1e-8) with torch's unbiased std, as CleanRL, in double.
void normalize_advantages(float* values, size_t n);

}  // namespace lockstep::algos
