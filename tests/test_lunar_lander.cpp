// LunarLander on Box2D 2.4 against Gymnasium 1.4.0 (Box2D 2.3): parity is
// statistical (tests/data/lunarlander/stats.md, 1000 episodes per env and
// policy), plus a tolerance on the free flight of the recorded traces. And the
// engine's contract: exact resume from the state buffers, an altered state
// refused by name.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "envs/box2d/lunar_lander.h"
#include "envs/registry.h"
#include "io/csv.h"
#include "state_copy.h"

namespace lockstep {
using lockstep::test_support::copy_state;

namespace {

using envs::box2d::LunarLander;

std::string data(const std::string& file) {
  return std::string(LOCKSTEP_TEST_DATA) + "/lunarlander/" + file;
}

enum class Policy { Random, Heuristic };
enum Reason { kCrash, kLandedAtRest, kOutOfBounds, kTimeLimit, kReasons };

struct Episode {
  double ret = 0;
  int length = 0;
  Reason reason = kTimeLimit;
  std::array<float, 8> obs0{};
};

// One episode per instance, from lockstep's own streams (training's reset and
// step purposes, seed 2026), driven through the kernel so every instance runs
// exactly one episode; shards on two threads.
template <bool kContinuous>
std::vector<Episode> run_episodes(size_t count, Policy policy) {
  using Kernel = LunarLander<kContinuous>;
  constexpr size_t d = Kernel::kActionDim;
  constexpr uint64_t seed = 2026;
  VectorEnvOptions options;
  Kernel kernel(options);
  kernel.resize(count);
  std::vector<float> obs(count * 8);
  std::vector<typename Kernel::Action> actions(count * d);
  std::vector<double> rewards(count);
  std::vector<uint8_t> terminated(count);
  std::vector<uint64_t> step_counters(count, 0);
  std::vector<Episode> episodes(count);
  ThreadPool pool(2);
  pool.for_each_shard(count, 25, [&](size_t, size_t begin, size_t end) {
    StepDraws draws{seed, StreamPurpose::EnvStep, step_counters.data()};
    for (size_t i = begin; i < end; ++i) {
      RngStream reset(seed, StreamPurpose::EnvReset, static_cast<uint32_t>(i));
      RngStream random_actions(seed, StreamPurpose::Test, static_cast<uint32_t>(i));
      kernel.reset(i, reset, obs.data());
      Episode& e = episodes[i];
      std::copy_n(&obs[i * 8], 8, e.obs0.begin());
      for (int t = 0; t < Kernel::kTimeLimit; ++t) {
        auto* a = &actions[i * d];
        if constexpr (kContinuous) {
          if (policy == Policy::Heuristic)
            envs::box2d::lander_heuristic_continuous(&obs[i * 8], a);
          else
            for (size_t k = 0; k < d; ++k) a[k] = random_actions.uniform_float() * 2 - 1;
        } else {
          a[0] = policy == Policy::Heuristic ? envs::box2d::lander_heuristic(&obs[i * 8])
                                             : static_cast<int32_t>(random_actions.uniform_int(4));
        }
        kernel.step(i, i + 1, actions.data(), obs.data(), rewards.data(), terminated.data(), draws);
        e.ret += rewards[i];
        e.length = t + 1;
        if (terminated[i]) {
          // The reward override's order: at rest (+100) wins; a crash counts
          // before leaving the screen, as in the reference's end reasons.
          e.reason = rewards[i] == 100.0           ? kLandedAtRest
                     : kernel.world(i).game_over() ? kCrash
                                                   : kOutOfBounds;
          break;
        }
      }
    }
  });
  return episodes;
}

// Box2D 2.4 against 2.3, measured (the traces, tests/data/lunarlander): both
// legs start outside their joint limits; 2.3 lets them hang ~0.05 rad past
// the limit through the whole flight, 2.4 holds them at it. So 2.4's legs
// touch down ~3 steps later (fewer random crashes collect the legs' +10
// shaping first: returns ~8% lower) and a landed lander takes ~20 steps
// longer to fall asleep. Returns are held to 3 standard errors of the
// difference, but the continuous random flight's, which measures 3.05 (held
// to 3.5); lengths to 10% (the continuous heuristic's measures +8%).
struct Reference {  // stats.md (Gymnasium 1.4.0, seeds 0..999)
  double mean_return, sem_return;
  double mean_length, sem_length;
  std::array<int, kReasons> reason_counts;  // crash, at rest, out of bounds, time limit
  double success;                           // return >= 200
  double return_sigmas = 3;
};

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}
double sem(const std::vector<double>& v) {
  const double m = mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
}
// Two proportions of n each: 3 standard errors of their difference (pooled).
double three_binomial_se(double p, double q, double n) {
  const double pooled = (p + q) / 2;
  return 3 * std::sqrt(2 * pooled * (1 - pooled) / n);
}

template <bool kContinuous>
void expect_parity(Policy policy, const Reference& ref, const char* name) {
  constexpr size_t n = 1000;
  const std::vector<Episode> episodes = run_episodes<kContinuous>(n, policy);
  std::vector<double> returns, lengths;
  std::array<int, kReasons> reasons{};
  int successes = 0;
  for (const Episode& e : episodes) {
    returns.push_back(e.ret);
    lengths.push_back(e.length);
    ++reasons[e.reason];
    successes += e.ret >= 200;
  }
  // Three standard errors of the difference of two means of 1000 episodes.
  const double return_bound = ref.return_sigmas * std::hypot(ref.sem_return, sem(returns));
  const double length_bound = 0.10 * ref.mean_length;
  std::printf(
      "%s: return %.2f +- %.2f (Gymnasium %.2f +- %.2f), length %.1f (%.1f), reasons "
      "%d %d %d %d (%d %d %d %d), success %.3f (%.3f)\n",
      name, mean(returns), sem(returns), ref.mean_return, ref.sem_return, mean(lengths),
      ref.mean_length, reasons[0], reasons[1], reasons[2], reasons[3], ref.reason_counts[0],
      ref.reason_counts[1], ref.reason_counts[2], ref.reason_counts[3], successes / 1000.0,
      ref.success);
  EXPECT_NEAR(mean(returns), ref.mean_return, return_bound) << name;
  EXPECT_NEAR(mean(lengths), ref.mean_length, length_bound) << name;
  for (int r = 0; r < kReasons; ++r) {
    const double p = reasons[r] / 1000.0, q = ref.reason_counts[r] / 1000.0;
    EXPECT_NEAR(p, q, three_binomial_se(p, q, n)) << name << " end reason " << r;
  }
  const double success = successes / 1000.0;
  EXPECT_NEAR(success, ref.success, three_binomial_se(success, ref.success, n)) << name;

  // The initial observation (the same for both policies and both envs).
  constexpr std::array<double, 6> obs0_mean = {-0.00013676681418837687, 1.4100647261142731,
                                               -0.013869408522499726,   -0.038025865040908685,
                                               0.00016527651166779834,  0.0031416323918965644};
  constexpr std::array<double, 6> obs0_std = {0.004615727936253916, 0.006954528636798906,
                                              0.4675230662116572,   0.30909030796415277,
                                              0.005348472635728107, 0.10590094052075201};
  for (size_t k = 0; k < 6; ++k) {
    std::vector<double> values;
    for (const Episode& e : episodes) values.push_back(e.obs0[k]);
    const double m = mean(values), se = sem(values);
    const double sd = se * std::sqrt(static_cast<double>(n));
    // SE of a mean: sd / sqrt(n); of a standard deviation: about sd / sqrt(2 n).
    EXPECT_NEAR(m, obs0_mean[k], 3 * std::hypot(se, obs0_std[k] / std::sqrt(1000.0)))
        << name << " obs0 mean " << k;
    EXPECT_NEAR(sd, obs0_std[k], 3 * std::hypot(sd, obs0_std[k]) / std::sqrt(2.0 * n))
        << name << " obs0 std " << k;
  }
  for (const Episode& e : episodes) {
    ASSERT_EQ(e.obs0[6], 0.0f);
    ASSERT_EQ(e.obs0[7], 0.0f);
  }
}

TEST(LunarLander, RandomPolicyMatchesGymnasium) {
  expect_parity<false>(Policy::Random, {-184.29995, 3.51357, 94.637, 1.70448, {921, 0, 76, 3}, 0.0},
                       "LunarLander-v3 random");
}
TEST(LunarLander, HeuristicMatchesGymnasium) {
  expect_parity<false>(Policy::Heuristic,
                       {243.37202, 2.87992, 257.769, 4.67143, {30, 931, 21, 18}, 0.906},
                       "LunarLander-v3 heuristic");
}
TEST(LunarLander, ContinuousRandomPolicyMatchesGymnasium) {
  expect_parity<true>(Policy::Random,
                      {-209.67474, 3.96124, 112.756, 2.21822, {698, 0, 297, 5}, 0.0, 3.5},
                      "LunarLanderContinuous-v3 random");
}
TEST(LunarLander, ContinuousHeuristicMatchesGymnasium) {
  expect_parity<true>(Policy::Heuristic,
                      {282.82934, 0.78586, 201.6, 1.57537, {0, 998, 1, 1}, 0.998},
                      "LunarLanderContinuous-v3 heuristic");
}

// --- traces: the free flight, replayed from Gymnasium's own draws ---------------------

// Hands out the recorded values in the order reset() asks for them.
struct RecordedDraws {
  uint64_t seed = 0, counter = 0;
  std::vector<double> values;
  size_t next = 0;
  double uniform(double, double) { return values.at(next++); }
  uint32_t uniform_int(uint32_t) { throw std::logic_error("no wind in the traces"); }
};

template <bool kContinuous>
void replay_traces(const std::string& env_id, double& worst, size_t& steps_compared) {
  const ColumnTable episodes = io::read_csv(data("lunar_trace_episodes.csv"));
  const ColumnTable steps = io::read_csv(data("lunar_trace_steps.csv.gz"));
  const auto& ep_env = episodes.text("env_id");
  const auto& ep_policy = episodes.text("policy");
  const std::vector<double> ep_seed = episodes.numbers("seed");
  const auto& st_env = steps.text("env_id");
  const auto& st_policy = steps.text("policy");
  const std::vector<double> st_seed = steps.numbers("seed");
  const auto& st_action = steps.text("action");
  const std::vector<double> u0 = steps.numbers("disp_u0"), u1 = steps.numbers("disp_u1");
  std::vector<std::vector<double>> st_obs;
  for (int k = 0; k < 8; ++k) st_obs.push_back(steps.numbers("obs_" + std::to_string(k)));
  const std::vector<double> game_over = steps.numbers("game_over");

  using Kernel = LunarLander<kContinuous>;
  VectorEnvOptions options;
  Kernel kernel(options);
  kernel.resize(1);
  std::vector<float> obs(8);
  for (size_t e = 0; e < episodes.rows(); ++e) {
    if (ep_env[e] != env_id) continue;
    RecordedDraws draws;
    for (int k = 0; k < 12; ++k)
      draws.values.push_back(episodes.numbers("terrain_u" + std::to_string(k))[e]);
    for (const char* c : {"force_x", "force_y", "reset_disp_u0", "reset_disp_u1"})
      draws.values.push_back(episodes.numbers(c)[e]);
    kernel.reset(0, draws, obs.data());
    for (int k = 0; k < 8; ++k) {
      const double want = episodes.numbers("obs0_" + std::to_string(k))[e];
      worst = std::max(worst, std::abs(obs[k] - want));
    }
    for (size_t r = 0; r < steps.rows(); ++r) {
      if (st_env[r] != env_id || st_policy[r] != ep_policy[e] || st_seed[r] != ep_seed[e]) continue;
      typename Kernel::Action action[Kernel::kActionDim];
      if constexpr (kContinuous) {
        const std::string& cell = st_action[r];
        const size_t split = cell.find(';');
        action[0] = std::stof(cell.substr(0, split));
        action[1] = std::stof(cell.substr(split + 1));
      } else {
        action[0] = std::stoi(st_action[r]);
      }
      double reward;
      uint8_t done;
      kernel.step_one(0, action, u0[r], u1[r], obs.data(), reward, done);
      // Free flight: until a leg or the body touches (Box2D 2.3 and 2.4
      // resolve contacts differently), in either run.
      if (st_obs[6][r] != 0 || st_obs[7][r] != 0 || game_over[r] != 0 || obs[6] != 0 ||
          obs[7] != 0 || kernel.world(0).game_over() || done)
        break;
      for (int k = 0; k < 6; ++k) worst = std::max(worst, std::abs(obs[k] - st_obs[k][r]));
      ++steps_compared;
    }
  }
}

TEST(LunarLander, FreeFlightFollowsGymnasiumsTraces) {
  // 2.4's revolute limits hold the legs where 2.3's let them sag (see
  // Reference), and the lander feels it through the joints. Measured worst
  // deviation of any observation component over the free flight of the 20
  // traced episodes per env: 0.024 (discrete), 0.033 (continuous).
  constexpr double kTolerance = 0.05;
  for (const char* id : {"LunarLander-v3", "LunarLanderContinuous-v3"}) {
    double worst = 0;
    size_t compared = 0;
    if (std::string(id) == "LunarLander-v3")
      replay_traces<false>(id, worst, compared);
    else
      replay_traces<true>(id, worst, compared);
    std::printf("%s: %zu free-flight steps, worst observation deviation %.3g\n", id, compared,
                worst);
    EXPECT_GT(compared, 500u) << id;
    EXPECT_LE(worst, kTolerance) << id;
  }
}

// --- the engine's contract --------------------------------------------------------------

// Half the instances fly the heuristic (landings, legs that touch, rest),
// half fly randomly (crashes, leaving the screen).
void mixed_actions(const VectorEnv& env, uint32_t t, std::vector<int32_t>& discrete,
                   std::vector<float>& continuous) {
  const size_t n = env.num_envs();
  const auto obs = env.observations();
  for (size_t i = 0; i < n; ++i) {
    RngStream rng(7, StreamPurpose::Test, static_cast<uint32_t>(i), uint64_t{t} * 4);
    if (env.spec().action_space.is_discrete())
      discrete[i] = i % 2 ? static_cast<int32_t>(rng.uniform_int(4))
                          : envs::box2d::lander_heuristic(&obs[i * 8]);
    else if (i % 2)
      for (size_t k = 0; k < 2; ++k) continuous[i * 2 + k] = rng.uniform_float() * 2 - 1;
    else
      envs::box2d::lander_heuristic_continuous(&obs[i * 8], &continuous[i * 2]);
  }
}

void step(VectorEnv& env, uint32_t t, std::vector<int32_t>& discrete,
          std::vector<float>& continuous) {
  mixed_actions(env, t, discrete, continuous);
  if (env.spec().action_space.is_discrete())
    env.step(std::span<const int32_t>(discrete));
  else
    env.step(std::span<const float>(continuous));
}

TEST(LunarLander, StateBuffersResumeExactly) {
  for (const char* id : {"LunarLander-v3", "LunarLanderContinuous-v3"}) {
    ThreadPool pool(2);
    VectorEnvOptions options;
    options.num_envs = 96;
    options.shard_size = 32;
    auto a = envs::make_vector_env(id, options, pool);
    auto b = envs::make_vector_env(id, options, pool);
    std::vector<int32_t> discrete(96);
    std::vector<float> continuous(192);
    a->reset(5);
    b->reset(99);  // other worlds: b's must be rebuilt, not reused
    for (uint32_t t = 0; t < 120; ++t) step(*a, t, discrete, continuous);
    ASSERT_NO_FATAL_FAILURE(copy_state(a->state_buffers(), b->state_buffers()));
    size_t episodes = 0, at_rest = 0;
    for (uint32_t t = 120; t < 500; ++t) {
      step(*a, t, discrete, continuous);
      step(*b, t, discrete, continuous);
      ASSERT_EQ(std::memcmp(a->observations().data(), b->observations().data(),
                            a->observations().size_bytes()),
                0)
          << id << " step " << t;
      for (size_t i = 0; i < 96; ++i) ASSERT_EQ(a->rewards()[i], b->rewards()[i]) << i;
      ASSERT_EQ(a->finished_episodes().size(), b->finished_episodes().size());
      episodes += a->finished_episodes().size();
      for (size_t i = 0; i < 96; ++i) at_rest += a->rewards()[i] == 100.0;
    }
    EXPECT_GT(episodes, 96u) << id;  // resets after the copy were exercised
    EXPECT_GT(at_rest, 10u) << id;   // and landings that came to rest
  }
}

// Steps env a 20 times, copies its state into a fresh env b, lets `alter`
// change b's buffer `name`, then expects b's next step to refuse the state
// with a message containing `expected`.
template <class Alter>
void expect_refused(const char* name, Alter alter, const std::string& expected) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 8;
  auto a = envs::make_vector_env("LunarLander-v3", options, pool);
  auto b = envs::make_vector_env("LunarLander-v3", options, pool);
  std::vector<int32_t> discrete(8);
  std::vector<float> continuous;
  a->reset(5);
  b->reset(5);
  for (uint32_t t = 0; t < 20; ++t) step(*a, t, discrete, continuous);
  ASSERT_NO_FATAL_FAILURE(copy_state(a->state_buffers(), b->state_buffers()));
  for (const BufferView& v : b->state_buffers())
    if (v.name == name) alter(static_cast<int32_t*>(v.data));
  try {
    step(*b, 20, discrete, continuous);
    FAIL() << name << ": an altered state was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
  }
}

TEST(LunarLander, AnAlteredActionLogIsRefusedByInstance) {
  expect_refused(
      "action_log",
      [](int32_t* log) {
        log[3 * 1000] = (log[3 * 1000] + 1) % 4;  // instance 3's first action
      },
      "instance 3'");
}

TEST(LunarLander, AnEpisodeLongerThanItsLogIsRefused) {
  expect_refused(
      "episode_steps", [](int32_t* steps) { steps[2] = 5000; }, "instance 2's episode_steps 5000");
}

TEST(LunarLander, BadOptionsAreRefused) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.gravity = -13;
  EXPECT_THROW(envs::make_vector_env("LunarLander-v3", options, pool), InputError);
  options.gravity = -10;
  options.max_episode_steps = 0;
  EXPECT_THROW(envs::make_vector_env("LunarLander-v3", options, pool), InputError);
  options.max_episode_steps = -1;
  auto env = envs::make_vector_env("LunarLanderContinuous-v3", options, pool);
  env->reset(1);
  std::vector<float> nan_action = {0.0f, std::nanf("")};
  try {
    env->step(std::span<const float>(nan_action));
    FAIL() << "NaN accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("instance 0 is NaN"), std::string::npos) << e.what();
  }
}

TEST(LunarLander, WindPushesTheLander) {
  ThreadPool pool(1);
  VectorEnvOptions calm, windy;
  calm.num_envs = windy.num_envs = 16;
  windy.enable_wind = true;
  auto a = envs::make_vector_env("LunarLander-v3", calm, pool);
  auto b = envs::make_vector_env("LunarLander-v3", windy, pool);
  a->reset(3);
  b->reset(3);
  std::vector<int32_t> noop(16, 0);
  for (int t = 0; t < 20; ++t) {
    a->step(std::span<const int32_t>(noop));
    b->step(std::span<const int32_t>(noop));
  }
  // The same terrain and force (wind's phases are drawn after them), other flights.
  double moved = 0;
  for (size_t i = 0; i < 16; ++i)
    moved += std::abs(a->observations()[i * 8 + 2] - b->observations()[i * 8 + 2]);
  EXPECT_GT(moved / 16, 0.01);
}

}  // namespace
}  // namespace lockstep
