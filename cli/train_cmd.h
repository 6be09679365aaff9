#pragma once
// `lockstep train` (every algorithm), `lockstep bench train` and `lockstep eval`.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "algos/a2c.h"
#include "algos/algorithm.h"
#include "algos/on_policy.h"
#include "algos/ppo.h"
#include "io/config.h"

namespace lockstep::cli {

struct TrainOptions {
  std::string config_path;
  std::vector<std::string> overrides;  // --set key=value
  int threads = 0;
  std::optional<std::string> out;  // run folder; default runs/<config file stem>
  long long seed = -1;             // --seed; -1: the config's
  long long total_steps = -1;      // --total-steps; -1: the config's
  std::string json_summary;        // --json-summary FILE
  uint64_t checkpoint_every = 0;   // --checkpoint-every K updates; 0: a tenth of the run
  bool force = false;              // --force: replace an existing run folder
};

// Dispatches on the config's `algo` key: tabular, ppo, a2c.
int train_command(const TrainOptions& options);
// `train --help-config ALGO`: every key of ALGO's config with its default, check and doc.
int help_config_command(const std::string& algo);

struct ResumeOptions {
  std::string run_dir;
  std::string from;  // step_N (default: the newest checkpoint)
  uint64_t until_step = 0;
  int threads = 0;
  uint64_t checkpoint_every = 0;
  std::string json_summary;
};
int resume_command(const ResumeOptions& options);

struct VerifyOptions {
  std::string run_dir;
  uint64_t until_step = 0;
  std::string from_checkpoint;
  int threads = 0;
};
int verify_command(const VerifyOptions& options);

int inspect_command(const std::string& path);

// A registered algorithm's config (algos/registry.cpp), read through its
// declared keys and validated, naming the file or --set in errors.
std::unique_ptr<algos::AlgorithmConfig> read_registered_config(io::Config& config,
                                                               const std::string& algo);
// The whole config of a ppo / a2c run, read and validated as `lockstep train` does.
algos::PpoConfig read_ppo_config(const std::string& text, const std::string& source);
algos::A2cConfig read_a2c_config(const std::string& text, const std::string& source);

struct BenchTrainOptions {
  std::string config_path;
  std::vector<std::string> overrides;
  int threads = 0;
  size_t warmup_updates = 2;
  // ... and at least this long: this VM's cores reach full speed only after
  // ~0.1-0.3 s of load, which a short timed run would otherwise include.
  double warmup_seconds = 0.5;
  size_t updates = 5;
  bool json = false;
};
int bench_train_command(const BenchTrainOptions& options);

struct EvalOptions {
  std::string run_dir;
  size_t episodes = 100;
  bool deterministic = false;
  int threads = 0;
  long long seed = -1;  // -1: the run's seed (with evaluation's own stream purposes)
  bool json = false;
};
int eval_command(const EvalOptions& options);

}  // namespace lockstep::cli
