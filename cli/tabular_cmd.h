#pragma once
// `lockstep train` for tabular configs and `lockstep show`.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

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

int train_tabular_command(const TrainOptions& options);
int show_command(const std::string& run_dir, size_t agent, bool json);

}  // namespace lockstep::cli
