#pragma once
// `lockstep train` (every algorithm), `lockstep bench train` and `lockstep eval`.
#include <string>
#include <vector>

#include "cli/tabular_cmd.h"

namespace lockstep::cli {

// Dispatches on the config's `algo` key: tabular, ppo, a2c.
int train_command(const TrainOptions& options);

struct BenchTrainOptions {
  std::string config_path;
  std::vector<std::string> overrides;
  int threads = 0;
  size_t warmup_updates = 2;
  size_t updates = 5;
  bool json = false;
};
int bench_train_command(const BenchTrainOptions& options);

struct EvalOptions {
  std::string run_dir;
  size_t episodes = 100;
  bool deterministic = false;
  int threads = 0;
  long long seed = -1;  // -1: a seed derived from the run's, never used in training
  bool json = false;
};
int eval_command(const EvalOptions& options);

}  // namespace lockstep::cli
