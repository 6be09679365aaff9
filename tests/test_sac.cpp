// SAC's parts (algos/sac.h, kernels/distributions.h): the tanh-squashed
// Gaussian's log-density against the change of variables and its
// normalisation, its pathwise gradient and the whole actor gradient against
// finite differences, the soft twin target, the temperature's update, and
// the config's refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "algos/optimizer.h"
#include "algos/sac.h"
#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "kernels/distributions.h"

namespace lockstep {
namespace {

TEST(Sac, SquashedGaussianLogProbIsTheChangeOfVariables) {
  // log pi(y) = log N(u; mean, std) - log(dy/du), u = atanh(y), dy/du = 1 - y^2
  // (up to the 1e-6 that keeps the log finite at |y| -> 1).
  const double mean = 0.3, log_std = -0.4, sigma = std::exp(log_std);
  for (double eps : {-2.5, -1.0, 0.0, 0.7, 1.9}) {
    double y = 0;
    const double lp = kernels::squashed_gaussian_sample(&mean, &log_std, &eps, 1, &y);
    const double u = mean + sigma * eps;
    const double gauss = -0.5 * eps * eps - log_std - 0.5 * std::log(2 * std::numbers::pi);
    EXPECT_NEAR(y, std::tanh(u), 1e-15);
    EXPECT_NEAR(lp, gauss - std::log(1 - y * y), 1e-5) << "eps " << eps;
  }
  // The density integrates to 1 over (-1, 1): sum over a fine grid of u,
  // pi(y(u)) dy/du du, which is the Gaussian's mass.
  double mass = 0;
  const double du = 1e-4;
  for (double u = mean - 12 * sigma; u < mean + 12 * sigma; u += du) {
    const double eps = (u - mean) / sigma;
    double y = 0;
    const double lp = kernels::squashed_gaussian_sample(&mean, &log_std, &eps, 1, &y);
    mass += std::exp(lp) * (1 - y * y) * du;
  }
  EXPECT_NEAR(mass, 1.0, 1e-4);
}

TEST(Sac, SquashedGaussianGradientMatchesFiniteDifferences) {
  // L = sum_k d_y[k] y_k + c log pi(y), eps fixed, in double.
  constexpr size_t d = 3;
  const double eps[d] = {0.8, -1.3, 0.1}, d_y[d] = {0.5, -2.0, 1.5};
  const double c = 0.7;
  double mean[d] = {0.2, -0.9, 1.4}, log_std[d] = {-0.5, 0.3, -1.2}, y[d];
  const auto loss = [&] {
    const double lp = kernels::squashed_gaussian_sample(mean, log_std, eps, d, y);
    double l = c * lp;
    for (size_t k = 0; k < d; ++k) l += d_y[k] * y[k];
    return l;
  };
  loss();
  double grad_mean[d], grad_log_std[d];
  kernels::squashed_gaussian_backward(log_std, eps, y, d, d_y, c, grad_mean, grad_log_std);
  for (size_t k = 0; k < d; ++k)
    for (double* param : {&mean[k], &log_std[k]}) {
      const double saved = *param, h = 1e-6;
      *param = saved + h;
      const double up = loss();
      *param = saved - h;
      const double down = loss();
      *param = saved;
      const double numeric = (up - down) / (2 * h);
      const double analytic = param == &mean[k] ? grad_mean[k] : grad_log_std[k];
      EXPECT_NEAR(analytic, numeric, 1e-6 * (1 + std::abs(numeric))) << "dimension " << k;
    }
}

// SB3's policy loss by forward passes alone: mean_b [alpha log pi - min(Q1, Q2)].
double policy_loss(ThreadPool& pool, const algos::SacConfig& c, kernels::Network& actor,
                   kernels::Network& q1, kernels::Network& q2, const std::vector<float>& obs,
                   size_t batch, const std::vector<float>& eps, const algos::ActionBounds& bounds,
                   float alpha) {
  const size_t d = actor.input_size(), ad = bounds.scale.size();
  actor.forward(pool, obs.data(), batch);
  std::vector<float> y(batch * ad), lp(batch), input(batch * (d + ad));
  algos::sac_policy_head(actor.output(), eps, ad, c.log_std_min, c.log_std_max, y, lp);
  for (size_t b = 0; b < batch; ++b) {
    for (size_t k = 0; k < d; ++k) input[b * (d + ad) + k] = obs[b * d + k];
    for (size_t k = 0; k < ad; ++k)
      input[b * (d + ad) + d + k] = bounds.scale[k] * y[b * ad + k] + bounds.bias[k];
  }
  q1.forward(pool, input.data(), batch);
  const std::vector<float> first(q1.output().begin(), q1.output().end());
  q2.forward(pool, input.data(), batch);
  double sum = 0;
  for (size_t b = 0; b < batch; ++b)
    sum += static_cast<double>(alpha) * lp[b] - std::min(first[b], q2.output()[b]);
  return sum / static_cast<double>(batch);
}

// With log_std_max -3, every log-std head (a small tanh net's outputs, near
// 0) is clipped: the loss does not depend on it and the clip passes no gradient.
class SacPolicyGradient : public ::testing::TestWithParam<double> {};

TEST_P(SacPolicyGradient, MatchesFiniteDifferencesThroughBothCritics) {
  ThreadPool pool(2);
  algos::SacConfig c;
  c.log_std_max = GetParam();
  c.net.actor_hidden = {8, 6};
  c.net.critic_hidden = {7};
  c.net.activation = "tanh";  // smooth, so central differences are accurate
  constexpr size_t d = 3, ad = 2, B = 6;
  kernels::Network actor(algos::sac_actor_spec(c, d, ad), B, 2, 11);
  kernels::Network q1(algos::sac_critic_spec(c, d, ad, "critic"), B, 2, 12);
  kernels::Network q2(algos::sac_critic_spec(c, d, ad, "critic2"), B, 2, 13);
  RngStream rng(3, StreamPurpose::Test, 0);
  std::vector<float> obs(B * d), eps(B * ad);
  for (float& x : obs) x = static_cast<float>(rng.uniform(-1, 1));
  for (float& x : eps) x = rng.normal_float();
  const algos::ActionBounds bounds(Space::box({-2.0, 0.0}, {2.0, 1.0}, Dtype::Float32));
  constexpr float alpha = 0.4f;
  algos::SacPolicyScratch scratch(B, d, ad);
  double mean_log_prob = 0;
  const double loss = algos::sac_policy_gradient(pool, c, actor, q1, q2, obs, B, eps, bounds, alpha,
                                                 scratch, mean_log_prob);
  EXPECT_NEAR(loss, policy_loss(pool, c, actor, q1, q2, obs, B, eps, bounds, alpha), 1e-6);
  // Unclipped, both critics are the smaller on some rows, or the test would
  // not cover the min.
  size_t first_smaller = 0;
  for (size_t b = 0; b < B; ++b) first_smaller += scratch.d_q1[b] != 0;
  if (c.log_std_max > 0) {
    EXPECT_GT(first_smaller, 0u);
    EXPECT_LT(first_smaller, B);
  }
  const std::vector<float> analytic(actor.grads().begin(), actor.grads().end());
  double worst = 0;
  for (size_t p = 0; p < actor.num_params(); ++p) {
    const float saved = actor.params()[p];
    constexpr float h = 1e-2f;
    actor.params()[p] = saved + h;
    const double up = policy_loss(pool, c, actor, q1, q2, obs, B, eps, bounds, alpha);
    actor.params()[p] = saved - h;
    const double down = policy_loss(pool, c, actor, q1, q2, obs, B, eps, bounds, alpha);
    actor.params()[p] = saved;
    const double numeric = (up - down) / (2.0 * h);
    worst = std::max(worst, std::abs(numeric - analytic[p]));
    EXPECT_NEAR(analytic[p], numeric, 3e-3 + 2e-2 * std::abs(numeric)) << "parameter " << p;
  }
  std::printf(
      "SAC actor gradient (log_std_max %g): worst |analytic - numeric| %.2e over %zu "
      "parameters\n",
      c.log_std_max, worst, actor.num_params());
}
INSTANTIATE_TEST_SUITE_P(LogStdClip, SacPolicyGradient, ::testing::Values(2.0, -3.0));

TEST(Sac, SoftTwinTargetTakesTheSmallerCriticMinusTheEntropyTerm) {
  const std::vector<float> q1 = {1.0f, -2.0f, 5.0f}, q2 = {3.0f, -1.0f, 4.0f};
  const std::vector<float> log_probs = {-0.5f, 2.0f, 1.0f};
  const std::vector<float> returns = {0.5f, 0.5f, 1.0f}, discounts = {0.9f, 0.0f, 0.5f};
  std::vector<float> y(3);
  algos::soft_twin_targets(q1, q2, log_probs, 0.2f, returns, discounts, y);
  EXPECT_FLOAT_EQ(y[0], 0.5f + 0.9f * (1.0f - 0.2f * -0.5f));
  EXPECT_FLOAT_EQ(y[1], 0.5f);  // terminal: no bootstrap
  EXPECT_FLOAT_EQ(y[2], 1.0f + 0.5f * (4.0f - 0.2f * 1.0f));
}

TEST(Sac, TemperatureRisesWhenEntropyIsBelowTargetAndFallsAbove) {
  // grad log_alpha = -mean(log pi + target): entropy -mean(log pi) below
  // the target gives a negative gradient, so descent raises alpha.
  const std::vector<float> low_entropy = {1.5f, 2.5f}, high_entropy = {-3.0f, -1.0f};
  EXPECT_DOUBLE_EQ(algos::temperature_gradient(low_entropy, -1.0), -(2.0 - 1.0));
  EXPECT_DOUBLE_EQ(algos::temperature_gradient(high_entropy, -1.0), -(-2.0 - 1.0));
  for (bool low : {true, false}) {
    const algos::OptimizerConfig adam = algos::off_policy_optim(1e-2);
    std::vector<float> log_alpha = {0.0f}, grad = {0.0f};
    const std::vector<std::span<float>> params = {log_alpha}, grads = {grad};
    algos::BlockOptimizer optimizer(adam, params, 1);
    for (uint64_t step = 0; step < 100; ++step) {
      grad[0] =
          static_cast<float>(algos::temperature_gradient(low ? low_entropy : high_entropy, -1.0));
      optimizer.step(params, grads, step);
    }
    // Adam's steps are ~lr each: 100 steps move log alpha by ~1.
    if (low)
      EXPECT_NEAR(log_alpha[0], 1.0, 0.05);
    else
      EXPECT_NEAR(log_alpha[0], -1.0, 0.05);
  }
}

TEST(Sac, ConfigsItCannotTrainAreRefused) {
  const auto refused = [](algos::SacConfig c, const std::string& expected) {
    try {
      algos::validate(c);
      ADD_FAILURE() << "accepted: " << expected;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  algos::SacConfig c;
  c.env.env_id = "Pendulum-v1";
  c.total_steps = 5000;
  algos::validate(c);  // the base is fine
  algos::SacConfig discrete = c;
  discrete.env.env_id = "CartPole-v1";
  refused(discrete, "SAC needs continuous (Box) actions");
  algos::SacConfig tau = c;
  tau.loop.tau = 0;
  refused(tau, "sac.tau");
  algos::SacConfig batch = c;
  batch.loop.buffer_size = 100;
  refused(batch, "sac.batch_size: 256 is more than the replay holds");
  algos::SacConfig alpha = c;
  alpha.alpha = 0;
  refused(alpha, "sac.alpha");
  algos::SacConfig bounds = c;
  bounds.log_std_min = 3;
  refused(bounds, "sac.log_std_min: 3 is not below sac.log_std_max 2");
}

}  // namespace
}  // namespace lockstep
