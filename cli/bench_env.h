#pragma once
// `lockstep bench env`: steps N instances for S steps with random actions drawn
// from a Philox stream, times it, and digests every output in instance order.
#include <cstdint>
#include <string>

#include "engine/digest.h"
#include "engine/vector_env.h"

namespace lockstep::cli {

struct BenchEnvConfig {
  std::string env_id = "CartPole-v1";
  size_t num_envs = 4096;
  int threads = 0;  // 0: all cores
  size_t steps = 1000;
  uint64_t seed = 0;
  size_t shard_size = 256;
  Physics physics = Physics::Exact;
  bool digest = true;  // hashing is excluded from the timing either way
};

// Timing covers VectorEnv::step (physics, time limit, auto-reset, statistics);
// drawing the random actions is timed apart, and hashing not at all.
struct BenchEnvResult {
  double seconds = 0;         // in VectorEnv::step
  double action_seconds = 0;  // drawing the actions
  double steps_per_s = 0;     // instance steps per second of VectorEnv::step
  double ns_per_step = 0;
  double steps_per_s_with_actions = 0;
  uint64_t episodes = 0;
  double obs_bytes_per_step = 0;  // observation bytes one instance step writes
  Digest128 digest;
  int threads = 0;
};

BenchEnvResult run_bench_env(const BenchEnvConfig& config);

}  // namespace lockstep::cli
