// VectorEnv semantics: determinism over threads and shard sizes, time limit,
// same-step auto-reset, episode statistics, reset distributions, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "cli/bench_env.h"
#include "engine/digest.h"
#include "engine/error.h"
#include "engine/soa_env.h"
#include "envs/cartpole.h"
#include "envs/registry.h"

using namespace lockstep;

namespace {

Digest128 state_digest(VectorEnv& env) {
  Hasher h;
  for (const BufferView& b : env.state_buffers()) h.update(b.data, b.count * dtype_size(b.dtype));
  return h.finish();
}

}  // namespace

TEST(VectorEnv, BenchDigestIdenticalForAnyThreadsAndShardSize) {
  for (const envs::EnvInfo& info : envs::registered_envs()) {
    for (Physics physics : {Physics::Exact, Physics::Fast}) {
      if (physics == Physics::Fast && !info.has_fast_physics) continue;
      cli::BenchEnvConfig config;
      config.env_id = info.spec.id;
      // Not a multiple of the shard sizes: ragged last shard. Long enough for
      // every env to finish episodes (Box2D's: fewer, costlier steps).
      config.num_envs = info.box2d_worlds ? 300 : 1000;
      config.steps = info.box2d_worlds ? 150 : 300;
      config.seed = 11;
      config.physics = physics;
      Digest128 reference;
      bool first = true;
      for (int threads : {1, 2, 3, 4}) {
        for (size_t shard : {size_t{64}, size_t{256}, config.num_envs}) {
          config.threads = threads;
          config.shard_size = shard;
          const cli::BenchEnvResult r = cli::run_bench_env(config);
          if (first) reference = r.digest;
          first = false;
          EXPECT_EQ(r.digest, reference)
              << info.spec.id << " threads " << threads << " shard " << shard;
        }
      }
      // And the digest does depend on the seed (it is not a constant).
      config.seed = 12;
      EXPECT_NE(cli::run_bench_env(config).digest, reference) << info.spec.id;
    }
  }
}

TEST(VectorEnv, FastPhysicsIsADifferentComputation) {
  // Over many steps the fast mode's last bits change the trajectories, so its
  // digest differs from the exact one: the flag really switches the code.
  // Not CartPole: its small-angle polynomial differs from glibc by at most
  // 2 ULP in 0.2-0.5% of inputs (Math.SmallAngleSinCosWithinTwoUlp), and no
  // such difference has been seen to survive the step's roundings.
  for (const char* id : {"Pendulum-v1", "Acrobot-v1"}) {
    const envs::EnvInfo& info = envs::find_env(id);
    cli::BenchEnvConfig config;
    config.env_id = info.spec.id;
    config.num_envs = 512;
    config.steps = 400;
    config.threads = 2;
    const Digest128 exact = cli::run_bench_env(config).digest;
    config.physics = Physics::Fast;
    EXPECT_NE(cli::run_bench_env(config).digest, exact) << info.spec.id;
  }
}

TEST(VectorEnv, TimeLimitTruncatesAndAutoResetKeepsFinalObservation) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 8;
  options.shard_size = 3;
  auto env = envs::make_vector_env("Pendulum-v1", options, pool);  // never terminates
  env->reset(5);
  const std::vector<float> zero(8, 0.0f);
  std::vector<float> before_last(8 * 3);
  double returns[8] = {};
  for (int t = 1; t <= 200; ++t) {
    if (t == 200)
      std::copy(env->observations().begin(), env->observations().end(), before_last.begin());
    env->step(std::span<const float>(zero));
    for (size_t i = 0; i < 8; ++i) {
      returns[i] += env->rewards()[i];
      EXPECT_EQ(env->terminated()[i], 0);
      EXPECT_EQ(env->truncated()[i], t == 200 ? 1 : 0) << t;
    }
    EXPECT_EQ(env->finished_episodes().size(), t == 200 ? 8u : 0u);
  }
  // Every instance ended at once; records in instance order with the sums.
  for (size_t i = 0; i < 8; ++i) {
    const EpisodeEnd& e = env->finished_episodes()[i];
    EXPECT_EQ(e.instance, i);
    EXPECT_EQ(e.length, 200);
    EXPECT_FALSE(e.terminated);
    EXPECT_EQ(e.episode_return, returns[i]);
    // The final observation is the step's result, not the reset one.
    const float* final_obs = &env->final_observations()[3 * i];
    const float* new_obs = &env->observations()[3 * i];
    EXPECT_NE(final_obs[2], new_obs[2]);
    // New episode starts within the reset bounds: |theta_dot| <= 1.
    EXPECT_LE(std::fabs(new_obs[2]), 1.0f);
  }
}

TEST(VectorEnv, TerminationResetsOnlyThatInstance) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 4;
  auto env = envs::make_vector_env("CartPole-v1", options, pool);
  env->reset(3);
  const std::vector<int32_t> push_right(4, 1);
  int steps = 0;
  while (env->finished_episodes().empty() && steps < 500) {
    env->step(std::span<const int32_t>(push_right));
    ++steps;
  }
  ASSERT_FALSE(env->finished_episodes().empty());
  EXPECT_LT(steps, 100);  // always pushing right topples the pole quickly
  for (const EpisodeEnd& e : env->finished_episodes()) {
    EXPECT_TRUE(e.terminated);
    EXPECT_EQ(e.length, steps);
    EXPECT_EQ(e.episode_return, static_cast<double>(steps));  // reward 1 on every step
    const float theta = env->final_observations()[4 * e.instance + 2];
    EXPECT_GT(std::fabs(theta), envs::CartPole::theta_threshold_radians * 0.99);
    EXPECT_LE(std::fabs(env->observations()[4 * e.instance + 2]), 0.05f);  // reset state
  }
}

TEST(VectorEnv, ResetDistributionsMatchGymnasium) {
  struct Expect {
    const char* id;
    std::vector<double> low, high;  // per state component, uniform
  };
  const double pi = std::numbers::pi;
  const Expect expects[] = {
      {"CartPole-v1", {-0.05, -0.05, -0.05, -0.05}, {0.05, 0.05, 0.05, 0.05}},
      {"MountainCar-v0", {-0.6, 0}, {-0.4, 0}},
      {"MountainCarContinuous-v0", {-0.6, 0, 0}, {-0.4, 0, 0}},
      {"Pendulum-v1", {-pi, -1}, {pi, 1}},
      {"Acrobot-v1", {-0.1, -0.1, -0.1, -0.1}, {0.1, 0.1, 0.1, 0.1}},
  };
  const size_t n = 100000;
  for (const Expect& expect : expects) {
    ThreadPool pool(2);
    VectorEnvOptions options;
    options.num_envs = n;
    auto env = envs::make_vector_env(expect.id, options, pool);
    env->reset(2024);
    const auto buffers = env->state_buffers();
    for (size_t c = 0; c < expect.low.size(); ++c) {
      const BufferView& b = buffers[c];
      ASSERT_EQ(b.count, n);
      const double lo = expect.low[c], hi = expect.high[c];
      double sum = 0, sum_sq = 0, seen_lo = 1e9, seen_hi = -1e9;
      for (size_t i = 0; i < n; ++i) {
        const double v = b.dtype == Dtype::Float64
                             ? static_cast<double*>(b.data)[i]
                             : static_cast<double>(static_cast<uint8_t*>(b.data)[i]);
        sum += v;
        sum_sq += v * v;
        seen_lo = std::min(seen_lo, v);
        seen_hi = std::max(seen_hi, v);
      }
      const double mean = sum / n, var = sum_sq / n - mean * mean;
      if (lo == hi) {
        EXPECT_EQ(seen_lo, lo) << expect.id << " " << b.name;
        EXPECT_EQ(seen_hi, hi) << expect.id << " " << b.name;
        continue;
      }
      const double width = hi - lo;
      EXPECT_GE(seen_lo, lo) << expect.id << " " << b.name;
      // Acrobot rounds to float32 like Gymnasium's astype, which can reach the bound.
      EXPECT_LE(seen_hi, hi + 1e-8) << expect.id << " " << b.name;
      EXPECT_LT(seen_lo, lo + width * 1e-3) << expect.id << " " << b.name;
      EXPECT_GT(seen_hi, hi - width * 1e-3) << expect.id << " " << b.name;
      EXPECT_NEAR(mean, (lo + hi) / 2, 5 * width / std::sqrt(12.0 * n))
          << expect.id << " " << b.name;
      EXPECT_NEAR(var, width * width / 12, width * width / 12 * 0.02) << expect.id << " " << b.name;
    }
  }
}

TEST(VectorEnv, ResetStatesAreFloat32ForAcrobot) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 100;
  auto env = envs::make_vector_env("Acrobot-v1", options, pool);
  env->reset(1);
  const BufferView b = env->state_buffers()[0];
  for (size_t i = 0; i < b.count; ++i) {
    const double v = static_cast<double*>(b.data)[i];
    EXPECT_EQ(v, static_cast<double>(static_cast<float>(v)));
  }
}

TEST(VectorEnv, BadActionsAreErrorsNamingTheInstanceAndChangeNothing) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 600;
  options.shard_size = 128;
  auto cartpole = envs::make_vector_env("CartPole-v1", options, pool);
  cartpole->reset(1);
  const Digest128 before = state_digest(*cartpole);
  std::vector<int32_t> actions(600, 0);
  actions[517] = 2;
  try {
    cartpole->step(std::span<const int32_t>(actions));
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("instance 517"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("Discrete(2)"), std::string::npos) << e.what();
  }
  actions[517] = -1;
  EXPECT_THROW(cartpole->step(std::span<const int32_t>(actions)), InputError);
  EXPECT_EQ(state_digest(*cartpole), before);
  // Wrong count and wrong type.
  std::vector<int32_t> short_actions(599, 0);
  EXPECT_THROW(cartpole->step(std::span<const int32_t>(short_actions)), InputError);
  std::vector<float> float_actions(600, 0.0f);
  EXPECT_THROW(cartpole->step(std::span<const float>(float_actions)), InputError);
  EXPECT_EQ(state_digest(*cartpole), before);

  auto pendulum = envs::make_vector_env("Pendulum-v1", options, pool);
  pendulum->reset(1);
  std::vector<float> torques(600, 0.5f);
  torques[42] = std::nanf("");
  try {
    pendulum->step(std::span<const float>(torques));
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("instance 42 is NaN"), std::string::npos) << e.what();
  }
  std::vector<int32_t> ints(600, 0);
  EXPECT_THROW(pendulum->step(std::span<const int32_t>(ints)), InputError);
  // Infinite torques are clipped like Gymnasium's np.clip, not rejected.
  torques[42] = INFINITY;
  EXPECT_NO_THROW(pendulum->step(std::span<const float>(torques)));
}

TEST(VectorEnv, UnknownIdAndUnsupportedPhysicsAreErrors) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  EXPECT_THROW(envs::make_vector_env("CartPole-v9", options, pool), InputError);
  options.physics = Physics::Fast;
  EXPECT_THROW(envs::make_vector_env("MountainCar-v0", options, pool), InputError);
  options.physics = Physics::Exact;
  options.num_envs = 0;
  EXPECT_THROW(envs::make_vector_env("CartPole-v1", options, pool), InputError);
}

TEST(VectorEnv, SpecsAsGymnasium) {
  EXPECT_EQ(envs::find_env("CartPole-v1").spec.max_episode_steps, 500);
  EXPECT_EQ(envs::find_env("CartPole-v0").spec.max_episode_steps, 200);
  EXPECT_EQ(envs::find_env("MountainCarContinuous-v0").spec.max_episode_steps, 999);
  EXPECT_EQ(envs::find_env("Pendulum-v0").spec.max_episode_steps, 200);
  EXPECT_EQ(envs::find_env("Acrobot-v1").spec.action_space.describe(), "Discrete(3)");
  EXPECT_EQ(envs::find_env("Pendulum-v1").spec.action_space.describe(),
            "Box(-2.0, 2.0, (1,), float32)");
  EXPECT_EQ(*envs::find_env("MountainCar-v0").spec.reward_threshold, -110.0);
  EXPECT_FALSE(envs::find_env("Pendulum-v1").spec.reward_threshold.has_value());
}

// Every per-instance array owns whole pages, so no two arrays (and no other
// heap data) share a page that the hardware prefetcher could pull across cores.
TEST(VectorEnv, PerInstanceArraysOwnWholePages) {
  constexpr uintptr_t kPage = 4096;
  auto page_of = [](const void* p) { return reinterpret_cast<uintptr_t>(p) / kPage; };
  SoaArray<uint8_t> a(100), b(5000), c(1);
  for (const auto* array : {&a, &b, &c}) {
    EXPECT_EQ(reinterpret_cast<uintptr_t>(array->data()) % kPage, 0u);
  }
  // Whole pages: the last page of one array is never the first of another.
  for (const auto* x : {&a, &b, &c})
    for (const auto* y : {&a, &b, &c})
      if (x != y) {
        EXPECT_NE(page_of(x->data() + x->size() - 1), page_of(y->data()));
      }

  ThreadPool pool(2);
  // Every env: each kernel declares its own state arrays, so each could forget.
  for (const envs::EnvInfo& info : envs::registered_envs()) {
    const std::string& id = info.spec.id;
    VectorEnvOptions options;
    options.num_envs = 1000;  // not a multiple of a page of anything
    auto env = envs::make_vector_env(id, options, pool);
    std::vector<std::pair<uintptr_t, uintptr_t>> pages;  // first and last page of each buffer
    for (const BufferView& view : env->state_buffers()) {
      if (view.count < 2) continue;  // one-value buffers (the reset seed) are not per instance
      SCOPED_TRACE(id + " " + view.name);
      EXPECT_EQ(reinterpret_cast<uintptr_t>(view.data) % kPage, 0u);
      const auto* bytes = static_cast<const uint8_t*>(view.data);
      pages.push_back({page_of(bytes), page_of(bytes + view.count * dtype_size(view.dtype) - 1)});
    }
    // The outputs that are not state.
    for (const void* output : {static_cast<const void*>(env->rewards().data()),
                               static_cast<const void*>(env->final_observations().data()),
                               static_cast<const void*>(env->terminated().data()),
                               static_cast<const void*>(env->truncated().data())})
      EXPECT_EQ(reinterpret_cast<uintptr_t>(output) % kPage, 0u) << id;
    for (size_t i = 0; i < pages.size(); ++i)
      for (size_t j = 0; j < pages.size(); ++j)
        if (i != j) {
          const bool disjoint =
              pages[i].second < pages[j].first || pages[j].second < pages[i].first;
          EXPECT_TRUE(disjoint) << id << ": buffers " << i << " and " << j << " share a page";
        }
  }
}
