// DDPG's parts (algos/ddpg.h): the deterministic policy gradient against
// finite differences through the critic, the Ornstein-Uhlenbeck process's
// statistics, and the config's refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "algos/continuous_control.h"
#include "algos/ddpg.h"
#include "algos/sac.h"
#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "io/config.h"
#include "runner/session.h"
#include "state_copy.h"

namespace lockstep {
namespace {

// -mean_b Q(s_b, mu(s_b)) by forward passes alone, in double.
double policy_loss(ThreadPool& pool, kernels::Network& actor, kernels::Network& critic,
                   const std::vector<float>& obs, size_t batch, const std::vector<float>& scale,
                   const std::vector<float>& bias) {
  const size_t d = actor.input_size(), ad = actor.output_size();
  actor.forward(pool, obs.data(), batch);
  std::vector<float> input(batch * (d + ad));
  for (size_t b = 0; b < batch; ++b) {
    for (size_t k = 0; k < d; ++k) input[b * (d + ad) + k] = obs[b * d + k];
    for (size_t k = 0; k < ad; ++k)
      input[b * (d + ad) + d + k] = scale[k] * actor.output()[b * ad + k] + bias[k];
  }
  critic.forward(pool, input.data(), batch);
  double sum = 0;
  for (size_t b = 0; b < batch; ++b) sum += critic.output()[b];
  return -sum / static_cast<double>(batch);
}

TEST(Ddpg, PolicyGradientMatchesFiniteDifferencesThroughTheCritic) {
  ThreadPool pool(2);
  algos::DdpgConfig c;
  c.net.actor_hidden = {8, 6};
  c.net.critic_hidden = {7};
  c.net.activation = "tanh";  // smooth, so central differences are accurate
  constexpr size_t d = 3, ad = 2, B = 5;
  kernels::Network actor(algos::ddpg_actor_spec(c, d, ad), B, 2, 11);
  kernels::Network critic(algos::ddpg_critic_spec(c, d, ad), B, 2, 12);
  RngStream rng(3, StreamPurpose::Test, 0);
  std::vector<float> obs(B * d);
  for (float& x : obs) x = static_cast<float>(rng.uniform(-1, 1));
  const std::vector<float> scale = {2.0f, 0.5f}, bias = {0.0f, 0.25f};
  std::vector<float> critic_input(B * (d + ad)), d_actor(B * ad);
  algos::policy_gradient(pool, actor, critic, obs, B, scale, bias, critic_input, d_actor);
  const std::vector<float> analytic(actor.grads().begin(), actor.grads().end());
  double worst = 0;
  for (size_t p = 0; p < actor.num_params(); ++p) {
    const float saved = actor.params()[p];
    constexpr float h = 1e-2f;
    actor.params()[p] = saved + h;
    const double up = policy_loss(pool, actor, critic, obs, B, scale, bias);
    actor.params()[p] = saved - h;
    const double down = policy_loss(pool, actor, critic, obs, B, scale, bias);
    actor.params()[p] = saved;
    const double numeric = (up - down) / (2.0 * h);
    worst = std::max(worst, std::abs(numeric - analytic[p]));
    EXPECT_NEAR(analytic[p], numeric, 2e-3 + 2e-2 * std::abs(numeric)) << "parameter " << p;
  }
  std::printf("DPG gradient: worst |analytic - numeric| %.2e over %zu parameters\n", worst,
              actor.num_params());
}

TEST(Ddpg, OrnsteinUhlenbeckHasItsStationaryStatistics) {
  // x' = x + theta (0 - x) dt + sigma sqrt(dt) N: stationary mean 0, variance
  // sigma^2 dt / (1 - (1 - theta dt)^2), lag-one correlation 1 - theta dt.
  constexpr double theta = 0.15, sigma = 0.2, dt = 0.5;
  constexpr size_t chains = 4000, steps = 400;
  std::vector<double> x(chains, 0.0), previous(chains);
  RngStream rng(5, StreamPurpose::Test, 1);
  double sum = 0, square = 0, lagged = 0;
  size_t count = 0;
  for (size_t t = 0; t < steps; ++t) {
    previous = x;
    algos::ou_step(x, theta, sigma, dt, rng);
    if (t < 200) continue;  // past the burn-in (the correlation time is 1 / (theta dt) ~ 13)
    for (size_t i = 0; i < chains; ++i) {
      sum += x[i];
      square += x[i] * x[i];
      lagged += x[i] * previous[i];
      ++count;
    }
  }
  const double mean = sum / count, variance = square / count - mean * mean;
  const double expected = sigma * sigma * dt / (1 - (1 - theta * dt) * (1 - theta * dt));
  EXPECT_NEAR(mean, 0.0, 0.02 * std::sqrt(expected));
  EXPECT_NEAR(variance, expected, 0.03 * expected);
  EXPECT_NEAR(lagged / square, 1 - theta * dt, 0.01);
}

TEST(Ddpg, ScriptedEpisodesActWithTheScriptedAction) {
  // The first episode of each instance with torque 1.5 throughout: its return
  // is that of the same env driven by hand; the second episode (the warm-up's
  // random actions) is another.
  algos::DdpgConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 2;
  c.total_steps = 1200;
  c.loop.learning_starts = 1000;
  c.loop.iteration_steps = 1200;
  c.scripted_episodes = 1;
  c.scripted_action = {1.5};
  ThreadPool pool(1);
  algos::DdpgTrainer trainer(c, pool);
  trainer.iterate();
  algos::OnPolicyEnv by_hand(c.env, pool, c.seed, true);
  by_hand.reset();
  const std::vector<float> torque(2, 1.5f);
  std::vector<double> returns(2, 0.0);
  for (int t = 0; t < 200; ++t) {
    by_hand.step(std::span<const float>(torque));
    for (size_t i = 0; i < 2; ++i) returns[i] += by_hand.env().rewards()[i];
  }
  const auto episodes = trainer.episodes();
  ASSERT_EQ(episodes.size(), 6u);  // 3 episodes of 200 steps per instance
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(episodes[i].instance, i);
    EXPECT_DOUBLE_EQ(episodes[i].episode_return, returns[i]);
    EXPECT_NE(episodes[2 + i].episode_return, episodes[i].episode_return);
  }
}

TEST(Ddpg, PlannedUpdatesAreWhatTheLoopRuns) {
  // The annealed learning rates' schedule length: the sum of updates_due
  // over the run's vector steps, and every policy_every-th of those.
  for (size_t num_envs : {1, 3, 8})
    for (uint64_t learning_starts : {0, 5, 100})
      for (uint64_t train_every : {1, 2, 7})
        for (size_t gradient_steps : {1, 3})
          for (uint64_t policy_every : {1, 2, 3}) {
            algos::ReplayLoopConfig loop;
            loop.learning_starts = learning_starts;
            loop.train_every = train_every;
            loop.gradient_steps = gradient_steps;
            loop.policy_every = policy_every;
            const uint64_t run_steps = 600 * num_envs;
            uint64_t critic = 0, actor = 0;
            for (uint64_t first = 0; first < run_steps; first += num_envs)
              for (uint64_t k = algos::updates_due(loop, first, num_envs); k > 0; --k)
                actor += critic++ % policy_every == 0;
            const algos::PlannedUpdates planned = algos::planned_updates(loop, run_steps);
            EXPECT_EQ(planned.critic, critic) << num_envs << " " << learning_starts;
            EXPECT_EQ(planned.actor, actor) << num_envs << " " << learning_starts;
          }
}

// Trains a 3-iteration run; whether its actor's parameters changed in the last.
bool actor_moves_in_last_iteration(algos::Trainer& trainer) {
  const auto actor_params = [&] {
    for (const BufferView& b : trainer.state())
      if (b.name == "actor_params") {
        const auto* p = static_cast<const float*>(b.data);
        return std::vector<float>(p, p + b.count);
      }
    ADD_FAILURE() << "no actor_params";
    return std::vector<float>{};
  };
  trainer.iterate();
  trainer.iterate();
  const std::vector<float> before_last = actor_params();
  trainer.iterate();
  EXPECT_FALSE(trainer.more(0));
  return actor_params() != before_last;
}

TEST(Ddpg, AnnealedLearningRatesLastTheWholeRun) {
  // lr annealed to 0 over the run's updates: the actor still moves in the
  // last iteration (a schedule of one update would have stopped it at once).
  // DDPG's wiring, and SAC's (whose LunarLanderContinuous preset anneals).
  ThreadPool pool(1);
  algos::DdpgConfig c;
  c.env.env_id = "Pendulum-v1";
  c.total_steps = 600;
  c.loop.learning_starts = 100;
  c.loop.batch_size = 32;
  c.loop.iteration_steps = 200;
  c.actor_optim.anneal_lr = true;
  c.critic_optim.anneal_lr = true;
  algos::DdpgTrainer ddpg(c, pool);
  EXPECT_TRUE(actor_moves_in_last_iteration(ddpg));
  algos::SacConfig s;
  s.env.env_id = "Pendulum-v1";
  s.total_steps = 600;
  s.loop.learning_starts = 100;
  s.loop.batch_size = 32;
  s.loop.iteration_steps = 200;
  s.actor_optim.anneal_lr = s.critic_optim.anneal_lr = s.alpha_optim.anneal_lr = true;
  s.net.actor_hidden = s.net.critic_hidden = {32, 32};
  algos::SacTrainer sac(s, pool);
  EXPECT_TRUE(actor_moves_in_last_iteration(sac));
}

TEST(Ddpg, ConfigsItCannotTrainAreRefused) {
  const auto refused = [](algos::DdpgConfig c, const std::string& expected) {
    try {
      algos::validate(c);
      ADD_FAILURE() << "accepted: " << expected;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  algos::DdpgConfig c;
  c.env.env_id = "Pendulum-v1";
  c.total_steps = 5000;
  c.loop.learning_starts = 1000;
  algos::validate(c);  // the base is fine
  algos::DdpgConfig discrete = c;
  discrete.env.env_id = "CartPole-v1";
  refused(discrete, "DDPG needs continuous (Box) actions");
  algos::DdpgConfig noise = c;
  noise.noise_scale = -0.1;
  refused(noise, "ddpg.noise_scale");
  algos::DdpgConfig tau = c;
  tau.loop.tau = 0;
  refused(tau, "ddpg.tau");
  tau.loop.tau = 1.5;
  refused(tau, "ddpg.tau");
  algos::DdpgConfig batch = c;
  batch.loop.buffer_size = 100;
  batch.loop.batch_size = 256;
  refused(batch, "ddpg.batch_size: 256 is more than the replay holds");
  algos::DdpgConfig scripted = c;
  scripted.scripted_episodes = 10;
  scripted.scripted_action = {0.0, 1.0};
  refused(scripted, "ddpg.scripted_action: 2 values for 1 action dimensions of Pendulum-v1");
  scripted.scripted_action = {3.0};
  refused(scripted, "ddpg.scripted_action: value 0 is outside the action space");
}

}  // namespace
}  // namespace lockstep

namespace lockstep {
namespace {

TEST(Td3, TwinTargetsTakeTheSmallerCritic) {
  const std::vector<float> q1 = {1.0f, -2.0f, 5.0f}, q2 = {3.0f, -1.0f, 4.0f};
  const std::vector<float> returns = {0.5f, 0.5f, 1.0f}, discounts = {0.9f, 0.0f, 0.5f};
  std::vector<float> y(3);
  algos::twin_targets(q1, q2, returns, discounts, y);
  EXPECT_FLOAT_EQ(y[0], 0.5f + 0.9f * 1.0f);
  EXPECT_FLOAT_EQ(y[1], 0.5f);  // terminal: no bootstrap
  EXPECT_FLOAT_EQ(y[2], 1.0f + 0.5f * 4.0f);
}

TEST(Td3, TargetSmoothingNoiseIsClippedAndActionsBounded) {
  const Space box = Space::box({-2.0, 0.0}, {2.0, 1.0}, Dtype::Float32);
  const std::vector<float> scale = {2.0f, 0.5f}, bias = {0.0f, 0.5f};
  constexpr size_t B = 4000;
  std::vector<float> raw(B * 2, 0.0f), actions(B * 2);
  raw[0] = 0.9f;  // near the bound: clipped to it
  // Wide noise: every draw is clipped to +-0.5 half ranges (+-1 of torque, +-0.25 of the second).
  algos::smoothed_target_actions(raw, scale, bias, box, 10.0, 0.5, 7, 3, actions);
  size_t at_clip = 0;
  for (size_t b = 1; b < B; ++b) {
    EXPECT_LE(std::abs(actions[b * 2]), 1.0f + 1e-6f);
    EXPECT_GE(actions[b * 2 + 1], 0.25f - 1e-6f);
    EXPECT_LE(actions[b * 2 + 1], 0.75f + 1e-6f);
    at_clip += std::abs(actions[b * 2]) == 1.0f;
  }
  EXPECT_GT(at_clip, B * 9 / 10);
  EXPECT_EQ(actions[0], 2.0f);  // 2 x (0.9 + 0.5) clipped to the bound
  // Narrow noise: N(0, 0.1) in half ranges, unclipped: a torque std of 0.2; a
  // pure function of (seed, update), another update draws other noise.
  algos::smoothed_target_actions(raw, scale, bias, box, 0.1, 0.5, 7, 3, actions);
  double sum = 0, square = 0;
  for (size_t b = 1; b < B; ++b) {
    sum += actions[b * 2];
    square += actions[b * 2] * actions[b * 2];
  }
  const double mean = sum / (B - 1), sd = std::sqrt(square / (B - 1) - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.02);
  EXPECT_NEAR(sd, 0.2, 0.01);
  std::vector<float> again(B * 2), other(B * 2);
  algos::smoothed_target_actions(raw, scale, bias, box, 0.1, 0.5, 7, 3, again);
  algos::smoothed_target_actions(raw, scale, bias, box, 0.1, 0.5, 7, 4, other);
  EXPECT_EQ(again, actions);
  EXPECT_NE(other, actions);
}

// --- The actor's parameter average (eval_average_tau), DDPG's, TD3's and SAC's ---

using test_support::float_buffer;

uint64_t average_updates(const std::vector<BufferView>& state) {
  for (const BufferView& v : state)
    if (v.name == "average_updates") return static_cast<const uint64_t*>(v.data)[0];
  ADD_FAILURE() << "no state buffer 'average_updates'";
  return 0;
}

std::unique_ptr<algos::AlgorithmConfig> averaged_config(const std::string& algo, double tau) {
  io::Config config = io::Config::parse(
      "algo = \"" + algo + "\"\nenv_id = \"Pendulum-v1\"\nnum_envs = 1\ntotal_steps = 40\n" +
          "[net]\nactor_hidden = [16]\ncritic_hidden = [16]\n[actor]\nlr = 0.01\n[" + algo +
          "]\nlearning_starts = 30\nbatch_size = 8\niteration_steps = 1\npolicy_every = 1\n" +
          "eval_average_tau = " + std::to_string(tau) + "\n",
      "averaged.toml");
  return runner::read_algorithm_config(config, runner::read_algo(config));
}

class ActorAverage : public testing::TestWithParam<const char*> {};

// The average is the plain mean of the first 1/tau = 4 actor updates'
// parameters, then average <- tau actor + (1 - tau) average (checked against
// sums in double), and it is what evaluation, render and export load.
TEST_P(ActorAverage, IsTheMeanThenAnExponentialAverageAndWhatTheActorLoads) {
  const std::string algo = GetParam();
  const auto averaged = averaged_config(algo, 0.25);
  ThreadPool pool(1);
  const auto trainer = averaged->trainer(pool);
  std::vector<double> sum, expected;
  std::vector<float> live;
  uint64_t seen = 0;
  while (trainer->more(0)) {
    trainer->iterate();
    const std::vector<BufferView> state = trainer->state();
    const uint64_t n = average_updates(state);
    if (n == seen) continue;  // the warm-up's steps: no actor update
    ASSERT_EQ(n, seen + 1) << "one actor update a step";
    seen = n;
    live = float_buffer(state, "actor_params");
    sum.resize(live.size(), 0.0);
    expected.resize(live.size(), 0.0);
    double worst = 0.0;
    const std::vector<float> average = float_buffer(state, "average_actor_params");
    ASSERT_EQ(average.size(), live.size());
    for (size_t i = 0; i < live.size(); ++i) {
      sum[i] += live[i];
      expected[i] = n <= 4 ? sum[i] / static_cast<double>(n) : 0.25 * live[i] + 0.75 * expected[i];
      worst = std::max(worst, std::abs(average[i] - expected[i]));
    }
    EXPECT_LT(worst, 1e-6) << "after actor update " << n;
  }
  EXPECT_EQ(seen, 10u);  // steps 30-39
  EXPECT_NE(float_buffer(trainer->state(), "average_actor_params"), live);
  const auto actor = averaged->actor(pool, 2, 7, algos::ActorUse::Evaluation);
  const std::vector<BufferView> loads = actor->checkpoint_buffers();
  ASSERT_EQ(loads.size(), 1u);
  EXPECT_EQ(loads[0].name, "average_actor_params");
  EXPECT_EQ(loads[0].count, live.size());
  // Without the key: no average in the state, and the actor loads the last parameters.
  const auto last = averaged_config(algo, 0.0);
  for (const BufferView& v : last->trainer(pool)->state())
    EXPECT_FALSE(v.name.starts_with("average_")) << v.name;
  EXPECT_EQ(last->actor(pool, 2, 7, algos::ActorUse::Evaluation)->checkpoint_buffers()[0].name,
            "actor_params");
}

INSTANTIATE_TEST_SUITE_P(ContinuousControl, ActorAverage, testing::Values("ddpg", "td3", "sac"));

}  // namespace
}  // namespace lockstep
