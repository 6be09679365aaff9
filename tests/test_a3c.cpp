// A3C's schedule: the same bits for any thread count and any staleness
// (waves of workers side by side), one worker equal to A2C, and the refusals.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "algos/a2c.h"
#include "algos/a3c.h"
#include "engine/digest.h"
#include "engine/error.h"

using namespace lockstep;
using namespace lockstep::algos;

namespace {

struct Trace {
  std::vector<UpdateStats> rounds;
  std::vector<EpisodeRecord> episodes;
  Digest128 digest, params;
};

Trace run(const A3cConfig& c, int threads) {
  ThreadPool pool(threads);
  A3c a3c(c, pool);
  Trace t;
  while (a3c.more(0)) {
    t.rounds.push_back(a3c.iterate());
    t.episodes.insert(t.episodes.end(), a3c.episodes().begin(), a3c.episodes().end());
  }
  t.digest = a3c.state_digest().total;
  t.params = a3c.global().param_digest();
  return t;
}

A3cConfig small(size_t workers, size_t staleness) {
  A3cConfig c;
  c.env.env_id = "CartPole-v1";
  c.workers = workers;
  c.staleness = staleness;
  c.env.num_envs = 2 * workers;
  c.env.shard_size = 8;
  c.net.trunk = {16, 8};
  c.rollout_steps = 20;
  c.total_steps = 2 * workers * 20 * 8;
  c.optim.lr = 1e-3;
  return c;
}

// S = 0 (serial), 1 (waves of two), W - 1 (the whole round at once), and
// W = 3, S = 1 (waves of 2 and 1): 1, 2 and 3 threads give the same bits.
TEST(A3c, SameBitsForAnyThreadCountAndStaleness) {
  std::vector<Digest128> digests;
  for (auto [workers, staleness] : {std::pair<size_t, size_t>{4, 0}, {4, 1}, {4, 3}, {3, 1}}) {
    A3cConfig c = small(workers, staleness);
    if (workers == 3) c.eval_average_tau = 0.2;  // the global network's average is state too
    const Trace one = run(c, 1);
    ASSERT_EQ(one.rounds.size(), 8u);
    EXPECT_FALSE(one.episodes.empty());
    for (int threads : {2, 3}) {
      const Trace other = run(c, threads);
      EXPECT_EQ(other.digest, one.digest)
          << "W " << workers << ", S " << staleness << ", " << threads << " threads";
      ASSERT_EQ(other.episodes.size(), one.episodes.size());
      for (size_t k = 0; k < one.episodes.size(); ++k) {
        EXPECT_EQ(other.episodes[k].step, one.episodes[k].step);
        EXPECT_EQ(other.episodes[k].instance, one.episodes[k].instance);
        EXPECT_EQ(other.episodes[k].episode_return, one.episodes[k].episode_return);
      }
    }
    // Episodes are reported in step order, instances numbered over all workers.
    for (size_t k = 1; k < one.episodes.size(); ++k)
      EXPECT_LE(one.episodes[k - 1].step, one.episodes[k].step);
    for (const EpisodeRecord& e : one.episodes) EXPECT_LT(e.instance, c.env.num_envs);
    digests.push_back(one.digest);
  }
  // Staleness changes what the workers read: S = 0, 1 and 3 train differently.
  EXPECT_NE(digests[0], digests[1]);
  EXPECT_NE(digests[1], digests[2]);
}

// Observation statistics are global and versioned as the parameters: every
// raw observation (the resets' and every step's) is merged once, whatever the
// threads; the statistics a rollout reads depend on S.
TEST(A3c, NormalisedObservationsSameBitsAndEveryObservationMergedOnce) {
  std::vector<Digest128> digests;
  for (auto [workers, staleness] : {std::pair<size_t, size_t>{4, 0}, {4, 3}, {3, 1}}) {
    A3cConfig c = small(workers, staleness);
    c.env.normalize_obs = true;
    const Trace one = run(c, 1);
    for (int threads : {2, 3})
      EXPECT_EQ(run(c, threads).digest, one.digest)
          << "W " << workers << ", S " << staleness << ", " << threads << " threads";
    ThreadPool pool(2);
    A3c a3c(c, pool);
    while (a3c.more(0)) a3c.iterate();
    EXPECT_EQ(a3c.state_digest().total, one.digest);
    double count = -1, worker_count = -1;
    std::vector<double> mean;
    for (const BufferView& v : a3c.state_buffers()) {
      const double* values = static_cast<const double*>(v.data);
      if (v.name == "obs_stats_count") count = values[0];
      if (v.name == "obs_stats_mean") mean.assign(values, values + v.count);
      if (v.name == "worker0_gathered_obs_stats_count") worker_count = values[0];
    }
    EXPECT_DOUBLE_EQ(count, 1e-4 + static_cast<double>(c.env.num_envs + c.total_steps));
    EXPECT_EQ(worker_count, 0.0);  // merged and cleared by its application
    ASSERT_EQ(mean.size(), 4u);
    EXPECT_NE(mean[0], 0.0);
    digests.push_back(one.digest);
  }
  EXPECT_NE(digests[0], digests[1]);
  A3cConfig plain = small(4, 0);
  EXPECT_NE(run(plain, 1).digest, digests[0]);  // the normaliser is used
}

// One worker with no staleness is A2C: the same streams, the same loss, the
// same optimiser steps on the same parameters.
TEST(A3c, OneWorkerIsA2c) {
  A3cConfig c = small(1, 0);
  c.env.num_envs = 6;
  c.total_steps = 6 * 20 * 10;
  A2cConfig a;
  static_cast<OnPolicyConfig&>(a) = c;
  a.sum_losses = c.sum_losses;
  ThreadPool pool(2);
  A2c a2c(a, pool);
  std::vector<EpisodeRecord> a2c_episodes;
  while (a2c.run().more(0)) {
    a2c.iterate();
    a2c_episodes.insert(a2c_episodes.end(), a2c.run().episodes.begin(), a2c.run().episodes.end());
  }
  const Trace a3c = run(c, 2);
  EXPECT_EQ(a3c.params, a2c.run().agent.param_digest());
  ASSERT_EQ(a3c.episodes.size(), a2c_episodes.size());
  for (size_t k = 0; k < a2c_episodes.size(); ++k) {
    EXPECT_EQ(a3c.episodes[k].step, a2c_episodes[k].step);
    EXPECT_EQ(a3c.episodes[k].episode_return, a2c_episodes[k].episode_return);
  }
}

TEST(A3c, BadConfigsNameTheKey) {
  auto message = [](const A3cConfig& c) -> std::string {
    try {
      validate(c);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  auto expect_key = [&](const char* key, auto&& change) {
    A3cConfig c;
    change(c);
    EXPECT_NE(message(c).find(key), std::string::npos) << key << ": " << message(c);
  };
  expect_key("a3c.staleness", [](A3cConfig& c) { c.staleness = 4; });  // W = 4
  expect_key("a3c.workers", [](A3cConfig& c) { c.workers = 0; });
  expect_key("num_envs", [](A3cConfig& c) { c.env.num_envs = 6; });
  EXPECT_EQ(message(A3cConfig{}), "no error");
}

}  // namespace
