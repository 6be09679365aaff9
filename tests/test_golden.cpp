// Every golden transition recorded from Gymnasium replays bit for bit (exact
// physics) or within the stated ULP tolerance (fast physics).
#include <gtest/gtest.h>

#include <string>

#include "engine/thread_pool.h"
#include "envs/registry.h"
#include "io/csv.h"

using namespace lockstep;

namespace {

struct GoldenFile {
  const char* env_id;
  const char* file;
  NumpySemantics numpy;
};

const GoldenFile kFiles[] = {
    {"CartPole-v1", "cartpole_transitions.csv", NumpySemantics::V2},
    {"MountainCar-v0", "mountaincar_transitions.csv", NumpySemantics::V2},
    {"MountainCarContinuous-v0", "mountaincarcontinuous_transitions.csv", NumpySemantics::V2},
    {"MountainCarContinuous-v0", "mountaincarcontinuous_np1_transitions.csv", NumpySemantics::V1},
    {"Pendulum-v1", "pendulum_transitions.csv", NumpySemantics::V2},
    {"Pendulum-v1", "pendulum_np1_transitions.csv", NumpySemantics::V1},
    {"Acrobot-v1", "acrobot_transitions.csv", NumpySemantics::V2},
    {"CliffWalking-v1", "cliffwalking_transitions.csv", NumpySemantics::V2},
};

std::string data(const char* file) {
  return std::string(LOCKSTEP_TEST_DATA) + "/" + file;
}

envs::ReplayReport replay(const GoldenFile& g, Physics physics, int threads, size_t shard) {
  ThreadPool pool(threads);
  VectorEnvOptions options;
  options.physics = physics;
  options.numpy = g.numpy;
  options.shard_size = shard;
  const envs::ReplayTolerance tolerance =
      physics == Physics::Fast ? envs::fast_physics_tolerance() : envs::ReplayTolerance{};
  return envs::replay_transitions(g.env_id, io::read_csv(data(g.file)), options, pool, tolerance);
}

}  // namespace

TEST(Golden, ExactPhysicsReplaysEveryRowBitForBit) {
  for (const GoldenFile& g : kFiles) {
    for (int threads : {1, 2}) {
      const envs::ReplayReport report = replay(g, Physics::Exact, threads, 100);
      EXPECT_GT(report.rows, 3000u) << g.file;
      EXPECT_EQ(report.mismatched_rows, 0u) << g.file << " threads " << threads;
      for (const auto& column : report.columns) {
        EXPECT_EQ(column.mismatches, 0u) << g.file << " column " << column.name;
        EXPECT_EQ(column.worst_ulp, 0.0) << g.file << " column " << column.name;
      }
    }
  }
}

TEST(Golden, TheWrongNumpySemanticsIsDetected) {
  // The replay can fail: the NumPy-1 file does not replay under NumPy-2 rules.
  GoldenFile wrong = kFiles[5];
  wrong.numpy = NumpySemantics::V2;
  EXPECT_GT(replay(wrong, Physics::Exact, 1, 256).mismatched_rows, 100u);
}

TEST(Golden, FastPhysicsWithinStatedTolerance) {
  for (const GoldenFile& g : kFiles) {
    const envs::EnvInfo& info = envs::find_env(g.env_id);
    if (!info.has_fast_physics || g.numpy != NumpySemantics::V2) continue;
    const envs::ReplayReport report = replay(g, Physics::Fast, 2, 64);
    EXPECT_EQ(report.mismatched_rows, 0u) << g.file;
    for (const auto& column : report.columns) {
      EXPECT_EQ(column.mismatches, 0u)
          << g.file << " " << column.name << " worst " << column.worst_ulp;
    }
  }
}
