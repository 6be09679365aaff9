// `lockstep bench replay`: replay storage on its own. Fills a buffer of
// `rows` rows of `obs_dim` float observations (N instances a step, random
// contents), then times batch draws (uniform, or prioritised with a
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
  spec.n_step = o.n_step;
  spec.prioritized = o.prioritized;
  if (spec.slots() < spec.n_step + 1)
    throw InputError("--rows: fewer than n_step + 1 steps of --instances rows");
  const auto rows = static_cast<long double>(spec.slots() * spec.instances);
  MemoryBudget()
      .add("the replay", {rows, 2 * 4 * static_cast<long double>(o.obs_dim) + 10})
      .add("the priority tree", {o.prioritized ? 4 * rows : 0, 8})
      .check("bench replay (--rows)");
  ReplayBuffer replay(spec);
  const size_t n = o.instances, d = o.obs_dim;
  std::vector<float> obs(n * d), next(n * d);
  std::vector<int32_t> actions(n);
  std::vector<double> rewards(n);
  std::vector<uint8_t> terminated(n), truncated(n);
  RngStream rng(o.seed, StreamPurpose::BenchActions, 0);
  const auto fill_start = Clock::now();
  for (size_t step = 0; step < spec.slots(); ++step) {
    for (size_t i = 0; i < n * d; ++i) next[i] = rng.uniform_float();
    for (size_t i = 0; i < n; ++i) {
      actions[i] = static_cast<int32_t>(rng.uniform_int(2));
      rewards[i] = 1.0;
      terminated[i] = rng.uniform_int(200) == 0;
    }
    replay.add(obs, actions, rewards, terminated, truncated, next);
    std::swap(obs, next);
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
  // What a sampled row moves: its observation, next observation and scalars.
  const double row_bytes = 2.0 * 4.0 * static_cast<double>(d) + 16.0;
  const double bandwidth = copy_bandwidth();
  if (o.json) {
    std::printf(
        "{\"rows\": %zu, \"instances\": %zu, \"obs_dim\": %zu, \"n_step\": %zu, "
        "\"prioritized\": %s, \"batch\": %zu, \"bytes\": %zu, \"fill_rows_per_s\": %.1f, "
        "\"sampled_rows_per_s\": %.1f, \"sampled_bytes_per_s\": %.1f, "
        "\"memcpy_bytes_per_s\": %.1f, \"load_avg\": \"%s\"}\n",
        spec.slots() * n, n, d, o.n_step, o.prioritized ? "true" : "false", o.batch, bytes,
        static_cast<double>(spec.slots() * n) / fill_seconds, rows_per_s, rows_per_s * row_bytes,
        bandwidth, load_average().c_str());
    return 0;
  }
  std::printf("replay of %zu rows (%zu instances x %zu slots), %zu floats an observation, %s\n",
              spec.slots() * n, n, spec.slots(), d, o.prioritized ? "prioritised" : "uniform");
  std::printf("  %.1f MiB held; filled at %.3g rows/s\n", static_cast<double>(bytes) / 1048576.0,
              static_cast<double>(spec.slots() * n) / fill_seconds);
  std::printf(
      "  batches of %zu (%zu-step returns): %.3g rows/s, %.3g GB/s of rows; memcpy %.3g GB/s "
      "(load average %s)\n",
      o.batch, o.n_step, rows_per_s, rows_per_s * row_bytes / 1e9, bandwidth / 1e9,
      load_average().c_str());
  return 0;
}

}  // namespace lockstep::cli
