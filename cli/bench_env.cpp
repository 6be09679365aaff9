#include "cli/bench_env.h"

#include <chrono>
#include <vector>

#include "engine/rng.h"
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
  std::vector<int32_t> discrete(action_space.is_discrete() ? num_actions : 0);
  std::vector<float> continuous(action_space.is_discrete() ? 0 : num_actions);

  using Clock = std::chrono::steady_clock;  // timing only: never feeds the numbers
  Clock::duration timed{};
  Hasher hasher;
  BenchEnvResult result;
  result.threads = pool.threads();

  env->reset(config.seed);
  hasher.update(env->observations());
  for (size_t t = 0; t < config.steps; ++t) {
    const auto start = Clock::now();
    // Step t's actions come from the stream (seed, BenchActions, t), drawn in
    // instance order: the same actions whatever the thread count.
    RngStream rng(config.seed, StreamPurpose::BenchActions, static_cast<uint32_t>(t));
    if (action_space.is_discrete()) {
      const auto n = static_cast<uint32_t>(action_space.n);
      for (auto& a : discrete) a = static_cast<int32_t>(rng.uniform_int(n));
      env->step(std::span<const int32_t>(discrete));
    } else {
      for (size_t k = 0; k < num_actions; ++k) {
        const size_t d = k % env->action_dim();
        const double low = action_space.low[d], high = action_space.high[d];
        continuous[k] = static_cast<float>(low + (high - low) * rng.uniform_float());
      }
      env->step(std::span<const float>(continuous));
    }
    timed += Clock::now() - start;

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
  result.seconds = std::chrono::duration<double>(timed).count();
  const double total_steps = static_cast<double>(config.steps) * static_cast<double>(config.num_envs);
  result.steps_per_s = total_steps / result.seconds;
  result.ns_per_step = result.seconds * 1e9 / total_steps;
  result.digest = hasher.finish();
  return result;
}

}  // namespace lockstep::cli
