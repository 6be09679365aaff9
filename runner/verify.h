#pragma once
// `verify`: re-runs a run from its saved config and seed (or from one of its
// checkpoints) and compares every iteration's state digest, by part, and its
// log with the run's digest chain.
#include <cstdint>
#include <filesystem>
#include <string>

namespace lockstep::runner {

struct VerifyOptions {
  std::filesystem::path run;
  uint64_t until_step = 0;      // 0: the whole chain
  std::string from_checkpoint;  // step_N; empty: from the start
  int threads = 0;
};

struct VerifyResult {
  bool reproduced = false;
  std::string message;  // what was reproduced, or the first iteration that differs and how
};

VerifyResult verify(const VerifyOptions& options);

}  // namespace lockstep::runner
