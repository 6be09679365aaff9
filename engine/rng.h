#pragma once
// The one random stream type of lockstep: Philox4x32-10 (Random123), keyed by
// (seed, purpose) and addressed by (index, counter). A value depends only on
// those four numbers, never on the thread that draws it or on draw order across
// indices, which is what makes any --threads give the same bits.
//
// Layout of one Philox call: key = seed (2 x 32 bit); counter words =
// {block number low, block number high, index, purpose}. Each block yields four
// 32-bit words; `counter` counts the words consumed, so a stream is plain data
// (four integers) and can be checkpointed and restored exactly.
#include <Random123/philox.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace lockstep {

// Every use of randomness has its own purpose, so streams never overlap.
enum class StreamPurpose : uint32_t {
  EnvReset = 1,        // initial states, index = env instance
  BenchActions = 2,    // random actions of `lockstep bench env`, index = step
  Init = 3,            // network initialisers, index = hash(network, layer, part)
  Sample = 4,          // action sampling from a policy, index = sample or agent
  Evaluation = 5,      // evaluation rollouts (greedy paths' tie-breaks), index = agent
  ActionNoise = 6,     // exploration noise added by the action wrapper, index = env instance
  Shuffle = 7,         // minibatch permutations, index = update
  EvalReset = 8,       // initial states of `lockstep eval`'s environments, index = env instance
  ExportReset = 9,     // ... of `lockstep export`'s, index = env instance
  ExportActions = 10,  // the actions `lockstep export` draws (policy or random), index = instance
  ReplaySample = 11,   // which replay rows a gradient step trains on, index = the update
  Explore = 12,        // epsilon-greedy exploration of off-policy learners, index = instance
  NoisyNet = 13,       // noisy layers' noise: index 0 acting, 1 online update, 2 target update
  EnvStep = 14,        // draws inside an env step (sticky actions), index = env instance
  EvalStep = 15,       // ... of `lockstep eval`'s environments
  ExportStep = 16,     // ... of `lockstep export`'s
  TargetNoise = 17,    // TD3's target policy smoothing, index = the update
  PolicyNoise = 18,    // SAC's reparameterised action noise in an update, index = the update
  Test = 0xFFFF,       // unit tests
};

// splitmix64's finaliser: a 64-bit mix for keys and derived seeds (not a stream).
inline uint64_t splitmix64_mix(uint64_t x) {
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

inline std::array<uint32_t, 4> philox_block(uint64_t seed, uint32_t purpose, uint32_t index,
                                            uint64_t block) {
  using Philox = r123::Philox4x32;
  Philox::ctr_type ctr = {
      {static_cast<uint32_t>(block), static_cast<uint32_t>(block >> 32), index, purpose}};
  Philox::key_type key = {{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32)}};
  Philox::ctr_type out = Philox()(ctr, key);
  return {out[0], out[1], out[2], out[3]};
}

// Lemire's multiply-shift: the integer in [0, n) that `word` maps to, or
// false when the word falls in the rejected (biased) zone.
inline bool lemire_accept(uint32_t word, uint32_t n, uint32_t& value) {
  const uint64_t product = static_cast<uint64_t>(word) * n;
  value = static_cast<uint32_t>(product >> 32);
  const uint32_t low = static_cast<uint32_t>(product);
  return low >= n || low >= static_cast<uint32_t>(-n) % n;
}

// A double in [0, 1) from the 53 high bits of a 64-bit word (every multiple of 2^-53).
inline double unit_double(uint64_t word) {
  return static_cast<double>(word >> 11) * 0x1p-53;
}

struct RngStream {
  uint64_t seed = 0;
  uint32_t purpose = 0;
  uint32_t index = 0;
  uint64_t counter = 0;  // 32-bit words consumed so far: with the three above, the whole state

  // The block the counter is in, kept so four words cost one Philox call. It is
  // derived from the state above and recomputed whenever it does not match.
  uint64_t cached_block = ~uint64_t{0};
  std::array<uint32_t, 4> cache{};

  RngStream() = default;
  RngStream(uint64_t seed_, StreamPurpose purpose_, uint32_t index_, uint64_t counter_ = 0)
      : seed(seed_), purpose(static_cast<uint32_t>(purpose_)), index(index_), counter(counter_) {}

  uint32_t next_u32() {
    const uint64_t block = counter >> 2;
    if (block != cached_block) {
      cache = philox_block(seed, purpose, index, block);
      cached_block = block;
    }
    return cache[counter++ & 3];
  }
  uint64_t next_u64() {
    const uint64_t hi = next_u32();
    return (hi << 32) | next_u32();
  }
  // [0, 1) with 24 random bits: every float32 multiple of 2^-24.
  float uniform_float() { return static_cast<float>(next_u32() >> 8) * 0x1p-24f; }
  // [0, 1) with 53 random bits: every double multiple of 2^-53.
  double uniform_double() { return unit_double(next_u64()); }
  // NumPy's Generator.uniform formula: low + (high - low) * U[0, 1).
  double uniform(double low, double high) { return low + (high - low) * uniform_double(); }
  // Uniform integer in [0, n) without modulo bias (Lemire's multiply-and-reject).
  uint32_t uniform_int(uint32_t n);
  // Standard normal by Box-Muller (one value per two uniforms; glibc log/cos,
  // so the bits are fixed for a given build).
  double normal() {
    const double u1 = 1.0 - uniform_double();  // (0, 1]: log stays finite
    const double u2 = uniform_double();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  float normal_float() { return static_cast<float>(normal()); }
};

inline uint32_t RngStream::uniform_int(uint32_t n) {
  uint32_t value;
  while (!lemire_accept(next_u32(), n, value)) {
  }
  return value;
}

// Slot-addressed batch draws. Slot s of stream (seed, purpose, index) is the
// s-th 32-bit word; a value depends only on (seed, purpose, index, slot), so
// shards may fill disjoint slot ranges in any order. A rejected word (p < n /
// 2^32) is redrawn from the slot's own sub-stream far beyond the slot words.
inline constexpr uint64_t kRejectionWords = uint64_t{1} << 48;

inline void uniform_ints_at(uint64_t seed, StreamPurpose purpose, uint32_t index, uint32_t n,
                            size_t first_slot, size_t count, int32_t* out) {
  RngStream words(seed, purpose, index, first_slot);
  for (size_t k = 0; k < count; ++k) {
    uint32_t value;
    if (!lemire_accept(words.next_u32(), n, value)) {
      RngStream retry(seed, purpose, index, kRejectionWords + (first_slot + k) * 64);
      value = retry.uniform_int(n);
    }
    out[k] = static_cast<int32_t>(value);
  }
}

// low + (high - low) * U[0, 1) in float32, one word per slot.
inline void uniform_floats_at(uint64_t seed, StreamPurpose purpose, uint32_t index, float low,
                              float high, size_t first_slot, size_t count, float* out) {
  RngStream words(seed, purpose, index, first_slot);
  for (size_t k = 0; k < count; ++k)
    out[k] = low + (high - low) * (static_cast<float>(words.next_u32() >> 8) * 0x1p-24f);
}

}  // namespace lockstep
