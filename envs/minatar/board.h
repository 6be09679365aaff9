#pragma once
// What the MinAtar games share: a 10 x 10 grid held as bit boards (bit
// y * 10 + x is cell [row y, column x], row 0 at the top), the action letters,
// sticky actions, and the observation layout [row][column][channel] as uint8.
#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "engine/error.h"
#include "engine/vector_env.h"

namespace lockstep::envs::minatar {

inline constexpr int kSize = 10;  // rows and columns
inline constexpr int kCells = 100;

// MinAtar's action_map = ['n','l','u','r','d','f'], by full index.
enum FullAction : int32_t { kNoop = 0, kLeft = 1, kUp = 2, kRight = 3, kDown = 4, kFire = 5 };

// A whole board: 100 bits in an unsigned 128-bit integer; stored in state
// arrays as two uint64 words (low, high).
using Board = unsigned __int128;
inline constexpr Board kAll = (Board{1} << kCells) - 1;
inline constexpr Board bit(int y, int x) {
  return Board{1} << (y * kSize + x);
}
inline constexpr Board row_mask(int y) {
  return Board{0x3FF} << (y * kSize);
}
inline constexpr Board column_mask(int x) {
  Board b = 0;
  for (int y = 0; y < kSize; ++y) b |= bit(y, x);
  return b;
}
inline constexpr std::array<Board, kSize> kColumnMasks = [] {
  std::array<Board, kSize> masks{};
  for (int x = 0; x < kSize; ++x) masks[x] = column_mask(x);
  return masks;
}();
inline constexpr Board kColumn0 = kColumnMasks[0], kColumn9 = kColumnMasks[9];
inline int count(Board b) {
  return std::popcount(static_cast<uint64_t>(b)) + std::popcount(static_cast<uint64_t>(b >> 64));
}
inline bool test(Board b, int y, int x) {
  return ((b >> (y * kSize + x)) & 1) != 0;
}
inline Board load(const uint64_t* words) {
  return (Board{words[1]} << 64) | words[0];
}
inline void store(Board b, uint64_t* words) {
  words[0] = static_cast<uint64_t>(b);
  words[1] = static_cast<uint64_t>(b >> 64);
}

// The options every MinAtar game takes, checked once.
inline double sticky_probability(const VectorEnvOptions& options) {
  const double p = options.sticky_action_prob;
  if (!(p >= 0.0 && p <= 1.0))
    throw InputError("env.sticky_action_prob must be in [0, 1], got " + std::to_string(p));
  return p;
}

// The full index (0..5) of an agent's action: -v1 ids act in their game's minimal set.
template <bool kMinimal, size_t N>
inline int32_t full_action(const std::array<int32_t, N>& minimal_set, int32_t agent_action) {
  return kMinimal ? minimal_set[static_cast<size_t>(agent_action)] : agent_action;
}

// MinAtar's Environment.act: one draw on every step; with probability p the
// previous applied action is repeated instead of the agent's. last_action
// holds the applied full index and survives resets.
template <class Draws>
inline int32_t sticky_action(size_t i, int32_t agent_action, uint8_t& last_action, double p,
                             Draws& draws) {
  const int32_t applied = draws.chance(i, p) ? last_action : agent_action;
  last_action = static_cast<uint8_t>(applied);
  return applied;
}

}  // namespace lockstep::envs::minatar
