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
#include "envs/box2d/racing.h"
#include "envs/box2d/racing_world.h"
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

// Racing-v0 driven by its heuristic (laps, few resets: the workload of a
// policy that drives), the actions computed between steps.
static void Racing_driving(benchmark::State& state) {
  const size_t n = static_cast<size_t>(state.range(0));
  ThreadPool pool(static_cast<int>(state.range(1)));
  VectorEnvOptions options;
  options.num_envs = n;
  auto env = envs::make_vector_env("Racing-v0", options, pool);
  env->reset(1);
  std::vector<float> actions(n * 3);
  for (auto _ : state) {
    const auto obs = env->observations();
    for (size_t i = 0; i < n; ++i)
      envs::box2d::racing::heuristic(&obs[i * envs::box2d::Racing::kObsDim], &actions[i * 3]);
    env->step(std::span<const float>(actions));
    benchmark::DoNotOptimize(env->observations().data());
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
}
BENCHMARK(Racing_driving)
    ->ArgNames({"envs", "threads"})
    ->Args({1024, 1})
    ->Args({1024, 2})
    ->UseRealTime();

// The floor Box2D sets for Racing: the env's worlds and tracks, and per step
// what the env asks of Box2D, on one thread: the chassis moved along the
// centre line at 90 km/h, then five b2World::Steps with four wheel forces and
// the drag applied before each, and the 19 range finders' ray casts; none of
// the car model, the track search, the observation or the shard loop.
static void Racing_box2d_floor(benchmark::State& state) {
  using namespace envs::box2d;
  const size_t n = static_cast<size_t>(state.range(0));
  std::vector<std::unique_ptr<RacingWorld>> worlds;
  std::vector<racing::TrackGeometry> tracks(n);
  std::vector<size_t> vertex(n, 0);
  for (size_t i = 0; i < n; ++i) {
    worlds.push_back(std::make_unique<RacingWorld>(static_cast<float>(racing::kHalfLength),
                                                   static_cast<float>(racing::kHalfWidthCar),
                                                   static_cast<float>(racing::kMass)));
    RngStream reset(1, StreamPurpose::EnvReset, static_cast<uint32_t>(i));
    racing::draw_track(reset, tracks[i]);
    worlds[i]->build_track(tracks[i].left_edge, tracks[i].right_edge);
  }
  for (auto _ : state) {
    for (size_t i = 0; i < n; ++i) {
      RacingWorld& world = *worlds[i];
      const racing::TrackGeometry& track = tracks[i];
      vertex[i] = (vertex[i] + 1) % racing::kTrackPoints;  // ~2.5 m a step
      const auto& c = track.centre[vertex[i]];
      const auto& t = track.tangent[vertex[i]];
      const float yaw = static_cast<float>(std::atan2(t[1], t[0]));
      world.place_chassis({static_cast<float>(c[0]), static_cast<float>(c[1]), yaw,
                           static_cast<float>(25 * t[0]), static_cast<float>(25 * t[1]), 0});
      b2Body& body = world.body();
      for (int sub = 0; sub < racing::kSubsteps; ++sub) {
        for (const auto& [x, y] : {std::pair{1.3f, -0.8f}, std::pair{1.3f, 0.8f},
                                   std::pair{-1.3f, -0.8f}, std::pair{-1.3f, 0.8f}})
          body.ApplyForce(body.GetWorldVector(b2Vec2(500, 0)), body.GetWorldPoint(b2Vec2(x, y)),
                          true);
        body.ApplyForceToCenter(-0.4f * 25 * body.GetLinearVelocity(), true);
        world.step(static_cast<float>(racing::kPhysicsDt));
      }
      const b2Vec2 from = body.GetPosition();
      float seen = 0;
      for (int k = 0; k < racing::kRangeFinders; ++k) {
        const float ray = body.GetAngle() + static_cast<float>((-90.0 + 10.0 * k) * M_PI / 180);
        seen += world.ray_cast(from, from + 200.0f * b2Vec2(std::cos(ray), std::sin(ray)));
      }
      benchmark::DoNotOptimize(seen);
    }
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
}
BENCHMARK(Racing_box2d_floor)->ArgNames({"envs"})->Arg(1024)->UseRealTime();

BENCHMARK_MAIN();
