// DQN's pieces on hand-computed cases (TD targets, the dueling aggregation),
// gradients by finite differences, and whole runs: the same bits for any
// thread count and after a resume from a full prioritised replay.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "algos/dqn.h"
#include "algos/q_network.h"
#include "engine/rng.h"

namespace lockstep::algos {
namespace {

TEST(Dqn, TargetsTakeTheTargetNetsMaxOrTheOnlineNetsChoice) {
  const std::vector<float> target_next = {1, 5, 2, 4, 0, 3};  // 2 rows x 3 actions
  const std::vector<float> online_next = {9, 0, 0, 0, 0, 7};
  const std::vector<float> returns = {1, 2}, discounts = {0.5f, 0.0f};  // row 1 terminated
  std::vector<float> y(2);
  q_targets(target_next, {}, 3, returns, discounts, y);
  EXPECT_EQ(y, (std::vector<float>{1 + 0.5f * 5, 2}));
  // Double DQN: the online net picks actions 0 and 2, the target net values them.
  q_targets(target_next, online_next, 3, returns, discounts, y);
  EXPECT_EQ(y, (std::vector<float>{1 + 0.5f * 1, 2}));
}

TEST(Dqn, EpsilonSchedulesAreLinearInOneOrTwoPieces) {
  DqnConfig c;  // CleanRL: 1 -> 0.05 over 250,000 steps, then flat
  c.epsilon_start = 1.0;
  c.epsilon_end = 0.05;
  c.epsilon_decay_steps = 250000;
  EXPECT_DOUBLE_EQ(c.epsilon_at(0), 1.0);
  EXPECT_DOUBLE_EQ(c.epsilon_at(125000), 0.525);
  EXPECT_NEAR(c.epsilon_at(250000), 0.05, 1e-15);  // slope t + start: CleanRL's rounding
  EXPECT_EQ(c.epsilon_at(400000), 0.05);           // then the end value exactly
  // The book's: 1 -> 0.1 over 1M steps, then 0.1 -> 0.01 over the next 1M.
  c.epsilon_mid = 0.1;
  c.epsilon_end = 0.01;
  c.epsilon_decay_steps = 1000000;
  c.epsilon_decay2_steps = 1000000;
  EXPECT_DOUBLE_EQ(c.epsilon_at(500000), 0.55);
  EXPECT_NEAR(c.epsilon_at(1000000), 0.1, 1e-15);
  EXPECT_NEAR(c.epsilon_at(1500000), 0.055, 1e-12);
  EXPECT_NEAR(c.epsilon_at(2000000), 0.01, 1e-15);
  EXPECT_EQ(c.epsilon_at(5000000), 0.01);
}

TEST(Dqn, C51ProjectsTheShiftedDistributionOntoTheSupport) {
  const std::vector<float> support = {-1, 0, 1};
  // Row 0: p = (0.2, 0.5, 0.3) moved to 0.5 + z = (-0.5, 0.5, 1.5 -> 1): the
  // first atom splits half and half between -1 and 0, the second between 0
  // and 1, the third lands on 1. Row 1 terminated: all mass at R = -0.25,
  // split 1/4 to -1 and 3/4 to 0.
  const std::vector<float> next = {0.2f, 0.5f, 0.3f, 0.1f, 0.1f, 0.8f};
  const std::vector<float> returns = {0.5f, -0.25f}, discounts = {1.0f, 0.0f};
  std::vector<float> m(6);
  c51_project(next, support, returns, discounts, m);
  const std::vector<float> want = {0.1f, 0.1f + 0.25f, 0.25f + 0.3f, 0.25f, 0.75f, 0.0f};
  for (size_t k = 0; k < 6; ++k) EXPECT_FLOAT_EQ(m[k], want[k]) << k;
  // Softmax rows and expected values: logits (0, ln 3) -> (1/4, 3/4), mean 0.5 on {-1, 1}.
  const std::vector<float> logits = {0.0f, std::log(3.0f)}, two = {-1, 1};
  std::vector<float> probs(2), value(1);
  softmax_rows(logits, 2, probs);
  EXPECT_FLOAT_EQ(probs[0], 0.25f);
  EXPECT_FLOAT_EQ(probs[1], 0.75f);
  expected_values(logits, two, value);
  EXPECT_FLOAT_EQ(value[0], 0.5f);
}

QNetSpec spec(bool dueling) {
  QNetSpec s;
  s.inputs = 3;
  s.actions = 4;
  s.hidden = {8, 6};
  s.activation = "tanh";  // smooth, for finite differences
  s.dueling = dueling;
  s.stream_hidden = {5};
  return s;
}

QNetSpec spec(bool dueling, size_t atoms) {
  QNetSpec s = spec(dueling);
  s.atoms = atoms;
  return s;
}

// forward_pair (the target net on s' beside the online net on s, shared
// regions) gives each net the bits of its own forward, on 1 and 2 threads,
// for a batch of one shard and of several.
TEST(Dqn, APairOfForwardPassesEqualsEachNetsOwn) {
  for (const bool dueling : {false, true})
    for (const size_t shard : {2, 8})
      for (const int threads : {1, 2}) {
        ThreadPool pool(threads);
        const QNetSpec s = spec(dueling, 3);
        QNetwork online(s, 5, shard, 3, "q"), target(s, 5, shard, 4, "q_other");
        std::vector<float> obs(15), next(15);
        for (size_t k = 0; k < 15; ++k) {
          obs[k] = 0.1f * static_cast<float>(k % 7) - 0.3f;
          next[k] = 0.2f - 0.05f * static_cast<float>(k % 5);
        }
        target.forward(pool, next.data(), 5);
        const std::vector<float> target_alone(target.q().begin(), target.q().end());
        online.forward(pool, obs.data(), 5);
        const std::vector<float> online_alone(online.q().begin(), online.q().end());
        ASSERT_NE(target_alone, online_alone);
        QNetwork::forward_pair(pool, target, next.data(), online, obs.data(), 5);
        EXPECT_EQ(std::vector<float>(target.q().begin(), target.q().end()), target_alone)
            << dueling << " " << shard << " " << threads;
        EXPECT_EQ(std::vector<float>(online.q().begin(), online.q().end()), online_alone)
            << dueling << " " << shard << " " << threads;
      }
}

TEST(Dqn, TheDuelingHeadIsValuePlusCentredAdvantage) {
  ThreadPool pool(1);
  QNetwork net(spec(true), 4, 4, 3, "q");
  const std::vector<float> obs = {0.1f, -0.2f, 0.3f, 1.0f, 0.5f, -0.7f};
  auto params = net.params();  // trunk, value stream, advantage stream
  ASSERT_EQ(params.size(), 3u);
  // V = 0: each row's Q values are A - mean A, which sum to zero.
  const std::vector<float> value(params[1].begin(), params[1].end());
  std::fill(params[1].begin(), params[1].end(), 0.0f);
  net.forward(pool, obs.data(), 2);
  for (size_t b = 0; b < 2; ++b) {
    double sum = 0;
    for (size_t a = 0; a < 4; ++a) sum += net.q()[b * 4 + a];
    EXPECT_NEAR(sum, 0.0, 1e-6);
    EXPECT_NE(net.q()[b * 4], net.q()[b * 4 + 1]);
  }
  // A = 0: every action's Q is V.
  std::copy(value.begin(), value.end(), params[1].begin());
  std::fill(params[2].begin(), params[2].end(), 0.0f);
  net.forward(pool, obs.data(), 2);
  for (size_t b = 0; b < 2; ++b) {
    EXPECT_NE(net.q()[b * 4], 0.0f);
    for (size_t a = 1; a < 4; ++a) EXPECT_EQ(net.q()[b * 4 + a], net.q()[b * 4]);
  }
}

// d(sum_b,a c_ba Q_ba)/d(theta) by backward() against central differences.
void gradcheck(const QNetSpec& s, const std::vector<float>& obs) {
  ThreadPool pool(1);
  const size_t atoms = s.atoms;
  const bool dueling = s.dueling;
  QNetwork net(s, 3, 2, 11, "q");
  const RngStream noise(5, StreamPurpose::Test, 0);  // the same draw for every evaluation
  std::vector<float> c(3 * 4 * atoms);
  for (size_t k = 0; k < c.size(); ++k) c[k] = 0.3f * static_cast<float>(k % 5) - 0.5f;
  auto loss = [&] {
    RngStream draw = noise;
    net.draw_noise(draw);
    net.forward(pool, obs.data(), 3);
    double l = 0;
    for (size_t k = 0; k < c.size(); ++k) l += static_cast<double>(c[k]) * net.q()[k];
    return l;
  };
  loss();
  net.backward(pool, c.data());
  std::vector<std::vector<float>> analytic;
  for (auto g : net.grads()) analytic.emplace_back(g.begin(), g.end());
  auto params = net.params();
  size_t checked = 0;
  for (size_t block = 0; block < params.size(); ++block)
    for (size_t i = 0; i < params[block].size(); i += 3) {
      const float saved = params[block][i], h = 1e-2f;
      params[block][i] = saved + h;
      const double up = loss();
      params[block][i] = saved - h;
      const double down = loss();
      params[block][i] = saved;
      const double numeric = (up - down) / (2.0 * h);
      EXPECT_NEAR(analytic[block][i], numeric, 2e-3 + 2e-2 * std::fabs(numeric))
          << (dueling ? "dueling" : "plain") << " block " << block << " param " << i;
      ++checked;
    }
  EXPECT_GT(checked, 30u);
}

void gradcheck(bool dueling, size_t atoms = 1, bool noisy = false) {
  QNetSpec s = spec(dueling, atoms);
  s.noisy = noisy;
  gradcheck(s, {0.1f, -0.2f, 0.3f, 1.0f, 0.5f, -0.7f, -0.4f, 0.2f, 0.9f});
}

TEST(Dqn, GradientsMatchFiniteDifferences) {
  gradcheck(false);
  gradcheck(true);
  gradcheck(true, 5);         // a dueling C51 head: the combination is made atom by atom
  gradcheck(false, 1, true);  // noisy layers: d/dmu and d/dsigma
  gradcheck(true, 3, true);
}

// The book's dueling net: both streams straight on the flattened conv
// features, no fully connected trunk layer (as configs/book/rainbow_breakout.toml).
TEST(Dqn, ADuelingHeadOnConvolutionsAloneMatchesFiniteDifferences) {
  QNetSpec s = spec(true, 3);
  s.input_shape = {4, 4, 2};
  s.inputs = 32;
  s.conv.filters = {3};
  s.conv.kernels = {3};
  s.conv.strides = {1};
  s.hidden = {};
  s.noisy = true;
  std::vector<float> obs(3 * 32);
  for (size_t k = 0; k < obs.size(); ++k) obs[k] = 0.05f * static_cast<float>(k % 17) - 0.4f;
  gradcheck(s, obs);
}

TEST(Dqn, NoisyWeightsAreMuPlusSigmaTimesFactorisedNoise) {
  QNetSpec s;
  s.inputs = 2;
  s.actions = 3;
  s.hidden = {};
  s.noisy = true;
  s.noisy_sigma0 = 0.5;
  QNetwork net(s, 1, 1, 4, "q");
  auto blocks = net.params();  // mu, sigma of the one 2 -> 3 layer
  ASSERT_EQ(blocks.size(), 2u);
  ASSERT_EQ(blocks[0].size(), 2u * 3 + 3);
  for (float sigma : blocks[1]) EXPECT_FLOAT_EQ(sigma, 0.5f / std::sqrt(2.0f));
  for (size_t k = 0; k < blocks[0].size(); ++k) blocks[0][k] = 0.1f * static_cast<float>(k);
  RngStream rng(9, StreamPurpose::Test, 0), copy = rng;
  net.draw_noise(rng);
  auto f = [](double x) { return static_cast<float>(x < 0 ? -std::sqrt(-x) : std::sqrt(x)); };
  float e_in[2], e_out[3];
  for (float& e : e_in) e = f(copy.normal());
  for (float& e : e_out) e = f(copy.normal());
  // Q = x W + b for x = (1, 0) and (0, 1): rows of W plus b.
  ThreadPool pool(1);
  for (size_t i = 0; i < 2; ++i) {
    const float x[2] = {i == 0 ? 1.0f : 0.0f, i == 1 ? 1.0f : 0.0f};
    net.forward(pool, x, 1);
    for (size_t o = 0; o < 3; ++o) {
      const float w = blocks[0][i * 3 + o] + blocks[1][i * 3 + o] * (e_in[i] * e_out[o]);
      const float b = blocks[0][6 + o] + blocks[1][6 + o] * e_out[o];
      EXPECT_FLOAT_EQ(net.q()[o], w + b) << i << " " << o;
    }
  }
  net.mean_weights();  // without noise: Q = x mu_W + mu_b
  const float x[2] = {1.0f, 1.0f};
  net.forward(pool, x, 1);
  for (size_t o = 0; o < 3; ++o)
    EXPECT_FLOAT_EQ(net.q()[o], blocks[0][o] + blocks[0][3 + o] + blocks[0][6 + o]);
}

// Rainbow's parts but C51 and noisy nets: Double, dueling, 3-step returns,
// prioritised replay; 4 instances, a replay of 1,000 rows that wraps twice.
DqnConfig small_run() {
  DqnConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 4;
  c.env.shard_size = 8;
  c.total_steps = 4000;
  c.net.hidden = {16};
  c.net.dueling = true;
  c.net.stream_hidden = {8};
  c.loop.buffer_size = 1000;
  c.loop.batch_size = 32;
  c.loop.learning_starts = 200;
  c.loop.train_every = 4;
  c.target_every = 100;
  c.double_q = true;
  c.n_step = 3;
  c.prioritized = true;
  c.loss = "huber";
  c.epsilon_decay_steps = 2000;
  c.loop.iteration_steps = 400;
  return c;
}

std::vector<StateDigest> chain(DqnTrainer& trainer, uint64_t iterations) {
  std::vector<StateDigest> digests;
  while (trainer.more(0) && digests.size() < iterations) {
    trainer.iterate();
    digests.push_back(trainer.digest());
  }
  return digests;
}

// bench train's count (network_flops_done), by hand: greedy acting is one
// online forward of every instance a vector step; an update of Double DQN is
// the online net's forward on s' and on s, its backward (no input gradient),
// and the target net's forward on s'.
TEST(Dqn, NetworkPassesAreCountedAsTheyRun) {
  DqnConfig c;
  c.env.env_id = "CartPole-v1";
  c.env.num_envs = 2;
  c.total_steps = 400;
  c.loop.iteration_steps = 200;
  c.net.hidden = {120, 84};
  c.epsilon_start = c.epsilon_mid = c.epsilon_end = 0;  // every step greedy
  c.loop.buffer_size = 1000;
  c.loop.batch_size = 16;
  c.loop.learning_starts = 100;
  c.loop.train_every = 10;
  c.double_q = true;
  ThreadPool pool(2);
  DqnTrainer trainer(c, pool);
  const double forward = 2.0 * (4 * 120 + 120 * 84 + 84 * 2);
  const double backward = forward + 2.0 * (120 * 84 + 84 * 2);  // dW, and dX above layer 0
  double updates = 0;
  while (trainer.more(0)) {
    trainer.iterate();
    updates += trainer.metrics()[3];
  }
  EXPECT_GT(updates, 0);
  const double vector_steps = 400 / 2;
  EXPECT_EQ(trainer.network_flops_done(),
            vector_steps * 2 * forward + updates * 16 * (3 * forward + backward));
}

// The learning-rate and beta schedules' length is the number of updates the
// run makes, whatever the warm-up, replay ratio and instance count.
TEST(Dqn, PlannedUpdatesAreWhatTheLoopRuns) {
  for (size_t num_envs : {1, 3})
    for (uint64_t learning_starts : {32, 35, 100})
      for (uint64_t train_every : {1, 4, 7})
        for (size_t gradient_steps : {1, 2}) {
          DqnConfig c;
          c.env.env_id = "CartPole-v1";
          c.env.num_envs = num_envs;
          c.total_steps = 300;
          c.net.hidden = {4};
          c.loop.buffer_size = 400;
          c.loop.batch_size = 8;
          c.loop.iteration_steps = 100;
          c.loop.learning_starts = learning_starts;
          c.loop.train_every = train_every;
          c.loop.gradient_steps = gradient_steps;
          ThreadPool pool(1);
          DqnTrainer trainer(c, pool);
          double updates = 0;
          while (trainer.more(0)) {
            trainer.iterate();
            updates += trainer.metrics()[3];
          }
          EXPECT_EQ(static_cast<double>(c.planned_updates()), updates)
              << num_envs << " instances, learning_starts " << learning_starts << ", train_every "
              << train_every << ", gradient_steps " << gradient_steps;
        }
}

TEST(Dqn, SameBitsForAnyThreadCountAndAfterAResumeFromAFullPrioritisedReplay) {
  const DqnConfig c = small_run();
  ThreadPool one(1), two(2);
  DqnTrainer reference(c, one);
  const std::vector<StateDigest> want = chain(reference, 100);
  ASSERT_EQ(want.size(), 10u);
  DqnTrainer other(c, two);
  EXPECT_EQ(chain(other, 100), want);
  // Six iterations, the state copied out (as a checkpoint holds it), then a
  // fresh trainer on another thread count continues from the copy.
  DqnTrainer first(c, two);
  chain(first, 6);
  std::vector<std::vector<uint8_t>> saved;
  for (const BufferView& b : first.state()) {
    const auto* p = static_cast<const uint8_t*>(b.data);
    saved.emplace_back(p, p + b.count * dtype_size(b.dtype));
  }
  DqnTrainer resumed(c, one);
  const std::vector<BufferView> state = resumed.state();
  ASSERT_EQ(state.size(), saved.size());
  for (size_t k = 0; k < state.size(); ++k)
    std::memcpy(state[k].data, saved[k].data(), saved[k].size());
  EXPECT_EQ(resumed.digest(), want[5]);
  EXPECT_EQ(chain(resumed, 100), std::vector<StateDigest>(want.begin() + 6, want.end()));
  EXPECT_EQ(resumed.param_digest(), reference.param_digest());
  // Rainbow's six parts (C51 and noisy nets too): the same bits on 1 and 2 threads.
  DqnConfig c51 = c;
  c51.net.noisy = true;
  c51.epsilon_start = c51.epsilon_end = 0;  // the noise explores
  c51.distributional = true;
  c51.atoms = 11;
  c51.v_min = 0;
  c51.v_max = 50;
  DqnTrainer c51_one(c51, one), c51_two(c51, two);
  const std::vector<StateDigest> c51_chain = chain(c51_one, 100);
  EXPECT_EQ(chain(c51_two, 100), c51_chain);
  EXPECT_NE(c51_chain.back(), want.back());
  // And the learning changed the state: a run with another seed differs.
  DqnConfig seeded = c;
  seeded.seed = 2;
  DqnTrainer different(seeded, one);
  EXPECT_NE(chain(different, 100).back(), want.back());
}

}  // namespace
}  // namespace lockstep::algos
