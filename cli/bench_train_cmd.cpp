// `lockstep bench train CONFIG`: a short timed training run.
#include <cstdio>

#include "cli/bench_kernels.h"
#include "cli/commands.h"
#include "io/config.h"
#include "runner/bench_train.h"

namespace lockstep::cli {

int bench_train_command(const BenchTrainOptions& options) {
  io::Config config = io::Config::load(options.config_path, options.overrides);
  runner::BenchTrainOptions o;
  o.threads = options.threads;
  o.warmup_updates = options.warmup_updates;
  o.warmup_seconds = options.warmup_seconds;
  o.updates = options.updates;
  const runner::BenchTrainResult r = runner::bench_train(config, o);
  if (options.json) {
    std::printf(
        "{\"algo\": \"%s\", \"env_id\": \"%s\", \"num_envs\": %zu, \"threads\": %d, "
        "\"warmup_updates\": %zu, \"updates\": %zu, \"steps\": %.0f, \"wall_seconds\": %.4f, "
        "\"steps_per_s\": %.1f, \"share\": {",
        r.algo.c_str(), r.env_id.c_str(), r.num_envs, r.threads, r.warmup_updates, r.updates,
        r.steps, r.wall_seconds, r.steps_per_second);
    for (const auto& [phase, share] : r.phase_shares) std::printf("\"%s\": %.4f, ", phase, share);
    std::printf("\"untimed\": %.4f}", r.untimed_share);
    if (r.network_gflop > 0)
      std::printf(
          ", \"network_gflop\": %.4f, \"network_gflops\": %.3f, \"measured_peak_gflops\": %.1f",
          r.network_gflop, r.network_gflops, measured_fma_gflops(r.threads));
    std::printf(", \"load_avg\": \"%s\"}\n", load_average().c_str());
    return 0;
  }
  std::printf("%s on %s: %zu instances, %d threads, %zu updates after %zu warm-up\n",
              r.algo.c_str(), r.env_id.c_str(), r.num_envs, r.threads, r.updates, r.warmup_updates);
  std::printf("  %.4g steps/s (%.0f steps in %.3f s), load average %s\n  time:", r.steps_per_second,
              r.steps, r.wall_seconds, load_average().c_str());
  for (const auto& [phase, share] : r.phase_shares) std::printf(" %s %.1f%%,", phase, 100 * share);
  std::printf(" untimed %.1f%%\n", 100 * r.untimed_share);
  if (r.network_gflop > 0) {
    const double peak = measured_fma_gflops(r.threads);
    std::printf(
        "  networks: %.3g GFLOP forward and backward, %.1f GFLOP/s over those phases (%.0f%% of "
        "the %.0f GFLOP/s FMA peak measured on %d threads)\n",
        r.network_gflop, r.network_gflops, 100 * r.network_gflops / peak, peak, r.threads);
  }
  return 0;
}

}  // namespace lockstep::cli
