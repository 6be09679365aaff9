#pragma once
// The run folder's HDF5 files: runs/<name>/run.h5 (build info, config, logs,
// digest chain) and runs/<name>/checkpoints/step_<N>.h5 (the whole training
// state, and how far the logs went at it with their digest: a resumed run
// continues run.h5's logs from there exactly). Both are written to a
// temporary file and renamed (io::H5Writer); run.h5 before each checkpoint.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "algos/train_log.h"
#include "engine/state.h"
#include "io/hdf5.h"

namespace lockstep::runner {

// One update's row of the log (its named metrics are in RunLog::metrics).
struct LogRow {
  uint64_t update = 0;  // 1-based
  uint64_t steps = 0;   // environment steps so far, all instances
  algos::StateDigest digest;
  double wall_seconds = 0;  // since the run started, over all its sessions (logging only)
};

// A run's log: the episodes, one row per update with the algorithm's named
// metrics (updates/<name> in the files), and the digest chain.
struct RunLog {
  std::vector<std::string> metric_names;  // the algorithm's, in its order
  std::vector<algos::EpisodeRecord> episodes;
  std::vector<LogRow> updates;
  std::vector<double> metrics;  // [update][metric], flat
  std::span<const double> metrics_of(size_t row) const {
    return {metrics.data() + row * metric_names.size(), metric_names.size()};
  }
};

struct RunInfo {
  std::string algo;
  std::string config_text;  // the resolved TOML
  uint64_t seed = 0;
  int threads = 0;
};
// The identity of a run: XXH3-128 of its algorithm and resolved config (which
// holds the seed). run.h5 and every checkpoint carry it as "run_id".
std::string run_id(const RunInfo& info);

// The log's digest chain: entry k hashes entry k-1, update k's log row and the
// episodes that ended in it ("digests/log"; what verify compares besides the state).
Digest128 log_digest(const Digest128& previous, uint64_t update, uint64_t steps,
                     std::span<const double> metrics,
                     std::span<const algos::EpisodeRecord> episodes);
std::vector<Digest128> log_chain(const RunLog& log);

// Ring buffers (BufferView::ring_written) are stored by segments: the slots
// [from, to) written between two checkpoints go to
// checkpoints/replay_rows_<from>_<to>.h5 (kind "lockstep replay rows"), and a
// checkpoint records only each ring's count of slots written ("rings/NAME").
// Loading gathers a ring's last min(written, slots) slots from the segments.
struct RingSegment {
  uint64_t from = 0, to = 0;  // slots written: [from, to)
};
std::filesystem::path ring_segment_path(const std::filesystem::path& run, uint64_t from,
                                        uint64_t to);
// (from, to) of a segment's file name, or nothing for any other name.
std::optional<RingSegment> ring_segment_range(const std::string& file_name);

// `state`: every buffer whole, except ring buffers, whose views hold only the
// slots [ring.from, ring.to) (in written order) and which go to the segment.
void write_checkpoint(const std::filesystem::path& path, const RunInfo& info,
                      const std::vector<BufferView>& state, const RunLog& log, uint64_t update,
                      uint64_t steps, const RingSegment& ring = {});
void write_run_file(const std::filesystem::path& path, const RunInfo& info, const RunLog& log,
                    const std::string& last_checkpoint);

// Bits are the same for any thread count, not across ISA levels (an AVX-512
// build sums a layer in another order), so a run file of another level than
// this build's is refused for `action` ("verify", "resume"): InputError, one
// line naming the file, both levels and the build to use.
void require_this_isa(const io::H5Reader& run_file, const std::string& action);

// The logs stored in a checkpoint or run file (InputError naming what is
// missing or corrupt: each column carries its digest, and the chain in
// digests/log must match the rows).
RunLog read_log(const io::H5Reader& file);
// Reads a checkpoint of the run folder `run` into `state` (and its logs into
// `log`, if given) after checking that it is a checkpoint of that run (its
// run_id is run.h5's) and that it holds every buffer `state` names (with
// StateScope::Whole, also none that `state` lacks: a trainer's whole state,
// for resume and verify); a difference is an InputError naming the first
// buffer that differs and the commit that wrote the file. Every buffer is
// checked against the digest it carries; InputError names the first corrupt
// part and suggests the previous checkpoint.
enum class StateScope { Part, Whole };
void load_checkpoint(const std::filesystem::path& run, const std::filesystem::path& checkpoint,
                     const std::vector<BufferView>& state, StateScope scope, RunLog* log = nullptr);
// "; the previous checkpoint is step_N (--from step_N)", or that there is none.
std::string previous_checkpoint_hint(const std::filesystem::path& run,
                                     const std::filesystem::path& checkpoint);
// "lockstep run" or "lockstep checkpoint"; InputError for any other HDF5 file.
std::string file_kind(const io::H5Reader& file);

std::filesystem::path checkpoint_path(const std::filesystem::path& run, uint64_t steps);
// --keep-checkpoints: deletes this run's checkpoints older than the `keep`
// newest up to step `newest` (the one just written; later ones, left by a
// resume from an earlier checkpoint, are the same run's future and stay),
// then the replay-row segments that hold no slot a remaining checkpoint
// needs. Only what lockstep wrote for this run is deleted: regular files of
// its names, sealed, of the right kind, with this run's run_id; anything else
// stays (and is counted in `kept_foreign`). Called by the checkpoint writer
// after a checkpoint is in place; never throws for a file it cannot read.
struct RingShape {
  std::string name;  // the ring buffer's state name ("rings/NAME" in a checkpoint)
  StatePart part;
  uint64_t slots = 0;
};
struct Pruned {
  size_t checkpoints = 0, segments = 0, kept_foreign = 0;
};
Pruned prune_checkpoints(const std::filesystem::path& run, const std::string& run_id,
                         uint64_t newest, size_t keep, const std::vector<RingShape>& rings);

// N of a checkpoint's file name "step_N.h5", or nothing for any other name.
std::optional<uint64_t> checkpoint_steps(const std::string& file_name);
// The newest checkpoint of a run folder, or a named one ("step_N" or a path).
// InputError naming the folder when there is none.
std::filesystem::path find_checkpoint(const std::filesystem::path& run,
                                      const std::string& name = "");

}  // namespace lockstep::runner
