#pragma once
// Generic VectorEnv wrappers, usable by any algorithm: the book's exploration
// and reward tricks, applied to a whole batch at once.
//   - action_every K: the agent's action is taken only on steps 0, K, 2K, ...
//     of an episode and held in between (the book's "a new action every 8
//     steps");
//   - action_noise sigma: Gaussian noise added to the executed continuous
//     action on every step, then clipped to the action space's bounds; between
//     new actions it accumulates (a random walk from the held action), as the
//     book's loop `a += 0.1 * randn(); a = clip(a)` does;
//   - clip_actions: continuous actions clipped to the action space's bounds on
//     their way to the environment (Gymnasium's ClipAction, as CleanRL); the
//     executed actions reported stay the unclipped ones the agent drew, whose
//     log-probability the algorithm uses;
//   - reward shaping: a batch function of the observations before and after
//     the step (the final one where an episode ended) that rewrites the
//     rewards and may end episodes the environment would continue (the
//     inner env's end_episodes);
//   - an episode-length curriculum: each instance's k-th episode truncated
//     after a step limit that depends on k (the inner env's end_episodes);
//   - reward_scale: rewards multiplied by a constant (the book's rewards / 100).
// The rewards the wrapper outputs are the training rewards; the episode
// statistics (finished_episodes) stay those of the unwrapped environment, so
// logs and reward thresholds always mean the environment's true return.
// executed_*_actions() are the actions the inner environment received; an
// algorithm stores those in its rollout.
#include <memory>
#include <vector>

#include "engine/vector_env.h"

namespace lockstep {

// One step's batch for a shaping function: n instances' rows of obs_dim.
struct ShapingBatch {
  size_t n = 0, obs_dim = 0;
  const float* obs = nullptr;       // before the step
  const float* next_obs = nullptr;  // after it: the final observation where an episode ended
  const uint8_t* ended = nullptr;   // the environment ended the episode in this step
  double* rewards = nullptr;        // rewritten in place
  uint8_t* end = nullptr;           // set to 1 to end the episode here (0 on entry)
};
using RewardShaping = void (*)(const ShapingBatch& batch);

// The step limit of an instance's episode-th episode (0-based), tighter than
// the env's own (which still applies); 0: none. A training curriculum (the
// book's racing schedule): the episode is truncated there.
using EpisodeLimit = int64_t (*)(uint64_t episode);

struct WrapperOptions {
  int action_every = 1;
  double action_noise = 0.0;
  bool clip_actions = false;
  double reward_scale = 1.0;
  RewardShaping shaping = nullptr;
  EpisodeLimit episode_limit = nullptr;
  uint64_t noise_seed = 0;
};

class WrappedVectorEnv final : public VectorEnv {
 public:
  WrappedVectorEnv(std::unique_ptr<VectorEnv> inner, const WrapperOptions& options);

  void reset(uint64_t seed) override;
  void step(std::span<const int32_t> actions) override;
  void step(std::span<const float> actions) override;
  std::vector<BufferView> state_buffers() override;
  std::vector<BufferView> physics_state() override { return inner_->physics_state(); }
  bool keep_final_state() override { return inner_->keep_final_state(); }
  std::vector<BufferView> final_physics_state() override { return inner_->final_physics_state(); }
  bool draw_scene(size_t i, Scene& scene) const override { return inner_->draw_scene(i, scene); }
  // The inner env's, which a checkpoint restores (the wrapper never changes
  // them, and frees the base class's observations_).
  std::span<const float> observations() const override { return inner_->observations(); }

  // True when the executed actions can differ from the agent's.
  bool changes_actions() const { return options_.action_every != 1 || options_.action_noise > 0; }
  std::span<const int32_t> executed_int_actions() const { return int_actions_; }
  std::span<const float> executed_float_actions() const { return float_actions_; }

 private:
  template <class Action>
  void step_impl(std::span<const Action> actions, std::vector<Action>& executed);
  void copy_outputs();
  void end_episodes_by_shaping();
  void end_episodes_by_limit();
  // After the inner env ended the flagged episodes: its observations, final
  // observations and episode records back, the flags set, the step counts 0.
  void take_inner_ends(std::span<const uint8_t> end, bool truncate);

  std::unique_ptr<VectorEnv> inner_;
  WrapperOptions options_;
  std::vector<int32_t> int_actions_;
  std::vector<float> float_actions_;
  std::vector<float> clipped_actions_;   // what the inner env gets with clip_actions
  std::vector<int32_t> episode_step_;    // steps since the instance's last reset
  std::vector<uint64_t> noise_counter_;  // words used of each instance's noise stream
  std::vector<float> next_obs_;          // scratch: the observation after the step
  std::vector<float> obs_before_;        // scratch: the observation before it (with shaping)
  std::vector<uint8_t> ended_, end_;     // scratch: who ended in the step, who shaping ends
  std::vector<uint64_t> episode_index_;  // with episode_limit: each instance's episode count
  std::vector<uint8_t> limit_end_;       // scratch: whose episode the limit ends
};

}  // namespace lockstep
