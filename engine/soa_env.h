#pragma once
// The one adapter from an environment's SoA step kernel to a VectorEnv. It owns
// everything that is not physics: sharding, action checks, the time limit,
// same-step auto-reset, episode statistics and the reset streams. An
// environment file then only has to provide a kernel:
//
//   struct Kernel {
//     using Action = int32_t or float;
//     static constexpr size_t kObsDim, kActionDim;
//     static constexpr int32_t kNumActions;          // discrete kernels only
//     explicit Kernel(const VectorEnvOptions&);      // may reject a physics mode
//     void resize(size_t n);
//     template <class V> void visit_state(V&& v);    // v("name", SoaArray<T>&)
//     void reset(size_t i, RngStream& rng, float* obs);  // obs: all rows
//     void step(size_t begin, size_t end, const Action* actions, float* obs,
//               double* reward, uint8_t* terminated);    // arrays: all rows
//   };
//
// A kernel may also declare
//     using Obs = uint8_t;                 // observations as uint8 (the spec's dtype)
//     static constexpr bool kStepDraws = true;
// and then takes a last argument `StepDraws& draws` in step: draws made inside
// a step (MinAtar's sticky actions) come from each instance's own stream,
// whose position is part of the env state. Kernels write their reset and step
// as templates over the draw source, so a golden replay can feed recorded
// draws in its place.
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>

#include "engine/error.h"
#include "engine/rng.h"
#include "engine/thread_pool.h"
#include "engine/vector_env.h"

namespace lockstep {

// Instance i's in-step draws: the stream (seed, purpose, i), at the word
// counter[i]. A value depends on those alone, never on the thread or shard.
struct StepDraws {
  uint64_t seed = 0;
  StreamPurpose purpose = StreamPurpose::EnvStep;
  uint64_t* counter = nullptr;

  uint32_t next_u32(size_t i) {
    const uint64_t c = counter[i]++;
    return philox_block(seed, static_cast<uint32_t>(purpose), static_cast<uint32_t>(i),
                        c >> 2)[c & 3];
  }
  // True with probability p, from one 32-bit word (p = 0: never; p = 1: always).
  bool chance(size_t i, double p) { return static_cast<double>(next_u32(i)) < p * 0x1p32; }
  // As RngStream::uniform: low + (high - low) * U[0, 1), 53 bits from two words.
  double uniform(size_t i, double low, double high) {
    const uint64_t hi = next_u32(i);
    const uint64_t word = (hi << 32) | next_u32(i);
    return low + (high - low) * unit_double(word);
  }
};

namespace detail {
template <class K>
concept HasObsType = requires {
  typename K::Obs;
};
template <class K>
struct ObsOf {
  using type = float;
};
template <HasObsType K>
struct ObsOf<K> {
  using type = typename K::Obs;
};
template <class K>
concept HasStepDraws = requires {
  K::kStepDraws;
};
template <class K>
concept DrawsScenes = requires(const K& k, Scene& s) {
  k.draw_scene(size_t{0}, s);
};
}  // namespace detail

template <class Kernel>
class SoaVectorEnv final : public VectorEnv {
  using Action = typename Kernel::Action;
  using Obs = typename detail::ObsOf<Kernel>::type;
  static constexpr bool kDiscrete = std::is_same_v<Action, int32_t>;
  static constexpr bool kUInt8 = std::is_same_v<Obs, uint8_t>;
  static constexpr bool kStepDraws = detail::HasStepDraws<Kernel>;

 public:
  SoaVectorEnv(EnvSpec spec, const VectorEnvOptions& options, ThreadPool& pool)
      : VectorEnv(std::move(spec), options.num_envs, options.max_episode_steps,
                  options.float_observations),
        kernel_(options),
        pool_(pool),
        shard_size_(options.shard_size == 0 ? 256 : options.shard_size),
        seed_(1, 0),
        reset_purpose_(options.reset_purpose),
        reset_counter_(options.num_envs, 0),
        step_counter_(kStepDraws ? options.num_envs : 0, 0),
        episode_length_(options.num_envs, 0),
        episode_return_(options.num_envs, 0.0),
        ended_(options.num_envs),
        shard_ended_(ThreadPool::shard_count(options.num_envs, shard_size_), 0) {
    if (num_envs_ == 0) throw InputError("num_envs must be at least 1");
    if (kUInt8 != (observation_dtype() == Dtype::UInt8))
      throw InputError(spec_.id + ": the kernel's observation type is not the spec's");
    step_draws_.purpose = step_purpose_for(reset_purpose_);
    kernel_.resize(num_envs_);
  }

  Kernel& kernel() { return kernel_; }

  void reset(uint64_t seed) override {
    seed_[0] = seed;
    pool_.for_each_shard(num_envs_, shard_size_, [&](size_t, size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        reset_counter_[i] = 0;
        if constexpr (kStepDraws) step_counter_[i] = 0;
        reset_instance(i);
        episode_length_[i] = 0;
        episode_return_[i] = 0.0;
        terminated_[i] = truncated_[i] = 0;
        rewards_[i] = 0.0;
      }
    });
    finished_.clear();
  }

  void step(std::span<const int32_t> actions) override { step_checked(actions); }
  void step(std::span<const float> actions) override { step_checked(actions); }

  std::vector<BufferView> physics_state() override {
    std::vector<BufferView> views;
    kernel_.visit_state([&](const char* name, auto& values) {
      views.push_back(view_of(name, values, StatePart::Environment));
    });
    return views;
  }

  bool keep_final_state() override {
    if (!final_state_.empty()) return true;
    // Per-instance arrays only (one or more values an instance, in instance order).
    std::vector<BufferView> live = physics_state();
    for (const BufferView& view : live)
      if (view.count % num_envs_ != 0) return false;
    live_state_ = std::move(live);  // the kernel's arrays stay where they are from now on
    for (const BufferView& view : live_state_) {
      final_state_.push_back(view);
      final_bytes_.emplace_back(view.count * dtype_size(view.dtype));
      final_state_.back().data = final_bytes_.back().data();
    }
    return true;
  }

  std::vector<BufferView> final_physics_state() override { return final_state_; }

  bool draw_scene(size_t i, Scene& scene) const override {
    if constexpr (detail::DrawsScenes<Kernel>) {
      if (i >= num_envs_) return false;
      kernel_.draw_scene(i, scene);
      return true;
    } else {
      return false;
    }
  }

  void end_episodes(std::span<const uint8_t> end, bool truncate = false) override {
    if (end.size() != num_envs_)
      throw InputError(spec_.id + ": end_episodes takes " + std::to_string(num_envs_) +
                       " flags, got " + std::to_string(end.size()));
    // The step's own ends are in finished_ in instance order; the new ones are
    // merged in from the back, within its capacity (no allocation).
    size_t added = 0;
    for (size_t i = 0; i < num_envs_; ++i) added += end[i] && !(terminated_[i] | truncated_[i]);
    if (added == 0) return;
    size_t from = finished_.size();
    finished_.resize(from + added);
    size_t to = finished_.size();
    for (size_t i = num_envs_; i-- > 0;) {
      if (!end[i] || (terminated_[i] | truncated_[i])) continue;
      while (from > 0 && finished_[from - 1].instance > i) finished_[--to] = finished_[--from];
      (truncate ? truncated_ : terminated_)[i] = 1;
      finished_[--to] = finish_episode(i);
    }
  }

  std::vector<BufferView> state_buffers() override {
    std::vector<BufferView> views = physics_state();
    views.push_back(view_of("episode_length", episode_length_, StatePart::Environment));
    views.push_back(view_of("episode_return", episode_return_, StatePart::Environment));
    views.push_back(view_of("reset_seed", seed_, StatePart::Rng));
    views.push_back(view_of("reset_counter", reset_counter_, StatePart::Rng));
    if constexpr (kStepDraws)
      views.push_back(view_of("step_counter", step_counter_, StatePart::Rng));
    if constexpr (kUInt8)
      views.push_back(
          view_of("observations_u8", obs_u8_, StatePart::Environment, {num_envs_, obs_dim_}));
    if (!observations_.empty())
      views.push_back(
          view_of("observations", observations_, StatePart::Environment, {num_envs_, obs_dim_}));
    return views;
  }

 private:
  template <class A>
  void step_checked(std::span<const A> actions) {
    if constexpr (!std::is_same_v<A, Action>) {
      throw InputError(spec_.id + " takes " +
                       (kDiscrete ? "discrete (integer)" : "continuous (float)") +
                       " actions, got " + (kDiscrete ? "float" : "integer") + " actions");
    } else {
      const size_t expected = num_envs_ * action_dim_;
      if (actions.size() != expected)
        throw InputError(spec_.id + ": expected " + std::to_string(expected) + " actions (" +
                         std::to_string(num_envs_) + " instances x " + std::to_string(action_dim_) +
                         "), got " + std::to_string(actions.size()));
      check_actions(actions);
      step_unchecked(actions.data());
    }
  }

  static bool invalid(Action a) {
    if constexpr (kDiscrete)
      return static_cast<uint32_t>(a) >= static_cast<uint32_t>(Kernel::kNumActions);
    else
      return a != a;  // NaN; infinities are clipped like any other value
  }

  // Reject invalid actions before anything changes, naming the instance: one
  // branch-free pass on the calling thread (vectorised, and without the second
  // parallel region per step that a parallel pass would cost), and only on
  // failure a search for the first bad index.
  void check_actions(std::span<const Action> actions) const {
    uint32_t bad = 0;  // an integer, not a bool: GCC 12 vectorises this reduction only then
    for (Action a : actions) bad |= static_cast<uint32_t>(invalid(a));
    if (bad == 0) return;
    for (size_t k = 0; k < actions.size(); ++k) {
      if (!invalid(actions[k])) continue;
      const std::string instance = std::to_string(k / action_dim_);
      if constexpr (kDiscrete)
        throw InputError(spec_.id + ": action " + std::to_string(actions[k]) + " of instance " +
                         instance + " is outside Discrete(" + std::to_string(Kernel::kNumActions) +
                         ")");
      else
        throw InputError(spec_.id + ": action of instance " + instance + " is NaN");
    }
  }

  void step_unchecked(const Action* actions) {
    pool_.for_each_shard(num_envs_, shard_size_, [&](size_t shard, size_t begin, size_t end) {
      if constexpr (kStepDraws) {
        StepDraws draws = step_draws_;
        draws.seed = seed_[0];
        draws.counter = step_counter_.data();
        kernel_.step(begin, end, actions, obs_data(), rewards_.data(), terminated_.data(), draws);
      } else {
        kernel_.step(begin, end, actions, obs_data(), rewards_.data(), terminated_.data());
      }
      mirror_rows(begin, end);
      count_steps(begin, end);
      // Ended episodes go to this shard's own slice of `ended_`, so no other
      // core touches this shard's per-instance data.
      size_t ended = begin;
      for_each_done(begin, end, [&](size_t i) { ended_[ended++] = finish_episode(i); });
      shard_ended_[shard] = static_cast<uint32_t>(ended - begin);
    });
    // Concatenate in shard order = instance order, whatever the thread count.
    finished_.clear();
    for (size_t shard = 0; shard < shard_ended_.size(); ++shard) {
      const EpisodeEnd* first = &ended_[shard * shard_size_];
      finished_.insert(finished_.end(), first, first + shard_ended_[shard]);
    }
  }

  // Episode statistics and Gymnasium's TimeLimit (truncated whether or not
  // terminated is also set), one branch-free pass.
  void count_steps(size_t begin, size_t end) {
    const int32_t limit =
        max_episode_steps_ > 0 ? max_episode_steps_ : std::numeric_limits<int32_t>::max();
    // Local restrict pointers: the uint8 stores could otherwise alias the
    // vectors' own pointers, and the loop would not vectorise.
    double* __restrict returns = episode_return_.data();
    int32_t* __restrict lengths = episode_length_.data();
    const double* __restrict rewards = rewards_.data();
    uint8_t* __restrict truncated = truncated_.data();
    for (size_t i = begin; i < end; ++i) {
      returns[i] += rewards[i];
      const int32_t length = ++lengths[i];
      truncated[i] = length >= limit;
    }
  }

  // Calls fn(i) for every instance in [begin, end) whose episode ended this
  // step (terminated or truncated), in order, skipping eight at a time.
  template <class Fn>
  void for_each_done(size_t begin, size_t end, Fn&& fn) const {
    const uint8_t* terminated = terminated_.data();
    const uint8_t* truncated = truncated_.data();
    size_t i = begin;
    for (; i + 8 <= end; i += 8) {
      uint64_t terminated8, truncated8;
      std::memcpy(&terminated8, terminated + i, sizeof terminated8);
      std::memcpy(&truncated8, truncated + i, sizeof truncated8);
      if ((terminated8 | truncated8) == 0) continue;
      for (size_t j = i; j < i + 8; ++j)
        if (terminated[j] | truncated[j]) fn(j);
    }
    for (; i < end; ++i)
      if (terminated[i] | truncated[i]) fn(i);
  }

  // Instance i's episode ended in this step (terminated_/truncated_ say how):
  // its record, its last observation kept as the final one, and a reset.
  EpisodeEnd finish_episode(size_t i) {
    const EpisodeEnd record{static_cast<uint32_t>(i), episode_length_[i], episode_return_[i],
                            terminated_[i] != 0};
    episode_length_[i] = 0;
    episode_return_[i] = 0.0;
    if (!observations_.empty())
      std::memcpy(&final_obs_[i * obs_dim_], &observations_[i * obs_dim_],
                  obs_dim_ * sizeof(float));
    if constexpr (kUInt8)
      std::memcpy(&final_obs_u8_[i * obs_dim_], &obs_u8_[i * obs_dim_], obs_dim_);
    if (!final_state_.empty()) keep_state_of(i);
    reset_instance(i);
    return record;
  }

  // Instance i's rows of every physics array, into the final-state copies.
  void keep_state_of(size_t i) {
    for (size_t c = 0; c < final_state_.size(); ++c) {
      const size_t row = final_state_[c].count / num_envs_ * dtype_size(final_state_[c].dtype);
      std::memcpy(static_cast<uint8_t*>(final_state_[c].data) + i * row,
                  static_cast<const uint8_t*>(live_state_[c].data) + i * row, row);
    }
  }

  void reset_instance(size_t i) {
    RngStream rng(seed_[0], reset_purpose_, static_cast<uint32_t>(i), reset_counter_[i]);
    kernel_.reset(i, rng, obs_data());
    reset_counter_[i] = rng.counter;
    mirror_rows(i, i + 1);
  }

  Obs* obs_data() {
    if constexpr (kUInt8)
      return obs_u8_.data();
    else
      return observations_.data();
  }

  // A UInt8 env's float copy of rows [begin, end), while they are in cache.
  void mirror_rows(size_t begin, size_t end) {
    if constexpr (kUInt8) {
      if (observations_.empty()) return;
      const uint8_t* __restrict from = obs_u8_.data() + begin * obs_dim_;
      float* __restrict to = observations_.data() + begin * obs_dim_;
      for (size_t k = 0, n = (end - begin) * obs_dim_; k < n; ++k) to[k] = from[k];
    }
  }

  Kernel kernel_;
  ThreadPool& pool_;
  size_t shard_size_;
  std::vector<uint64_t> seed_;  // one element, a buffer so it checkpoints like the rest
  StreamPurpose reset_purpose_;
  SoaArray<uint64_t> reset_counter_;  // words consumed from each instance's reset stream
  SoaArray<uint64_t> step_counter_;   // ... from its in-step stream (kernels with kStepDraws)
  StepDraws step_draws_;
  SoaArray<int32_t> episode_length_;
  SoaArray<double> episode_return_;
  SoaArray<EpisodeEnd> ended_;         // per shard slice [begin, end): episodes ended this step
  std::vector<uint32_t> shard_ended_;  // how many of each slice are filled
  // With keep_final_state(): the physics arrays, and a copy of each that
  // holds an ended instance's rows as they were at its final observation.
  std::vector<BufferView> live_state_, final_state_;
  std::vector<std::vector<uint8_t>> final_bytes_;
};

}  // namespace lockstep
