// TRPO: the exact Fisher-vector product against an explicit Fisher matrix and
// against differences of the KL's gradient (every head), conjugate gradient
// on known systems, the line search's acceptance rule, determinism over
// thread counts and the refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "algos/trpo.h"
#include "engine/digest.h"
#include "engine/error.h"
#include "envs/registry.h"
#include "kernels/conjugate_gradient.h"

using namespace lockstep;
using namespace lockstep::algos;

namespace {

// One (row, action, weight) of an expectation over each row's actions:
// categorical, every action weighted by its probability; Gaussian, the
// 3-point Gauss-Hermite rule (nodes 0, +-sqrt 3; weights 2/3, 1/6, 1/6),
// exact here because a Gaussian score is a polynomial of degree 2 in the
// standardised action, so a product of two scores has degree 4 < 6.
struct Draw {
  size_t row;
  std::vector<float> action;  // one int (as a float) or action_dim floats
  double weight;
};

struct Fixture {
  ThreadPool pool{2};
  EnvSpec spec;
  size_t batch = 6, obs_dim = 0;
  ActorCritic ac;
  std::vector<float> obs;
  Fixture(const NetConfig& net, const char* env_id)
      : spec(envs::find_env(env_id).spec),
        obs_dim(spec.observation_space.flat_size()),
        ac(net, spec, batch, 2, 11),
        obs(batch * obs_dim) {
    RngStream rng(5, StreamPurpose::Test, 0);
    for (float& x : obs) x = rng.uniform_float() * 2.0f - 1.0f;
  }
  size_t params() const { return ac.policy_param_count(); }

  // The current policy's draws (the expectation a Fisher matrix or a KL
  // from this policy is taken over).
  std::vector<Draw> draws() {
    ac.forward_policy(pool, obs.data(), batch);
    std::vector<Draw> out;
    std::vector<float> dist(ac.distribution_width());
    for (size_t r = 0; r < batch; ++r) {
      ac.distribution(r, dist.data());
      if (ac.discrete()) {
        float lp[16];
        kernels::log_softmax(dist.data(), dist.size(), lp);
        for (size_t a = 0; a < dist.size(); ++a)
          out.push_back({r, {static_cast<float>(a)}, std::exp(static_cast<double>(lp[a]))});
        continue;
      }
      check_one_dimensional(ac.action_dim());
      const double mean = dist[0], std = std::exp(static_cast<double>(dist[1]));
      for (auto [node, weight] :
           {std::pair{0.0, 2.0 / 3}, {std::sqrt(3.0), 1.0 / 6}, {-std::sqrt(3.0), 1.0 / 6}})
        out.push_back({r, {static_cast<float>(mean + std * node)}, weight});
    }
    return out;
  }
  static void check_one_dimensional(size_t d) { ASSERT_EQ(d, 1u) << "the quadrature here is 1-d"; }

  // d log pi(action | obs_row) / d(policy parameters) at the current policy.
  std::vector<float> score(const Draw& d) {
    ac.forward_policy(pool, obs.data(), batch);
    ac.zero_policy_grads(batch);
    auto unit = [](float, float) { return std::pair<float, float>{1.0f, 0.0f}; };
    if (ac.discrete()) {
      const auto action = static_cast<int32_t>(d.action[0]);
      ac.policy_loss_row(d.row, &action, unit);
    } else {
      ac.policy_loss_row(d.row, d.action.data(), unit);
    }
    std::vector<float> g(params());
    ac.policy_backward(pool, g);
    return g;
  }

  // The gradient of the mean KL(old || current), old given by its draws:
  // -E_old[score of the current policy] / batch.
  std::vector<double> kl_gradient(const std::vector<Draw>& old) {
    std::vector<double> g(params(), 0.0);
    for (const Draw& d : old) {
      const std::vector<float> s = score(d);
      for (size_t i = 0; i < g.size(); ++i) g[i] -= d.weight * s[i] / static_cast<double>(batch);
    }
    return g;
  }

  std::vector<float> fvp(const std::vector<float>& v) {
    ac.forward_policy(pool, obs.data(), batch);
    std::vector<float> out(params());
    ac.fisher_vector_product(pool, v, out);
    return out;
  }
};

std::vector<float> random_vector(size_t n, uint32_t index) {
  RngStream rng(9, StreamPurpose::Test, index);
  std::vector<float> v(n);
  for (float& x : v) x = rng.uniform_float() * 2.0f - 1.0f;
  return v;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::fabs(x));
  return m;
}

// Measured gaps (largest entry, relative to max(1, |F v|)): against the
// explicit matrix 2e-8 to 1.8e-7 (float rounding); against the differences
// at e = 3e-3, 4e-6 to 1.4e-4 (their O(e^2) error). The bounds are 2e-6 and 1e-3.
void check_fisher(const NetConfig& net, const char* env_id, bool differences = true) {
  Fixture f(net, env_id);
  const size_t n = f.params();
  const std::vector<Draw> old = f.draws();
  // The explicit Fisher matrix E[score score^T] / batch, from reverse-mode
  // scores only: no Hessian formula, no forward-mode product.
  std::vector<double> fisher(n * n, 0.0);
  for (const Draw& d : old) {
    const std::vector<float> s = f.score(d);
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < n; ++j)
        fisher[i * n + j] += d.weight * s[i] * s[j] / static_cast<double>(f.batch);
  }
  for (uint32_t trial = 0; trial < 3; ++trial) {
    const std::vector<float> v = random_vector(n, trial);
    const std::vector<float> product = f.fvp(v);
    std::vector<double> explicit_product(n, 0.0), gap(n);
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < n; ++j) explicit_product[i] += fisher[i * n + j] * v[j];
    for (size_t i = 0; i < n; ++i) gap[i] = product[i] - explicit_product[i];
    EXPECT_LT(max_abs(gap), 2e-6 * std::max(1.0, max_abs(explicit_product)))
        << env_id << ": F v against the explicit Fisher matrix";

    if (!differences) continue;
    // Central differences of the KL's gradient along v: (g(+e) - g(-e)) / 2e = F v + O(e^2).
    std::vector<float> theta(n), moved(n);
    f.ac.get_policy_params(theta);
    const double eps = 3e-3;
    auto kl_gradient_at = [&](double step) {
      for (size_t i = 0; i < n; ++i) moved[i] = theta[i] + static_cast<float>(step) * v[i];
      f.ac.set_policy_params(moved);
      return f.kl_gradient(old);
    };
    const std::vector<double> up = kl_gradient_at(eps), down = kl_gradient_at(-eps);
    f.ac.set_policy_params(theta);
    for (size_t i = 0; i < n; ++i) gap[i] = product[i] - (up[i] - down[i]) / (2 * eps);
    EXPECT_LT(max_abs(gap), 1e-3 * std::max(1.0, max_abs(explicit_product)))
        << env_id << ": F v against differences of the KL's gradient";
  }
}

TEST(Trpo, FisherProductMatchesExplicitFisherCategorical) {
  NetConfig net;
  net.actor_hidden = {8};
  net.critic_hidden = {4};
  net.actor_out_gain = 1.0;  // probabilities away from uniform
  check_fisher(net, "Acrobot-v1");
}

TEST(Trpo, FisherProductMatchesExplicitFisherGaussian) {
  NetConfig net;
  net.actor_hidden = {8, 6};
  net.critic_hidden = {4};
  net.actor_out_gain = 1.0;
  net.init_log_std = -0.3;
  check_fisher(net, "Pendulum-v1");
}

TEST(Trpo, FisherProductMatchesExplicitFisherStateDependentStd) {
  NetConfig net;
  net.actor_hidden = {8};
  net.critic_hidden = {4};
  net.activation = "relu";
  net.init = "xavier";
  net.bias = 0.05;
  net.actor_out_gain = 1.0;
  net.head = "gaussian_sigma";
  check_fisher(net, "MountainCarContinuous-v0");
}

TEST(Trpo, FisherProductMatchesExplicitFisherGsde) {
  NetConfig net;
  net.actor_hidden = {8, 6};
  net.critic_hidden = {4};
  net.actor_out_gain = 1.0;
  net.head = "gsde";
  net.init_log_std = -0.5;
  // The explicit matrix only: gsde's sigma reads the features without their
  // gradient (SB3's), so moving the parameters moves sigma in a way the
  // detached gradient leaves out, and differences of it are not F v.
  check_fisher(net, "Pendulum-v1", false);
}

// --- Conjugate gradient ----------------------------------------------------------------------

TEST(Trpo, ConjugateGradientSolvesAKnownSystem) {
  const size_t n = 12;
  // A = M M^T + I (SPD), x* known, b = A x*.
  const std::vector<float> m = random_vector(n * n, 20), x_star = random_vector(n, 21);
  std::vector<double> a(n * n, 0.0);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) {
      for (size_t k = 0; k < n; ++k)
        a[i * n + j] += static_cast<double>(m[i * n + k]) * m[j * n + k];
      if (i == j) a[i * n + j] += 1.0;
    }
  auto times = [&](std::span<const float> v, std::span<float> out) {
    for (size_t i = 0; i < n; ++i) {
      double s = 0;
      for (size_t j = 0; j < n; ++j) s += a[i * n + j] * v[j];
      out[i] = static_cast<float>(s);
    }
  };
  std::vector<float> b(n), x(n);
  times(x_star, b);
  kernels::CgBuffers cg;
  cg.resize(n);
  auto error = [&] {
    double e = 0;
    for (size_t i = 0; i < n; ++i)
      e = std::max(e, std::fabs(static_cast<double>(x[i]) - x_star[i]));
    return e;
  };
  kernels::conjugate_gradient(times, b, x, 3, 0.0, cg);
  const double after_three = error();
  kernels::conjugate_gradient(times, b, x, 4 * n, 1e-12, cg);
  EXPECT_LT(error(), 1e-3);
  EXPECT_GT(after_three, 10 * error());

  // Two distinct eigenvalues: CG is exact after two iterations and stops there.
  auto two_values = [](std::span<const float> v, std::span<float> out) {
    for (size_t i = 0; i < v.size(); ++i) out[i] = (i < 3 ? 1.0f : 3.0f) * v[i];
  };
  std::vector<float> b2 = {1, 2, 3, 4, 5, 6}, x2(6);
  cg.resize(6);
  EXPECT_EQ(kernels::conjugate_gradient(two_values, b2, x2, 10, 1e-10, cg), 2u);
  for (size_t i = 0; i < 6; ++i) EXPECT_NEAR(x2[i], b2[i] / (i < 3 ? 1.0f : 3.0f), 1e-5);
}

// --- The line search -------------------------------------------------------------------------

TEST(Trpo, LineSearchRejectsStepsOutsideTheTrustRegion) {
  TrpoConfig c;
  c.target_kl = 0.01;
  c.line_search_steps = 10;
  c.line_search_shrink = 0.8;
  const Surrogate before{0.0, 0.0, 0.0};
  std::vector<double> tried;
  // KL grows with the square of the step: 2 delta at full size, so sizes 1 and
  // 0.8 break the bound (2 and 1.28 delta) and 0.64 keeps it (0.82 delta).
  auto quadratic = [&](double size) {
    tried.push_back(size);
    return Surrogate{size, 2 * c.target_kl * size * size, 0.0};
  };
  Surrogate accepted;
  EXPECT_EQ(backtracking_line_search(quadratic, before, 1.0, c, accepted), 2u);
  ASSERT_EQ(tried.size(), 3u);
  EXPECT_DOUBLE_EQ(tried[1], 0.8);
  EXPECT_LT(accepted.kl, c.target_kl);

  // Inside the region but no improvement at any size: no step.
  auto worse = [&](double size) { return Surrogate{-size, 0.0, 0.0}; };
  EXPECT_EQ(backtracking_line_search(worse, before, 1.0, c, accepted), c.line_search_steps);
  // Improving but never inside the region: no step.
  auto far = [&](double size) { return Surrogate{size, 1.0, 0.0}; };
  EXPECT_EQ(backtracking_line_search(far, before, 1.0, c, accepted), c.line_search_steps);
  // The bound is strict, as SB3-contrib's: KL equal to delta is refused.
  auto at_bound = [&](double size) { return Surrogate{size, c.target_kl, 0.0}; };
  EXPECT_EQ(backtracking_line_search(at_bound, before, 1.0, c, accepted), c.line_search_steps);
}

// Whole updates: every step taken kept the bound (measured after the step),
// and an update whose line search failed left the policy as it was.
TEST(Trpo, UpdatesStayInsideTheTrustRegion) {
  TrpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 4;
  c.rollout_steps = 128;
  c.total_steps = 4 * 128 * 12;
  c.target_kl = 0.002;
  c.line_search_steps = 3;
  c.line_search_shrink = 0.3;
  ThreadPool pool(2);
  Trpo trpo(c, pool);
  std::vector<float> before(trpo.run().agent.policy_param_count()), after(before.size());
  size_t taken = 0;
  while (trpo.run().more(0)) {
    trpo.run().agent.get_policy_params(before);
    const UpdateStats u = trpo.iterate();
    trpo.run().agent.get_policy_params(after);
    if (u.backtracks < static_cast<double>(c.line_search_steps)) {
      ++taken;
      EXPECT_GT(u.approx_kl, 0.0);
      EXPECT_LT(u.approx_kl, c.target_kl);
      EXPECT_GT(u.improvement, 0.0);
      EXPECT_NE(before, after);
    } else {
      EXPECT_EQ(before, after) << "update " << u.update << ": a failed search must not step";
    }
  }
  EXPECT_GT(taken, 6u);
}

// --- Determinism -----------------------------------------------------------------------------

struct Trace {
  std::vector<UpdateStats> updates;
  Digest128 digest;
};

Trace run(const TrpoConfig& c, int threads) {
  ThreadPool pool(threads);
  Trpo trpo(c, pool);
  Trace t;
  while (trpo.run().more(0)) t.updates.push_back(trpo.iterate());
  Hasher h;
  for (const BufferView& b : trpo.run().state_buffers())
    h.update(b.data, b.count * dtype_size(b.dtype));
  t.digest = h.finish();
  return t;
}

void expect_same_for_any_threads(const TrpoConfig& c) {
  const Trace one = run(c, 1);
  ASSERT_FALSE(one.updates.empty());
  for (int threads : {2, 3}) {
    const Trace other = run(c, threads);
    EXPECT_EQ(other.digest, one.digest) << threads << " threads";
    ASSERT_EQ(other.updates.size(), one.updates.size());
    for (size_t k = 0; k < one.updates.size(); ++k) {
      EXPECT_EQ(other.updates[k].digest, one.updates[k].digest) << "update " << k;
      EXPECT_EQ(other.updates[k].surrogate, one.updates[k].surrogate);
      EXPECT_EQ(other.updates[k].approx_kl, one.updates[k].approx_kl);
      EXPECT_EQ(other.updates[k].backtracks, one.updates[k].backtracks);
    }
  }
}

TEST(Trpo, DiscreteIsBitIdenticalForAnyThreadCount) {
  TrpoConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 24;
  c.env.shard_size = 16;  // several shards of instances and of samples
  c.rollout_steps = 32;
  c.critic_minibatch = 100;  // a short last minibatch
  c.critic_epochs = 3;
  c.total_steps = 24 * 32 * 4;
  c.seed = 3;
  expect_same_for_any_threads(c);
}

TEST(Trpo, ContinuousWithNormalisersIsBitIdenticalForAnyThreadCount) {
  TrpoConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 12;
  c.env.shard_size = 8;
  c.env.normalize_obs = c.env.normalize_reward = true;
  c.env.max_episode_steps = 50;
  c.rollout_steps = 40;
  c.critic_epochs = 2;
  c.total_steps = 12 * 40 * 3;
  c.ent_coef = 0.01;
  expect_same_for_any_threads(c);
}

TEST(Trpo, GsdeIsBitIdenticalForAnyThreadCount) {
  TrpoConfig c;
  c.env.env_id = "Pendulum-v1";
  c.env.num_envs = 12;
  c.env.shard_size = 8;
  c.net.head = "gsde";
  c.net.gsde_sample_every = 4;
  c.rollout_steps = 40;
  c.critic_epochs = 2;
  c.total_steps = 12 * 40 * 3;
  expect_same_for_any_threads(c);
}

TEST(Trpo, BookHeadIsBitIdenticalForAnyThreadCount) {
  TrpoConfig c;
  c.env.env_id = "MountainCarContinuous-v0";
  c.env.num_envs = 10;
  c.env.shard_size = 8;
  c.net.activation = "relu";
  c.net.init = "xavier";
  c.net.head = "gaussian_sigma";
  c.rollout_steps = 32;
  c.critic_minibatch = 32;
  c.critic_epochs = 2;
  c.total_steps = 10 * 32 * 3;
  expect_same_for_any_threads(c);
}

// --- Refusals --------------------------------------------------------------------------------

TEST(Trpo, BadConfigsNameTheKey) {
  auto message = [](const TrpoConfig& c) -> std::string {
    try {
      validate(c);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  auto expect_key = [&](const char* key, auto&& change) {
    TrpoConfig c;
    change(c);
    EXPECT_NE(message(c).find(key), std::string::npos) << key << ": " << message(c);
  };
  expect_key("trpo.target_kl", [](TrpoConfig& c) { c.target_kl = 0; });
  expect_key("trpo.target_kl", [](TrpoConfig& c) { c.target_kl = -0.01; });
  expect_key("trpo.cg_iterations", [](TrpoConfig& c) { c.cg_iterations = 0; });
  expect_key("trpo.cg_damping", [](TrpoConfig& c) { c.cg_damping = -1; });
  expect_key("trpo.line_search_shrink", [](TrpoConfig& c) { c.line_search_shrink = 1.0; });
  expect_key("trpo.line_search_steps", [](TrpoConfig& c) { c.line_search_steps = 0; });
  expect_key("trpo.critic_minibatch", [](TrpoConfig& c) { c.critic_minibatch = 1 << 24; });
  expect_key("net.trunk", [](TrpoConfig& c) { c.net.trunk = {64}; });
  EXPECT_EQ(message(TrpoConfig{}), "no error");
}

}  // namespace
