#pragma once
// What a training loop reports: finished episodes, one record per update, and
// the time spent in each phase (logging only: nothing numeric depends on it).
#include <chrono>
#include <cstdint>

#include <span>
#include <vector>
#include "engine/digest.h"
#include "engine/state.h"

namespace lockstep::algos {

struct EpisodeRecord {
  uint64_t step;  // environment steps (all instances) when it ended
  uint32_t instance;
  int32_t length;
  double episode_return;  // the environment's own return (never shaped or scaled)
  bool terminated;        // false: truncated by the time limit
};

// The run's state after an update, hashed (XXH3-128) as a whole and by part;
// the chain of these is what `verify` compares.
struct StateDigest {
  Digest128 total, parameters, optimizer, environment, rng;
  bool operator==(const StateDigest&) const = default;
};
// The digest of state buffers in their order, by their StatePart tags (a
// replay buffer counts in the total only, until the replay issue gives it a
// part); a buffer with a running digest counts by that digest, not its bytes.
StateDigest digest_of(const std::vector<BufferView>& state);

struct UpdateStats {
  uint64_t update = 0;  // 1-based
  uint64_t steps = 0;   // environment steps so far, all instances
  double lr = 0;
  double policy_loss = 0, value_loss = 0, entropy = 0;
  double approx_kl = 0, clip_fraction = 0, grad_norm = 0;
  // TRPO: the surrogate E[ratio A] before the step, its gain, and the line
  // search's backtracks (line_search_steps: no step was taken).
  double surrogate = 0, improvement = 0, backtracks = 0;
  StateDigest digest;       // of the state after this update
  double wall_seconds = 0;  // since the run started (logging only; set by the caller)
};

// Seconds per phase, accumulated over a run.
struct PhaseTimes {
  double env = 0;         // VectorEnv::step
  double forward = 0;     // network forward passes (collection and training)
  double backward = 0;    // network backward passes
  double optimizer = 0;   // clipping and optimiser steps
  double sampling = 0;    // drawing actions, rewards, normalisers, bootstrapping
  double advantages = 0;  // GAE / returns, advantage normalisation
  double shuffle = 0;     // minibatch permutations and gathers
  double loss = 0;        // per-sample loss gradients and statistics
};

// Adds the time from construction to destruction to one phase.
class PhaseTimer {
 public:
  explicit PhaseTimer(double& phase) : phase_(phase), start_(std::chrono::steady_clock::now()) {}
  ~PhaseTimer() {
    phase_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  PhaseTimer(const PhaseTimer&) = delete;
  PhaseTimer& operator=(const PhaseTimer&) = delete;

 private:
  double& phase_;
  std::chrono::steady_clock::time_point start_;
};

// Receives each update's record and the episodes that ended during it.
class TrainObserver {
 public:
  virtual ~TrainObserver() = default;
  virtual void on_update(const UpdateStats& stats, std::span<const EpisodeRecord> episodes,
                         const PhaseTimes& times) = 0;
  // Asked after every update: true ends the training loop there (SIGINT).
  virtual bool stop_requested() { return false; }
};

// The mean return of the last `window` episodes (Gymnasium's solved criterion).
class ReturnWindow {
 public:
  explicit ReturnWindow(size_t window = 100) : values_(window, 0.0) {}
  void add(double episode_return) {
    values_[next_] = episode_return;
    next_ = (next_ + 1) % values_.size();
    count_ = count_ < values_.size() ? count_ + 1 : count_;
  }
  bool full() const { return count_ == values_.size(); }
  size_t count() const { return count_; }
  double mean() const {
    double s = 0;
    for (size_t k = 0; k < count_; ++k) s += values_[k];
    return count_ ? s / static_cast<double>(count_) : 0.0;
  }

 private:
  std::vector<double> values_;
  size_t next_ = 0, count_ = 0;
};

}  // namespace lockstep::algos
