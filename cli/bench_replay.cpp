// `lockstep bench replay`: replay storage on its own. Fills a buffer of
// `rows` rows of `obs_dim`-value observations (float32, bytes or bits; N
// instances a step, random contents), then times batch draws (uniform, or prioritised with a
// priority update after each draw) and reports rows per second, the memory
// the buffer holds and the machine's memory-copy bandwidth beside it.
#include <chrono>
#include <cstdio>
#include <cstring>
#include <vector>

#include "cli/bench_kernels.h"
#include "cli/commands.h"
#include "engine/error.h"
#include "engine/memory.h"
#include "engine/replay.h"
#include "engine/rng.h"

namespace lockstep::cli {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// memcpy of a 256 MiB buffer, best of three: bytes per second.
double copy_bandwidth() {
  const size_t bytes = size_t{256} << 20;
  std::vector<char> from(bytes, 1), to(bytes, 0);
  double best = 0;
  for (int k = 0; k < 3; ++k) {
    const auto start = Clock::now();
    std::memcpy(to.data(), from.data(), bytes);
    best = std::max(best, static_cast<double>(bytes) / seconds_since(start));
  }
  if (to[bytes / 2] != 1) std::printf("(copy check failed)\n");
  return best;
}

}  // namespace

int bench_replay_command(const BenchReplayOptions& o) {
  ReplaySpec spec;
  spec.instances = o.instances;
  spec.capacity = o.rows;
  spec.obs_dim = o.obs_dim;
  spec.storage = o.storage == "bits"    ? ReplaySpec::Storage::Bits
                 : o.storage == "bytes" ? ReplaySpec::Storage::Bytes
                                        : ReplaySpec::Storage::Float32;
  spec.n_step = o.n_step;
  spec.frame_stack = o.frame_stack;
  if (o.obs_dim % o.frame_stack != 0)
    throw InputError("--obs-dim: not a whole number of --frame-stack frames");
  spec.prioritized = o.prioritized;
  if (spec.slots() < spec.n_step + spec.frame_stack)
    throw InputError("--rows: fewer than n_step + frame_stack steps of --instances rows");
  const auto rows = static_cast<long double>(spec.slots() * spec.instances);
  MemoryBudget()
      .add("the replay", {rows, static_cast<long double>(spec.bytes_per_row())})
      .check("bench replay (--rows)");
  ReplayBuffer replay(spec);
  const size_t n = o.instances, d = o.obs_dim;
  const bool floats = spec.storage == ReplaySpec::Storage::Float32;
  std::vector<float> obs(floats ? n * d : 0);
  std::vector<uint8_t> obs_u8(floats ? 0 : n * d);
  std::vector<int32_t> actions(n);
  std::vector<double> rewards(n);
  std::vector<uint8_t> terminated(n), truncated(n);
  RngStream rng(o.seed, StreamPurpose::BenchActions, 0);
  const auto fill_start = Clock::now();
  for (size_t step = 0; step < spec.slots(); ++step) {
    for (float& v : obs) v = rng.uniform_float();
    // Grids: one cell in eight set; frames: any byte.
    for (uint8_t& v : obs_u8)
      v = static_cast<uint8_t>(spec.storage == ReplaySpec::Storage::Bits ? rng.uniform_int(8) == 0
                                                                         : rng.next_u32() & 255);
    for (size_t i = 0; i < n; ++i) {
      actions[i] = static_cast<int32_t>(rng.uniform_int(2));
      rewards[i] = 1.0;
      terminated[i] = rng.uniform_int(200) == 0;
    }
    replay.add(ObsRows{obs, obs_u8}, actions, rewards, terminated, truncated, ObsRows{obs, obs_u8});
  }
  const double fill_seconds = seconds_since(fill_start);
  size_t bytes = 0;
  for (const BufferView& b : replay.state_buffers()) bytes += b.count * dtype_size(b.dtype);
  ReplayBatch batch(spec, o.batch);
  std::vector<float> errors(o.batch);
  for (size_t b = 0; b < o.batch; ++b) errors[b] = 0.1f * static_cast<float>(b % 7);
  const auto sample_start = Clock::now();
  uint64_t draws = 0;
  while (seconds_since(sample_start) < o.seconds) {
    for (int k = 0; k < 64; ++k, ++draws) {
      replay.sample(o.seed, draws, o.batch, 0.5, batch);
      if (o.prioritized) replay.update_priorities(batch.rows, errors);
    }
  }
  const double sample_seconds = seconds_since(sample_start);
  const double rows_per_s = static_cast<double>(draws * o.batch) / sample_seconds;
  // What a sampled row moves: its observation and next observation as
  // stored (every frame of their stacks), and its scalars.
  const double row_bytes = 2.0 * static_cast<double>(spec.obs_bytes() * spec.frame_stack) + 16.0;
  // ... and what it becomes in the batch: two float32 observations.
  const double batch_row_bytes = 2.0 * 4.0 * static_cast<double>(d) + 16.0;
  const double bandwidth = copy_bandwidth();
  if (o.json) {
    std::printf(
        "{\"rows\": %zu, \"instances\": %zu, \"obs_dim\": %zu, \"storage\": \"%s\", "
        "\"frame_stack\": %zu, "
        "\"n_step\": %zu, "
        "\"prioritized\": %s, \"batch\": %zu, \"bytes\": %zu, \"fill_rows_per_s\": %.1f, "
        "\"sampled_rows_per_s\": %.1f, \"sampled_bytes_per_s\": %.1f, "
        "\"batch_bytes_per_s\": %.1f, "
        "\"memcpy_bytes_per_s\": %.1f, \"load_avg\": \"%s\"}\n",
        spec.slots() * n, n, d, o.storage.c_str(), o.frame_stack, o.n_step,
        o.prioritized ? "true" : "false", o.batch, bytes,
        static_cast<double>(spec.slots() * n) / fill_seconds, rows_per_s, rows_per_s * row_bytes,
        rows_per_s * batch_row_bytes, bandwidth, load_average().c_str());
    return 0;
  }
  std::printf(
      "replay of %zu rows (%zu instances x %zu slots), %zu values an observation as %s, %s\n",
      spec.slots() * n, n, spec.slots(), d, o.storage.c_str(),
      o.prioritized ? "prioritised" : "uniform");
  std::printf("  %.1f MiB held; filled at %.3g rows/s\n", static_cast<double>(bytes) / 1048576.0,
              static_cast<double>(spec.slots() * n) / fill_seconds);
  std::printf(
      "  batches of %zu (%zu-step returns): %.3g rows/s, %.3g GB/s of stored rows read, %.3g GB/s "
      "of float batches written; memcpy %.3g GB/s (load average %s)\n",
      o.batch, o.n_step, rows_per_s, rows_per_s * row_bytes / 1e9,
      rows_per_s * batch_row_bytes / 1e9, bandwidth / 1e9, load_average().c_str());
  return 0;
}

}  // namespace lockstep::cli
