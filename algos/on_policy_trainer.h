#pragma once
// PPO and A2C behind the algorithm interface (algos/algorithm.h): both run an
// OnPolicyRun and fill an UpdateStats per update; each names the metrics of
// its log row.
#include <memory>
#include <string>
#include <vector>

#include "algos/actor_critic.h"
#include "algos/algorithm.h"

namespace lockstep::algos {

// `Algo` (Ppo, A2c) has iterate() -> UpdateStats, run(); `metrics` maps an
// update's stats to the log row named by `names`.
template <class Algo, class Config>
class OnPolicyTrainer final : public Trainer {
 public:
  using Metrics = void (*)(const UpdateStats&, std::vector<double>&);
  OnPolicyTrainer(const Config& config, ThreadPool& pool, const std::vector<std::string>& names,
                  Metrics metrics)
      : algo_(config, pool), names_(names), metrics_fn_(metrics), values_(names.size(), 0.0) {}

  const EnvSpec& env_spec() const override { return run().env.spec(); }
  bool more(uint64_t until_steps) const override { return run().more(until_steps); }
  void iterate() override {
    last_ = algo_.iterate();
    metrics_fn_(last_, values_);
  }
  uint64_t iteration() const override { return run().update(); }
  uint64_t steps() const override { return run().steps(); }
  uint64_t planned_iterations() const override { return run().total_updates; }
  uint64_t steps_per_iteration() const override { return run().config.steps_per_update(); }
  std::span<const EpisodeRecord> episodes() const override { return run().episodes; }
  const std::vector<std::string>& metric_names() const override { return names_; }
  std::span<const double> metrics() const override { return values_; }
  StateDigest digest() override {  // the last update's, unless a checkpoint was loaded since
    const bool fresh = last_.update > 0 && last_.update == run().update();
    return fresh ? last_.digest : algo_.run().state_digest();
  }
  std::vector<BufferView> state() override { return algo_.run().state_buffers(); }
  Digest128 param_digest() const override { return run().agent.param_digest(); }
  const PhaseTimes& times() const override { return run().times; }

 private:
  const OnPolicyRun& run() const { return const_cast<Algo&>(algo_).run(); }
  Algo algo_;
  std::vector<std::string> names_;
  Metrics metrics_fn_;
  std::vector<double> values_;
  UpdateStats last_;
};

// The algorithm's validate(Config), found where Config is declared (ADL).
template <class Config>
void validate_config(const Config& config) {
  validate(config);
}

template <class Algo, class Config>
class OnPolicyAlgorithmConfig final : public AlgorithmConfig {
 public:
  using Metrics = typename OnPolicyTrainer<Algo, Config>::Metrics;
  OnPolicyAlgorithmConfig(std::vector<std::string> names, Metrics metrics)
      : names_(std::move(names)), metrics_(metrics) {}
  void visit(config::FieldVisitor& visitor) override { visit_fields(visitor, config_); }
  void validate() const override { validate_config(config_); }
  uint64_t seed() const override { return config_.seed; }
  std::unique_ptr<Trainer> trainer(ThreadPool& pool) const override {
    return std::make_unique<OnPolicyTrainer<Algo, Config>>(config_, pool, names_, metrics_);
  }
  const Config& config() const { return config_; }

 private:
  Config config_;
  std::vector<std::string> names_;
  Metrics metrics_;
};

}  // namespace lockstep::algos
