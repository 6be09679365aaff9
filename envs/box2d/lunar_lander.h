#pragma once
// LunarLander-v3 and LunarLanderContinuous-v3 (gymnasium/envs/box2d/lunar_lander.py,
// Gymnasium 1.4.0) on Debian's Box2D 2.4. The rules a port gets wrong are in
// ../shared/golden/lunarlander/NOTES.md; this file keeps to them: reset ends
// with a full step(0) that sets prev_shaping, two dispersion draws on every
// step (no-op included), the terminal +-100 replaces the step's reward and
// at-rest wins over a crash. Gymnasium runs Box2D 2.3, so parity with it is
// statistical (tests/test_lunar_lander.cpp), not bitwise.
//
// Each instance owns a b2World (lander_world.h), stepped by the thread that
// runs its shard. Box2D has no snapshot, and a world's solver keeps warm-
// starting impulses that positions and velocities do not capture, so a
// checkpoint keeps instead what makes a world: the episode's reset stream
// position, its step stream position and the actions since the reset (at
// most the time limit's). After a load the kernel sees that a world does not
// belong to its state (the running `history` key differs) and re-simulates
// the episode, then checks the result against the checkpointed lander pose.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <numbers>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/error.h"
#include "engine/memory.h"
#include "engine/rng.h"
#include "engine/soa_array.h"
#include "engine/soa_env.h"
#include "engine/vector_env.h"
#include "envs/box2d/lander_world.h"

namespace lockstep::envs::box2d {

// Gymnasium's heuristic controller (lunar_lander.py's heuristic()), for eval
// and export (`--policy heuristic`) and the parity tests.
struct LanderHeuristicTargets {
  double angle_todo, hover_todo;
};
inline LanderHeuristicTargets lander_heuristic_targets(const float* s) {
  double angle_targ = s[0] * 0.5 + s[2] * 1.0;      // point towards the centre
  angle_targ = std::clamp(angle_targ, -0.4, 0.4);   // more than 22 degrees is bad
  const double hover_targ = 0.55 * std::abs(s[0]);  // higher when further out
  double angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0;
  double hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5;
  if (s[6] != 0 || s[7] != 0) {  // legs touch: only slow the fall
    angle_todo = 0;
    hover_todo = -s[3] * 0.5;
  }
  return {angle_todo, hover_todo};
}
inline int32_t lander_heuristic(const float* s) {
  const LanderHeuristicTargets t = lander_heuristic_targets(s);
  if (t.hover_todo > std::abs(t.angle_todo) && t.hover_todo > 0.05) return 2;
  if (t.angle_todo < -0.05) return 3;
  if (t.angle_todo > 0.05) return 1;
  return 0;
}
inline void lander_heuristic_continuous(const float* s, float* action) {
  const LanderHeuristicTargets t = lander_heuristic_targets(s);
  action[0] = static_cast<float>(std::clamp(t.hover_todo * 20 - 1, -1.0, 1.0));
  action[1] = static_cast<float>(std::clamp(-t.angle_todo * 20, -1.0, 1.0));
}

template <bool kContinuous>
struct LunarLander {
  using Action = std::conditional_t<kContinuous, float, int32_t>;
  static constexpr bool kStepDraws = true;
  static constexpr size_t kObsDim = 8;
  static constexpr size_t kActionDim = kContinuous ? 2 : 1;
  static constexpr int32_t kNumActions = 4;  // noop, left engine, main engine, right engine
  static constexpr int kTimeLimit = 1000;    // the spec's, and the action log's default length
  // numpy's integers(-9999, 9999): the wind's phases.
  static constexpr int kWindPhases = 9999;

  // Options (Gymnasium's constructor arguments).
  double gravity;
  bool enable_wind;
  double wind_power, turbulence_power;
  StreamPurpose reset_purpose;
  size_t log_length;  // actions an episode can hold: the time limit

  // The state a checkpoint keeps.
  SoaArray<double> prev_shaping;
  SoaArray<int64_t> wind_idx, torque_idx;
  SoaArray<int32_t> episode_steps;
  SoaArray<uint64_t> episode_reset_counter;  // reset stream position at this episode's reset
  SoaArray<uint64_t> episode_step_counter;   // step stream position at its first step
  SoaArray<uint64_t> history;                // running key of (seed, streams, actions)
  SoaArray<float> lander_pose;               // [N][6]: x, y, angle, vx, vy, omega (Box2D's)
  SoaArray<Action> action_log;               // [N][log_length][kActionDim]

  // Not state: the worlds, and which history each world is at.
  std::vector<std::unique_ptr<LanderWorld>> worlds;
  std::vector<uint64_t> world_history;
  SoaArray<uint64_t> replay_counter;  // step stream positions while re-simulating

  explicit LunarLander(const VectorEnvOptions& o)
      : gravity(o.gravity),
        enable_wind(o.enable_wind),
        wind_power(o.wind_power),
        turbulence_power(o.turbulence_power),
        reset_purpose(o.reset_purpose) {
    if (!(gravity > -12.0 && gravity < 0.0))
      throw InputError("env.gravity must be in (-12, 0) (Gymnasium's LunarLander), got " +
                       std::to_string(gravity));
    if (!std::isfinite(wind_power) || !std::isfinite(turbulence_power))
      throw InputError("env.wind_power and env.turbulence_power must be finite");
    if (o.max_episode_steps == 0)
      throw InputError(
          "LunarLander needs a time limit (env.max_episode_steps > 0): a checkpoint keeps the "
          "actions since each episode's reset, at most that many");
    log_length = o.max_episode_steps > 0 ? static_cast<size_t>(o.max_episode_steps) : kTimeLimit;
    initialise_box2d_once();
  }

  void resize(size_t n) {
    // A world's Box2D heap besides the object itself: its block allocator's
    // chunks and broad-phase buffers, about 8 chunks of 16 KiB (an estimate).
    constexpr long double kWorldHeap = 128 * 1024;
    MemoryBudget()
        .add("the action logs", {static_cast<long double>(n), static_cast<long double>(log_length),
                                 kActionDim, sizeof(Action)})
        .add("the Box2D worlds", {static_cast<long double>(n), sizeof(LanderWorld) + kWorldHeap})
        .check("LunarLander with " + std::to_string(n) + " instances and a " +
               std::to_string(log_length) + "-step time limit");
    prev_shaping.assign(n, 0.0);
    wind_idx.assign(n, 0);
    torque_idx.assign(n, 0);
    episode_steps.assign(n, 0);
    for (auto* v : {&episode_reset_counter, &episode_step_counter, &history, &replay_counter})
      v->assign(n, 0);
    lander_pose.assign(n * 6, 0.0f);
    action_log.assign(n * log_length * kActionDim, Action{});
    worlds.clear();
    for (size_t i = 0; i < n; ++i) worlds.push_back(std::make_unique<LanderWorld>());
    world_history.assign(n, 0);
  }

  template <class V>
  void visit_state(V&& visit) {
    visit("prev_shaping", prev_shaping);
    visit("wind_idx", wind_idx);
    visit("torque_idx", torque_idx);
    visit("episode_steps", episode_steps);
    visit("episode_reset_counter", episode_reset_counter);
    visit("episode_step_counter", episode_step_counter);
    visit("history", history);
    visit("lander_pose", lander_pose);
    visit("action_log", action_log);
  }

  // Gymnasium's reset: 12 terrain heights, the initial force, (with wind) the
  // two wind phases, then step(0) with its two dispersion draws. Rng is the
  // instance's reset stream, or a source of recorded draws in the trace test.
  template <class Rng>
  void reset(size_t i, Rng& rng, float* obs) {
    episode_reset_counter[i] = rng.counter;
    history[i] = world_history[i] = start_key(rng.seed, i, rng.counter);
    std::array<double, CHUNKS + 1> heights;
    for (double& h : heights) h = rng.uniform(0.0, H / 2);
    const double fx = rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
    const double fy = rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM);
    if (enable_wind) {
      wind_idx[i] = static_cast<int64_t>(rng.uniform_int(2 * kWindPhases)) - kWindPhases;
      torque_idx[i] = static_cast<int64_t>(rng.uniform_int(2 * kWindPhases)) - kWindPhases;
    }
    worlds[i]->build(heights, fx, fy, gravity);
    const double d0 = rng.uniform(-1.0, 1.0) / SCALE, d1 = rng.uniform(-1.0, 1.0) / SCALE;
    const LanderReadout r = advance(i, EngineCommand{}, d0, d1);
    // step(0)'s reward is dropped and its termination not checked, but it sets prev_shaping.
    prev_shaping[i] = shaping(r.state);
    observe(i, r, obs);
    episode_steps[i] = 0;
  }

  void step(size_t begin, size_t end, const Action* actions, float* obs, double* reward,
            uint8_t* terminated, StepDraws& draws) {
    for (size_t i = begin; i < end; ++i) {
      if (history[i] != world_history[i] || !worlds[i]->built()) rebuild(i, draws, obs);
      if (episode_steps[i] == 0) episode_step_counter[i] = draws.counter[i];
      const double d0 = draws.uniform(i, -1.0, 1.0), d1 = draws.uniform(i, -1.0, 1.0);
      step_one(i, &actions[i * kActionDim], d0, d1, obs, reward[i], terminated[i]);
    }
  }

  // One step of instance i with the raw dispersion draws (uniform(-1, 1)).
  void step_one(size_t i, const Action* action, double u0, double u1, float* obs, double& reward,
                uint8_t& terminated) {
    const size_t t = static_cast<size_t>(episode_steps[i]);
    if (t >= log_length)
      throw InputError("LunarLander: instance " + std::to_string(i) +
                       " stepped past its time limit's action log");
    Action* logged = &action_log[(i * log_length + t) * kActionDim];
    uint64_t key = history[i];
    for (size_t k = 0; k < kActionDim; ++k) {
      logged[k] = action[k];
      key = splitmix64_mix(key ^ action_bits(action[k]));
    }
    history[i] = key;

    const EngineCommand engines = command(action);
    const LanderReadout r = advance(i, engines, u0 / SCALE, u1 / SCALE);
    const double now = shaping(r.state);
    double step_reward = now - prev_shaping[i];
    prev_shaping[i] = now;
    step_reward -= engines.m_power * 0.30;  // fuel: about -30 for a heuristic landing
    step_reward -= engines.s_power * 0.03;
    bool done = false;
    if (r.game_over || std::abs(r.state[0]) >= 1.0) {
      done = true;
      step_reward = -100;
    }
    if (!r.awake) {  // at rest: wins over a crash in the same step
      done = true;
      step_reward = +100;
    }
    reward = step_reward;
    terminated = done;
    observe(i, r, obs);
    episode_steps[i] = static_cast<int32_t>(t + 1);
    world_history[i] = key;
  }

  const LanderWorld& world(size_t i) const { return *worlds[i]; }
  void draw_scene(size_t i, Scene& scene) const { worlds[i]->draw(scene); }

 private:
  LanderReadout advance(size_t i, const EngineCommand& engines, double d0, double d1) {
    LanderWorld& w = *worlds[i];
    if (enable_wind && !w.legs_touch()) {
      // tanh(sin(2 k x) + sin(pi k x)), k = 0.01: never periodic.
      const auto wave = [](int64_t x) {
        const double phase = static_cast<double>(x);
        return std::tanh(std::sin(0.02 * phase) + std::sin(std::numbers::pi * 0.01 * phase));
      };
      const double wind_mag = wave(wind_idx[i]++) * wind_power;
      const double torque_mag = wave(torque_idx[i]++) * turbulence_power;
      w.apply_wind(wind_mag, torque_mag);
    }
    return w.step(engines, d0, d1);
  }

  static EngineCommand command(const Action* action) {
    EngineCommand e;
    if constexpr (kContinuous) {
      // np.clip(action, -1, +1).astype(np.float32), then float32 arithmetic.
      const float main = std::clamp(action[0], -1.0f, 1.0f);
      const float lateral = std::clamp(action[1], -1.0f, 1.0f);
      if (main > 0.0f) e.m_power = (std::clamp(main, 0.0f, 1.0f) + 1.0f) * 0.5f;  // 0.5..1
      if (std::abs(lateral) > 0.5f) {
        e.direction = lateral > 0 ? 1.0 : -1.0;
        e.s_power = std::clamp(std::abs(lateral), 0.5f, 1.0f);
      }
    } else {
      if (action[0] == 2) e.m_power = 1.0;
      if (action[0] == 1 || action[0] == 3) {
        e.direction = action[0] - 2;  // 1: left engine pushes right (-1), 3: +1
        e.s_power = 1.0;
      }
    }
    return e;
  }

  // Ten points per leg touching: losing contact after landing costs them back.
  static double shaping(const std::array<double, 8>& s) {
    return -100 * std::sqrt(s[0] * s[0] + s[1] * s[1]) -
           100 * std::sqrt(s[2] * s[2] + s[3] * s[3]) - 100 * std::abs(s[4]) + 10 * s[6] +
           10 * s[7];
  }

  void observe(size_t i, const LanderReadout& r, float* obs) {
    for (size_t k = 0; k < kObsDim; ++k) obs[i * kObsDim + k] = static_cast<float>(r.state[k]);
    const std::array<float, 6> pose = worlds[i]->lander_pose();
    std::copy(pose.begin(), pose.end(), &lander_pose[i * 6]);
  }

  static uint64_t action_bits(Action a) {
    if constexpr (kContinuous) {
      uint32_t bits;
      std::memcpy(&bits, &a, sizeof bits);
      return bits;
    } else {
      return static_cast<uint32_t>(a);
    }
  }
  static uint64_t start_key(uint64_t seed, size_t i, uint64_t counter) {
    // Never 0: that marks a world not yet built.
    return splitmix64_mix(splitmix64_mix(splitmix64_mix(seed) ^ i) ^ counter) | 1;
  }

  // Re-simulates instance i's episode from the checkpointed streams and
  // actions, into a new world, and checks it arrives where the state says.
  void rebuild(size_t i, StepDraws& draws, float* obs) {
    const uint64_t target_history = history[i];
    const uint64_t target_counter = draws.counter[i];
    const int32_t steps = episode_steps[i];
    if (steps < 0 || static_cast<size_t>(steps) > log_length)
      throw InputError("LunarLander: instance " + std::to_string(i) + "'s episode_steps " +
                       std::to_string(steps) + " is outside its action log (0.." +
                       std::to_string(log_length) + ")");
    const double target_shaping = prev_shaping[i];
    std::array<float, 6> target_pose;
    std::copy(&lander_pose[i * 6], &lander_pose[i * 6] + 6, target_pose.begin());

    RngStream rng(draws.seed, reset_purpose, static_cast<uint32_t>(i), episode_reset_counter[i]);
    reset(i, rng, obs);
    StepDraws replay = draws;
    replay_counter[i] = episode_step_counter[i];
    replay.counter = replay_counter.data();
    for (int32_t t = 0; t < steps; ++t) {
      Action action[kActionDim];
      std::copy_n(&action_log[(i * log_length + static_cast<size_t>(t)) * kActionDim], kActionDim,
                  action);
      const double d0 = replay.uniform(i, -1.0, 1.0), d1 = replay.uniform(i, -1.0, 1.0);
      double reward;
      uint8_t done;
      step_one(i, action, d0, d1, obs, reward, done);
    }
    const bool same_pose = std::equal(target_pose.begin(), target_pose.end(), &lander_pose[i * 6],
                                      [](float a, float b) { return std::memcmp(&a, &b, 4) == 0; });
    if (history[i] != target_history || (steps > 0 && replay_counter[i] != target_counter) ||
        std::memcmp(&prev_shaping[i], &target_shaping, sizeof target_shaping) != 0 || !same_pose)
      throw InputError("LunarLander: instance " + std::to_string(i) +
                       "'s world could not be rebuilt from the loaded state (its action log, "
                       "stream positions and lander pose disagree)");
  }
};

}  // namespace lockstep::envs::box2d
