#pragma once
// Everything that must survive a checkpoint is exposed as named, typed
// buffers. io/ writes and reads them, the digest hashes them; no engine,
// environment or algorithm code knows about file formats.
#include <cstdint>
#include <string>
#include <vector>

#include "engine/spaces.h"

namespace lockstep {

// Which part of the training state a buffer is: the digest chain hashes each
// part apart (verify names the part that differs), and a checkpoint may treat
// them differently (replay buffers are large and append-only).
enum class StatePart : uint8_t {
  Parameters = 1,   // network weights and biases, log-stds
  Optimizer = 2,    // moments, step counts
  Environment = 3,  // every instance's state, episode statistics, normalisers, wrappers
  Rng = 4,          // random-stream positions and seeds, the run's counters
  Replay = 5,       // stored transitions (off-policy learners)
};

struct BufferView {
  std::string name;
  Dtype dtype;
  void* data;
  size_t count;  // elements
  StatePart part;
  // Its dimensions, outermost first (a Q table: {agents, states, actions});
  // empty: one dimension of `count`. Checkpoints store the buffer so, and a
  // checkpoint whose buffer has another shape is refused.
  std::vector<uint64_t> shape = {};
  // For large buffers that change a little per iteration (replay): a digest
  // of the contents its owner keeps up to date as it writes (a running hash of
  // the rows added, say), which the state digest takes instead of rehashing
  // every byte after every iteration. Two words (a Digest128's high and low),
  // which the owner keeps in a state buffer of its own, so that a checkpoint
  // restores them with the contents. Null: the bytes are hashed.
  const uint64_t* running_digest = nullptr;
  // A ring of slots written in order (replay rows): the first dimension is
  // the slots, and this points to the owner's count of slots ever written
  // (slot w is at w % slots). A checkpoint then stores only the slots
  // written since the previous one, in a segment file of its own
  // (runner/run_files.h). Null: the buffer is stored whole.
  const uint64_t* ring_written = nullptr;
};

template <class T>
constexpr Dtype dtype_of();
template <>
constexpr Dtype dtype_of<float>() {
  return Dtype::Float32;
}
template <>
constexpr Dtype dtype_of<double>() {
  return Dtype::Float64;
}
template <>
constexpr Dtype dtype_of<int32_t>() {
  return Dtype::Int32;
}
template <>
constexpr Dtype dtype_of<int64_t>() {
  return Dtype::Int64;
}
template <>
constexpr Dtype dtype_of<uint8_t>() {
  return Dtype::UInt8;
}
template <>
constexpr Dtype dtype_of<uint32_t>() {
  return Dtype::UInt32;
}
template <>
constexpr Dtype dtype_of<uint64_t>() {
  return Dtype::UInt64;
}

template <class T, class Allocator>
BufferView view_of(std::string name, std::vector<T, Allocator>& values, StatePart part,
                   std::vector<uint64_t> shape = {}) {
  return {std::move(name), dtype_of<T>(), values.data(), values.size(), part, std::move(shape)};
}

// Element i of a buffer as a double (exact for every dtype but 64-bit
// integers past 2^53, which no env's state holds).
inline double element_as_double(const BufferView& b, size_t i) {
  switch (b.dtype) {
    case Dtype::Float64:
      return static_cast<const double*>(b.data)[i];
    case Dtype::Float32:
      return static_cast<const float*>(b.data)[i];
    case Dtype::Int32:
      return static_cast<const int32_t*>(b.data)[i];
    case Dtype::UInt32:
      return static_cast<const uint32_t*>(b.data)[i];
    case Dtype::UInt64:
      return static_cast<double>(static_cast<const uint64_t*>(b.data)[i]);
    case Dtype::Int64:
      return static_cast<double>(static_cast<const int64_t*>(b.data)[i]);
    case Dtype::UInt8:
    case Dtype::Bool:
      return static_cast<const uint8_t*>(b.data)[i];
  }
  return 0;
}

// The dimensions a buffer is stored with: its shape, or {count}.
inline std::vector<uint64_t> dims_of(const BufferView& b) {
  return b.shape.empty() ? std::vector<uint64_t>{b.count} : b.shape;
}

}  // namespace lockstep
