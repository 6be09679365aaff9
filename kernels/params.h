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

// The global L2 norm, summed in index order in double (one fixed order).
inline double global_norm(std::span<const float> values) {
  double sum = 0.0;
  for (float v : values) sum += static_cast<double>(v) * v;
  return std::sqrt(sum);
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
  double sum = 0.0;
  for (const auto& block : blocks)
    for (float v : block) sum += static_cast<double>(v) * v;
  return std::sqrt(sum);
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
