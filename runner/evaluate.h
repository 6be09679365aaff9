#pragma once
// `eval`: a run's trained policy (its newest checkpoint) on fresh
// environments, one episode per instance, so short episodes are not favoured.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace lockstep::runner {

struct EvalOptions {
  std::filesystem::path run;
  size_t episodes = 100;
  bool deterministic = false;  // the policy's mode instead of samples
  // "latest": the run's newest checkpoint; "heuristic": the env's scripted
  // controller (LunarLander's) on the run's environment pipeline.
  std::string policy = "latest";
  int threads = 0;
  long long seed = -1;  // -1: the run's seed (with evaluation's own stream purposes)
};

struct EvalResult {
  std::string env_id;
  size_t episodes = 0;
  uint64_t seed = 0;
  double mean_return = 0, std_return = 0, min_return = 0, max_return = 0;
  double mean_length = 0;
  size_t terminated = 0;  // episodes that ended before the time limit
  // The env's progress measures at each episode's end (Racing: laps,
  // distance_raced): name, mean, min, max over the episodes.
  struct Progress {
    std::string name;
    double mean = 0, min = 0, max = 0;
  };
  std::vector<Progress> progress;
};

EvalResult evaluate(const EvalOptions& options);

}  // namespace lockstep::runner
