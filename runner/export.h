#pragma once
// `export`: rollouts of a run's policy (or a random one), collected in batch
// on N instances, written as a Minari dataset or a D4RL file.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace lockstep::runner {

struct ExportOptions {
  std::string run_dir;
  std::string format;             // minari or d4rl
  uint64_t episodes = 0;          // stop after this many complete episodes
  uint64_t steps = 0;             // ... or once the complete episodes hold this many steps
  std::string policy = "latest";  // latest, random, heuristic (the env's own), checkpoint:step_N
  size_t instances = 64;
  std::optional<std::string>
      out;                 // Minari: the datasets root; D4RL: the file (defaults in RUN_DIR)
  std::string dataset_id;  // Minari: namespace/name-vN (default lockstep/<run>-v0)
  bool deterministic = false;
  long long seed = -1;  // -1: the run's seed (with export's own stream purposes)
  int threads = 0;
  bool force = false;  // replace an existing dataset (only one lockstep exported)
  // policy: rollouts of the run's policy; replay: the episodes in a checkpoint's
  // replay buffer (off-policy runs; --episodes/--steps optional: default all).
  std::string source = "policy";
  std::string compression = "none";  // none or gzip (chunked datasets, level 4)
  // Minari's metadata: who made the dataset, and what it is (default: said from the collection).
  std::string author = "lockstep", author_email, code_permalink = "lockstep export", description;
};

// How `export` picks episodes, as README and the datasets' metadata state it:
// from the policy's rollouts, and from a replay buffer.
extern const char* const kEpisodeSelectionRule;
extern const char* const kReplaySelectionRule;

struct ExportResult {
  std::string format, path;       // where: the Minari data folder or the D4RL file
  std::string env_id, algorithm;  // the policy: "random" or "ALGO (latest, step N)"
  uint64_t transitions = 0;
  std::vector<double> returns;  // each episode's, as written
  double collect_seconds = 0, write_seconds = 0;
};

ExportResult export_dataset(const ExportOptions& options);

}  // namespace lockstep::runner
