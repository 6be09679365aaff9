#pragma once
// Replay storage for off-policy learners (DQN now; DDPG, TD3 and SAC next).
//
// A ring of slots, one slot per vector step of N instances: the row of
// instance i at slot t is (observation, action, reward, terminated,
// truncated), each field an array of its own [slots x instances (x width)].
// An instance's consecutive steps are consecutive slots, so an n-step return
// reads along the instance's lane, stopping at the end of an episode: a
// terminated step ends the return with no bootstrap, a truncated one
// bootstraps from its final observation.
//
// Observations are stored once: the observation after step t is the one
// before step t + 1, in the next slot. Only a truncated step needs another
// (its final observation); those go to a small ring per lane, of
// slots / time limit + 2 entries (a lane cannot truncate more often), and the
// row keeps its index there. Rows are sampleable once the slot after their n
// steps is stored. Observations keep their dtype: float32, bytes, or bits
// for 0/1 grids (MinAtar's 400-cell frames are 50 bytes); a batch decodes
// them to float32 (bytes times byte_scale: the pixel pipeline's 1/255).
//
// Frame stacks (the pixel pipeline's 84 x 84 x 4) are stored once per frame:
// a row keeps only its observation's newest frame, and a sampled stack is
// made of the newest frames of the lane's earlier slots, the episode's first
// frame repeated where the episode is younger than the stack (as the
// pipeline's own stacks after a reset). The oldest frame_stack - 1 slots are
// not sampled: their earlier frames are overwritten.
//
// Sampling is a pure function of (seed, update) and the stored rows: the
// indices come from the Philox stream (seed, ReplaySample, update), so a batch
// is the same for any thread count. With prioritised replay, rows are drawn
// in proportion to priority^alpha from a sum tree (stratified: one draw in
// each of `batch` equal slices of the total), new rows enter at the largest
// priority so far, and each draw carries its importance weight
// (rows x P(row))^-beta over the batch's largest.
//
// The state (rows, tree, head, counts) goes into checkpoints as Replay
// buffers; the state digest takes a running hash of what was written (every
// row added, every priority set) instead of rehashing the buffer each time.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "engine/spaces.h"
#include "engine/state.h"
#include "engine/sum_tree.h"

namespace lockstep {

struct ReplaySpec {
  enum class Storage : uint8_t { Float32, Bytes, Bits };
  size_t instances = 1;
  size_t capacity = 0;  // rows over all instances; whole slots of `instances` rows
  size_t obs_dim = 0;
  Storage storage = Storage::Float32;  // Bytes and Bits take uint8 observations
  int max_episode_steps = 0;           // the env's time limit (0: none, so no truncations)
  size_t frame_stack = 1;              // > 1: obs_dim values are that many frames, interleaved last
  float byte_scale = 1.0f;             // Bytes and Bits decode to value x this
  size_t action_dim = 1;               // 1 for a discrete action
  bool discrete = true;
  size_t n_step = 1;    // steps per return (1: one-step TD)
  double gamma = 0.99;  // the n-step return's discount
  bool prioritized = false;
  double alpha = 0.6;          // priority exponent
  double priority_eps = 1e-6;  // added to |TD error|
  // Also keep the final observation of every row that ends an episode (a
  // termination's too, which learning never reads), so that the stored
  // episodes can be exported whole: one more observation per slot of memory.
  bool keep_end_obs = false;
  size_t slots() const { return capacity / instances; }
  size_t frame_dim() const { return obs_dim / frame_stack; }
  size_t obs_bytes() const;      // one stored observation (its newest frame, with stacks)
  size_t final_slots() const;    // entries of each lane's final-observation ring
  double bytes_per_row() const;  // the buffer's memory over its rows
};

// The storage that keeps an observation space's values: bits for a uint8 box
// of 0/1, bytes for other uint8 boxes, float32 otherwise.
ReplaySpec::Storage replay_storage_for(Dtype dtype, double high);

// One vector step's observations: float32 rows, or uint8 rows (Bytes, Bits).
struct ObsRows {
  std::span<const float> floats;
  std::span<const uint8_t> bytes;
};

// A sampled batch, preallocated for `batch` rows.
struct ReplayBatch {
  explicit ReplayBatch(const ReplaySpec& spec, size_t batch);
  size_t size = 0;
  std::vector<uint64_t> rows;        // row ids (slot x instances + instance), for priority updates
  std::vector<float> obs;            // batch x obs_dim
  std::vector<int32_t> actions;      // discrete
  std::vector<float> float_actions;  // continuous: batch x action_dim
  std::vector<float> returns;        // sum_k gamma^k r_k over the n steps (or to the episode's end)
  std::vector<float> discounts;      // gamma^steps for the bootstrap, 0 after a termination
  std::vector<float> next_obs;       // what to bootstrap from: batch x obs_dim
  std::vector<float> weights;        // importance weights (1 without prioritised replay)
};

class ReplayBuffer {
 public:
  explicit ReplayBuffer(const ReplaySpec& spec);
  const ReplaySpec& spec() const { return spec_; }

  // One vector step: every instance's row. `final_obs` holds the final
  // observation of the rows truncated (and not terminated) by this step,
  // [N][obs_dim] (other rows unread); the observation after every other row
  // is the next step's `obs`.
  void add(ObsRows obs, std::span<const int32_t> actions, std::span<const double> rewards,
           std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
           ObsRows final_obs);
  void add(ObsRows obs, std::span<const float> actions, std::span<const double> rewards,
           std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
           ObsRows final_obs);
  // Float rows (the tests' and benchmarks' shorthand).
  void add(std::span<const float> obs, std::span<const int32_t> actions,
           std::span<const double> rewards, std::span<const uint8_t> terminated,
           std::span<const uint8_t> truncated, std::span<const float> final_obs) {
    add(ObsRows{obs, {}}, actions, rewards, terminated, truncated, ObsRows{final_obs, {}});
  }
  void add(std::span<const float> obs, std::span<const float> actions,
           std::span<const double> rewards, std::span<const uint8_t> terminated,
           std::span<const uint8_t> truncated, std::span<const float> final_obs) {
    add(ObsRows{obs, {}}, actions, rewards, terminated, truncated, ObsRows{final_obs, {}});
  }

  size_t rows() const { return filled() * spec_.instances; }  // stored
  // Rows a batch can hold: the stored ones whose n steps, and the slot after
  // them, are all stored (the newest n slots wait).
  size_t sampleable_rows() const;

  // `out.size` rows for gradient step `update`; beta: the importance-weight
  // exponent (prioritised replay).
  void sample(uint64_t seed, uint64_t update, size_t batch, double beta, ReplayBatch& out) const;
  // Prioritised replay: the sampled rows' new priorities from their |TD errors|.
  void update_priorities(std::span<const uint64_t> rows, std::span<const float> td_errors);

  // Everything to continue exactly; the contents count in the state digest
  // through the running digest.
  std::vector<BufferView> state_buffers();

  // Reading the stored rows (export): the slot `age` slots after the oldest
  // stored one; whether the row at (slot, instance) begins an episode (the
  // lane's previous row ended, or it is the lane's first row ever); the
  // row's observation as a batch would decode it (frame stacks made whole);
  // and the observation after a row that ended its episode (false if it is
  // not kept: a termination's without keep_end_obs).
  size_t stored_slots() const { return filled(); }
  size_t slot_at_age(size_t age) const { return slot_after_oldest(age); }
  bool begins_episode(size_t slot, size_t instance) const;
  void observation(size_t slot, size_t instance, float* to) const;
  bool end_observation(size_t slot, size_t instance, float* to) const;
  int32_t action(size_t slot, size_t instance) const {
    return actions_[slot * spec_.instances + instance];
  }
  const float* float_action(size_t slot, size_t instance) const {
    return &float_actions_[(slot * spec_.instances + instance) * spec_.action_dim];
  }
  float reward(size_t slot, size_t instance) const {
    return rewards_[slot * spec_.instances + instance];
  }
  bool terminated(size_t slot, size_t instance) const {
    return terminated_[slot * spec_.instances + instance] != 0;
  }
  bool truncated(size_t slot, size_t instance) const {
    return truncated_[slot * spec_.instances + instance] != 0;
  }

 private:
  template <class Action>
  void add_impl(ObsRows obs, std::span<const Action> actions, std::vector<Action>& stored,
                std::span<const double> rewards, std::span<const uint8_t> terminated,
                std::span<const uint8_t> truncated, ObsRows final_obs);
  // Row `row`'s newest frame encoded into `to` (obs_bytes()); frames back to
  // floats at `to[p * stride]` (stride: the stack's depth).
  void encode(const ObsRows& rows, size_t row, uint8_t* to) const;
  void decode(const uint8_t* from, float* to, size_t stride) const;
  const uint8_t* frame(size_t slot, size_t instance) const {
    return &obs_[(slot * spec_.instances + instance) * obs_bytes_];
  }
  // True if the row at `slot` starts an episode (the lane's previous row ended).
  bool episode_start(size_t slot, size_t instance) const;
  // The stack whose newest frame is `newest`, its older frames from `slot`
  // back (`slot`'s own frame first when `include_slot`), into `to`.
  void stack(const uint8_t* newest, size_t slot, size_t instance, bool include_slot,
             float* to) const;
  size_t sampled_age(size_t k) const { return k + spec_.frame_stack - 1; }
  size_t filled() const { return static_cast<size_t>(counters_[1]); }
  size_t head() const { return static_cast<size_t>(counters_[0]); }
  // The slot `age` slots after the oldest stored one.
  size_t slot_after_oldest(size_t age) const;
  void gather(size_t slot, size_t instance, size_t b, ReplayBatch& out) const;

  ReplaySpec spec_;
  size_t slots_;
  size_t obs_bytes_, final_slots_;
  std::vector<uint8_t> obs_;        // slots x instances x obs_bytes
  std::vector<uint8_t> final_obs_;  // instances x final_slots x obs_bytes
  std::vector<uint8_t> end_obs_;    // with keep_end_obs: slots x instances x obs_bytes
  std::vector<uint32_t>
      final_index_;  // slots x instances: a truncated row's entry in its lane's ring
  std::vector<uint64_t> final_count_;  // per instance: entries written to its ring
  std::vector<float> float_actions_, rewards_;
  std::vector<int32_t> actions_;
  std::vector<uint8_t> terminated_, truncated_;
  std::vector<uint64_t> counters_{0, 0};  // {head: the slot the next step goes to, slots filled}
  std::vector<uint64_t> written_{0};      // slots ever written (checkpoints store the new ones)
  std::vector<double> max_priority_{1.0};
  std::vector<uint64_t> digest_{0, 0};  // the running digest of everything written
  SumTree tree_;
};

}  // namespace lockstep
