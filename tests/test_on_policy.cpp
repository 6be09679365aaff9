// PPO and A2C: the policy heads' gradients, GAE, the normalisers and
// wrappers, and determinism of whole training runs over thread counts.
#include <gtest/gtest.h>

#include <cstring>

#include <algorithm>
#include <cmath>
#include <string>

#include "algos/a2c.h"
#include "algos/on_policy_trainer.h"
#include "algos/ppo.h"
#include "engine/digest.h"
#include "engine/error.h"
#include "engine/running_stats.h"
#include "engine/wrappers.h"
#include "envs/registry.h"
#include "envs/shaping.h"
#include "state_copy.h"

using namespace lockstep;
using lockstep::test_support::copy_state;
using lockstep::test_support::float_buffer;
using namespace lockstep::algos;

namespace {

// --- Policy heads through the whole network: backward vs central differences ---

// loss = sum_r a log pi(action_r | obs_r) + b H(pi(. | obs_r)) + c V(obs_r)
template <class Action>
double head_loss(ActorCritic& ac, ThreadPool& pool, const std::vector<float>& obs, size_t batch,
                 const std::vector<Action>& actions, double a, double b, double c) {
  ac.forward(pool, obs.data(), batch);
  double loss = 0;
  const size_t ad = actions.size() / batch;
  for (size_t r = 0; r < batch; ++r)
    loss += a * ac.log_prob(r, &actions[r * ad]) + b * ac.entropy(r) + c * ac.values()[r];
  return loss;
}

template <class Action>
void check_head_gradients(const NetConfig& net, const char* env_id,
                          const std::vector<Action>& actions) {
  ThreadPool pool(2);
  const EnvSpec& spec = envs::find_env(env_id).spec;
  const size_t batch = 6, obs_dim = spec.observation_space.flat_size();
  ActorCritic ac(net, spec, batch, 2, 11);
  std::vector<float> obs(batch * obs_dim);
  RngStream rng(3, StreamPurpose::Test, 0);
  for (float& x : obs) x = rng.uniform_float() * 2.0f - 1.0f;
  const double a = 0.7, b = -0.3, c = 0.5;
  const size_t ad = actions.size() / batch;
  ac.forward(pool, obs.data(), batch);
  ac.zero_policy_grads(batch);
  for (size_t r = 0; r < batch; ++r) {
    ac.policy_loss_row(r, &actions[r * ad], [&](float, float) {
      return std::pair<float, float>{static_cast<float>(a), static_cast<float>(b)};
    });
    ac.value_grads()[r] = static_cast<float>(c);
  }
  ac.backward(pool);
  const auto params = ac.param_blocks();
  const auto grads = ac.grad_blocks();
  size_t checked = 0;
  for (size_t blk = 0; blk < params.size(); ++blk)
    for (size_t i = 0; i < params[blk].size(); i += 2) {
      const float saved = params[blk][i];
      const float h = 2e-3f * std::max(1.0f, std::fabs(saved));
      params[blk][i] = saved + h;
      const double up = head_loss(ac, pool, obs, batch, actions, a, b, c);
      params[blk][i] = saved - h;
      const double down = head_loss(ac, pool, obs, batch, actions, a, b, c);
      params[blk][i] = saved;
      const double numeric = (up - down) / (2.0 * h);
      EXPECT_NEAR(grads[blk][i], numeric, 2e-2 * std::max(1.0, std::fabs(numeric)))
          << env_id << " block " << blk << " parameter " << i;
      ++checked;
    }
  EXPECT_GT(checked, 35u);
}

TEST(OnPolicy, CategoricalHeadGradientsMatchDifferences) {
  NetConfig net;
  net.actor_hidden = {8};
  net.critic_hidden = {8};
  net.actor_out_gain = 1.0;
  check_head_gradients<int32_t>(net, "CartPole-v1", {0, 1, 1, 0, 1, 0});
}

TEST(OnPolicy, SharedTrunkGradientsMatchDifferences) {
  NetConfig net;
  net.trunk = {8, 6};
  net.actor_hidden = {};
  net.critic_hidden = {};
  net.activation = "elu";
  net.init = "xavier";
  net.bias = 0.05;
  net.actor_out_gain = 1.0;
  net.critic_out_uniform = 3e-3;
  check_head_gradients<int32_t>(net, "Acrobot-v1", {0, 1, 2, 2, 1, 0});
}

TEST(OnPolicy, GaussianLogStdHeadGradientsMatchDifferences) {
  NetConfig net;
  net.actor_hidden = {8};
  net.critic_hidden = {8};
  net.actor_out_gain = 1.0;
  net.init_log_std = -0.4;
  check_head_gradients<float>(net, "Pendulum-v1", {0.3f, -1.2f, 2.0f, 0.1f, -0.5f, 1.5f});
}

TEST(OnPolicy, BookSigmaHeadGradientsMatchDifferences) {
  NetConfig net;
  net.actor_hidden = {8};
  net.critic_hidden = {8};
  net.activation = "relu";
  net.init = "xavier";
  net.bias = 0.05;
  net.actor_out_gain = 1.0;
  net.head = "gaussian_sigma";
  check_head_gradients<float>(net, "MountainCarContinuous-v0",
                              {0.3f, -0.9f, 0.5f, 0.1f, -0.2f, 0.8f});
}

// The book's PPO draws its heads' output weights from U(-3e-3, 3e-3); the
// hidden layers keep their Xavier weights and every bias starts at 0.05.
TEST(OnPolicy, OutputHeadsCanBeDrawnFromASmallUniform) {
  NetConfig net;
  net.activation = "relu";
  net.init = "xavier";
  net.bias = 0.05;
  net.actor_out_gain = 1.0;
  net.head = "gaussian_sigma";
  net.actor_out_uniform = 3e-3;
  net.critic_out_uniform = 3e-3;
  ActorCritic agent(net, envs::find_env("MountainCarContinuous-v0").spec, 4, 4, 1);
  const std::vector<BufferView> state = agent.state_buffers();
  ASSERT_EQ(state.size(), 2u);
  // Layout per layer: weights, then biases; 64 hidden units before each head.
  for (size_t k = 0; k < 2; ++k) {
    const auto* values = static_cast<const float*>(state[k].data);
    const size_t outputs = k == 0 ? 2 : 1, head = 64 * outputs;
    const size_t head_begin = state[k].count - outputs - head;
    float largest_head = 0, largest_hidden = 0;
    for (size_t i = 0; i < head_begin - 64; ++i)
      largest_hidden = std::max(largest_hidden, std::abs(values[i]));
    for (size_t i = head_begin; i < head_begin + head; ++i) {
      EXPECT_LE(std::abs(values[i]), 3e-3f) << state[k].name << " weight " << i;
      largest_head = std::max(largest_head, std::abs(values[i]));
    }
    for (size_t i = head_begin + head; i < state[k].count; ++i) EXPECT_EQ(values[i], 0.05f);
    EXPECT_GT(largest_head, 1e-3f) << state[k].name;   // drawn, not zero
    EXPECT_GT(largest_hidden, 0.1f) << state[k].name;  // Xavier, untouched
  }
  net.actor_out_uniform = -1;
  EXPECT_THROW(ActorCritic(net, envs::find_env("MountainCarContinuous-v0").spec, 4, 4, 1),
               InputError);
}

// The FLOP count bench train divides by: 2 x the multiply-adds of CleanRL's
// CartPole nets, counted by hand (actor 4-64-64-2, critic 4-64-64-1).
TEST(OnPolicy, FlopsPerSampleCountTheLayers) {
  NetConfig net;
  ActorCritic ac(net, envs::find_env("CartPole-v1").spec, 4, 4, 1);
  const double actor = 2.0 * (4 * 64 + 64 * 64 + 64 * 2), critic = 2.0 * (4 * 64 + 64 * 64 + 64);
  EXPECT_EQ(ac.flops_per_sample(true, false, false), actor);
  EXPECT_EQ(ac.flops_per_sample(true, true, false), actor + critic);
  // Backward: dW for every layer, dX for all but the first.
  const double actor_backward = 2.0 * (4 * 64 + 64 * 64 + 64 * 2) + 2.0 * (64 * 64 + 64 * 2);
  EXPECT_EQ(ac.flops_per_sample(true, false, true), actor + actor_backward);
}

// The running count bench train reads (ActorCritic::flops_done): one PPO
// update is the collection's forward passes (policy and value on every step,
// the value on the last observations) plus `epochs` forward and backward
// passes over the rollout.
TEST(OnPolicy, PassesAreCountedAsTheyRun) {
  PpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 8;
  c.rollout_steps = 16;
  c.epochs = 3;
  c.minibatches = 4;
  c.total_steps = 8 * 16 * 2;
  ThreadPool pool(2);
  Ppo ppo(c, pool);
  const ActorCritic& ac = ppo.run().agent;
  EXPECT_EQ(ac.flops_done(), 0.0);
  const double rows = 8 * 16;
  const double per_update = rows * ac.flops_per_sample(true, true, false) +
                            8 * ac.flops_per_sample(false, true, false) +
                            3 * rows * ac.flops_per_sample(true, true, true);
  ppo.iterate();
  EXPECT_EQ(ac.flops_done(), per_update);
  ppo.iterate();
  EXPECT_EQ(ac.flops_done(), 2 * per_update);
}

TEST(OnPolicy, HeadMustFitTheActionSpace) {
  NetConfig net;
  net.head = "gaussian";
  EXPECT_THROW(ActorCritic(net, envs::find_env("CartPole-v1").spec, 4, 4, 1), InputError);
  net.head = "categorical";
  EXPECT_THROW(ActorCritic(net, envs::find_env("Pendulum-v1").spec, 4, 4, 1), InputError);
}

// A sampled action's log-probability equals the head's log_prob of it, and
// sample frequencies follow the softmax.
TEST(OnPolicy, SamplingFollowsThePolicy) {
  ThreadPool pool(1);
  NetConfig net;
  net.actor_hidden = {4};
  net.actor_out_gain = 3.0;
  const EnvSpec& spec = envs::find_env("Acrobot-v1").spec;
  ActorCritic ac(net, spec, 1, 1, 5);
  const std::vector<float> obs = {0.2f, -0.4f, 0.9f, 0.1f, 0.3f, -0.7f};
  ac.forward(pool, obs.data(), 1);
  std::vector<double> counts(3, 0.0);
  const int draws = 60000;
  for (int k = 0; k < draws; ++k) {
    RngStream rng(1, StreamPurpose::Test, 0, static_cast<uint64_t>(k) * 2);
    int32_t a = -1;
    const float lp = ac.sample(0, rng, false, &a);
    ASSERT_FLOAT_EQ(lp, ac.log_prob(0, &a));
    counts[static_cast<size_t>(a)] += 1;
  }
  for (int32_t a = 0; a < 3; ++a)
    EXPECT_NEAR(counts[static_cast<size_t>(a)] / draws, std::exp(ac.log_prob(0, &a)), 0.01);
}

// gSDE (SB3's use_sde, full_std): the noise phi(s) E holds for
// gsde_sample_every steps and is redrawn after; over many draws it has the
// head's variance sigma_k^2 = sum_j phi_j^2 exp(2 log_std_jk) + 1e-6; the
// log-std matrix's gradient matches differences (the features carry none).
TEST(OnPolicy, GsdeHoldsItsNoiseAndHasTheHeadsVariance) {
  ThreadPool pool(1);
  NetConfig net;
  net.actor_hidden = {6, 5};
  net.head = "gsde";
  net.gsde_sample_every = 4;
  net.init_log_std = -0.7;
  const EnvSpec& spec = envs::find_env("Pendulum-v1").spec;
  ActorCritic ac(net, spec, 2, 2, 5);
  const std::vector<float> obs = {0.3f, -0.8f, 1.5f, -0.6f, 0.2f, 0.4f};
  ac.forward(pool, obs.data(), 2);
  ASSERT_EQ(ac.log_std().size(), 5u);  // latent 5 x 1 action
  auto action_at = [&](uint64_t vector_step, uint32_t instance, size_t row) {
    RngStream rng(1, StreamPurpose::Test, instance, ac.sample_position(vector_step));
    float a = 0;
    const float lp = ac.sample(row, rng, false, &a);
    EXPECT_FLOAT_EQ(lp, ac.log_prob(row, &a));
    return a;
  };
  for (uint64_t t = 1; t < 4; ++t) EXPECT_EQ(action_at(t, 0, 0), action_at(0, 0, 0));
  EXPECT_NE(action_at(4, 0, 0), action_at(3, 0, 0));
  EXPECT_NE(action_at(0, 1, 0), action_at(0, 0, 0));  // another instance, another matrix
  // Variance over many stretches, for both rows (two states, two sigmas).
  float dist[2];
  for (size_t row = 0; row < 2; ++row) {
    ac.distribution(row, dist);
    double sum = 0, sum2 = 0;
    const int draws = 40000;
    for (int k = 0; k < draws; ++k) {
      const double noise = action_at(4 * static_cast<uint64_t>(k), 7, row) - dist[0];
      sum += noise;
      sum2 += noise * noise;
    }
    const double sigma = std::exp(static_cast<double>(dist[1]));
    EXPECT_NEAR(sum / draws, 0.0, 4 * sigma / std::sqrt(draws));
    EXPECT_NEAR(sum2 / draws / (sigma * sigma), 1.0, 0.03) << "row " << row;
  }
  // d/d log_std of a log-prob and entropy loss against central differences.
  const std::vector<float> actions = {0.4f, -1.1f};
  auto loss = [&] {
    ac.forward(pool, obs.data(), 2);
    double l = 0;
    for (size_t r = 0; r < 2; ++r) l += 0.6 * ac.log_prob(r, &actions[r]) - 0.2 * ac.entropy(r);
    return l;
  };
  loss();
  ac.zero_policy_grads(2);
  for (size_t r = 0; r < 2; ++r)
    ac.policy_loss_row(r, &actions[r], [](float, float) { return std::pair{0.6f, -0.2f}; });
  ac.backward(pool);
  const auto blocks = ac.param_blocks();
  const auto grads = ac.grad_blocks();
  const std::span<float> log_std = blocks.back(), grad = grads.back();
  for (size_t i = 0; i < log_std.size(); ++i) {
    const float saved = log_std[i], h = 1e-3f;
    log_std[i] = saved + h;
    const double up = loss();
    log_std[i] = saved - h;
    const double down = loss();
    log_std[i] = saved;
    EXPECT_NEAR(grad[i], (up - down) / (2 * h), 1e-3) << "log_std " << i;
  }
}

// --- GAE -------------------------------------------------------------------------------------

TEST(OnPolicy, GaeMatchesTheRecursionByHand) {
  ThreadPool pool(2);
  Rollout r(3, 2, 1, 1, true);
  r.rewards = {1, 0, 2, 1, 3, -1};  // [t][i]
  r.values = {0.5f, 0.2f, 0.1f, 0.4f, 0.3f, 0.6f};
  r.dones = {0, 0, 1, 0, 0, 1};  // instance 0 ends at t = 1, instance 1 at t = 2
  r.last_values = {0.9f, 0.7f};
  const double g = 0.9, l = 0.8;
  compute_gae(r, g, l, pool, 1);
  // Instance 0: t2 bootstraps from last_values; t1 ended; t0 continues into t1.
  const double d02 = 3 + g * 0.9 - 0.3, d01 = 2 + 0 - 0.1, d00 = 1 + g * 0.1 - 0.5;
  const double a02 = d02, a01 = d01, a00 = d00 + g * l * a01;
  // Instance 1: t2 ended; t1 and t0 continue.
  const double d12 = -1 - 0.6, d11 = 1 + g * 0.6 - 0.4, d10 = 0 + g * 0.4 - 0.2;
  const double a12 = d12, a11 = d11 + g * l * a12, a10 = d10 + g * l * a11;
  const double expected[6] = {a00, a10, a01, a11, a02, a12};
  for (size_t k = 0; k < 6; ++k) {
    EXPECT_NEAR(r.advantages[k], expected[k], 1e-6) << k;
    EXPECT_NEAR(r.returns[k], expected[k] + r.values[k], 1e-6) << k;
  }
}

// --- Normalisers and wrappers ---------------------------------------------------------------

TEST(OnPolicy, RunningMeanStdMergesBatchesLikeOneBatch) {
  RunningMeanStd stats(2);
  std::vector<double> all;
  RngStream rng(9, StreamPurpose::Test, 1);
  for (int batch = 0; batch < 5; ++batch) {
    std::vector<double> x(2 * 7);
    for (double& v : x) v = rng.normal() * 3 + 1;
    stats.update(x.data(), 7);
    all.insert(all.end(), x.begin(), x.end());
  }
  for (size_t k = 0; k < 2; ++k) {
    double mean = 0, var = 0;
    for (size_t r = 0; r < 35; ++r) mean += all[r * 2 + k];
    mean /= 35;
    for (size_t r = 0; r < 35; ++r) var += (all[r * 2 + k] - mean) * (all[r * 2 + k] - mean);
    var /= 35;
    EXPECT_NEAR(stats.mean()[k], mean, 1e-4);  // the initial count of 1e-4 pulls slightly
    EXPECT_NEAR(stats.var()[k], var, 1e-3 * var);
  }
}

// A3C's global statistics: batches gathered from empty statistics and merged
// in order give what updating with the same batches in order gives.
TEST(OnPolicy, RunningMeanStdMergeOfGatheredBatchesEqualsUpdates) {
  RunningMeanStd updated(3), merged(3), gathered(3);
  RngStream rng(11, StreamPurpose::Test, 2);
  for (int batch = 0; batch < 6; ++batch) {
    std::vector<double> x(3 * 5);
    for (double& v : x) v = rng.normal() * (batch + 1) + batch;
    updated.update(x.data(), 5);
    gathered.clear();
    EXPECT_EQ(gathered.count(), 0.0);
    merged.merge(gathered);  // empty: nothing changes
    gathered.update(x.data(), 5);
    EXPECT_EQ(gathered.count(), 5.0);
    merged.merge(gathered);
  }
  EXPECT_DOUBLE_EQ(merged.count(), updated.count());
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_NEAR(merged.mean()[k], updated.mean()[k], 1e-12);
    EXPECT_NEAR(merged.var()[k], updated.var()[k], 1e-12 * updated.var()[k]);
  }
  RunningMeanStd copy(3);
  copy.assign(merged);
  EXPECT_EQ(copy.mean(), merged.mean());
  EXPECT_EQ(copy.var(), merged.var());
  EXPECT_EQ(copy.count(), merged.count());
}

// A shaping sees the observation before the step, also in the first step
// after the state was restored into another env (the book's LunarLander
// shaping ends an episode that moved less than 1e-4 in a step). This one
// pays the first observation component before the step.
TEST(OnPolicy, ShapingAfterARestoreSeesTheRestoredObservation) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 3;
  WrapperOptions w;
  w.shaping = [](const ShapingBatch& b) {
    for (size_t i = 0; i < b.n; ++i) b.rewards[i] = b.obs[i * b.obs_dim];
  };
  WrappedVectorEnv a(envs::make_vector_env("CartPole-v1", options, pool), w);
  WrappedVectorEnv b(envs::make_vector_env("CartPole-v1", options, pool), w);
  a.reset(5);
  b.reset(99);
  const std::vector<int32_t> actions = {1, 0, 1};
  for (int t = 0; t < 6; ++t) a.step(std::span<const int32_t>(actions));
  ASSERT_NO_FATAL_FAILURE(copy_state(a.state_buffers(), b.state_buffers()));
  const std::vector<float> before(a.observations().begin(), a.observations().end());
  a.step(std::span<const int32_t>(actions));
  b.step(std::span<const int32_t>(actions));
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(a.rewards()[i], before[i * 4]) << i;
    EXPECT_EQ(b.rewards()[i], a.rewards()[i]) << i;
  }
}

// What a reader sees between a restore and the next step: the restored
// observations, float and uint8, not those of the wrapper's own last reset.
TEST(OnPolicy, WrapperObservationsAfterARestoreAreTheRestoredOnes) {
  ThreadPool pool(1);
  for (const std::string id : {"CartPole-v1", "MinAtar/Breakout-v1"}) {
    VectorEnvOptions options;
    options.num_envs = 3;
    WrapperOptions w;
    w.reward_scale = 0.5;
    WrappedVectorEnv a(envs::make_vector_env(id, options, pool), w);
    WrappedVectorEnv b(envs::make_vector_env(id, options, pool), w);
    a.reset(5);
    b.reset(99);
    const std::vector<int32_t> actions = {1, 0, id == "CartPole-v1" ? 1 : 2};
    for (int t = 0; t < 6; ++t) a.step(std::span<const int32_t>(actions));
    ASSERT_NO_FATAL_FAILURE(copy_state(a.state_buffers(), b.state_buffers()));
    ASSERT_FALSE(a.observations().empty()) << id;
    EXPECT_TRUE(std::ranges::equal(a.observations(), b.observations())) << id;
    EXPECT_TRUE(std::ranges::equal(a.observations_u8(), b.observations_u8())) << id;
  }
}

TEST(OnPolicy, WrapperHoldsActionsShapesAndScalesRewardsButLogsTrueReturns) {
  ThreadPool pool(1);
  VectorEnvOptions options;
  options.num_envs = 2;
  WrapperOptions w;
  w.action_every = 3;
  w.reward_scale = 0.5;
  w.shaping = envs::book_mountain_car_shaping;
  WrappedVectorEnv env(envs::make_vector_env("MountainCarContinuous-v0", options, pool), w);
  auto reference = envs::make_vector_env("MountainCarContinuous-v0", options, pool);
  env.reset(4);
  reference->reset(4);
  for (int t = 0; t < 7; ++t) {
    const std::vector<float> a = {static_cast<float>(t) * 0.1f, -0.5f};
    env.step(std::span<const float>(a));
    const float held = static_cast<float>(t / 3 * 3) * 0.1f;  // taken at t = 0, 3, 6
    EXPECT_FLOAT_EQ(env.executed_float_actions()[0], held) << t;
    reference->step(env.executed_float_actions());
    for (size_t i = 0; i < 2; ++i) {
      double shaped = reference->rewards()[i];
      const uint8_t ended = 0;
      uint8_t end = 0;
      envs::book_mountain_car_shaping(
          {1, 2, nullptr, &reference->observations()[i * 2], &ended, &shaped, &end});
      EXPECT_DOUBLE_EQ(env.rewards()[i], 0.5 * shaped);
      EXPECT_EQ(env.observations()[i * 2], reference->observations()[i * 2]);
    }
  }
  // Episode statistics stay those of the unwrapped environment.
  VectorEnvOptions one;
  one.num_envs = 1;
  one.max_episode_steps = 5;
  WrappedVectorEnv short_env(envs::make_vector_env("MountainCarContinuous-v0", one, pool), w);
  auto short_ref = envs::make_vector_env("MountainCarContinuous-v0", one, pool);
  short_env.reset(1);
  short_ref->reset(1);
  const float push = 0.3f;
  for (int t = 0; t < 5; ++t) {
    short_env.step(std::span<const float>(&push, 1));
    short_ref->step(std::span<const float>(&push, 1));
  }
  ASSERT_EQ(short_env.finished_episodes().size(), 1u);
  EXPECT_EQ(short_env.finished_episodes()[0].episode_return,
            short_ref->finished_episodes()[0].episode_return);
}

TEST(OnPolicy, BookShapingFollowsTheBooksTerms) {
  const float next_obs[] = {0.2f, 0.05f, -0.8f, -0.01f};
  double rewards[] = {-0.1, 0.0};
  const uint8_t ended[] = {0, 0};
  uint8_t end[] = {0, 0};
  envs::book_mountain_car_shaping({2, 2, nullptr, next_obs, ended, rewards, end});
  EXPECT_EQ(end[0] | end[1], 0);
  const double p = 0.2f, v = 0.05f, q = -0.8f;
  EXPECT_DOUBLE_EQ(rewards[0], -0.1 + 5 * (p + 0.4) + 100 * p + 4000 * (v - 0.02));
  EXPECT_DOUBLE_EQ(rewards[1], 5 * (-0.7 - q));
}

// --- Whole runs: identical bits for any thread count ----------------------------------------

struct RunOutput {
  Digest128 digest;
  std::vector<EpisodeRecord> episodes;
  std::vector<UpdateStats> updates;
};

class Recorder final : public TrainObserver {
 public:
  explicit Recorder(RunOutput& out) : out_(out) {}
  void on_update(const UpdateStats& u, std::span<const EpisodeRecord> e,
                 const PhaseTimes&) override {
    out_.updates.push_back(u);
    out_.episodes.insert(out_.episodes.end(), e.begin(), e.end());
  }

 private:
  RunOutput& out_;
};

template <class Algo, class Config>
RunOutput run(const Config& config, int threads) {
  ThreadPool pool(threads);
  Algo algo(config, pool);
  RunOutput out;
  Recorder recorder(out);
  algo.train(&recorder);
  // The full training state, not only the parameters.
  Hasher h;
  for (const BufferView& b : algo.run().state_buffers())
    h.update(b.data, b.count * dtype_size(b.dtype));
  out.digest = h.finish();
  return out;
}

template <class Algo, class Config>
void expect_same_for_any_threads(const Config& config) {
  const RunOutput one = run<Algo>(config, 1);
  ASSERT_FALSE(one.updates.empty());
  for (int threads : {2, 4}) {
    const RunOutput other = run<Algo>(config, threads);
    EXPECT_EQ(other.digest, one.digest) << threads << " threads";
    ASSERT_EQ(other.episodes.size(), one.episodes.size()) << threads << " threads";
    for (size_t k = 0; k < one.episodes.size(); ++k) {
      EXPECT_EQ(other.episodes[k].step, one.episodes[k].step);
      EXPECT_EQ(other.episodes[k].instance, one.episodes[k].instance);
      EXPECT_EQ(other.episodes[k].episode_return, one.episodes[k].episode_return);
    }
    for (size_t k = 0; k < one.updates.size(); ++k) {
      EXPECT_EQ(other.updates[k].policy_loss, one.updates[k].policy_loss);
      EXPECT_EQ(other.updates[k].value_loss, one.updates[k].value_loss);
      EXPECT_EQ(other.updates[k].grad_norm, one.updates[k].grad_norm);
    }
  }
}

TEST(OnPolicy, PpoDiscreteIsBitIdenticalForAnyThreadCount) {
  PpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 40;
  c.env.shard_size = 16;  // 3 shards of instances, several of samples
  c.rollout_steps = 32;
  c.total_steps = 40 * 32 * 4;
  c.seed = 3;
  expect_same_for_any_threads<Ppo>(c);
}

TEST(OnPolicy, PpoContinuousWithNormalisersIsBitIdenticalForAnyThreadCount) {
  PpoConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 24;
  c.env.shard_size = 8;
  c.env.normalize_obs = c.env.normalize_reward = true;
  c.env.max_episode_steps = 50;  // truncations, bootstrapped
  c.rollout_steps = 40;
  c.minibatches = 6;
  c.total_steps = 24 * 40 * 3;
  c.target_kl = 0.5;
  expect_same_for_any_threads<Ppo>(c);
}

TEST(OnPolicy, PpoGsdeIsBitIdenticalForAnyThreadCount) {
  PpoConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 24;
  c.env.shard_size = 8;
  c.net.head = "gsde";
  c.net.gsde_sample_every = 4;
  c.rollout_steps = 40;
  c.minibatches = 6;
  c.total_steps = 24 * 40 * 3;
  expect_same_for_any_threads<Ppo>(c);
}

TEST(OnPolicy, BookPpoWithWrappersIsBitIdenticalForAnyThreadCount) {
  PpoConfig c;
  c.env.env_id = "MountainCarContinuous-v0";
  c.env.num_envs = 20;
  c.env.shard_size = 8;
  c.env.action_every = 8;
  c.env.action_noise = 0.1;
  c.env.reward_shaping = "book_mountain_car";
  c.net.activation = "relu";
  c.net.init = "xavier";
  c.net.head = "gaussian_sigma";
  c.rollout_steps = 32;
  c.minibatches = 1;
  c.epochs = 10;
  c.total_steps = 20 * 32 * 3;
  expect_same_for_any_threads<Ppo>(c);
}

// total_episodes ends the run after the update in which the count is reached,
// whichever of it and total_steps comes first; the episodes are counted in the
// training state (so a resumed run stops at the same update).
TEST(OnPolicy, TotalEpisodesStopsTheRunAfterTheUpdateThatReachesIt) {
  PpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 16;
  c.rollout_steps = 32;
  c.total_steps = 16 * 32 * 40;
  c.total_episodes = 100;  // random-ish CartPole episodes last ~20 steps: a few updates
  const RunOutput out = run<Ppo>(c, 2);
  ASSERT_GE(out.episodes.size(), 100u);
  ASSERT_LT(out.updates.size(), 40u);
  // The update before the last had not reached the count yet.
  size_t before_last = 0;
  for (const EpisodeRecord& e : out.episodes)
    if (e.step <= out.updates[out.updates.size() - 2].steps) ++before_last;
  EXPECT_LT(before_last, 100u);
  ThreadPool pool(1);
  Ppo algo(c, pool);
  algo.train(nullptr);
  EXPECT_EQ(algo.run().episodes_done(), out.episodes.size());
  EXPECT_EQ(algo.run().update(), out.updates.size());
  // Resumed from a copy of the training state after 2 updates (what a
  // checkpoint holds): it stops at the same update.
  Ppo first(c, pool), second(c, pool);
  first.train(nullptr, 16 * 32 * 2);
  ASSERT_LT(first.run().episodes_done(), c.total_episodes);  // stopped mid-run
  ASSERT_NO_FATAL_FAILURE(copy_state(first.run().state_buffers(), second.run().state_buffers()));
  second.train(nullptr);
  EXPECT_EQ(second.run().update(), out.updates.size());
  EXPECT_EQ(second.run().episodes_done(), out.episodes.size());
}

TEST(OnPolicy, A2cDiscreteWithTrunkIsBitIdenticalForAnyThreadCount) {
  A2cConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 48;
  c.env.shard_size = 16;
  c.env.reward_scale = 0.01;
  c.net.trunk = {32, 16};
  c.net.actor_hidden = {};
  c.net.critic_hidden = {};
  c.net.activation = "elu";
  c.optim.kind = "adam";
  c.optim.weight_decay = 5e-4;
  c.rollout_steps = 25;
  c.total_steps = 48 * 25 * 6;
  expect_same_for_any_threads<A2c>(c);
}

TEST(OnPolicy, A2cContinuousIsBitIdenticalForAnyThreadCount) {
  A2cConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 24;
  c.env.shard_size = 8;
  c.env.normalize_obs = true;
  c.gae_lambda = 0.95;
  c.norm_adv = true;
  c.rollout_steps = 10;
  c.total_steps = 24 * 10 * 5;
  c.eval_average_tau = 0.1;  // the parameter average is part of the state
  expect_same_for_any_threads<A2c>(c);
}

// --- The parameter average (eval_average_tau) ---

A2cConfig averaged_a2c() {
  A2cConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 8;
  c.env.normalize_obs = true;
  c.rollout_steps = 5;
  c.total_steps = 8 * 5 * 10;
  c.optim.lr = 3e-3;  // updates that move the parameters visibly
  c.eval_average_tau = 0.25;
  return c;
}

// The plain mean of the first 1/tau = 4 updates' parameters, then
// average <- tau params + (1 - tau) average; checked against sums in double.
TEST(OnPolicy, ParameterAverageIsTheMeanThenAnExponentialAverage) {
  const A2cConfig c = averaged_a2c();
  ThreadPool pool(1);
  A2c run(c, pool);
  const std::vector<std::string> names{"actor_params", "critic_params", "log_std"};
  std::vector<std::vector<double>> expected(names.size()), sum(names.size());
  std::vector<std::vector<float>> live(names.size());
  for (int update = 1; update <= 8; ++update) {
    run.iterate();
    const std::vector<BufferView> state = run.run().state_buffers();
    for (size_t k = 0; k < names.size(); ++k) {
      live[k] = float_buffer(state, names[k]);
      const std::vector<float> average = float_buffer(state, ParameterAverage::name_of(names[k]));
      ASSERT_EQ(average.size(), live[k].size()) << names[k];
      sum[k].resize(live[k].size(), 0.0);
      expected[k].resize(live[k].size(), 0.0);
      double worst = 0.0;
      for (size_t i = 0; i < live[k].size(); ++i) {
        sum[k][i] += live[k][i];
        expected[k][i] =
            update <= 4 ? sum[k][i] / update : 0.25 * live[k][i] + 0.75 * expected[k][i];
        worst = std::max(worst, std::abs(average[i] - expected[k][i]));
      }
      EXPECT_LT(worst, 1e-6) << names[k] << " after update " << update;
    }
  }
  const std::vector<BufferView> state = run.run().state_buffers();
  for (size_t k = 0; k < names.size(); ++k)
    EXPECT_NE(float_buffer(state, ParameterAverage::name_of(names[k])), live[k])
        << names[k] << ": the average is not the last parameters";
}

// A run resumed from a copy of its state after 3 updates ends with the
// uninterrupted run's average (it is checkpointed with its count).
TEST(OnPolicy, ParameterAverageResumesBitExact) {
  const A2cConfig c = averaged_a2c();
  ThreadPool pool(2);
  A2c whole(c, pool), first(c, pool), second(c, pool);
  whole.train(nullptr);
  first.train(nullptr, 8 * 5 * 3);
  ASSERT_NO_FATAL_FAILURE(copy_state(first.run().state_buffers(), second.run().state_buffers()));
  second.train(nullptr);
  EXPECT_EQ(float_buffer(second.run().state_buffers(), "average_actor_params"),
            float_buffer(whole.run().state_buffers(), "average_actor_params"));
  EXPECT_EQ(second.run().state_digest().total, whole.run().state_digest().total);
}

// Evaluation (and so render and export) acts with the average: the same
// actions as a policy whose parameters are the average, not the last ones'.
TEST(OnPolicy, EvaluationActsWithTheParameterAverage) {
  const A2cConfig c = averaged_a2c();
  A2cConfig last = c;
  last.eval_average_tau = 0.0;
  ThreadPool pool(1);
  A2c algo(c, pool);
  algo.train(nullptr);
  const std::vector<BufferView> state = algo.run().state_buffers();
  // Loads the actor's buffers by name, each from `source(name)`.
  auto greedy_actions = [&](const A2cConfig& config, auto source) {
    OnPolicyActor actor(config, pool, 6, 77, ActorUse::Evaluation);
    for (const BufferView& to : actor.checkpoint_buffers()) {
      const std::string from = source(to.name);
      bool found = false;
      for (const BufferView& v : state)
        if (v.name == from) {
          EXPECT_EQ(v.count, to.count) << from;
          std::memcpy(to.data, v.data, v.count * dtype_size(v.dtype));
          found = true;
        }
      EXPECT_TRUE(found) << from;
    }
    actor.reset();
    std::vector<float> actions(6);
    actor.draw_actions(0, true, {}, actions);
    return actions;
  };
  auto same = [](const std::string& name) { return name; };
  auto average_of_parameters = [](const std::string& name) {
    const bool parameters = name.ends_with("_params") || name == "log_std";
    return parameters ? ParameterAverage::name_of(name) : name;
  };
  const std::vector<float> averaged = greedy_actions(c, same);
  EXPECT_EQ(averaged, greedy_actions(last, average_of_parameters));
  EXPECT_NE(averaged, greedy_actions(last, same));
}

// The first update of a fresh policy: the probability ratio is exactly 1, so
// nothing is clipped and the approximate KL is 0 before the first step.
TEST(OnPolicy, PpoFirstMinibatchSeesRatioOne) {
  PpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 8;
  c.rollout_steps = 16;
  c.epochs = 1;
  c.minibatches = 1;
  c.total_steps = 8 * 16;
  RunOutput out = run<Ppo>(c, 1);
  ASSERT_EQ(out.updates.size(), 1u);
  EXPECT_EQ(out.updates[0].clip_fraction, 0.0);
  EXPECT_EQ(out.updates[0].approx_kl, 0.0);
}

TEST(OnPolicy, BadConfigsNameTheKey) {
  auto message = [](auto&& fn) -> std::string {
    try {
      fn();
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  PpoConfig c;
  c.optim.lr = -1;
  EXPECT_NE(message([&] { validate(c); }).find("ppo.lr"), std::string::npos);
  c = PpoConfig{};
  c.env.num_envs = 0;
  EXPECT_NE(message([&] { validate(c); }).find("num_envs"), std::string::npos);
  c = PpoConfig{};
  c.minibatches = 3;
  c.env.num_envs = 5;
  c.rollout_steps = 7;
  EXPECT_NE(message([&] { validate(c); }).find("ppo.minibatches"), std::string::npos);
  c = PpoConfig{};
  c.env.env_id = "CartPole-v9";
  EXPECT_NE(message([&] { validate(c); }).find("CartPole-v9"), std::string::npos);
}

}  // namespace

// --- Episodes a wrapper ends (the book's LunarLander shaping) --------------------------------

TEST(OnPolicy, EndEpisodesMergesWithTheStepsOwnEndsInInstanceOrder) {
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 8;
  options.shard_size = 3;
  auto env = envs::make_vector_env("CartPole-v1", options, pool);
  env->reset(2);
  const std::vector<int32_t> left(8, 0);
  // Pushing left ends every episode within ~10 steps; stop at the first step that ends some.
  int t = 0;
  do {
    env->step(std::span<const int32_t>(left));
    ASSERT_LT(++t, 100);
  } while (env->finished_episodes().empty());
  std::vector<uint8_t> natural(env->terminated().begin(), env->terminated().end());
  const std::vector<float> before(env->observations().begin(), env->observations().end());
  std::vector<uint8_t> end(8, 0);
  end[1] = end[3] = end[6] = 1;
  for (size_t i = 0; i < 8; ++i) end[i] = end[i] || natural[i];  // flagging an ended one: no-op
  env->end_episodes(end);
  const auto finished = env->finished_episodes();
  size_t expected = 0;
  for (size_t i = 0; i < 8; ++i) expected += end[i];
  ASSERT_EQ(finished.size(), expected);
  for (size_t k = 0; k + 1 < finished.size(); ++k)
    EXPECT_LT(finished[k].instance, finished[k + 1].instance);
  for (const EpisodeEnd& e : finished) {
    EXPECT_TRUE(e.terminated);
    EXPECT_EQ(e.length, t) << e.instance;  // every instance started at the same reset
    EXPECT_EQ(env->terminated()[e.instance], 1);
    if (!natural[e.instance]) {
      // Ended here: its last observation is the final one, and a new episode began.
      for (size_t k = 0; k < 4; ++k)
        EXPECT_EQ(env->final_observations()[e.instance * 4 + k], before[e.instance * 4 + k]);
      EXPECT_NE(env->observations()[e.instance * 4], before[e.instance * 4]);
    }
  }
  EXPECT_THROW(env->end_episodes(std::vector<uint8_t>(3, 1)), InputError);
}

TEST(OnPolicy, BookRacingScheduleHasTheBooksEpisodeLengths) {
  EXPECT_EQ(envs::book_racing_episode_limit(0), 100);
  EXPECT_EQ(envs::book_racing_episode_limit(99), 100);
  EXPECT_EQ(envs::book_racing_episode_limit(100), 100);
  EXPECT_EQ(envs::book_racing_episode_limit(150), 550);
  EXPECT_EQ(envs::book_racing_episode_limit(199), 991);
  EXPECT_EQ(envs::book_racing_episode_limit(200), 1000);  // no jump at 200
  EXPECT_EQ(envs::book_racing_episode_limit(600), 3000);  // Racing-v0's own limit from here
  EXPECT_EQ(envs::find_episode_schedule("book_racing"), &envs::book_racing_episode_limit);
  EXPECT_EQ(envs::find_episode_schedule("none"), nullptr);
  EXPECT_THROW(envs::find_episode_schedule("book"), InputError);
}

// k-th episode: 3 + k steps, unlimited from the 5th on.
int64_t growing_limit(uint64_t episode) {
  return episode < 5 ? 3 + static_cast<int64_t>(episode) : 0;
}

TEST(OnPolicy, EpisodeScheduleTruncatesEachInstancesEpisodesAtItsLimit) {
  // Pendulum never terminates; its own limit is 200 steps. Every episode is
  // truncated, not terminated, at 3, 4, 5, 6, 7 steps, then at the env's
  // 200; the wrapper's episode counts are state.
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 2;
  WrapperOptions w;
  w.episode_limit = growing_limit;
  WrappedVectorEnv env(envs::make_vector_env("Pendulum-v1", options, pool), w);
  env.reset(4);
  const std::vector<float> torque(2, 0.5f);
  std::vector<int32_t> lengths;
  for (int t = 0; t < 230; ++t) {
    env.step(std::span<const float>(torque));
    for (const EpisodeEnd& e : env.finished_episodes()) {
      EXPECT_FALSE(e.terminated);
      EXPECT_EQ(env.truncated()[e.instance], 1);
      EXPECT_EQ(env.terminated()[e.instance], 0);
      if (e.instance == 0) lengths.push_back(e.length);
    }
  }
  EXPECT_EQ(lengths, (std::vector<int32_t>{3, 4, 5, 6, 7, 200}));
  bool counted = false;
  for (const BufferView& b : env.state_buffers())
    if (b.name == "wrapper_episode_index") {
      counted = true;
      EXPECT_EQ(static_cast<const uint64_t*>(b.data)[0], 6u);
    }
  EXPECT_TRUE(counted);
  // Without a schedule the wrapper's state has no such buffer (digests stay as they were).
  WrappedVectorEnv plain(envs::make_vector_env("Pendulum-v1", options, pool), WrapperOptions{});
  for (const BufferView& b : plain.state_buffers()) EXPECT_NE(b.name, "wrapper_episode_index");
}

TEST(OnPolicy, BookLunarLanderShapingEndsBelowThePadAndWhenStuck) {
  // Rows: falling below the pad; barely moving; below the pad but ended by
  // the env itself (its reward stands); flying.
  const float obs[] = {0.1f, 0.02f, 0.3f, 0.3f, 0.1f, 0.5f, 0.0f, 0.4f};
  const float next[] = {0.1f, -0.01f, 0.30005f, 0.3f, 0.1f, -0.2f, 0.02f, 0.38f};
  const uint8_t ended[] = {0, 0, 1, 0};
  double rewards[] = {2.0, 1.0, -100.0, 0.5};
  uint8_t end[] = {0, 0, 0, 0};
  envs::book_lunar_lander_shaping({4, 2, obs, next, ended, rewards, end});
  EXPECT_EQ(rewards[0], -1.0);
  EXPECT_EQ(end[0], 1);
  EXPECT_EQ(rewards[1], -0.5);
  EXPECT_EQ(end[1], 1);
  EXPECT_EQ(rewards[2], -100.0);
  EXPECT_EQ(end[2], 0);
  EXPECT_EQ(rewards[3], 0.5);
  EXPECT_EQ(end[3], 0);
  EXPECT_THROW(envs::find_reward_shaping("book_lunar_lander", "CartPole-v1"), InputError);
}

TEST(OnPolicy, WrapperEndsTheEpisodesShapingEnds) {
  // Free fall (no-op) over terrain that is often below the pad: the book's
  // rule ends those episodes when y < 0, before the crash; the episode's
  // record keeps the environment's own return, and the instance starts over.
  ThreadPool pool(2);
  VectorEnvOptions options;
  options.num_envs = 16;
  options.shard_size = 5;
  WrapperOptions w;
  w.shaping = envs::book_lunar_lander_shaping;
  WrappedVectorEnv env(envs::make_vector_env("LunarLander-v3", options, pool), w);
  auto reference = envs::make_vector_env("LunarLander-v3", options, pool);
  env.reset(6);
  reference->reset(6);
  const std::vector<int32_t> noop(16, 0);
  std::vector<double> true_return(16, 0.0);
  std::vector<uint8_t> diverged(16, 0);
  size_t shaped_ends = 0;
  for (int t = 0; t < 300; ++t) {
    env.step(std::span<const int32_t>(noop));
    reference->step(std::span<const int32_t>(noop));
    for (size_t i = 0; i < 16; ++i) {
      if (diverged[i]) continue;
      true_return[i] += reference->rewards()[i];
      const bool by_env = reference->terminated()[i] || reference->truncated()[i];
      if (by_env) {
        EXPECT_EQ(env.rewards()[i], reference->rewards()[i]) << i;  // the env's ends stand
        diverged[i] = 1;
        continue;
      }
      if (!env.terminated()[i]) {
        ASSERT_EQ(env.observations()[i * 8 + 1], reference->observations()[i * 8 + 1]) << i;
        continue;
      }
      // Ended by the rule: y < 0 in the final observation, reward -1.
      ++shaped_ends;
      diverged[i] = 1;
      EXPECT_LT(env.final_observations()[i * 8 + 1], 0.0f) << i;
      EXPECT_EQ(env.rewards()[i], -1.0);
      bool recorded = false;
      for (const EpisodeEnd& e : env.finished_episodes())
        if (e.instance == i) {
          recorded = true;
          EXPECT_TRUE(e.terminated);
          EXPECT_EQ(e.length, t + 1);
          EXPECT_DOUBLE_EQ(e.episode_return, true_return[i]);
        }
      EXPECT_TRUE(recorded) << i;
      EXPECT_GT(env.observations()[i * 8 + 1], 1.0f) << i;  // a new lander, high up
    }
  }
  EXPECT_GT(shaped_ends, 2u);
}
