#pragma once
// PPO and A2C behind the algorithm interface (algos/algorithm.h): both run an
// OnPolicyRun and fill an UpdateStats per update; each names the metrics of
// its log row.
#include <memory>
#include <string>
#include <vector>

#include "algos/algorithm.h"
#include "algos/on_policy.h"

namespace lockstep::algos {

// `Algo` (Ppo, A2c, Trpo) has iterate() -> UpdateStats and run(); `metrics`
// maps an update's stats to the log row named by `names`.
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
  uint64_t episodes_done() const override { return run().episodes_done(); }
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
  double network_flops_done() const override { return run().agent.flops_done(); }

 private:
  const OnPolicyRun& run() const { return const_cast<Algo&>(algo_).run(); }
  Algo algo_;
  std::vector<std::string> names_;
  Metrics metrics_fn_;
  std::vector<double> values_;
  UpdateStats last_;
};

// The actor-critic's policy on an OnPolicyEnv that does not learn.
class OnPolicyActor final : public Actor {
 public:
  OnPolicyActor(const OnPolicyConfig& c, ThreadPool& pool, size_t instances, uint64_t seed,
                ActorUse use)
      : pool_(pool),
        normalize_obs_(c.env.normalize_obs),
        eval_average_(c.eval_average_tau > 0.0),
        env_(with_instances(c.env, instances), pool, seed, false, actor_reset_purpose(use),
             actor_action_purpose(use)),
        agent_(c.net, env_.spec(), instances, c.env.shard_size, c.seed) {}
  const EnvSpec& env_spec() const override { return env_.spec(); }
  std::vector<BufferView> checkpoint_buffers() override {
    std::vector<BufferView> buffers = agent_.state_buffers();
    if (eval_average_)  // act with the trainer's average (ParameterAverage)
      for (BufferView& v : buffers) v.name = ParameterAverage::name_of(v.name);
    if (normalize_obs_) env_.obs_stats().append_state("obs_stats", buffers);
    return buffers;
  }
  void reset() override { env_.reset(); }
  void draw_actions(uint64_t vector_step, bool deterministic, std::span<int32_t> int_actions,
                    std::span<float> float_actions) override {
    env_.draw_actions(pool_, agent_, vector_step, deterministic, int_actions, float_actions);
  }
  void step(std::span<const int32_t> actions) override { env_.step(actions); }
  void step(std::span<const float> actions) override { env_.step(actions); }
  WrappedVectorEnv& env() override { return env_.env(); }

 private:
  ThreadPool& pool_;
  bool normalize_obs_;
  bool eval_average_;
  OnPolicyEnv env_;
  ActorCritic agent_;
};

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
  std::unique_ptr<Actor> actor(ThreadPool& pool, size_t instances, uint64_t seed,
                               ActorUse use) const override {
    return std::make_unique<OnPolicyActor>(config_, pool, instances, seed, use);
  }
  const Config& config() const { return config_; }

 private:
  Config config_;
  std::vector<std::string> names_;
  Metrics metrics_;
};

}  // namespace lockstep::algos
