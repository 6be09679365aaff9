#include "engine/replay.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "engine/digest.h"
#include "engine/rng.h"

namespace lockstep {
namespace {

// The eight 0/1 floats of each byte of bits, lowest bit first.
const auto kBitFloats = [] {
  std::array<std::array<float, 8>, 256> table{};
  for (size_t byte = 0; byte < 256; ++byte)
    for (size_t bit = 0; bit < 8; ++bit) table[byte][bit] = static_cast<float>((byte >> bit) & 1);
  return table;
}();

}  // namespace

size_t ReplaySpec::obs_bytes() const {
  switch (storage) {
    case Storage::Float32:
      return frame_dim() * sizeof(float);
    case Storage::Bytes:
      return frame_dim();
    case Storage::Bits:
      return (frame_dim() + 7) / 8;
  }
  return 0;
}

size_t ReplaySpec::final_slots() const {
  return max_episode_steps > 0 ? slots() / static_cast<size_t>(max_episode_steps) + 2 : 1;
}

double ReplaySpec::bytes_per_row() const {
  const double per_row = static_cast<double>(obs_bytes()) +
                         (discrete ? 4.0 : 4.0 * static_cast<double>(action_dim)) + 4 + 1 + 1 + 4;
  const double finals = static_cast<double>(final_slots() * obs_bytes()) /
                        static_cast<double>(std::max<size_t>(slots(), 1));
  return per_row + finals + (keep_end_obs ? static_cast<double>(obs_bytes()) : 0.0) +
         (prioritized ? 2 * 2 * sizeof(double) : 0);
}

ReplaySpec::Storage replay_storage_for(Dtype dtype, double high) {
  if (dtype != Dtype::UInt8) return ReplaySpec::Storage::Float32;
  return high <= 1.0 ? ReplaySpec::Storage::Bits : ReplaySpec::Storage::Bytes;
}

ReplayBatch::ReplayBatch(const ReplaySpec& spec, size_t batch)
    : rows(batch),
      obs(batch * spec.obs_dim),
      actions(spec.discrete ? batch : 0),
      float_actions(spec.discrete ? 0 : batch * spec.action_dim),
      returns(batch),
      discounts(batch),
      next_obs(batch * spec.obs_dim),
      weights(batch, 1.0f) {}

ReplayBuffer::ReplayBuffer(const ReplaySpec& spec)
    : spec_(spec),
      slots_(spec.slots()),
      obs_bytes_(spec.obs_bytes()),
      final_slots_(spec.final_slots()),
      tree_(spec.prioritized ? spec.slots() * spec.instances : 1) {
  if (slots_ < spec_.n_step + spec_.frame_stack)
    throw std::logic_error("replay: fewer slots than the n-step window and the frame stack");
  if (spec_.frame_stack < 1 || spec_.obs_dim % spec_.frame_stack != 0)
    throw std::logic_error("replay: observations are not whole frames");
  const size_t rows = slots_ * spec_.instances;
  obs_.assign(rows * obs_bytes_, 0);
  final_obs_.assign(spec_.instances * final_slots_ * obs_bytes_, 0);
  if (spec_.keep_end_obs) end_obs_.assign(rows * obs_bytes_, 0);
  final_index_.assign(rows, 0);
  final_count_.assign(spec_.instances, 0);
  if (spec_.discrete)
    actions_.assign(rows, 0);
  else
    float_actions_.assign(rows * spec_.action_dim, 0.0f);
  rewards_.assign(rows, 0.0f);
  terminated_.assign(rows, 0);
  truncated_.assign(rows, 0);
}

size_t ReplayBuffer::slot_after_oldest(size_t age) const {
  const size_t oldest = filled() < slots_ ? 0 : head();
  return (oldest + age) % slots_;
}

size_t ReplayBuffer::sampleable_rows() const {
  const size_t unsampled = spec_.n_step + spec_.frame_stack - 1;
  const size_t complete = filled() > unsampled ? filled() - unsampled : 0;
  return complete * spec_.instances;
}

bool ReplayBuffer::episode_start(size_t slot, size_t instance) const {
  const size_t previous = ((slot + slots_ - 1) % slots_) * spec_.instances + instance;
  return terminated_[previous] || truncated_[previous];
}

void ReplayBuffer::stack(const uint8_t* newest, size_t slot, size_t instance, bool include_slot,
                         float* to) const {
  const size_t k = spec_.frame_stack;
  decode(newest, to + (k - 1), k);
  // Walk back along the lane; at the episode's first frame, stay there.
  size_t at = slot;
  bool first = true;
  for (size_t j = k - 1; j-- > 0;) {
    if (!(first && include_slot) && !episode_start(at, instance)) at = (at + slots_ - 1) % slots_;
    first = false;
    decode(frame(at, instance), to + j, k);
  }
}

// The newest frame of a stacked row is every frame_stack-th value from the last.
void ReplayBuffer::encode(const ObsRows& rows, size_t row, uint8_t* to) const {
  const size_t d = spec_.obs_dim, k = spec_.frame_stack, f = spec_.frame_dim();
  switch (spec_.storage) {
    case ReplaySpec::Storage::Float32: {
      const float* from = rows.floats.data() + row * d + (k - 1);
      float value;
      for (size_t p = 0; p < f; ++p) {
        value = from[p * k];
        std::memcpy(to + p * sizeof(float), &value, sizeof(float));
      }
      return;
    }
    case ReplaySpec::Storage::Bytes: {
      const uint8_t* from = rows.bytes.data() + row * d + (k - 1);
      if (k == 1)
        std::memcpy(to, from, f);
      else
        for (size_t p = 0; p < f; ++p) to[p] = from[p * k];
      return;
    }
    case ReplaySpec::Storage::Bits: {
      const uint8_t* from = rows.bytes.data() + row * d + (k - 1);
      std::memset(to, 0, obs_bytes_);
      for (size_t p = 0; p < f; ++p)
        to[p >> 3] |= static_cast<uint8_t>((from[p * k] != 0) << (p & 7));
      return;
    }
  }
}

void ReplayBuffer::decode(const uint8_t* from, float* to, size_t stride) const {
  const size_t f = spec_.frame_dim();
  const float scale = spec_.byte_scale;
  switch (spec_.storage) {
    case ReplaySpec::Storage::Float32:
      for (size_t p = 0; p < f; ++p) std::memcpy(to + p * stride, from + p * sizeof(float), 4);
      return;
    case ReplaySpec::Storage::Bytes:
      for (size_t p = 0; p < f; ++p) to[p * stride] = static_cast<float>(from[p]) * scale;
      return;
    case ReplaySpec::Storage::Bits: {
      size_t p = 0;
      if (stride == 1 && scale == 1.0f)  // a byte's eight values at once
        for (; p + 8 <= f; p += 8) std::memcpy(to + p, kBitFloats[from[p >> 3]].data(), 32);
      for (; p < f; ++p) to[p * stride] = static_cast<float>((from[p >> 3] >> (p & 7)) & 1) * scale;
      return;
    }
  }
}

void ReplayBuffer::add(ObsRows obs, std::span<const int32_t> actions,
                       std::span<const double> rewards, std::span<const uint8_t> terminated,
                       std::span<const uint8_t> truncated, ObsRows final_obs) {
  add_impl(obs, actions, actions_, rewards, terminated, truncated, final_obs);
}

void ReplayBuffer::add(ObsRows obs, std::span<const float> actions, std::span<const double> rewards,
                       std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
                       ObsRows final_obs) {
  add_impl(obs, actions, float_actions_, rewards, terminated, truncated, final_obs);
}

template <class Action>
void ReplayBuffer::add_impl(ObsRows obs, std::span<const Action> actions,
                            std::vector<Action>& stored, std::span<const double> rewards,
                            std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
                            ObsRows final_obs) {
  const size_t n = spec_.instances, width = actions.size() / n;
  const bool floats = spec_.storage == ReplaySpec::Storage::Float32;
  if ((floats ? obs.floats.size() : obs.bytes.size()) != n * spec_.obs_dim)
    throw std::logic_error("replay: observations of the wrong kind or size");
  const size_t slot = head();
  const size_t row0 = slot * n;
  Hasher h;
  h.update(digest_);
  for (size_t i = 0; i < n; ++i) encode(obs, i, &obs_[(row0 + i) * obs_bytes_]);
  h.update(&obs_[row0 * obs_bytes_], n * obs_bytes_);
  std::copy(actions.begin(), actions.end(), stored.begin() + static_cast<long>(row0 * width));
  for (size_t i = 0; i < n; ++i) {
    rewards_[row0 + i] = static_cast<float>(rewards[i]);
    terminated_[row0 + i] = terminated[i];
    truncated_[row0 + i] = truncated[i];
    if (truncated[i] && !terminated[i]) {
      // The final observation goes to the lane's ring (a bootstrap needs it).
      if (spec_.max_episode_steps <= 0)
        throw std::logic_error("replay: a truncation without a time limit");
      const auto entry = static_cast<uint32_t>(final_count_[i]++ % final_slots_);
      uint8_t* to = &final_obs_[(i * final_slots_ + entry) * obs_bytes_];
      encode(final_obs, i, to);
      final_index_[row0 + i] = entry;
      h.update(to, obs_bytes_);
    }
    if (!end_obs_.empty() && (terminated[i] || truncated[i])) {
      uint8_t* to = &end_obs_[(row0 + i) * obs_bytes_];
      encode(final_obs, i, to);
      h.update(to, obs_bytes_);
    }
  }
  counters_[0] = (slot + 1) % slots_;
  counters_[1] = std::min<uint64_t>(counters_[1] + 1, slots_);
  ++written_[0];
  // The running digest: the previous one and every field of the new slot.
  h.update(actions);
  h.update(rewards);
  h.update(terminated);
  h.update(truncated);
  if (spec_.prioritized) {
    // The overwritten rows leave the tree; the slot whose n steps and the
    // observation after them are now stored enters it at the largest priority so far.
    for (size_t i = 0; i < n; ++i) tree_.set(row0 + i, 0.0);
    // With frame stacks the oldest frame_stack - 1 slots leave it too (the
    // slot that has just become the youngest of them).
    const size_t k = spec_.frame_stack;
    if (k > 1 && filled() == slots_)
      for (size_t i = 0; i < n; ++i) tree_.set(((slot + k - 1) % slots_) * n + i, 0.0);
    const size_t ready_age = filled() - 1 - spec_.n_step;  // when filled() > n_step
    if (filled() > spec_.n_step && (filled() == slots_ || ready_age >= k - 1)) {
      const size_t ready = (slot + slots_ - spec_.n_step) % slots_;
      for (size_t i = 0; i < n; ++i) tree_.set(ready * n + i, max_priority_[0]);
      h.update(&max_priority_[0], sizeof(double));
    }
  }
  const Digest128 next = h.finish();
  digest_ = {next.high, next.low};
}

void ReplayBuffer::gather(size_t slot, size_t instance, size_t b, ReplayBatch& out) const {
  const size_t n = spec_.instances, d = spec_.obs_dim;
  const size_t row = slot * n + instance;
  out.rows[b] = row;
  if (spec_.frame_stack == 1)
    decode(frame(slot, instance), &out.obs[b * d], 1);
  else
    stack(frame(slot, instance), slot, instance, false, &out.obs[b * d]);
  if (spec_.discrete)
    out.actions[b] = actions_[row];
  else
    std::copy_n(&float_actions_[row * spec_.action_dim], spec_.action_dim,
                &out.float_actions[b * spec_.action_dim]);
  // The n-step return along the instance's lane, to the end of its episode.
  double ret = 0, discount = 1;
  size_t last_slot = slot;
  bool bootstrap = true, truncated = false;
  for (size_t k = 0; k < spec_.n_step; ++k) {
    last_slot = (slot + k) % slots_;
    const size_t r = last_slot * n + instance;
    ret += discount * rewards_[r];
    discount *= spec_.gamma;
    if (terminated_[r]) {
      bootstrap = false;
      break;
    }
    if (truncated_[r]) {  // bootstrapped from the final observation
      truncated = true;
      break;
    }
  }
  out.returns[b] = static_cast<float>(ret);
  out.discounts[b] = bootstrap ? static_cast<float>(discount) : 0.0f;
  // After a termination the next slot's observation (the new episode's first)
  // is decoded too: its discount is 0, so it never counts.
  const size_t next_slot = (last_slot + 1) % slots_;
  const uint8_t* next =
      truncated ? &final_obs_[(instance * final_slots_ + final_index_[last_slot * n + instance]) *
                              obs_bytes_]
                : frame(next_slot, instance);
  if (spec_.frame_stack == 1)
    decode(next, &out.next_obs[b * d], 1);
  else if (truncated)  // the final frame on the episode's last frames
    stack(next, last_slot, instance, true, &out.next_obs[b * d]);
  else
    stack(next, next_slot, instance, false, &out.next_obs[b * d]);
}

bool ReplayBuffer::begins_episode(size_t slot, size_t instance) const {
  // Until the ring wraps, slot 0 holds every lane's first row; after, the
  // oldest slot's predecessor is gone, so whether it began one is unknown (no).
  if (written_[0] <= slots_) return slot == 0 || episode_start(slot, instance);
  return slot != head() && episode_start(slot, instance);
}

void ReplayBuffer::observation(size_t slot, size_t instance, float* to) const {
  if (spec_.frame_stack == 1)
    decode(frame(slot, instance), to, 1);
  else
    stack(frame(slot, instance), slot, instance, false, to);
}

bool ReplayBuffer::end_observation(size_t slot, size_t instance, float* to) const {
  const size_t row = slot * spec_.instances + instance;
  if (!terminated_[row] && !truncated_[row]) return false;
  const uint8_t* end;
  if (!end_obs_.empty())
    end = &end_obs_[row * obs_bytes_];
  else if (truncated_[row] && !terminated_[row])
    end = &final_obs_[(instance * final_slots_ + final_index_[row]) * obs_bytes_];
  else
    return false;
  if (spec_.frame_stack == 1)
    decode(end, to, 1);
  else  // the end frame on the episode's last frames
    stack(end, slot, instance, true, to);
  return true;
}

void ReplayBuffer::sample(uint64_t seed, uint64_t update, size_t batch, double beta,
                          ReplayBatch& out) const {
  const size_t rows = sampleable_rows();
  if (rows == 0) throw std::logic_error("replay: sampled before a row was complete");
  const size_t n = spec_.instances;
  // Updates are counted in 32 bits here (a run has far fewer than 2^32).
  RngStream draws(seed, StreamPurpose::ReplaySample, static_cast<uint32_t>(update));
  out.size = batch;
  if (!spec_.prioritized) {
    for (size_t b = 0; b < batch; ++b) {
      const size_t k = draws.uniform_int(static_cast<uint32_t>(rows));
      gather(slot_after_oldest(sampled_age(k / n)), k % n, b, out);
      out.weights[b] = 1.0f;
    }
    return;
  }
  // Stratified: one draw in each of `batch` equal slices of the total priority.
  const double total = tree_.total();
  double largest = 0;
  for (size_t b = 0; b < batch; ++b) {
    const double mass =
        (static_cast<double>(b) + draws.uniform_double()) * total / static_cast<double>(batch);
    const size_t row = tree_.find(std::min(mass, total));
    gather(row / n, row % n, b, out);
    const double p = tree_.leaf(row) / total;
    const double w = std::pow(static_cast<double>(rows) * p, -beta);
    out.weights[b] = static_cast<float>(w);
    largest = std::max(largest, w);
  }
  for (size_t b = 0; b < batch; ++b) out.weights[b] = static_cast<float>(out.weights[b] / largest);
}

void ReplayBuffer::update_priorities(std::span<const uint64_t> rows,
                                     std::span<const float> td_errors) {
  if (!spec_.prioritized) return;
  Hasher h;
  h.update(digest_);
  for (size_t b = 0; b < rows.size(); ++b) {
    const double priority =
        std::pow(std::fabs(static_cast<double>(td_errors[b])) + spec_.priority_eps, spec_.alpha);
    tree_.set(rows[b], priority);
    max_priority_[0] = std::max(max_priority_[0], priority);
    h.update(&rows[b], sizeof(uint64_t));
    h.update(&priority, sizeof(double));
  }
  const Digest128 next = h.finish();
  digest_ = {next.high, next.low};
}

std::vector<BufferView> ReplayBuffer::state_buffers() {
  const uint64_t s = slots_, n = spec_.instances, b = obs_bytes_, f = final_slots_;
  std::vector<BufferView> views = {
      view_of("replay_obs", obs_, StatePart::Replay, {s, n, b}),
      view_of("replay_final_obs", final_obs_, StatePart::Replay, {n, f, b}),
      view_of("replay_final_index", final_index_, StatePart::Replay, {s, n}),
      spec_.discrete
          ? view_of("replay_actions", actions_, StatePart::Replay, {s, n})
          : view_of("replay_actions", float_actions_, StatePart::Replay, {s, n, spec_.action_dim}),
      view_of("replay_rewards", rewards_, StatePart::Replay, {s, n}),
      view_of("replay_terminated", terminated_, StatePart::Replay, {s, n}),
      view_of("replay_truncated", truncated_, StatePart::Replay, {s, n}),
  };
  if (spec_.keep_end_obs)
    views.push_back(view_of("replay_end_obs", end_obs_, StatePart::Replay, {s, n, b}));
  if (spec_.prioritized) {
    views.push_back(tree_.state("replay_priority_tree"));
    views.push_back(view_of("replay_max_priority", max_priority_, StatePart::Replay));
  }
  for (BufferView& v : views) {
    v.running_digest = digest_.data();
    // Rows by slot: stored incrementally by checkpoints (the rest is small or,
    // as the priority tree, changes anywhere).
    const bool rows = v.name == "replay_obs" || v.name == "replay_end_obs" ||
                      v.name == "replay_final_index" || v.name == "replay_actions" ||
                      v.name == "replay_rewards" || v.name == "replay_terminated" ||
                      v.name == "replay_truncated";
    if (rows) v.ring_written = written_.data();
  }
  views.push_back(view_of("replay_slots_written", written_, StatePart::Rng));
  views.push_back(view_of("replay_counters", counters_, StatePart::Rng));
  views.push_back(view_of("replay_final_count", final_count_, StatePart::Rng));
  views.push_back(view_of("replay_digest", digest_, StatePart::Replay));
  return views;
}

}  // namespace lockstep
