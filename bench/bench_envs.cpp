// Google Benchmark: raw VectorEnv::step throughput per environment and physics
// mode, side by side in one run. Actions are fixed per instance (drawn once), so
// this measures stepping alone; `lockstep bench env` includes action drawing.
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <memory>

#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "envs/box2d/lander_world.h"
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
static void LunarLander(benchmark::State& s) {
  step_env(s, "LunarLander-v3", Physics::Exact);
}

BENCHMARK(LunarLander)
    ->ArgNames({"envs", "threads"})
    ->Args({1024, 1})
    ->Args({1024, 2})
    ->UseRealTime();

// The floor Box2D sets for LunarLander: the same worlds (Gymnasium's bodies,
// 180 velocity and 60 position iterations) and the same fixed actions as the
// LunarLander case, stepped through LanderWorld alone on one thread: engine
// impulses and b2World::Step, a new world when the episode ends, and none of
// the env's bookkeeping (observations, shaping, the action log and history
// key, the shard loop).
static void LunarLander_box2d_floor(benchmark::State& state) {
  using namespace envs::box2d;
  const size_t n = static_cast<size_t>(state.range(0));
  initialise_box2d_once();
  std::vector<std::unique_ptr<LanderWorld>> worlds;
  std::vector<RngStream> streams;
  const auto build = [&](size_t i) {
    std::array<double, CHUNKS + 1> heights;
    for (double& h : heights) h = streams[i].uniform(0.0, H / 2);
    const double fx = streams[i].uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
    const double fy = streams[i].uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
    worlds[i]->build(heights, fx, fy, -10.0);
  };
  RngStream actions(1, StreamPurpose::BenchActions, 0);
  std::vector<EngineCommand> commands(n);
  for (size_t i = 0; i < n; ++i) {
    worlds.push_back(std::make_unique<LanderWorld>());
    streams.emplace_back(1, StreamPurpose::EnvReset, static_cast<uint32_t>(i));
    build(i);
    const uint32_t a = actions.uniform_int(4);  // the discrete env's meaning of each action
    if (a == 2) commands[i].m_power = 1;
    if (a == 1 || a == 3) commands[i] = {0, 1, static_cast<double>(a) - 2};
  }
  for (auto _ : state) {
    for (size_t i = 0; i < n; ++i) {
      const double d0 = streams[i].uniform(-1, 1) / SCALE, d1 = streams[i].uniform(-1, 1) / SCALE;
      const LanderReadout r = worlds[i]->step(commands[i], d0, d1);
      if (r.game_over || !r.awake || std::abs(r.state[0]) >= 1.0) build(i);
    }
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
}
BENCHMARK(LunarLander_box2d_floor)->ArgNames({"envs"})->Arg(1024)->UseRealTime();

BENCHMARK_MAIN();
