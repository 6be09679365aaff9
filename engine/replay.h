#pragma once
// Replay storage for off-policy learners (DQN now; DDPG, TD3 and SAC next).
//
// A ring of slots, one slot per vector step of N instances: the row of
// instance i at slot t is (observation, action, reward, terminated,
// truncated, next observation), each field an array of its own
// [slots x instances (x width)]. An instance's consecutive steps are
// consecutive slots, so an n-step return reads along the instance's lane,
// stopping at the end of an episode: a terminated step ends the return with
// no bootstrap, a truncated one bootstraps from its final observation.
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

#include "engine/state.h"
#include "engine/sum_tree.h"

namespace lockstep {

struct ReplaySpec {
  size_t instances = 1;
  size_t capacity = 0;  // rows over all instances; whole slots of `instances` rows
  size_t obs_dim = 0;
  size_t action_dim = 1;  // 1 for a discrete action
  bool discrete = true;
  size_t n_step = 1;    // steps per return (1: one-step TD)
  double gamma = 0.99;  // the n-step return's discount
  bool prioritized = false;
  double alpha = 0.6;          // priority exponent
  double priority_eps = 1e-6;  // added to |TD error|
  size_t slots() const { return capacity / instances; }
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

  // One vector step: every instance's row. `next_obs` is the observation after
  // the step, the final one where an episode ended.
  void add(std::span<const float> obs, std::span<const int32_t> actions,
           std::span<const double> rewards, std::span<const uint8_t> terminated,
           std::span<const uint8_t> truncated, std::span<const float> next_obs);
  void add(std::span<const float> obs, std::span<const float> actions,
           std::span<const double> rewards, std::span<const uint8_t> terminated,
           std::span<const uint8_t> truncated, std::span<const float> next_obs);

  size_t rows() const { return filled() * spec_.instances; }  // stored
  // Rows a batch can hold: the stored ones whose n steps are all stored (the
  // newest n - 1 slots wait for theirs).
  size_t sampleable_rows() const;

  // `out.size` rows for gradient step `update`; beta: the importance-weight
  // exponent (prioritised replay).
  void sample(uint64_t seed, uint64_t update, size_t batch, double beta, ReplayBatch& out) const;
  // Prioritised replay: the sampled rows' new priorities from their |TD errors|.
  void update_priorities(std::span<const uint64_t> rows, std::span<const float> td_errors);

  // Everything to continue exactly; the contents count in the state digest
  // through the running digest.
  std::vector<BufferView> state_buffers();

 private:
  template <class Action>
  void add_impl(std::span<const float> obs, std::span<const Action> actions,
                std::vector<Action>& stored, std::span<const double> rewards,
                std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
                std::span<const float> next_obs);
  size_t filled() const { return static_cast<size_t>(counters_[1]); }
  size_t head() const { return static_cast<size_t>(counters_[0]); }
  // The slot `age` slots after the oldest stored one.
  size_t slot_after_oldest(size_t age) const;
  void gather(size_t slot, size_t instance, size_t b, ReplayBatch& out) const;

  ReplaySpec spec_;
  size_t slots_;
  std::vector<float> obs_, next_obs_, float_actions_, rewards_;
  std::vector<int32_t> actions_;
  std::vector<uint8_t> terminated_, truncated_;
  std::vector<uint64_t> counters_{0, 0};  // {head: the slot the next step goes to, slots filled}
  std::vector<double> max_priority_{1.0};
  std::vector<uint64_t> digest_{0, 0};  // the running digest of everything written
  SumTree tree_;
};

}  // namespace lockstep
