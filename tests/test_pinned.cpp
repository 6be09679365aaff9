// Pinned digests: the bits of short reference runs, as constants. A change of
// any bit of training (PPO, A2C, tabular) or of any environment's stepping
// fails here until it is deliberate: the commit that changes a constant says
// why. LOCKSTEP_PRINT_DIGESTS=1 prints the values this build gives.
// Training bits depend on the ISA level (a v4 build's 16-float packets sum a
// layer in another order than a v3 build's 8-float ones; the environments'
// bits never do), so each training pin holds one digest for each level this
// project builds, and training is skipped on any other.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "algos/a2c.h"
#include "algos/a3c.h"
#include "algos/ddpg.h"
#include "algos/dqn.h"
#include "algos/ppo.h"
#include "algos/sac.h"
#include "algos/tabular.h"
#include "algos/trpo.h"
#include "cli/bench_env.h"
#include "engine/build_info.h"
#include "envs/registry.h"
#include "io/config.h"
#include "runner/session.h"

namespace lockstep {
namespace {

void expect_pinned(const std::string& name, const Digest128& got, const char* pinned) {
  if (const char* p = std::getenv("LOCKSTEP_PRINT_DIGESTS"); p && *p == '1')
    std::printf("  %-60s %s\n", name.c_str(), got.hex().c_str());
  EXPECT_EQ(got.hex(), pinned) << name << ": the bits changed; if on purpose, update the "
                               << "constant and say why in the commit";
}

struct IsaDigests {
  const char* v3;  // the default build, -march=x86-64-v3
  const char* v4;  // -DLOCKSTEP_ISA=x86-64-v4 (preset release-v4)
};

bool pinned_isa() {
  if (std::strcmp(build_info::kIsa, "x86-64-v3") == 0) return true;
  if (std::strcmp(build_info::kIsa, "x86-64-v4") == 0) return true;
  std::printf("training digests are pinned for x86-64-v3 and -v4; this build is %s\n",
              build_info::kIsa);
  return false;
}

void expect_pinned(const std::string& name, const Digest128& got, const IsaDigests& pinned) {
  expect_pinned(name, got, std::strcmp(build_info::kIsa, "x86-64-v4") == 0 ? pinned.v4 : pinned.v3);
}

// A preset with overrides, resolved as `lockstep train` resolves it.
std::string preset(const std::string& name, const std::vector<std::string>& overrides) {
  const std::string path = std::string(LOCKSTEP_CONFIGS) + "/" + name;
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  return io::Config::parse(text, path, overrides).resolved();
}

template <class Algo, class AlgoConfig>
Digest128 final_state(const AlgoConfig& c, int threads) {
  ThreadPool pool(threads);
  Algo algo(c, pool);
  algo.train(nullptr);
  return algo.run().state_digest().total;
}

struct Pin {
  const char* preset;
  std::vector<std::string> overrides;
  IsaDigests digest;  // the whole-state digest after the last update, any thread count
};

TEST(Pinned, PpoRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const Pin pins[] = {
      {"ppo/cartpole.toml",
       {"total_steps=8192"},
       {"96b6ed945667bb92f9e006811810a768", "e73b2bf9ae8f17716f9d0756302c74e7"}},
      {"ppo/pendulum.toml",
       {"total_steps=8192"},
       {"2ff00b08db635cbb3a88b3950bcb6b24", "b9f1f456be1b43cda722384106534836"}},
      {"book/ppo_mountaincar_continuous.toml",
       {"total_steps=8192", "total_episodes=0"},
       {"d25e2701a2d0d3c3291de8b2208e8ff1", "f7f6ef3e556d5eba3f36fa9d733d8edb"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2})
      expect_pinned(
          std::string(pin.preset) + ", " + std::to_string(threads) + " threads",
          final_state<algos::Ppo>(runner::read_config_as<algos::PpoConfig>(
                                      preset(pin.preset, pin.overrides), pin.preset, "ppo"),
                                  threads),
          pin.digest);
}

TEST(Pinned, A2cRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const Pin pins[] = {
      {"a2c/cartpole.toml",
       {"total_steps=16384"},
       {"df8a6446eb2f6d37b614a3c325d0b39f", "9a8d27fd5f69e9e8e418c934868c5a39"}},
      {"book/a2c_cartpole.toml",
       {"total_steps=4096"},
       {"3f7d3e97410b17e31a628a356f70de4b", "b626d60a69c73ac19aebbeaed40cf450"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2})
      expect_pinned(
          std::string(pin.preset) + ", " + std::to_string(threads) + " threads",
          final_state<algos::A2c>(runner::read_config_as<algos::A2cConfig>(
                                      preset(pin.preset, pin.overrides), pin.preset, "a2c"),
                                  threads),
          pin.digest);
}

// TRPO: RL Zoo's CartPole and Pendulum presets, shortened (the line search
// takes and refuses steps; Pendulum's continuous head and short last
// value-fit minibatch).
TEST(Pinned, TrpoRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const Pin pins[] = {
      {"trpo/cartpole.toml",
       {"total_steps=8192"},
       {"7b9da677d6eb375da7f16dac560ad73e", "7ca58d12b126368e115b92075a404354"}},
      {"trpo/pendulum.toml",
       {"total_steps=8192", "trpo.critic_minibatch=100"},
       {"5511523870db1b98874dd76bbaa31f20", "f22da2e8c41f79ce55cd504b287a10ee"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      algos::Trpo trpo(runner::read_config_as<algos::TrpoConfig>(preset(pin.preset, pin.overrides),
                                                                 pin.preset, "trpo"),
                       pool);
      while (trpo.run().more(0)) trpo.iterate();
      expect_pinned(std::string(pin.preset) + ", " + std::to_string(threads) + " threads",
                    trpo.run().state_digest().total, pin.digest);
    }
}

// A3C: the book's CartPole preset (W = 4, staleness 3), serial (S = 0), and
// the LunarLander preset (W = 2, S = 1) with its versioned observation
// statistics.
TEST(Pinned, A3cRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const Pin pins[] = {
      {"book/a3c_cartpole.toml",
       {"total_steps=4000"},
       {"5dba953cab02535999cb160f91466431", "728b66323e9ecd38e493a42cace9c4b6"}},
      {"book/a3c_cartpole.toml",
       {"total_steps=4000", "a3c.staleness=0"},
       {"b167cabbd2bb22c8711944263776697f", "8e2d7a3d4630bca43b45051a1951e344"}},
      {"a3c/lunarlander.toml",
       {"total_steps=4000"},
       {"1ab5874486236ecd0181a2a6babdf2da", "e3474a0d3d177520cc127fa175856057"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      algos::A3c a3c(runner::read_config_as<algos::A3cConfig>(preset(pin.preset, pin.overrides),
                                                              pin.preset, "a3c"),
                     pool);
      while (a3c.more(0)) a3c.iterate();
      std::string name = pin.preset;
      for (const std::string& o : pin.overrides) name += " " + o;
      expect_pinned(name + ", " + std::to_string(threads) + " threads", a3c.state_digest().total,
                    pin.digest);
    }
}

// DQN: CleanRL's preset, shortened, plain and with Rainbow's parts (Double,
// dueling, 3-step returns, prioritised replay, C51); the replay wraps.
TEST(Pinned, DqnRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const std::vector<std::string> short_run = {"total_steps=4000", "dqn.learning_starts=1000",
                                              "dqn.buffer_size=2000", "dqn.iteration_steps=500",
                                              "dqn.epsilon_decay_steps=2000"};
  std::vector<std::string> rainbow = short_run;
  for (const char* key :
       {"dqn.double_q=true", "net.dueling=true", "dqn.n_step=3", "dqn.prioritized=true",
        "dqn.distributional=true", "dqn.atoms=11", "dqn.v_min=0", "dqn.v_max=100"})
    rainbow.push_back(key);
  // MinAtar Breakout: uint8 grids, sticky actions, a conv Q net, bit-packed replay.
  const std::vector<std::string> minatar = {
      "total_steps=3000",        "num_envs=4",
      "dqn.buffer_size=1600",    "dqn.learning_starts=1000",
      "dqn.iteration_steps=500", "dqn.train_every=8",
      "dqn.target_every=400",    "dqn.epsilon_decay_steps=2000"};
  const Pin pins[] = {
      {"dqn/cartpole_cleanrl.toml",
       short_run,
       {"b06bef2eb910ea0f8bc08d5ecc52afd8", "cd1e17647f6b98c6965afe2b619ff8dc"}},
      {"dqn/cartpole_cleanrl.toml",
       rainbow,
       {"7aaaa23adbc315fd91f6cb799fe79ce9", "755e8ae8a16145f0dcb53e9b63c4fc71"}},
      {"dqn/minatar_breakout_paper.toml",
       minatar,
       {"f898529e367d4e18ef07d8ac6da48d41", "998799267af717096f002aeeecb66c9a"}},
      {"dqn/minatar_breakout.toml",  // Adam, epsilon to 0.01
       minatar,
       {"c6c23870c69fac5d61e77b49b02d8bc0", "15660fa84c442fb0bf872261d34832ed"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      algos::DqnTrainer trainer(runner::read_config_as<algos::DqnConfig>(
                                    preset(pin.preset, pin.overrides), pin.preset, "dqn"),
                                pool);
      while (trainer.more(0)) trainer.iterate();
      expect_pinned(std::string(pin.preset) + (pin.overrides == rainbow ? " (rainbow parts)" : "") +
                        ", " + std::to_string(threads) + " threads",
                    trainer.digest().total, pin.digest);
    }
}

// DDPG: RL Zoo's Pendulum preset, shortened and with small nets, with
// Gaussian and Ornstein-Uhlenbeck noise; the replay wraps.
TEST(Pinned, DdpgRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const std::vector<std::string> short_run = {
      "total_steps=3000",
      "num_envs=2",
      "ddpg.learning_starts=1000",
      "ddpg.buffer_size=2000",
      "ddpg.batch_size=64",
      "ddpg.iteration_steps=500",
      "net.actor_hidden=[32, 32]",
      "net.critic_hidden=[32, 32]",
      "ddpg.policy_every=2",
      "shard_size=16"};  // batches of 64 in 4 shards: threads split the networks' work
  std::vector<std::string> ou = short_run;
  ou.push_back("ddpg.noise=\"ou\"");
  ou.push_back("ddpg.noise_scale=0.2");
  ou.push_back("net.init=\"book\"");
  // TD3: the same run with its keys (twin critics, smoothing, delayed actor).
  std::vector<std::string> td3;
  for (std::string key : short_run) {
    if (key.rfind("ddpg.", 0) == 0) key = "td3." + key.substr(5);
    td3.push_back(key);
  }
  // The book's racing preset, shortened: its episode-length schedule (100
  // steps an episode here) and its 10 full-throttle episodes, then 600 steps
  // of learning on Racing-v0.
  const std::vector<std::string> racing = {
      "total_steps=1600",           "ddpg.learning_starts=400",
      "ddpg.buffer_size=2000",      "ddpg.batch_size=32",
      "ddpg.iteration_steps=400",   "net.actor_hidden=[32, 32]",
      "net.critic_hidden=[32, 32]", "shard_size=16"};
  const Pin pins[] = {
      {"book/ddpg_racing.toml",
       racing,
       {"d4049591ea3aa08ae685d1641d901457", "d4e0c74a6874ccccc0ac5778bb333888"}},
      {"ddpg/pendulum.toml",
       short_run,
       {"4092efe8ee54ee087da67cc80bd6beb2", "a029d8f5709493c2899f60955edd4851"}},
      {"ddpg/pendulum.toml",
       ou,
       {"586cca6811a9d9ca67f806049d8011c6", "3c9f3e03871f93cffd2eaeb2267c806a"}},
      {"td3/pendulum.toml",
       td3,
       {"b04872bd84c87fc89f513c0597505058", "627ab94d04e3defaa1c86458e070eb4e"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      const bool is_td3 = std::string(pin.preset).rfind("td3", 0) == 0;
      algos::DdpgConfig defaults = is_td3 ? algos::td3_defaults() : algos::DdpgConfig{};
      algos::DdpgTrainer trainer(
          runner::read_config_as<algos::DdpgConfig>(preset(pin.preset, pin.overrides), pin.preset,
                                                    is_td3 ? "td3" : "ddpg", std::move(defaults)),
          pool);
      while (trainer.more(0)) trainer.iterate();
      expect_pinned(std::string(pin.preset) +
                        (pin.overrides == ou ? " (OU noise, book init)" : "") +
                        (pin.overrides == racing ? " (short)" : "") + ", " +
                        std::to_string(threads) + " threads",
                    trainer.digest().total, pin.digest);
    }
}

// SAC: RL Zoo's Pendulum preset, shortened and with small nets; the replay
// wraps; the temperature tuned, and fixed.
TEST(Pinned, SacRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  const std::vector<std::string> short_run = {
      "total_steps=3000",
      "num_envs=2",
      "sac.learning_starts=1000",
      "sac.buffer_size=2000",
      "sac.batch_size=64",
      "sac.iteration_steps=500",
      "net.actor_hidden=[32, 32]",
      "net.critic_hidden=[32, 32]",
      "shard_size=16"};  // batches of 64 in 4 shards: threads split the networks' work
  std::vector<std::string> fixed = short_run;
  fixed.push_back("sac.autotune=false");
  fixed.push_back("sac.alpha=0.2");
  fixed.push_back("sac.policy_every=2");
  const Pin pins[] = {
      {"sac/pendulum.toml",
       short_run,
       {"f86d7affb917c7c1d209e406164c2147", "10ac347b0806cea8ec8aa6bde84a66e6"}},
      {"sac/pendulum.toml",
       fixed,
       {"37326ed642332128c478d89403d8f30e", "11d8631c054f84e969b522095dfd9183"}},
  };
  for (const Pin& pin : pins)
    for (int threads : {1, 2}) {
      ThreadPool pool(threads);
      algos::SacTrainer trainer(runner::read_config_as<algos::SacConfig>(
                                    preset(pin.preset, pin.overrides), pin.preset, "sac"),
                                pool);
      while (trainer.more(0)) trainer.iterate();
      expect_pinned(std::string(pin.preset) + (pin.overrides == fixed ? " (fixed alpha)" : "") +
                        ", " + std::to_string(threads) + " threads",
                    trainer.digest().total, pin.digest);
    }
}

TEST(Pinned, TabularRuns) {
  if (!pinned_isa()) GTEST_SKIP();
  struct TabularPin {
    const char* method;
    const char* env_id;
    bool book_rules;
    IsaDigests digest;  // of the Q tables
  };
  const TabularPin pins[] = {
      {"sarsa",
       "book/CliffWalking",
       true,
       {"7bfd3948c2ae7c96545ee02bad0ac883", "7bfd3948c2ae7c96545ee02bad0ac883"}},
      {"q_learning",
       "book/CliffWalking",
       true,
       {"71478161e0c42a2e7da1215beadd8a40", "71478161e0c42a2e7da1215beadd8a40"}},
      {"sarsa",
       "book/GridWorld",
       true,
       {"582eec80221df6cedceeff989938759f", "582eec80221df6cedceeff989938759f"}},
      {"sarsa",
       "CliffWalking-v1",
       false,
       {"771178654f4b73b8e7b145f2835274c1", "771178654f4b73b8e7b145f2835274c1"}},
  };
  for (const TabularPin& pin : pins)
    for (int threads : {1, 2}) {
      algos::TabularConfig c;  // the book's numbers (configs/book/*.toml), 20 agents, 300 episodes
      c.method = pin.method;
      c.env_id = pin.env_id;
      c.book_rules = pin.book_rules;
      c.agents = 20;
      c.episodes = 300;
      c.shard_size = 8;
      c.alpha = 0.1;
      c.gamma = 0.95;
      c.epsilon = 0.1;
      c.seed = 1;
      ThreadPool pool(threads);
      const algos::TabularResult r = algos::train_tabular(c, pool);
      Hasher h;
      h.update(r.q);
      expect_pinned(std::string(pin.method) + " on " + pin.env_id + ", " + std::to_string(threads) +
                        " threads",
                    h.finish(), pin.digest);
    }
}

// Environments: `lockstep bench env`'s digest of every registered id (and its
// fast physics), 512 instances x 300 steps of random actions: pinned for every
// ISA level, since the physics keeps Gymnasium's bits on all of them.
TEST(Pinned, EveryEnvironmentsBenchDigest) {
  struct EnvPin {
    const char* id;
    Physics physics;
    const char* digest;
  };
  const EnvPin pins[] = {
      {"CartPole-v1", Physics::Exact, "837d00c9e7be8d26156c7604602f2c31"},
      {"CartPole-v1", Physics::Fast, "837d00c9e7be8d26156c7604602f2c31"},
      {"CartPole-v0", Physics::Exact, "837d00c9e7be8d26156c7604602f2c31"},
      {"CartPole-v0", Physics::Fast, "837d00c9e7be8d26156c7604602f2c31"},
      {"MountainCar-v0", Physics::Exact, "27fe70a7e7aecaf961ff374ef5ff84a9"},
      {"MountainCarContinuous-v0", Physics::Exact, "3c4d6e3c6643cb885389af292d795a63"},
      {"Pendulum-v1", Physics::Exact, "076d6e7ba59fe51e998e961aa9aeca92"},
      {"Pendulum-v1", Physics::Fast, "be1ee57b237f89c5d86a555681239d34"},
      {"Pendulum-v0", Physics::Exact, "076d6e7ba59fe51e998e961aa9aeca92"},
      {"Pendulum-v0", Physics::Fast, "be1ee57b237f89c5d86a555681239d34"},
      {"Acrobot-v1", Physics::Exact, "af23fe02cc0f3f6b6c16d6cbd7c977ae"},
      {"Acrobot-v1", Physics::Fast, "4dbcc7d5dd59ef60b84a917692eb7865"},
      {"CliffWalking-v1", Physics::Exact, "793839d64c46532e9101614c55785fcf"},
      {"book/CliffWalking", Physics::Exact, "b1c788fe90613c9eb61f6c21a53cd4ee"},
      {"book/GridWorld", Physics::Exact, "99edf0b92ad76db7b0da91ef9a5f0bdb"},
      {"MinAtar/Breakout-v0", Physics::Exact, "a700fcfab6f4b99544dc066fe5f0db61"},
      {"MinAtar/Breakout-v1", Physics::Exact, "d7fedb485c1db79ded215fc19df0eba1"},
      {"MinAtar/SpaceInvaders-v0", Physics::Exact, "7f982979523fe53face0c1ac4363b1b2"},
      {"MinAtar/SpaceInvaders-v1", Physics::Exact, "5bbfb0babc217edb8d91a696891790cf"},
      // Box2D 2.4.1 as Debian builds it (generic x86-64, so the bits are the package's).
      {"LunarLander-v3", Physics::Exact, "472ffdc591fdb57de6dff67ad05b1076"},
      {"LunarLanderContinuous-v3", Physics::Exact, "7b9d425bf72b8eee663166fa71b1ad52"},
      {"Racing-v0", Physics::Exact, "e71b45d29a4b68858e872a5a63312587"},
  };
  size_t pinned = 0;
  for (const envs::EnvInfo& info : envs::registered_envs())
    for (Physics physics : {Physics::Exact, Physics::Fast}) {
      if (physics == Physics::Fast && !info.has_fast_physics) continue;
      cli::BenchEnvConfig c;
      c.env_id = info.spec.id;
      c.num_envs = 512;
      c.steps = 300;
      c.threads = 2;
      c.physics = physics;
      const std::string name =
          info.spec.id + (physics == Physics::Fast ? " (fast physics)" : " (exact physics)");
      const char* want = "not pinned";
      for (const EnvPin& pin : pins)
        if (info.spec.id == pin.id && physics == pin.physics) want = pin.digest;
      pinned += std::strcmp(want, "not pinned") != 0;
      expect_pinned(name, cli::run_bench_env(c).digest, want);
    }
  EXPECT_EQ(pinned, std::size(pins)) << "a pinned id is no longer registered";
}

}  // namespace
}  // namespace lockstep
