// Config keys are declared once (visit_fields): the reader, the checks, the
// resolved config and --help-config all come from the declarations.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include "algos/a2c.h"
#include "algos/ppo.h"
#include "algos/tabular.h"
#include "engine/error.h"
#include "io/config.h"
#include "io/config_fields.h"
#include "runner/session.h"

namespace lockstep {
namespace {
namespace fs = std::filesystem;

// Collects the declared keys, failing on a key declared twice.
struct KeyList {
  std::set<std::string> keys;
  template <class T, class Check>
  void operator()(const std::string& key, T& field, const char* doc, const Check&) {
    (*this)(key, field, doc);
  }
  template <class T>
  void operator()(const std::string& key, T&, const char* doc) {
    EXPECT_TRUE(keys.insert(key).second) << key << " is declared twice";
    EXPECT_GE(std::string(doc).size(), 5u) << key << " has no documentation";
  }
};

TEST(Config, EveryKeyIsDeclaredOnceWithItsDocumentation) {
  KeyList ppo, a2c, tabular;
  algos::PpoConfig p;
  visit_fields(ppo, p);
  algos::A2cConfig a;
  visit_fields(a2c, a);
  algos::TabularConfig t;
  visit_fields(tabular, t);
  EXPECT_TRUE(ppo.keys.count("ppo.lr") && ppo.keys.count("net.actor_hidden") &&
              ppo.keys.count("env.normalize_obs") && ppo.keys.count("wrappers.action_every"));
  EXPECT_TRUE(a2c.keys.count("a2c.sum_losses") && !a2c.keys.count("ppo.lr"));
  EXPECT_TRUE(tabular.keys.count("tabular.path_checks"));
}

// Every preset, read and written back: the resolved text reads as the same
// config (every double in its shortest round-trip form), so a run verified
// from its stored config trains with the same values.
TEST(Config, ResolvedConfigsReadBackToTheSameValues) {
  size_t presets = 0;
  for (const auto& entry : fs::recursive_directory_iterator(LOCKSTEP_CONFIGS)) {
    if (entry.path().extension() != ".toml") continue;
    std::ifstream in(entry.path());
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    io::Config config = io::Config::parse(text, entry.path().string());
    std::string algo;
    config.get("algo", algo);
    // Through the registry, as `lockstep train` reads and saves it.
    auto resolve = [&](const std::string& toml, const std::string& source) {
      io::Config parsed = io::Config::parse(toml, source);
      const std::string name = runner::read_algo(parsed);
      return runner::resolved_config_text(name, *runner::read_algorithm_config(parsed, name));
    };
    const std::string first = resolve(text, entry.path().string());
    const std::string second = resolve(first, "resolved");
    EXPECT_EQ(first, second) << entry.path();
    EXPECT_NE(first.find("[" + algo + "]"), std::string::npos);
    ++presets;
  }
  EXPECT_GE(presets, 15u);
}

TEST(Config, ChecksNameTheKeyAndWhereItsValueCameFrom) {
  const std::string base = "algo = \"ppo\"\nenv_id = \"CartPole-v1\"\n";
  auto error = [&](const std::string& text, std::vector<std::string> overrides = {}) {
    try {
      io::Config config = io::Config::parse(text, "x.toml", overrides);
      std::string algo;
      config.get("algo", algo);
      algos::PpoConfig c;
      io::ConfigReader reader(config);
      visit_fields(reader, c);
      return std::string();
    } catch (const InputError& e) {
      return std::string(e.what());
    }
  };
  EXPECT_EQ(error(base + "[ppo]\nlr = -1.0\n"), "x.toml: key 'ppo.lr' must be > 0, got -1");
  EXPECT_EQ(error(base, {"ppo.gamma=1.5"}), "--set ppo.gamma must be in [0, 1], got 1.5");
  EXPECT_EQ(error(base + "[net]\nhead = \"beta\"\n"),
            "x.toml: key 'net.head' must be \"auto\", \"categorical\", \"gaussian\", "
            "\"gaussian_sigma\" or \"gsde\", got \"beta\"");
  EXPECT_EQ(error(base + "num_envs = 0\n"),
            "x.toml: key 'num_envs' must be in [1, 16777216], got 0");
  EXPECT_EQ(error(base), "");
}

}  // namespace
}  // namespace lockstep
