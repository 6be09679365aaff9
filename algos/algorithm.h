#pragma once
// What every algorithm implements, and all that the runner (runner/) and the
// command line see of it:
//   - its config: the keys declared once (visit_fields, engine/config_fields.h),
//     the checks a declaration cannot make, and a trainer built from it;
//   - a Trainer, which advances one iteration at a time and exposes its whole
//     state as tagged buffers (checkpoints, resume, the digest chain, verify),
//     the episodes that ended and the iteration's named metrics (the log).
// An algorithm is one line in algos/registry.cpp.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "algos/train_log.h"
#include "engine/config_fields.h"
#include "engine/replay.h"
#include "engine/rng.h"
#include "engine/spaces.h"
#include "engine/state.h"
#include "engine/thread_pool.h"
#include "engine/wrappers.h"

namespace lockstep::algos {

// What an algorithm adds to the end of a run: named numbers for summary.json
// and lines for the terminal (tabular: its agents' greedy paths).
struct RunReport {
  std::vector<std::pair<std::string, double>> values;
  std::vector<std::string> lines;
};

class Trainer {
 public:
  virtual ~Trainer() = default;
  virtual const EnvSpec& env_spec() const = 0;
  // Another iteration before the run's budget (and before `until_steps`
  // environment steps, if non-zero)?
  virtual bool more(uint64_t until_steps) const = 0;
  // One iteration (PPO: a rollout, then its epochs). Afterwards iteration(),
  // steps(), episodes(), metrics() and digest() describe it.
  virtual void iterate() = 0;
  virtual uint64_t iteration() const = 0;  // iterations done
  virtual uint64_t steps() const = 0;      // environment steps done, all instances
  virtual uint64_t planned_iterations() const = 0;
  virtual uint64_t steps_per_iteration() const = 0;
  virtual uint64_t episodes_done() const = 0;  // training episodes ended, all instances
  // The episodes that ended in the last iteration (logged one by one; an
  // algorithm whose runs end millions may log per-iteration sums instead).
  virtual std::span<const EpisodeRecord> episodes() const = 0;
  // The last iteration's log row: its values, in the order of metric_names().
  virtual const std::vector<std::string>& metric_names() const = 0;
  virtual std::span<const double> metrics() const = 0;
  // The state's digest after the last iteration (or as loaded).
  virtual StateDigest digest() = 0;
  // Everything needed to continue exactly, each buffer tagged with its part.
  // The buffers never move: the views stay valid for the trainer's life.
  virtual std::vector<BufferView> state() = 0;
  virtual Digest128 param_digest() const = 0;  // the parameters alone (the summary's digest)
  virtual const PhaseTimes& times() const = 0;
  // Multiply-adds x 2 of every network pass (forward, backward, JVP) run so
  // far, counted by the networks from their layer shapes (bench train's
  // GFLOP/s); 0: not counted. A statistic: in no state, no digest.
  virtual double network_flops_done() const { return 0; }
  virtual RunReport report() { return {}; }
  // An off-policy learner's replay buffer (`export --source replay` reads it
  // after a checkpoint is loaded into state()); null for the others.
  virtual const ReplayBuffer* replay() const { return nullptr; }
};

enum class ActorUse { Evaluation, Export };
// An actor's stream purposes: its environments' resets and its own draws
// (evaluation's and export's, never training's).
inline StreamPurpose actor_reset_purpose(ActorUse use) {
  return use == ActorUse::Export ? StreamPurpose::ExportReset : StreamPurpose::EvalReset;
}
inline StreamPurpose actor_action_purpose(ActorUse use) {
  return use == ActorUse::Export ? StreamPurpose::ExportActions : StreamPurpose::Evaluation;
}

// A trained policy acting on fresh environments (eval, export): the
// environment pipeline as training had it (wrappers; normalisers frozen) and
// the policy, whose parameters a checkpoint fills.
class Actor {
 public:
  virtual ~Actor() = default;
  virtual const EnvSpec& env_spec() const = 0;
  // What a checkpoint fills: the policy's parameters and what acting needs
  // of the training state (observation statistics).
  virtual std::vector<BufferView> checkpoint_buffers() = 0;
  virtual void reset() = 0;
  // The policy's actions for the current observations: one per instance in
  // `int_actions` (Discrete) or action-dim floats each in `float_actions`;
  // deterministic: the mode. Sampling streams are addressed by `vector_step`.
  virtual void draw_actions(uint64_t vector_step, bool deterministic,
                            std::span<int32_t> int_actions, std::span<float> float_actions) = 0;
  virtual void step(std::span<const int32_t> actions) = 0;
  virtual void step(std::span<const float> actions) = 0;
  // Observations, rewards, flags, finished episodes, executed actions, physics state.
  virtual WrappedVectorEnv& env() = 0;
};

// An algorithm's config, type-erased: the registry makes a default one, the
// runner reads it through visit() and validates it.
class AlgorithmConfig {
 public:
  virtual ~AlgorithmConfig() = default;
  virtual void visit(config::FieldVisitor& visitor) = 0;
  // InputError naming the key for what the declared checks cannot say.
  virtual void validate() const = 0;
  virtual uint64_t seed() const = 0;
  virtual std::unique_ptr<Trainer> trainer(ThreadPool& pool) const = 0;
  // The policy on `instances` fresh environments, for `use`: its reset and
  // sampling streams have purposes of their own (StreamPurpose::EvalReset,
  // ExportReset, ...), so with the run's own seed they never meet training's.
  virtual std::unique_ptr<Actor> actor(ThreadPool& pool, size_t instances, uint64_t seed,
                                       ActorUse use) const = 0;
};

// The algorithm's validate(Config), found where Config is declared (ADL).
template <class Config>
void validate_config(const Config& config) {
  validate(config);
}

// The AlgorithmConfig of a config struct with visit_fields and validate, a
// TrainerT built from (config, pool) and an ActorT from (config, pool,
// instances, seed, use): what most registry entries need.
template <class Config, class TrainerT, class ActorT>
class ConfigOf final : public AlgorithmConfig {
 public:
  explicit ConfigOf(Config defaults = {}) : config_(std::move(defaults)) {}
  void visit(config::FieldVisitor& visitor) override { visit_fields(visitor, config_); }
  void validate() const override { validate_config(config_); }
  uint64_t seed() const override { return config_.seed; }
  std::unique_ptr<Trainer> trainer(ThreadPool& pool) const override {
    return std::make_unique<TrainerT>(config_, pool);
  }
  std::unique_ptr<Actor> actor(ThreadPool& pool, size_t instances, uint64_t seed,
                               ActorUse use) const override {
    return std::make_unique<ActorT>(config_, pool, instances, seed, use);
  }

 private:
  Config config_;
};

struct Algorithm {
  const char* name;     // the config's `algo`
  const char* summary;  // one line, for `lockstep train --help-config`
  std::unique_ptr<AlgorithmConfig> (*new_config)();
};

}  // namespace lockstep::algos
