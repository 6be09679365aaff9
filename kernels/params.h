#pragma once
// A network's parameters and gradients: one flat float32 buffer each. Copy,
// Polyak averaging, clipping and optimiser steps are single loops over them.
#include <cmath>
#include <cstddef>
#include <span>
#include <vector>

namespace lockstep::kernels {

// target = tau * online + (1 - tau) * target
inline void polyak_update(std::span<const float> online, std::span<float> target, float tau) {
  for (size_t i = 0; i < target.size(); ++i) target[i] = tau * online[i] + (1.0f - tau) * target[i];
}

// Sum of squares in double over four interleaved lanes (element i goes to lane
// i mod 4), combined as (l0 + l1) + (l2 + l3): one fixed order, and four
// independent add chains instead of one.
inline void add_squares(std::span<const float> values, double lanes[4]) {
  size_t i = 0;
  for (; i + 4 <= values.size(); i += 4)
    for (size_t k = 0; k < 4; ++k) lanes[k] += static_cast<double>(values[i + k]) * values[i + k];
  for (size_t k = 0; i < values.size(); ++i, ++k)
    lanes[k] += static_cast<double>(values[i]) * values[i];
}

// The global L2 norm.
inline double global_norm(std::span<const float> values) {
  double lanes[4] = {0, 0, 0, 0};
  add_squares(values, lanes);
  return std::sqrt((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]));
}

// Scales values so their global norm is at most max_norm (PyTorch's
// clip_grad_norm_: factor max_norm / (norm + 1e-6)); returns the norm before.
inline double clip_global_norm(std::span<float> values, double max_norm) {
  const double norm = global_norm(values);
  if (norm > max_norm) {
    const auto scale = static_cast<float>(max_norm / (norm + 1e-6));
    for (float& v : values) v *= scale;
  }
  return norm;
}

// The same over several blocks as one vector (blocks in order, then index order).
inline double global_norm(const std::vector<std::span<float>>& blocks) {
  double lanes[4] = {0, 0, 0, 0};
  for (const auto& block : blocks) add_squares(block, lanes);
  return std::sqrt((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]));
}
inline double clip_global_norm(const std::vector<std::span<float>>& blocks, double max_norm) {
  const double norm = global_norm(blocks);
  if (norm > max_norm) {
    const auto scale = static_cast<float>(max_norm / (norm + 1e-6));
    for (const auto& block : blocks)
      for (float& v : block) v *= scale;
  }
  return norm;
}

}  // namespace lockstep::kernels
