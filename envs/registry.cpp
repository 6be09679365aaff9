#include "envs/registry.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <type_traits>

#include "engine/error.h"
#include "engine/soa_env.h"
#include "envs/acrobot.h"
#include "envs/box2d/lunar_lander.h"
#include "envs/box2d/racing.h"
#include "envs/cartpole.h"
#include "envs/golden_replay.h"
#include "envs/grid_worlds.h"
#include "envs/minatar/breakout.h"
#include "envs/minatar/golden.h"
#include "envs/minatar/space_invaders.h"
#include "envs/mountain_car.h"
#include "envs/mountain_car_continuous.h"
#include "envs/pendulum.h"

namespace lockstep::envs {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = std::numbers::pi;

using Factory = std::unique_ptr<VectorEnv> (*)(const EnvSpec&, const VectorEnvOptions&,
                                               ThreadPool&);
using Replayer = ReplayReport (*)(const EnvSpec&, const ColumnTable&, const VectorEnvOptions&,
                                  ThreadPool&, const ReplayTolerance&);

struct Entry {
  EnvInfo info;
  Factory make;
  Replayer replay;
  HeuristicPolicy heuristic = nullptr;
};

void lander_heuristic(const float* obs, int32_t* discrete, float*) {
  *discrete = box2d::lander_heuristic(obs);
}
void lander_heuristic_continuous(const float* obs, int32_t*, float* continuous) {
  box2d::lander_heuristic_continuous(obs, continuous);
}
void racing_heuristic(const float* obs, int32_t*, float* continuous) {
  box2d::racing::heuristic(obs, continuous);
}

template <class Kernel>
std::unique_ptr<VectorEnv> make_env(const EnvSpec& spec, const VectorEnvOptions& options,
                                    ThreadPool& pool) {
  return std::make_unique<SoaVectorEnv<Kernel>>(spec, options, pool);
}

// --- the registry ------------------------------------------------------------

// Box2D envs have no golden transitions: Gymnasium runs Box2D 2.3, so their
// parity with it is statistical (tests/test_lunar_lander.cpp).
ReplayReport no_golden_replay(const EnvSpec& spec, const ColumnTable&, const VectorEnvOptions&,
                              ThreadPool&, const ReplayTolerance&) {
  throw InputError(spec.id +
                   " has no golden transitions to replay: Gymnasium's Box2D 2.3 and Debian's "
                   "2.4 differ in their bits, so its parity is statistical "
                   "(tests/test_lunar_lander.cpp)");
}

// Racing-v0 is lockstep's own (TORCS, the book's, is not on our machines):
// there is nothing to replay it against (tests/test_racing.cpp checks it).
ReplayReport no_reference_replay(const EnvSpec& spec, const ColumnTable&, const VectorEnvOptions&,
                                 ThreadPool&, const ReplayTolerance&) {
  throw InputError(spec.id +
                   " has no golden transitions to replay: it is lockstep's own environment, "
                   "with TORCS's observation, action and reward (tests/test_racing.cpp)");
}

template <class Kernel>
Entry entry(EnvSpec spec, bool fast) {
  return {{std::move(spec), fast}, &make_env<Kernel>, &golden::replay<Kernel>};
}

EnvSpec spec(std::string id, Space obs, Space action, int limit, std::optional<double> threshold) {
  return {std::move(id), std::move(obs), std::move(action), limit, threshold};
}

const std::vector<Entry>& entries() {
  static const std::vector<Entry> table = [] {
    const Space cartpole_obs =
        Space::box({-4.8, -kInf, -CartPole::theta_threshold_radians * 2, -kInf},
                   {4.8, kInf, CartPole::theta_threshold_radians * 2, kInf}, Dtype::Float32);
    const Space mountain_obs = Space::box({-1.2, -0.07}, {0.6, 0.07}, Dtype::Float32);
    const Space pendulum_obs = Space::box({-1.0, -1.0, -8.0}, {1.0, 1.0, 8.0}, Dtype::Float32);
    const Space acrobot_obs = Space::box({-1.0, -1.0, -1.0, -1.0, -4 * kPi, -9 * kPi},
                                         {1.0, 1.0, 1.0, 1.0, 4 * kPi, 9 * kPi}, Dtype::Float32);
    const Space torque = Space::box({-2.0}, {2.0}, Dtype::Float32);
    std::vector<Entry> e;
    e.push_back(
        entry<CartPole>(spec("CartPole-v1", cartpole_obs, Space::discrete(2), 500, 475.0), true));
    e.push_back(
        entry<CartPole>(spec("CartPole-v0", cartpole_obs, Space::discrete(2), 200, 195.0), true));
    e.push_back(entry<MountainCar>(
        spec("MountainCar-v0", mountain_obs, Space::discrete(3), 200, -110.0), false));
    e.push_back(
        entry<MountainCarContinuous>(spec("MountainCarContinuous-v0", mountain_obs,
                                          Space::box({-1.0}, {1.0}, Dtype::Float32), 999, 90.0),
                                     false));
    e.push_back(
        entry<Pendulum>(spec("Pendulum-v1", pendulum_obs, torque, 200, std::nullopt), true));
    e.push_back(
        entry<Pendulum>(spec("Pendulum-v0", pendulum_obs, torque, 200, std::nullopt), true));
    e.push_back(
        entry<Acrobot>(spec("Acrobot-v1", acrobot_obs, Space::discrete(3), 500, -100.0), true));
    // Grid worlds: 48 cells, 4 moves, no time limit.
    const Space cells = Space::discrete(48), moves = Space::discrete(4);
    e.push_back(entry<CliffWalking>(spec("CliffWalking-v1", cells, moves, 0, std::nullopt), false));
    e.push_back(
        entry<BookCliffWalking>(spec("book/CliffWalking", cells, moves, 0, std::nullopt), false));
    e.push_back(entry<BookGridWorld>(spec("book/GridWorld", cells, moves, 0, std::nullopt), false));
    // MinAtar (github:kenjyoung/MinAtar): 10 x 10 x C grids of 0/1 bytes.
    // MinAtar itself has no time limit; 10000 steps, as Gym-MinAtar registers
    // them (a good Breakout player would otherwise never end an episode).
    // -v1 games are replayed with -v0's kernel: golden files log full actions.
    const auto grid = [](int channels) {
      const size_t n = static_cast<size_t>(minatar::kCells * channels);
      Space s = Space::box(std::vector<double>(n, 0.0), std::vector<double>(n, 1.0), Dtype::UInt8);
      s.shape = {10, 10, static_cast<size_t>(channels)};
      return s;
    };
    constexpr int kMinAtarLimit = 10000;
    using minatar::Breakout;
    using minatar::SpaceInvaders;
    e.push_back(
        {{spec("MinAtar/Breakout-v0", grid(4), Space::discrete(6), kMinAtarLimit, std::nullopt),
          false},
         &make_env<Breakout<false>>,
         &minatar::golden::replay<Breakout<false>>});
    e.push_back(
        {{spec("MinAtar/Breakout-v1", grid(4), Space::discrete(3), kMinAtarLimit, std::nullopt),
          false},
         &make_env<Breakout<true>>,
         &minatar::golden::replay<Breakout<false>>});
    e.push_back({{spec("MinAtar/SpaceInvaders-v0", grid(6), Space::discrete(6), kMinAtarLimit,
                       std::nullopt),
                  false},
                 &make_env<SpaceInvaders<false>>,
                 &minatar::golden::replay<SpaceInvaders<false>>});
    e.push_back({{spec("MinAtar/SpaceInvaders-v1", grid(6), Space::discrete(4), kMinAtarLimit,
                       std::nullopt),
                  false},
                 &make_env<SpaceInvaders<true>>,
                 &minatar::golden::replay<SpaceInvaders<false>>});
    // LunarLander (Box2D): Gymnasium's spaces, 1000 steps, reward threshold 200.
    const Space lander_obs = Space::box({-1.5, -1.5, -5.0, -5.0, -kPi, -5.0, -0.0, -0.0},
                                        {1.5, 1.5, 5.0, 5.0, kPi, 5.0, 1.0, 1.0}, Dtype::Float32);
    using box2d::LunarLander;
    e.push_back({{spec("LunarLander-v3", lander_obs, Space::discrete(4),
                       LunarLander<false>::kTimeLimit, 200.0),
                  false, true},
                 &make_env<LunarLander<false>>,
                 &no_golden_replay,
                 &lander_heuristic});
    e.push_back({{spec("LunarLanderContinuous-v3", lander_obs,
                       Space::box({-1.0, -1.0}, {1.0, 1.0}, Dtype::Float32),
                       LunarLander<true>::kTimeLimit, 200.0),
                  false, true},
                 &make_env<LunarLander<true>>,
                 &no_golden_replay,
                 &lander_heuristic_continuous});
    // Racing (Box2D): the book's TORCS task; observation bounds are the scaled
    // sensors' (range finders -1 off the track; speeds, spins and rpm unbounded).
    std::vector<double> racing_low(box2d::Racing::kObsDim, -kInf),
        racing_high(box2d::Racing::kObsDim, kInf);
    racing_low[0] = -1.0;
    racing_high[0] = 1.0;
    for (size_t k = 1; k <= 19; ++k) {
      racing_low[k] = -1.0;
      racing_high[k] = 1.0;
    }
    e.push_back({{spec("Racing-v0", Space::box(racing_low, racing_high, Dtype::Float32),
                       Space::box({-1.0, 0.0, 0.0}, {1.0, 1.0, 1.0}, Dtype::Float32),
                       box2d::Racing::kTimeLimit, std::nullopt),
                  false,
                  true,
                  {"laps", "distance_raced"}},
                 &make_env<box2d::Racing>,
                 &no_reference_replay,
                 &racing_heuristic});
    return e;
  }();
  return table;
}

const Entry& find_entry(std::string_view id) {
  for (const Entry& e : entries())
    if (e.info.spec.id == id) return e;
  std::string known;
  for (const Entry& e : entries()) known += (known.empty() ? "" : ", ") + e.info.spec.id;
  throw InputError("unknown env id '" + std::string(id) + "' (known: " + known + ")");
}

}  // namespace

const std::vector<EnvInfo>& registered_envs() {
  static const std::vector<EnvInfo> infos = [] {
    std::vector<EnvInfo> v;
    for (const Entry& e : entries()) v.push_back(e.info);
    return v;
  }();
  return infos;
}

const EnvInfo& find_env(std::string_view id) {
  return find_entry(id).info;
}

HeuristicPolicy find_heuristic(std::string_view id) {
  const Entry& e = find_entry(id);
  if (e.heuristic == nullptr) {
    std::string with;
    for (const Entry& other : entries())
      if (other.heuristic) with += (with.empty() ? "" : ", ") + other.info.spec.id;
    throw InputError("--policy heuristic: " + std::string(id) + " has no heuristic controller (" +
                     with + " have)");
  }
  return e.heuristic;
}

void act_heuristic(HeuristicPolicy heuristic, std::span<const float> observations, size_t n,
                   size_t obs_dim, size_t action_dim, std::span<int32_t> discrete,
                   std::span<float> continuous) {
  for (size_t i = 0; i < n; ++i)
    heuristic(&observations[i * obs_dim], discrete.empty() ? nullptr : &discrete[i],
              continuous.empty() ? nullptr : &continuous[i * action_dim]);
}

std::unique_ptr<VectorEnv> make_vector_env(std::string_view id, const VectorEnvOptions& options,
                                           ThreadPool& pool) {
  const Entry& e = find_entry(id);
  return e.make(e.info.spec, options, pool);
}

// Measured with `lockstep envcheck ... --physics fast` on the golden files:
// worst 16 ULP (Pendulum theta_dot) and 7.1e-15 absolute (Acrobot); Highway's
// sin/cos are within 3 ULP and the rest of the arithmetic is unchanged.
ReplayTolerance fast_physics_tolerance() {
  return {{16, 1e-14}, {1, 0}, {16, 1e-14}};
}

ReplayReport replay_transitions(std::string_view id, const ColumnTable& table,
                                const VectorEnvOptions& options, ThreadPool& pool,
                                const ReplayTolerance& tolerance) {
  const Entry& e = find_entry(id);
  return e.replay(e.info.spec, table, options, pool, tolerance);
}

}  // namespace lockstep::envs
