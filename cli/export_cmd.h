#pragma once
// `lockstep export RUN_DIR --format minari|d4rl`.
#include <cstdint>
#include <optional>
#include <string>

namespace lockstep::cli {

struct ExportOptions {
  std::string run_dir;
  std::string format;             // minari or d4rl
  uint64_t episodes = 0;          // stop after this many complete episodes
  uint64_t steps = 0;             // ... or once the complete episodes hold this many steps
  std::string policy = "latest";  // latest, random, checkpoint:step_N
  size_t instances = 64;
  std::optional<std::string>
      out;                 // Minari: the datasets root; D4RL: the file (defaults in RUN_DIR)
  std::string dataset_id;  // Minari: namespace/name-vN (default lockstep/<run>-v0)
  bool deterministic = false;
  long long seed = -1;  // -1: the run's seed (with export's own stream purposes)
  int threads = 0;
  bool json = false;
};
int export_command(const ExportOptions& options);

}  // namespace lockstep::cli
