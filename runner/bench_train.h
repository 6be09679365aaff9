#pragma once
// `bench train`: the training throughput of any registered algorithm's
// config, after a warm-up, with the share of each phase of an iteration.
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "io/config.h"

namespace lockstep::runner {

struct BenchTrainOptions {
  int threads = 0;
  size_t warmup_updates = 2;
  // ... and at least this long: this VM's cores reach full speed only after
  // ~0.1-0.3 s of load, which a short timed run would otherwise include.
  double warmup_seconds = 0.5;
  size_t updates = 5;
};

struct BenchTrainResult {
  std::string algo, env_id;
  size_t num_envs = 0;
  int threads = 0;
  size_t warmup_updates = 0, updates = 0;
  double steps = 0, wall_seconds = 0, steps_per_second = 0;
  std::vector<std::pair<const char*, double>> phase_shares;  // of the wall time
  double untimed_share = 0;
  // The network passes' multiply-adds x 2 over the timed iterations (0: the
  // algorithm does not count them), and their rate over the forward and
  // backward phases' time.
  double network_gflop = 0, network_gflops = 0;
};

// `config`: any registered algorithm's (its `algo` key); the budget is set to
// the warm-up and the timed iterations where the config counts it in steps.
BenchTrainResult bench_train(io::Config& config, const BenchTrainOptions& options);

}  // namespace lockstep::runner
