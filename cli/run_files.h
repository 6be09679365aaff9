#pragma once
// The run folder's HDF5 files: runs/<name>/run.h5 (build info, config, logs,
// digest chain) and runs/<name>/checkpoints/step_<N>.h5 (the whole training
// state, plus the logs so far, so a resumed run continues them exactly).
// Both are written to a temporary file and renamed (io::H5Writer).
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "algos/train_log.h"
#include "engine/state.h"
#include "io/hdf5.h"

namespace lockstep::cli {

struct RunLog {
  std::vector<algos::EpisodeRecord> episodes;
  std::vector<algos::UpdateStats> updates;  // with the digest chain
};

struct RunInfo {
  std::string algo;
  std::string config_text;  // the resolved TOML
  uint64_t seed = 0;
  int threads = 0;
};

void write_checkpoint(const std::filesystem::path& path, const RunInfo& info,
                      const std::vector<BufferView>& state, const RunLog& log, uint64_t update,
                      uint64_t steps);
void write_run_file(const std::filesystem::path& path, const RunInfo& info, const RunLog& log,
                    const std::string& last_checkpoint);

// The logs stored in a checkpoint or run file (InputError naming what is missing).
RunLog read_log(const io::H5Reader& file);
// "lockstep run" or "lockstep checkpoint"; InputError for any other HDF5 file.
std::string file_kind(const io::H5Reader& file);

std::filesystem::path checkpoint_path(const std::filesystem::path& run, uint64_t steps);
// The newest checkpoint of a run folder, or a named one ("step_N" or a path).
// InputError naming the folder when there is none.
std::filesystem::path find_checkpoint(const std::filesystem::path& run,
                                      const std::string& name = "");

}  // namespace lockstep::cli
