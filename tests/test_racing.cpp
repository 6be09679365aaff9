// Racing-v0 (envs/box2d/racing.h): the tracks it draws, the car's physics
// against hand-derived figures, the TORCS rules, the heuristic driver's laps,
// and the engine's contract (same bits on any thread count, exact resume).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "engine/digest.h"
#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "envs/box2d/racing.h"
#include "envs/registry.h"
#include "state_copy.h"

namespace lockstep {
using lockstep::test_support::copy_state;

namespace {

using envs::box2d::Racing;
namespace racing = envs::box2d::racing;
constexpr size_t kObs = Racing::kObsDim;

enum Reason { kOffTrack, kNoProgress, kTimeLimit };
struct Episode {
  double ret = 0;
  int length = 0;
  int laps = 0;
  Reason reason = kTimeLimit;
};

using Driver = void (*)(const float* obs, float* action, size_t t);

// One episode per instance through the kernel, `limit` steps at most, on two threads.
std::vector<Episode> drive(size_t count, Driver driver, int limit, uint64_t seed = 2026) {
  VectorEnvOptions options;
  Racing kernel(options);
  kernel.resize(count);
  std::vector<float> obs(count * kObs), actions(count * 3);
  std::vector<double> rewards(count);
  std::vector<uint8_t> terminated(count);
  std::vector<Episode> episodes(count);
  ThreadPool pool(2);
  pool.for_each_shard(count, 4, [&](size_t, size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      RngStream reset(seed, StreamPurpose::EnvReset, static_cast<uint32_t>(i));
      kernel.reset(i, reset, obs.data());
      Episode& e = episodes[i];
      for (int t = 0; t < limit; ++t) {
        driver(&obs[i * kObs], &actions[i * 3], static_cast<size_t>(t));
        kernel.step(i, i + 1, actions.data(), obs.data(), rewards.data(), terminated.data());
        e.ret += rewards[i];
        e.length = t + 1;
        e.laps = kernel.laps[i];
        if (terminated[i]) {
          e.reason = std::abs(obs[i * kObs + 20]) > 1 ? kOffTrack : kNoProgress;
          break;
        }
      }
    }
  });
  return episodes;
}

void heuristic(const float* obs, float* action, size_t) {
  racing::heuristic(obs, action);
}

// The tracks: closed, at least kMinBendRadius in every bend, the edges
// kHalfWidth from the axis, and the car's side sensors see them there.
TEST(Racing, TracksKeepTheirRules) {
  VectorEnvOptions options;
  Racing kernel(options);
  constexpr size_t n = 300;
  kernel.resize(n);
  std::vector<float> obs(n * kObs);
  size_t circles = 0;
  double shortest = 1e9, longest = 0;
  for (size_t i = 0; i < n; ++i) {
    RngStream reset(7, StreamPurpose::EnvReset, static_cast<uint32_t>(i));
    kernel.reset(i, reset, obs.data());
    const racing::TrackGeometry& track = kernel.tracks[i];
    circles += track.params[1] == 0 && track.params[3] == 0;
    shortest = std::min(shortest, track.length);
    longest = std::max(longest, track.length);
    const size_t m = racing::kTrackPoints;
    for (size_t j = 0; j < m; ++j) {
      const auto& a = track.centre[(j + m - 1) % m];
      const auto& b = track.centre[j];
      const auto& c = track.centre[(j + 1) % m];
      // The circumscribed circle of three neighbours: its radius is the bend's.
      const double ab = std::hypot(b[0] - a[0], b[1] - a[1]);
      const double bc = std::hypot(c[0] - b[0], c[1] - b[1]);
      const double ca = std::hypot(a[0] - c[0], a[1] - c[1]);
      const double area2 = std::abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]));
      if (area2 > 0) {
        ASSERT_GE(ab * bc * ca / (2 * area2), racing::kMinBendRadius) << i << " " << j;
      }
      const b2Vec2 left = track.left_edge[j], right = track.right_edge[m - 1 - j];
      EXPECT_NEAR(std::hypot(left.x - b[0], left.y - b[1]), racing::kHalfWidth, 1e-4);
      EXPECT_NEAR(std::hypot(right.x - b[0], right.y - b[1]), racing::kHalfWidth, 1e-4);
    }
    // On the axis at vertex 0, facing along it: the -90 and +90 degree range
    // finders meet the edges kHalfWidth away, and the car is centred.
    const float* o = &obs[i * kObs];
    EXPECT_NEAR(o[1] * racing::kRangeFinderReach, racing::kHalfWidth, 1e-3) << i;
    EXPECT_NEAR(o[19] * racing::kRangeFinderReach, racing::kHalfWidth, 1e-3) << i;
    EXPECT_NEAR(o[20], 0.0f, 1e-5f);
    EXPECT_NEAR(o[0], 0.0f, 1e-5f);
    for (int k = 1; k <= 19; ++k) EXPECT_GT(o[k], 0.0f) << i << " " << k;
  }
  // The drawn shapes vary (few draws fall back to a circle) and laps stay
  // between a circle of kMinRadius and 1.6 of one of kMaxRadius.
  std::printf("tracks: %zu of %zu circles; laps %.0f to %.0f m\n", circles, n, shortest, longest);
  EXPECT_LE(circles, n / 50);
  EXPECT_GT(shortest, 2 * std::numbers::pi * racing::kMinRadius * 0.85);
  EXPECT_LT(longest, 2 * std::numbers::pi * racing::kMaxRadius * 1.6);
  EXPECT_GT(longest - shortest, 200.0);
}

// The car in a state set by hand: instance 0 on its start line at `speed`
// m/s along the track, its wheels rolling.
struct Rig {
  VectorEnvOptions options;
  Racing kernel{options};
  std::vector<float> obs = std::vector<float>(kObs);
  std::vector<double> reward = std::vector<double>(1);
  std::vector<uint8_t> terminated = std::vector<uint8_t>(1);
  explicit Rig(double speed) {
    kernel.resize(1);
    RngStream reset(3, StreamPurpose::EnvReset, 0);
    kernel.reset(0, reset, obs.data());
    kernel.car_vx[0] = static_cast<float>(speed * std::cos(kernel.car_yaw[0]));
    kernel.car_vy[0] = static_cast<float>(speed * std::sin(kernel.car_yaw[0]));
    for (size_t w = 0; w < 4; ++w) kernel.wheel_spin[w] = speed / racing::kWheelRadius;
  }
  void step(float steer, float accel, float brake) {
    const float action[3] = {steer, accel, brake};
    kernel.step(0, 1, action, obs.data(), reward.data(), terminated.data());
  }
  double speed() const { return std::hypot(kernel.car_vx[0], kernel.car_vy[0]); }
};

TEST(Racing, BrakingAndCorneringMatchHandFigures) {
  {  // From 100 km/h, all four wheels lock: mu g, with drag k v^2 on top, gives
    // the distance (m / 2k) ln(1 + k v0^2 / (m mu g)).
    const double v0 = 100 / 3.6;
    Rig rig(v0);
    const double x0 = rig.kernel.car_x[0], y0 = rig.kernel.car_y[0];
    for (int t = 0; t < 100 && rig.speed() > 1e-3; ++t) rig.step(0, 0, 1);
    const double m = racing::kMass, k = racing::kDragCoefficient;
    const double expected =
        m / (2 * k) * std::log1p(k * v0 * v0 / (m * racing::kFriction * racing::kGravity));
    const double moved = std::hypot(rig.kernel.car_x[0] - x0, rig.kernel.car_y[0] - y0);
    std::printf("stopping distance from 100 km/h: %.2f m (hand figure %.2f m)\n", moved, expected);
    EXPECT_NEAR(moved, expected, 0.02 * expected);
    EXPECT_LT(rig.speed(), 1e-3);
  }
  {  // At 20 km/h with half lock, the car turns on the radius its wheelbase and
    // steering angle make, L / tan(delta) (a little wider: it understeers).
    Rig rig(20 / 3.6);
    for (int t = 0; t < 30; ++t) rig.step(0.5f, 0, 0);
    const double radius = rig.speed() / std::abs(rig.kernel.car_yaw_rate[0]);
    const double expected = 2 * racing::kAxle / std::tan(0.5 * racing::kSteerLock);
    std::printf("turning radius at 20 km/h, half lock: %.2f m (kinematic %.2f m)\n", radius,
                expected);
    EXPECT_GT(radius, expected);
    EXPECT_LT(radius, 1.05 * expected);
    EXPECT_GT(rig.kernel.car_yaw_rate[0], 0.0f);  // steer > 0 turns left
  }
  {  // From rest at full throttle: no faster than the rear tyres' grip allows
    // (2 mu N = mu m g / 2, so 0-100 km/h takes at least 100/3.6 / (mu g / 2)).
    Rig rig(0);
    int steps = 0;
    while (rig.kernel.car_vx[0] * std::cos(rig.kernel.car_yaw[0]) +
               rig.kernel.car_vy[0] * std::sin(rig.kernel.car_yaw[0]) <
           100 / 3.6) {
      rig.step(0, 1, 0);
      ASSERT_LT(++steps, 200);
    }
    const double limit = 100 / 3.6 / (racing::kFriction * racing::kGravity / 2);
    std::printf("0-100 km/h: %.1f s (grip limit %.2f s), gear %d\n", steps * 0.1, limit,
                rig.kernel.gear[0]);
    EXPECT_GE(steps * 0.1, limit);
    EXPECT_LT(steps * 0.1, 2 * limit);
    EXPECT_GT(rig.kernel.gear[0], 1);  // the gearbox shifted up
  }
}

TEST(Racing, RulesEndEpisodes) {
  {  // Standing still: the warm-up's 50 steps, then no progress ends it.
    Rig rig(0);
    for (int t = 1; t <= racing::kWarmupSteps; ++t) {
      rig.step(0, 0, 1);
      ASSERT_EQ(rig.terminated[0], 0) << t;
      EXPECT_EQ(rig.reward[0], 0.0);
    }
    rig.step(0, 0, 1);
    EXPECT_EQ(rig.terminated[0], 1);
    EXPECT_EQ(rig.reward[0], racing::kNoProgressReward);
  }
  {  // Full lock and throttle: off the track, -100, and the sensors read -1.
    Rig rig(60 / 3.6);
    int t = 0;
    while (!rig.terminated[0]) {
      rig.step(1, 1, 0);
      ASSERT_LT(++t, 100);
    }
    EXPECT_EQ(rig.reward[0], racing::kOffTrackReward);
    EXPECT_GT(std::abs(rig.obs[20]), 1.0f);
    for (int k = 1; k <= 19; ++k) EXPECT_EQ(rig.obs[k], -1.0f);
  }
  {  // Driving: the reward is TORCS's, of the observation's terms.
    Rig rig(0);
    float action[3];
    for (int t = 0; t < 400; ++t) {
      racing::heuristic(rig.obs.data(), action);
      rig.step(action[0], action[1], action[2]);
      ASSERT_EQ(rig.terminated[0], 0) << t;
      const double speed = rig.obs[21] * racing::kSpeedScale;
      const double angle = rig.obs[0] * std::numbers::pi;
      const double expected = speed * std::cos(angle) - std::abs(speed * std::sin(angle)) -
                              speed * std::abs(rig.obs[20]);
      EXPECT_NEAR(rig.reward[0], expected, 1e-4 * std::abs(expected) + 1e-3) << t;
    }
    EXPECT_GT(rig.obs[21] * racing::kSpeedScale, 40.0);
  }
}

TEST(Racing, HeuristicDriverLaps) {
  constexpr int kSteps = 2000;
  const std::vector<Episode> episodes = drive(50, &heuristic, kSteps);
  int finished = 0, laps = 0;
  for (const Episode& e : episodes) {
    finished += e.length == kSteps;
    laps += e.laps;
  }
  const double mean_laps = laps / 50.0;
  std::printf(
      "heuristic driver: %d of 50 drove %d steps without leaving the track; %.2f laps "
      "each\n",
      finished, kSteps, mean_laps);
  EXPECT_GE(finished, 47);
  EXPECT_GE(mean_laps, 3.5);
}

// Steps with the heuristic, but every fourth instance steers at random: it
// leaves the track, so episodes end and new tracks are drawn.
void step_mixed(VectorEnv& env, uint32_t t, std::vector<float>& actions) {
  const auto obs = env.observations();
  for (size_t i = 0; i < env.num_envs(); ++i) {
    racing::heuristic(&obs[i * kObs], &actions[i * 3]);
    if (i % 4 == 0) {
      RngStream noise(1, StreamPurpose::Test, static_cast<uint32_t>(i), t * 4ull);
      actions[i * 3] = noise.uniform_float() * 2 - 1;
    }
  }
  env.step(std::span<const float>(actions));
}

TEST(Racing, StateBuffersResumeExactly) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 48;
  options.shard_size = 16;
  auto a = envs::make_vector_env("Racing-v0", options, pool);
  auto b = envs::make_vector_env("Racing-v0", options, pool);
  std::vector<float> actions(48 * 3);
  a->reset(5);
  b->reset(99);  // other tracks and cars: b's worlds must be rebuilt from the state
  for (uint32_t t = 0; t < 150; ++t) step_mixed(*a, t, actions);
  ASSERT_NO_FATAL_FAILURE(copy_state(a->state_buffers(), b->state_buffers()));
  size_t episodes = 0;
  for (uint32_t t = 150; t < 700; ++t) {
    step_mixed(*a, t, actions);
    step_mixed(*b, t, actions);
    ASSERT_EQ(std::memcmp(a->observations().data(), b->observations().data(),
                          a->observations().size_bytes()),
              0)
        << "step " << t;
    for (size_t i = 0; i < 48; ++i) ASSERT_EQ(a->rewards()[i], b->rewards()[i]) << i;
    episodes += a->finished_episodes().size();
  }
  EXPECT_GT(episodes, 12u);  // resets after the copy were exercised
}

TEST(Racing, AnInvalidStateIsRefusedByInstance) {
  const auto refused = [](const char* name, auto alter, const std::string& expected) {
    ThreadPool pool(1);
    VectorEnvOptions options;
    options.num_envs = 4;
    auto a = envs::make_vector_env("Racing-v0", options, pool);
    auto b = envs::make_vector_env("Racing-v0", options, pool);
    a->reset(5);
    b->reset(5);
    std::vector<float> actions(12, 0.5f);
    a->step(std::span<const float>(actions));
    ASSERT_NO_FATAL_FAILURE(copy_state(a->state_buffers(), b->state_buffers()));
    for (const BufferView& v : b->state_buffers())
      if (v.name == name) alter(v.data);
    for (int attempt = 0; attempt < 2; ++attempt) {  // and again: a refusal is not forgotten
      try {
        b->step(std::span<const float>(actions));
        ADD_FAILURE() << name << ": an invalid state was accepted";
      } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
      }
    }
  };
  refused(
      "track_params", [](void* p) { static_cast<double*>(p)[2 * racing::kTrackParams] = -1; },
      "instance 2's track_params make no valid track");
  refused(
      "gear", [](void* p) { static_cast<int32_t*>(p)[1] = 9; }, "instance 1's gear 9");
  refused(
      "track_segment", [](void* p) { static_cast<int32_t*>(p)[3] = 400; },
      "instance 3's track_segment 400");
}

TEST(Racing, ActionsAreClippedAndNaNIsRefused) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 2;
  auto a = envs::make_vector_env("Racing-v0", options, pool);
  auto b = envs::make_vector_env("Racing-v0", options, pool);
  a->reset(8);
  b->reset(8);
  const std::vector<float> wild = {5, 7, -3, -2, 0.5f, 9};
  const std::vector<float> clipped = {1, 1, 0, -1, 0.5f, 1};
  for (int t = 0; t < 20; ++t) {
    a->step(std::span<const float>(wild));
    b->step(std::span<const float>(clipped));
    ASSERT_EQ(std::memcmp(a->observations().data(), b->observations().data(),
                          a->observations().size_bytes()),
              0);
  }
  std::vector<float> nan_action = {0, 1, 0, 0, std::nanf(""), 0};
  try {
    a->step(std::span<const float>(nan_action));
    FAIL() << "NaN accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("instance 1 is NaN"), std::string::npos) << e.what();
  }
  options.max_episode_steps = 0;
  EXPECT_THROW(envs::make_vector_env("Racing-v0", options, pool), InputError);
}

}  // namespace
}  // namespace lockstep
