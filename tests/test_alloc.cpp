// The step loop allocates nothing. This binary interposes glibc's malloc
// family, so every allocation is counted: operator new, TBB's task
// allocations and anything else that reaches the C allocator.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "algos/a2c.h"
#include "algos/a3c.h"
#include "algos/ddpg.h"
#include "algos/dqn.h"
#include "algos/ppo.h"
#include "algos/sac.h"
#include "algos/tabular.h"
#include "algos/trpo.h"
#include "engine/thread_pool.h"
#include "envs/registry.h"
#include "kernels/network.h"
#include "kernels/optim.h"

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {
std::atomic<long> g_allocations{0};
}

extern "C" {
void* malloc(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(n, size);
}
void* realloc(void* p, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
void* memalign(size_t alignment, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(alignment, n);
}
void* aligned_alloc(size_t alignment, size_t n) {
  return memalign(alignment, n);
}
int posix_memalign(void** out, size_t alignment, size_t n) {
  *out = memalign(alignment, n);
  return *out ? 0 : 12;
}
void free(void* p) {
  __libc_free(p);
}
}

using namespace lockstep;

TEST(Allocation, CountingWorks) {
  // Through volatile pointers, so the compiler cannot elide the pairs.
  void* (*volatile allocate)(size_t) = std::malloc;
  void (*volatile release)(void*) = std::free;
  const long before = g_allocations.load();
  release(allocate(64));
  std::vector<int> v(100);
  EXPECT_GE(g_allocations.load() - before, 2);
}

// Measured: see the Box2D branch below (a fresh world's chunks and buffers).
constexpr double kBox2dAllocationsPerEpisode = 16;

TEST(Allocation, StepLoopAllocatesNothing) {
  for (const envs::EnvInfo& info : envs::registered_envs()) {
    for (Physics physics : {Physics::Exact, Physics::Fast}) {
      if (physics == Physics::Fast && !info.has_fast_physics) continue;
      for (int threads : {1, 2}) {
        ThreadPool pool(threads);
        // Box2D's steps cost ~20x: fewer instances, still two shards.
        const size_t n = info.box2d_worlds ? 128 : 2048;
        VectorEnvOptions options;
        options.num_envs = n;
        options.shard_size = n / 2;
        options.physics = physics;
        auto env = envs::make_vector_env(info.spec.id, options, pool);
        env->reset(1);
        std::vector<int32_t> discrete(n, 1);
        std::vector<float> continuous(n * info.spec.action_space.flat_size(), 0.7f);
        auto step = [&] {
          if (info.spec.action_space.is_discrete())
            env->step(std::span<const int32_t>(discrete));
          else
            env->step(std::span<const float>(continuous));
        };
        for (int k = 0; k < 50; ++k) step();  // warm-up: TBB creates its workers and pools
        const long before = g_allocations.load();
        size_t episodes = 0;
        const int steps = info.box2d_worlds ? 600 : 1200;
        for (int k = 0; k < steps; ++k) {  // long enough for time limits and resets
          step();
          episodes += env->finished_episodes().size();
        }
        const long allocations = g_allocations.load() - before;
        if (info.box2d_worlds) {
          // Each episode builds a new b2World (Gymnasium's v3 does too, and it
          // is what makes a world a function of its episode alone): its block
          // allocator, broad-phase and contact buffers are Box2D's mallocs, a
          // fixed number per episode that does not grow with its length.
          ASSERT_GT(episodes, 0u) << info.spec.id;
          const double per_episode =
              static_cast<double>(allocations) / static_cast<double>(episodes);
          EXPECT_LE(per_episode, kBox2dAllocationsPerEpisode) << info.spec.id;
          std::printf("%s, %d threads: %.2f allocations per episode (%zu episodes)\n",
                      info.spec.id.c_str(), threads, per_episode, episodes);
        } else {
          EXPECT_EQ(allocations, 0) << info.spec.id << " threads " << threads;
        }
        // With a time limit, episodes must have ended (so resets were exercised);
        // the grid worlds have none and a constant action may never end one.
        if (info.spec.max_episode_steps > 0) {
          EXPECT_GT(episodes, 0u) << info.spec.id;
        }
      }
    }
  }
}

TEST(Allocation, ForwardBackwardAndOptimiserStepsAllocateNothing) {
  using namespace lockstep::kernels;
  const NetSpec mlp = mlp_spec("mlp", 64, {256, 128}, 4, Activation::ELU);
  const NetSpec minatar = minatar_spec("minatar", 4, 3);
  for (const NetSpec* spec : {&mlp, &minatar}) {
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      const size_t batch = 512;
      Network net(*spec, batch, 64, 1);
      Adam adam(net.num_params(), {});
      RmsProp rmsprop(net.num_params(), {});
      std::vector<float> x(batch * net.input_size(), 0.5f), d(batch * net.output_size(), 0.01f),
          v(net.num_params(), 0.1f), jv(batch * net.output_size());
      auto update = [&] {
        net.forward(pool, x.data(), batch);
        net.backward(pool, d.data(), spec == &mlp);
        adam.step(net.params(), net.grads(), 1e-4);
        rmsprop.step(net.params(), net.grads(), 1e-4);
        net.jvp(pool, v, jv);
      };
      for (int k = 0; k < 5; ++k) update();
      const long before = g_allocations.load();
      for (int k = 0; k < 50; ++k) update();
      EXPECT_EQ(g_allocations.load() - before, 0) << spec->name << " threads " << threads;
    }
  }
}

// Whole PPO and A2C updates (collection, GAE, minibatch epochs, optimiser,
// digest) allocate nothing once running: counted over updates 3-5.
TEST(Allocation, PpoAndA2cUpdatesAllocateNothing) {
  for (int threads : {1, 2}) {
    {
      algos::PpoConfig c;
      c.env.env_id = "Pendulum-v1";
      c.env.num_envs = 32;
      c.env.shard_size = 16;
      c.env.normalize_obs = c.env.normalize_reward = true;
      c.env.max_episode_steps = 50;  // truncations, bootstrapped
      c.rollout_steps = 32;
      c.minibatches = 4;
      c.total_steps = 32 * 32 * 5;
      ThreadPool pool(threads);
      algos::Ppo ppo(c, pool);
      ppo.train(nullptr, 32 * 32 * 2);
      const long before = g_allocations.load();
      ppo.train(nullptr);
      EXPECT_EQ(g_allocations.load() - before, 0) << "PPO, " << threads << " threads";
    }
    {
      algos::A2cConfig c;
      c.env.env_id = "CartPole-v1";
      c.env.num_envs = 32;
      c.env.shard_size = 16;
      c.net.trunk = {32};
      c.net.actor_hidden = {};
      c.net.critic_hidden = {};
      c.total_steps = 32 * 5 * 5;
      ThreadPool pool(threads);
      algos::A2c a2c(c, pool);
      a2c.train(nullptr, 32 * 5 * 2);
      const long before = g_allocations.load();
      a2c.train(nullptr);
      EXPECT_EQ(g_allocations.load() - before, 0) << "A2C, " << threads << " threads";
    }
  }
}

// TRPO updates (collection, the policy gradient, CG on Fisher products, the
// line search, the value fit) and A3C rounds (waves of workers side by side,
// ordered applications, the version ring) allocate nothing once running.
TEST(Allocation, TrpoAndA3cUpdatesAllocateNothing) {
  for (int threads : {1, 2}) {
    {
      algos::TrpoConfig c;
      c.env.env_id = "Pendulum-v1";
      c.env.num_envs = 16;
      c.env.shard_size = 16;
      c.env.normalize_obs = c.env.normalize_reward = true;
      c.env.max_episode_steps = 50;
      c.rollout_steps = 32;
      c.critic_minibatch = 100;  // a short last minibatch
      c.critic_epochs = 2;
      c.total_steps = 16 * 32 * 5;
      ThreadPool pool(threads);
      algos::Trpo trpo(c, pool);
      trpo.iterate();
      trpo.iterate();
      const long before = g_allocations.load();
      while (trpo.run().more(0)) trpo.iterate();
      EXPECT_EQ(g_allocations.load() - before, 0) << "TRPO, " << threads << " threads";
    }
    for (size_t staleness : {0, 2}) {
      algos::A3cConfig c;
      c.env.env_id = "CartPole-v1";
      c.env.num_envs = 12;
      c.workers = 4;
      c.staleness = staleness;
      c.env.normalize_obs = staleness > 0;  // the statistics' versions too
      c.net.trunk = {32};
      c.rollout_steps = 10;
      c.total_steps = 12 * 10 * 6;
      ThreadPool pool(threads);
      algos::A3c a3c(c, pool);
      a3c.iterate();
      a3c.iterate();
      const long before = g_allocations.load();
      while (a3c.more(0)) a3c.iterate();
      EXPECT_EQ(g_allocations.load() - before, 0)
          << "A3C, staleness " << staleness << ", " << threads << " threads";
    }
  }
}

// Tabular iterations (lockstep steps, TD updates, traces, path checks)
// allocate nothing once running: counted over iterations 3-6.
TEST(Allocation, TabularIterationsAllocateNothing) {
  for (const char* method : {"q_learning", "sarsa_lambda", "td_lambda"})
    for (int threads : {1, 2}) {
      algos::TabularConfig c;
      c.method = method;
      c.env_id = "book/CliffWalking";
      c.agents = 64;
      c.shard_size = 16;
      c.episodes = 200;
      c.episodes_per_iteration = 20;
      c.path_checks = 50;  // every iteration of the second half follows 64 greedy paths
      ThreadPool pool(threads);
      algos::TabularTrainer trainer(c, pool);
      trainer.iterate();
      trainer.iterate();
      const long before = g_allocations.load();
      for (int k = 0; k < 4; ++k) trainer.iterate();
      const long after_iterations = g_allocations.load();
      trainer.digest();
      EXPECT_EQ(g_allocations.load() - after_iterations, 0) << "digest";
      EXPECT_EQ(g_allocations.load() - before, 0) << method << ", " << threads << " threads";
    }
}

namespace {

// Allocations of a running trainer: counted over iterations 3-5 and a digest.
long allocations_once_running(algos::Trainer& trainer) {
  trainer.iterate();
  trainer.iterate();
  const long before = g_allocations.load();
  for (int k = 0; k < 3; ++k) trainer.iterate();
  trainer.digest();
  return g_allocations.load() - before;
}

}  // namespace

// DQN iterations (acting, replay, updates with every variant, target copies)
// allocate nothing once running.
TEST(Allocation, DqnIterationsAllocateNothing) {
  for (bool rainbow : {false, true})
    for (int threads : {1, 2}) {
      algos::DqnConfig c;
      c.env.env_id = "CartPole-v1";
      c.env.num_envs = 4;
      c.env.shard_size = 16;
      c.total_steps = 4000;
      c.net.hidden = {32};
      c.loop.buffer_size = 800;
      c.loop.batch_size = 32;
      c.loop.learning_starts = 100;
      c.loop.train_every = 4;
      c.target_every = 40;
      c.loop.iteration_steps = 400;
      if (rainbow) {
        c.double_q = c.net.dueling = c.net.noisy = c.prioritized = c.distributional = true;
        c.net.stream_hidden = {16};
        c.n_step = 3;
        c.atoms = 11;
        c.v_min = 0;
        c.v_max = 50;
      }
      ThreadPool pool(threads);
      algos::DqnTrainer trainer(c, pool);
      EXPECT_EQ(allocations_once_running(trainer), 0)
          << (rainbow ? "rainbow parts, " : "dqn, ") << threads << " threads";
    }
}

// DDPG, TD3 and SAC (one replay loop): 4 Pendulum instances, small nets, a
// replay that wraps.
namespace {

template <class Config>
Config small_pendulum_run(Config c) {
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 4;
  c.env.shard_size = 16;
  c.total_steps = 4000;
  c.net.actor_hidden = c.net.critic_hidden = {32, 32};
  c.loop.buffer_size = 800;
  c.loop.batch_size = 32;
  c.loop.learning_starts = 200;
  c.loop.iteration_steps = 400;
  return c;
}

}  // namespace

TEST(Allocation, DdpgIterationsAllocateNothing) {
  for (const char* noise : {"gaussian", "ou", "td3"})
    for (int threads : {1, 2}) {
      const bool td3 = std::string(noise) == "td3";
      algos::DdpgConfig c = small_pendulum_run(td3 ? algos::td3_defaults() : algos::DdpgConfig{});
      if (!td3) c.noise = noise;
      if (td3) c.loop.eval_average_tau = 0.1;  // the actor's average moves in every actor update
      ThreadPool pool(threads);
      algos::DdpgTrainer trainer(c, pool);
      EXPECT_EQ(allocations_once_running(trainer), 0) << noise << ", " << threads << " threads";
    }
}

TEST(Allocation, SacIterationsAllocateNothing) {
  for (bool autotune : {true, false})
    for (int threads : {1, 2}) {
      algos::SacConfig c = small_pendulum_run(algos::SacConfig{});
      c.autotune = autotune;
      c.loop.eval_average_tau = 0.1;
      ThreadPool pool(threads);
      algos::SacTrainer trainer(c, pool);
      EXPECT_EQ(allocations_once_running(trainer), 0)
          << (autotune ? "autotune, " : "fixed alpha, ") << threads << " threads";
    }
}
