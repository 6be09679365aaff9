#include "cli/bench_env.h"

#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "cli/bench_kernels.h"
#include "cli/commands.h"

#include <chrono>
#include <vector>

#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"

namespace lockstep::cli {

BenchEnvResult run_bench_env(const BenchEnvConfig& config) {
  ThreadPool pool(config.threads);
  VectorEnvOptions options;
  options.num_envs = config.num_envs;
  options.shard_size = config.shard_size;
  options.physics = config.physics;
  options.float_observations = false;  // uint8 envs: their own bytes only
  auto env = envs::make_vector_env(config.env_id, options, pool);
  const bool bytes = env->observation_dtype() == Dtype::UInt8;
  const Space& action_space = env->spec().action_space;
  const size_t num_actions = env->num_envs() * env->action_dim();
  // Shards on different threads draw these side by side: SoaArray, like the env's own arrays.
  SoaArray<int32_t> discrete(action_space.is_discrete() ? num_actions : 0);
  SoaArray<float> continuous(action_space.is_discrete() ? 0 : num_actions);

  using Clock = std::chrono::steady_clock;  // timing only: never feeds the numbers
  Clock::duration step_time{}, action_time{};
  Hasher hasher;
  BenchEnvResult result;
  result.threads = pool.threads();

  env->reset(config.seed);
  if (bytes)
    hasher.update(env->observations_u8());
  else
    hasher.update(env->observations());
  for (size_t t = 0; t < config.steps; ++t) {
    const auto start = Clock::now();
    Clock::time_point drawn;
    // Step t's actions: slot i of the stream (seed, BenchActions, t) is
    // instance i's action, so shards draw them in parallel and the values do
    // not depend on the thread count.
    const auto index = static_cast<uint32_t>(t);
    if (action_space.is_discrete()) {
      const auto n = static_cast<uint32_t>(action_space.n);
      pool.for_each_shard(num_actions, config.shard_size, [&](size_t, size_t begin, size_t end) {
        uniform_ints_at(config.seed, StreamPurpose::BenchActions, index, n, begin, end - begin,
                        &discrete[begin]);
      });
      drawn = Clock::now();
      env->step(std::span<const int32_t>(discrete));
    } else {
      // Every continuous env here has one action dimension with uniform bounds.
      const auto low = static_cast<float>(action_space.low[0]),
                 high = static_cast<float>(action_space.high[0]);
      pool.for_each_shard(num_actions, config.shard_size, [&](size_t, size_t begin, size_t end) {
        uniform_floats_at(config.seed, StreamPurpose::BenchActions, index, low, high, begin,
                          end - begin, &continuous[begin]);
      });
      drawn = Clock::now();
      env->step(std::span<const float>(continuous));
    }
    const auto stepped = Clock::now();
    action_time += drawn - start;
    step_time += stepped - drawn;

    result.episodes += env->finished_episodes().size();
    if (config.digest) {
      if (bytes)
        hasher.update(env->observations_u8());
      else
        hasher.update(env->observations());
      hasher.update(env->rewards());
      hasher.update(env->terminated());
      hasher.update(env->truncated());
      const size_t obs_dim = env->obs_dim();
      for (const EpisodeEnd& end : env->finished_episodes()) {
        if (bytes)
          hasher.update(env->final_observations_u8().subspan(end.instance * obs_dim, obs_dim));
        else
          hasher.update(env->final_observations().subspan(end.instance * obs_dim, obs_dim));
        hasher.update(&end.instance, sizeof end.instance);
        hasher.update(&end.length, sizeof end.length);
        hasher.update(&end.episode_return, sizeof end.episode_return);
      }
    }
  }
  result.seconds = std::chrono::duration<double>(step_time).count();
  result.action_seconds = std::chrono::duration<double>(action_time).count();
  const double total_steps =
      static_cast<double>(config.steps) * static_cast<double>(config.num_envs);
  result.steps_per_s = total_steps / result.seconds;
  result.ns_per_step = result.seconds * 1e9 / total_steps;
  result.steps_per_s_with_actions = total_steps / (result.seconds + result.action_seconds);
  result.obs_bytes_per_step =
      static_cast<double>(env->obs_dim() * dtype_size(env->observation_dtype()));
  result.digest = hasher.finish();
  return result;
}

// Runs the benchmark `repeat` times (fresh environment each time) and reports
// the median, with min and max; every run must give the same digest. Untimed
// runs come first for at least `warmup_seconds`: this VM's cores reach full
// speed only after some load, and a cold first run read 20-40% low.
int bench_env_command(const BenchEnvConfig& config, int repeat, double warmup_seconds, bool json) {
  using Clock = std::chrono::steady_clock;  // timing only
  const auto warmup_start = Clock::now();
  int warmup_runs = 0;
  while (std::chrono::duration<double>(Clock::now() - warmup_start).count() < warmup_seconds) {
    run_bench_env(config);
    ++warmup_runs;
  }
  std::vector<BenchEnvResult> runs;
  for (int k = 0; k < repeat; ++k) {
    runs.push_back(run_bench_env(config));
    if (config.digest && !(runs.back().digest == runs.front().digest))
      throw std::runtime_error("bench env: repeat " + std::to_string(k) + " gave digest " +
                               runs.back().digest.hex() + ", the first gave " +
                               runs.front().digest.hex());
  }
  std::sort(runs.begin(), runs.end(),
            [](const auto& a, const auto& b) { return a.steps_per_s < b.steps_per_s; });
  const BenchEnvResult& r = runs[runs.size() / 2];
  const double min_sps = runs.front().steps_per_s, max_sps = runs.back().steps_per_s;
  const char* physics = config.physics == Physics::Fast ? "fast" : "exact";
  // (Appended, not concatenated: GCC 12 warns falsely (-Wrestrict) on the latter here.)
  std::string digest = "null";
  if (config.digest) digest.assign(1, '"').append(r.digest.hex()).append(1, '"');
  if (json) {
    std::printf(
        "{\"env\": \"%s\", \"physics\": \"%s\", \"num_envs\": %zu, \"threads\": %d, \"steps\": "
        "%zu, "
        "\"shard_size\": %zu, \"seed\": %llu, \"repeat\": %d, \"warmup_runs\": %d, "
        "\"steps_per_s\": %.1f, "
        "\"steps_per_s_min\": %.1f, \"steps_per_s_max\": %.1f, \"ns_per_step\": %.3f, "
        "\"steps_per_s_with_actions\": %.1f, \"obs_bytes_per_step\": %.0f, "
        "\"obs_gbytes_per_s\": %.3f, \"episodes\": %llu, \"seconds\": %.4f, \"digest\": "
        "%s, "
        "\"load_avg\": \"%s\"}\n",
        config.env_id.c_str(), physics, config.num_envs, r.threads, config.steps, config.shard_size,
        static_cast<unsigned long long>(config.seed), repeat, warmup_runs, r.steps_per_s, min_sps,
        max_sps, r.ns_per_step, r.steps_per_s_with_actions, r.obs_bytes_per_step,
        r.steps_per_s * r.obs_bytes_per_step * 1e-9, static_cast<unsigned long long>(r.episodes),
        r.seconds, digest.c_str(), load_average().c_str());
  } else {
    std::printf(
        "%s (%s physics): %zu instances x %zu steps on %d threads, shard %zu, median of %d "
        "(after %d warm-up runs)\n",
        config.env_id.c_str(), physics, config.num_envs, config.steps, r.threads, config.shard_size,
        repeat, warmup_runs);
    std::printf(
        "  %.3g steps/s (min %.3g, max %.3g), %.2f ns/step in VectorEnv::step; %.3g steps/s with "
        "action drawing\n",
        r.steps_per_s, min_sps, max_sps, r.ns_per_step, r.steps_per_s_with_actions);
    std::printf("  observations: %.0f bytes a step, %.3g GB/s written\n", r.obs_bytes_per_step,
                r.steps_per_s * r.obs_bytes_per_step * 1e-9);
    std::printf("  %llu episodes finished, digest %s   (load average %s)\n",
                static_cast<unsigned long long>(r.episodes), digest.c_str(),
                load_average().c_str());
  }
  return 0;
}

}  // namespace lockstep::cli
