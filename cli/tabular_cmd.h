#pragma once
// `lockstep train` for tabular configs and `lockstep show`.
#include <string>

#include "cli/train_cmd.h"

namespace lockstep::cli {

int train_tabular_command(const TrainOptions& options);
int show_command(const std::string& run_dir, size_t agent, bool json);

}  // namespace lockstep::cli
