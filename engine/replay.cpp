#include "engine/replay.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "engine/digest.h"
#include "engine/rng.h"

namespace lockstep {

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
      tree_(spec.prioritized ? spec.slots() * spec.instances : 1) {
  if (slots_ < spec_.n_step + 1)
    throw std::logic_error("replay: fewer slots than the n-step window");
  const size_t rows = slots_ * spec_.instances;
  obs_.assign(rows * spec_.obs_dim, 0.0f);
  next_obs_.assign(rows * spec_.obs_dim, 0.0f);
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
  const size_t complete = filled() >= spec_.n_step ? filled() - (spec_.n_step - 1) : 0;
  return complete * spec_.instances;
}

void ReplayBuffer::add(std::span<const float> obs, std::span<const int32_t> actions,
                       std::span<const double> rewards, std::span<const uint8_t> terminated,
                       std::span<const uint8_t> truncated, std::span<const float> next_obs) {
  add_impl(obs, actions, actions_, rewards, terminated, truncated, next_obs);
}

void ReplayBuffer::add(std::span<const float> obs, std::span<const float> actions,
                       std::span<const double> rewards, std::span<const uint8_t> terminated,
                       std::span<const uint8_t> truncated, std::span<const float> next_obs) {
  add_impl(obs, actions, float_actions_, rewards, terminated, truncated, next_obs);
}

template <class Action>
void ReplayBuffer::add_impl(std::span<const float> obs, std::span<const Action> actions,
                            std::vector<Action>& stored, std::span<const double> rewards,
                            std::span<const uint8_t> terminated, std::span<const uint8_t> truncated,
                            std::span<const float> next_obs) {
  const size_t n = spec_.instances, d = spec_.obs_dim, width = actions.size() / n;
  const size_t slot = head();
  const size_t row0 = slot * n;
  std::copy(obs.begin(), obs.end(), obs_.begin() + static_cast<long>(row0 * d));
  std::copy(next_obs.begin(), next_obs.end(), next_obs_.begin() + static_cast<long>(row0 * d));
  std::copy(actions.begin(), actions.end(), stored.begin() + static_cast<long>(row0 * width));
  for (size_t i = 0; i < n; ++i) {
    rewards_[row0 + i] = static_cast<float>(rewards[i]);
    terminated_[row0 + i] = terminated[i];
    truncated_[row0 + i] = truncated[i];
  }
  counters_[0] = (slot + 1) % slots_;
  counters_[1] = std::min<uint64_t>(counters_[1] + 1, slots_);
  // The running digest: the previous one and every field of the new slot.
  Hasher h;
  h.update(digest_);
  h.update(obs);
  h.update(actions);
  h.update(rewards);
  h.update(terminated);
  h.update(truncated);
  h.update(next_obs);
  if (spec_.prioritized) {
    // The overwritten rows leave the tree; the slot whose n steps are now all
    // stored enters it at the largest priority so far.
    for (size_t i = 0; i < n; ++i) tree_.set(row0 + i, 0.0);
    if (filled() >= spec_.n_step) {
      const size_t ready = (slot + slots_ - (spec_.n_step - 1)) % slots_;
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
  std::copy_n(&obs_[row * d], d, &out.obs[b * d]);
  if (spec_.discrete)
    out.actions[b] = actions_[row];
  else
    std::copy_n(&float_actions_[row * spec_.action_dim], spec_.action_dim,
                &out.float_actions[b * spec_.action_dim]);
  // The n-step return along the instance's lane, to the end of its episode.
  double ret = 0, discount = 1;
  size_t last = row;
  bool bootstrap = true;
  for (size_t k = 0; k < spec_.n_step; ++k) {
    const size_t r = ((slot + k) % slots_) * n + instance;
    ret += discount * rewards_[r];
    discount *= spec_.gamma;
    last = r;
    if (terminated_[r]) {
      bootstrap = false;
      break;
    }
    if (truncated_[r]) break;  // bootstrapped from the final observation
  }
  out.returns[b] = static_cast<float>(ret);
  out.discounts[b] = bootstrap ? static_cast<float>(discount) : 0.0f;
  std::copy_n(&next_obs_[last * d], d, &out.next_obs[b * d]);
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
      gather(slot_after_oldest(k / n), k % n, b, out);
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
  const uint64_t s = slots_, n = spec_.instances, d = spec_.obs_dim;
  std::vector<BufferView> views = {
      view_of("replay_obs", obs_, StatePart::Replay, {s, n, d}),
      view_of("replay_next_obs", next_obs_, StatePart::Replay, {s, n, d}),
      spec_.discrete
          ? view_of("replay_actions", actions_, StatePart::Replay, {s, n})
          : view_of("replay_actions", float_actions_, StatePart::Replay, {s, n, spec_.action_dim}),
      view_of("replay_rewards", rewards_, StatePart::Replay, {s, n}),
      view_of("replay_terminated", terminated_, StatePart::Replay, {s, n}),
      view_of("replay_truncated", truncated_, StatePart::Replay, {s, n}),
  };
  if (spec_.prioritized) {
    views.push_back(tree_.state("replay_priority_tree"));
    views.push_back(view_of("replay_max_priority", max_priority_, StatePart::Replay));
  }
  for (BufferView& v : views) v.running_digest = digest_.data();
  views.push_back(view_of("replay_counters", counters_, StatePart::Rng));
  views.push_back(view_of("replay_digest", digest_, StatePart::Replay));
  return views;
}

}  // namespace lockstep
