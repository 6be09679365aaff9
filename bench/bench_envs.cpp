// Google Benchmark: raw VectorEnv::step throughput per environment and physics
// mode, side by side in one run. Actions are fixed per instance (drawn once), so
// this measures stepping alone; `lockstep bench env` includes action drawing.
#include <benchmark/benchmark.h>

#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"

using namespace lockstep;

static void step_env(benchmark::State& state, const char* id, Physics physics) {
  const size_t n = static_cast<size_t>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  ThreadPool pool(threads);
  VectorEnvOptions options;
  options.num_envs = n;
  options.physics = physics;
  auto env = envs::make_vector_env(id, options, pool);
  env->reset(1);
  RngStream rng(1, StreamPurpose::BenchActions, 0);
  const Space& space = env->spec().action_space;
  std::vector<int32_t> discrete(n);
  std::vector<float> continuous(n * env->action_dim());
  for (auto& a : discrete)
    a = static_cast<int32_t>(rng.uniform_int(static_cast<uint32_t>(std::max<int64_t>(space.n, 1))));
  for (auto& a : continuous)
    a = static_cast<float>(space.is_discrete() ? 0.0
                                               : space.low[0] + (space.high[0] - space.low[0]) *
                                                                    rng.uniform_double());
  for (auto _ : state) {
    if (space.is_discrete())
      env->step(std::span<const int32_t>(discrete));
    else
      env->step(std::span<const float>(continuous));
    benchmark::DoNotOptimize(env->observations().data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
}

#define LOCKSTEP_ENV_BENCH(name, id, physics) \
  static void name(benchmark::State& s) {     \
    step_env(s, id, physics);                 \
  }                                           \
  BENCHMARK(name)->ArgNames({"envs", "threads"})->Args({4096, 1})->Args({4096, 2})->UseRealTime()

LOCKSTEP_ENV_BENCH(CartPole_exact, "CartPole-v1", Physics::Exact);
LOCKSTEP_ENV_BENCH(CartPole_fast, "CartPole-v1", Physics::Fast);
LOCKSTEP_ENV_BENCH(Pendulum_exact, "Pendulum-v1", Physics::Exact);
LOCKSTEP_ENV_BENCH(Pendulum_fast, "Pendulum-v1", Physics::Fast);
LOCKSTEP_ENV_BENCH(Acrobot_exact, "Acrobot-v1", Physics::Exact);
LOCKSTEP_ENV_BENCH(Acrobot_fast, "Acrobot-v1", Physics::Fast);
LOCKSTEP_ENV_BENCH(MountainCar_exact, "MountainCar-v0", Physics::Exact);
LOCKSTEP_ENV_BENCH(MountainCarContinuous_exact, "MountainCarContinuous-v0", Physics::Exact);

BENCHMARK_MAIN();
