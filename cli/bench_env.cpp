#include "cli/bench_env.h"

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
  auto env = envs::make_vector_env(config.env_id, options, pool);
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
      hasher.update(env->observations());
      hasher.update(env->rewards());
      hasher.update(env->terminated());
      hasher.update(env->truncated());
      const size_t obs_dim = env->obs_dim();
      for (const EpisodeEnd& end : env->finished_episodes()) {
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
  result.digest = hasher.finish();
  return result;
}

}  // namespace lockstep::cli
