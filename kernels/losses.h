#pragma once
// Regression losses over a batch: the mean of per-sample losses, optionally
// weighted per sample (importance weights; a weight of 0 masks a sample).
// Each writes d(loss)/d(prediction) into `grad` and returns the loss, summed
// in index order in double.
#include <cmath>
#include <span>

namespace lockstep::kernels {

// mean_i w_i (p_i - t_i)^2
inline double mse_loss(std::span<const float> pred, std::span<const float> target,
                       std::span<float> grad, std::span<const float> weights = {}) {
  const double n = static_cast<double>(pred.size());
  double loss = 0.0;
  for (size_t i = 0; i < pred.size(); ++i) {
    const float w = weights.empty() ? 1.0f : weights[i];
    const float diff = pred[i] - target[i];
    loss += static_cast<double>(w) * diff * diff;
    grad[i] = static_cast<float>(2.0 * w * diff / n);
  }
  return loss / n;
}

// Huber with delta: 0.5 x^2 for |x| <= delta, delta (|x| - 0.5 delta) beyond
// (PyTorch's HuberLoss; with delta = 1 it is SmoothL1).
inline double huber_loss(std::span<const float> pred, std::span<const float> target,
                         std::span<float> grad, std::span<const float> weights = {},
                         float delta = 1.0f) {
  const double n = static_cast<double>(pred.size());
  double loss = 0.0;
  for (size_t i = 0; i < pred.size(); ++i) {
    const float w = weights.empty() ? 1.0f : weights[i];
    const float x = pred[i] - target[i];
    const float ax = std::fabs(x);
    const double l = ax <= delta ? 0.5 * x * x : delta * (ax - 0.5 * delta);
    const float g = ax <= delta ? x : (x > 0 ? delta : -delta);
    loss += w * l;
    grad[i] = static_cast<float>(w * g / n);
  }
  return loss / n;
}

}  // namespace lockstep::kernels
