#pragma once
// Optimisers over a flat parameter buffer, their state in flat buffers beside
// it, each step one loop. The update equations are PyTorch's (torch.optim,
// single-tensor path) unless said otherwise; scalars that PyTorch computes as
// Python floats are computed in double and rounded to float once.
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "engine/state.h"

namespace lockstep::kernels {

// Learning-rate schedule: constant, or linear from `initial` to `final` over
// `steps` optimiser steps (CleanRL's annealing is final = 0).
struct LrSchedule {
  enum class Kind { Constant, Linear };
  Kind kind = Kind::Constant;
  double initial = 3e-4;
  double final = 0.0;
  uint64_t steps = 1;
  double at(uint64_t step) const {
    if (kind == Kind::Constant) return initial;
    const double frac = std::min(1.0, static_cast<double>(step) / static_cast<double>(steps));
    return initial + (final - initial) * frac;
  }
};

struct AdamConfig {
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  double weight_decay = 0.0;  // L2 added to the gradient (torch.optim.Adam)
  bool decoupled = false;     // AdamW: decay the parameters instead
};

// A moment whose gradient stays zero (a dead ReLU unit) decays geometrically:
// Adam's first moment by beta1 per step, so within ~800 steps it is a float32
// subnormal, and every operation on a subnormal costs ~100 cycles on x86 (a
// DQN update ran 5x slower). Moments below FLT_MIN are set to zero instead:
// what they would add to a step is below 1e-38 x lr. PyTorch keeps them; this
// is the one place lockstep's optimisers differ from its bits.
inline float flush_subnormal(float x) {
  return std::fabs(x) < std::numeric_limits<float>::min() ? 0.0f : x;
}

class Adam {
 public:
  Adam(size_t n, AdamConfig config) : config_(config), m_(n, 0.0f), v_(n, 0.0f), t_(1, 0) {}
  void step(std::span<float> params, std::span<const float> grads, double lr) {
    const uint64_t t = ++t_[0];
    const double bias1 = 1.0 - std::pow(config_.beta1, static_cast<double>(t));
    const double bias2 = 1.0 - std::pow(config_.beta2, static_cast<double>(t));
    const auto step_size = static_cast<float>(lr / bias1);
    const auto bias2_sqrt = static_cast<float>(std::sqrt(bias2));
    const auto b1 = static_cast<float>(1.0 - config_.beta1), b2 = static_cast<float>(config_.beta2),
               one_minus_b2 = static_cast<float>(1.0 - config_.beta2),
               eps = static_cast<float>(config_.eps), wd = static_cast<float>(config_.weight_decay),
               decay = static_cast<float>(1.0 - lr * config_.weight_decay);
    // One branch-free loop over restrict pointers, so it vectorises; the
    // per-element operations (and so the bits) are those of the scalar form.
    float* __restrict p = params.data();
    const float* __restrict grad = grads.data();
    float* __restrict m = m_.data();
    float* __restrict v = v_.data();
    const size_t n = params.size();
    if (config_.decoupled)
      for (size_t i = 0; i < n; ++i) p[i] *= decay;
    const float l2 = config_.decoupled ? 0.0f : wd;
    for (size_t i = 0; i < n; ++i) {
      const float g = l2 != 0.0f ? grad[i] + l2 * p[i] : grad[i];
      m[i] += b1 * (g - m[i]);                  // exp_avg.lerp_(grad, 1 - beta1)
      v[i] = v[i] * b2 + one_minus_b2 * g * g;  // exp_avg_sq.mul_(beta2).addcmul_(g, g, 1 - beta2)
      m[i] = flush_subnormal(m[i]);
      v[i] = flush_subnormal(v[i]);
      const float denom = std::sqrt(v[i]) / bias2_sqrt + eps;
      p[i] += -step_size * (m[i] / denom);  // addcdiv_(exp_avg, denom, -step_size)
    }
  }
  uint64_t steps() const { return t_[0]; }
  std::vector<BufferView> state_buffers() {
    return {view_of("adam_m", m_, StatePart::Optimizer),
            view_of("adam_v", v_, StatePart::Optimizer),
            view_of("adam_t", t_, StatePart::Optimizer)};
  }

 private:
  AdamConfig config_;
  std::vector<float> m_, v_;
  std::vector<uint64_t> t_;
};

struct RmsPropConfig {
  enum class Style {
    TF1,       // tf.train.RMSPropOptimizer: ms = rho ms + (1-rho) g^2;
               // mom = momentum mom + lr g / sqrt(ms + eps); p -= mom (the book's DQN)
    Centered,  // torch.optim.RMSprop(centered=True): eps outside the sqrt (MinAtar's DQN)
    Torch,     // torch.optim.RMSprop(centered=False)
  };
  Style style = Style::TF1;
  double decay = 0.95;  // rho / alpha
  double momentum = 0.95;
  double eps = 0.01;
};

class RmsProp {
 public:
  RmsProp(size_t n, RmsPropConfig config)
      : config_(config), square_(n, 0.0f), mean_(n, 0.0f), mom_(n, 0.0f) {}
  void step(std::span<float> params, std::span<const float> grads, double lr) {
    const auto rho = static_cast<float>(config_.decay),
               one_minus_rho = static_cast<float>(1.0 - config_.decay),
               momentum = static_cast<float>(config_.momentum),
               eps = static_cast<float>(config_.eps), flr = static_cast<float>(lr);
    // One branch-free loop per style over restrict pointers, so it
    // vectorises (as Adam's); the per-element operations, and so the bits,
    // are those of the scalar form.
    float* __restrict p = params.data();
    const float* __restrict grad = grads.data();
    float* __restrict square = square_.data();
    float* __restrict mean = mean_.data();
    float* __restrict mom = mom_.data();
    const size_t n = params.size();
    switch (config_.style) {
      case RmsPropConfig::Style::TF1:
        for (size_t i = 0; i < n; ++i) {
          const float g = grad[i];
          square[i] = square[i] * rho + one_minus_rho * g * g;
          mom[i] = momentum * mom[i] + flr * g / std::sqrt(square[i] + eps);
          p[i] -= mom[i];
        }
        return;
      case RmsPropConfig::Style::Centered:
        if (momentum > 0.0f)
          return torch_loop<true, true>(p, grad, square, mean, mom, n, rho, one_minus_rho, momentum,
                                        eps, flr);
        return torch_loop<true, false>(p, grad, square, mean, mom, n, rho, one_minus_rho, momentum,
                                       eps, flr);
      case RmsPropConfig::Style::Torch:
        if (momentum > 0.0f)
          return torch_loop<false, true>(p, grad, square, mean, mom, n, rho, one_minus_rho,
                                         momentum, eps, flr);
        return torch_loop<false, false>(p, grad, square, mean, mom, n, rho, one_minus_rho, momentum,
                                        eps, flr);
    }
  }
  std::vector<BufferView> state_buffers() {
    return {view_of("rmsprop_square", square_, StatePart::Optimizer),
            view_of("rmsprop_mean", mean_, StatePart::Optimizer),
            view_of("rmsprop_momentum", mom_, StatePart::Optimizer)};
  }

 private:
  // torch.optim.RMSprop's step, eps outside the square root: centered
  // subtracts the squared running mean of g; momentum keeps a buffer of
  // g / denominator. One loop, resolved at compile time, so each form
  // vectorises with the scalar form's per-element operations.
  template <bool Centered, bool Momentum>
  static void torch_loop(float* __restrict p, const float* __restrict grad,
                         float* __restrict square, float* __restrict mean, float* __restrict mom,
                         size_t n, float rho, float one_minus_rho, float momentum, float eps,
                         float flr) {
    for (size_t i = 0; i < n; ++i) {
      const float g = grad[i];
      square[i] = square[i] * rho + one_minus_rho * g * g;
      if constexpr (Centered) mean[i] += one_minus_rho * (g - mean[i]);  // grad_avg.lerp_
      const float denominator =
          Centered ? std::sqrt(square[i] - mean[i] * mean[i]) + eps : std::sqrt(square[i]) + eps;
      if constexpr (Momentum) {
        mom[i] = mom[i] * momentum + g / denominator;
        p[i] -= flr * mom[i];
      } else {
        p[i] += -flr * (g / denominator);
      }
    }
  }

  RmsPropConfig config_;
  std::vector<float> square_, mean_, mom_;
};

// torch.optim.SGD with momentum (dampening 0): buf = momentum buf + g (buf = g
// on the first step); p -= lr buf, or lr (g + momentum buf) with Nesterov.
class Sgd {
 public:
  Sgd(size_t n, double momentum, bool nesterov = false)
      : momentum_(static_cast<float>(momentum)),
        nesterov_(nesterov),
        buf_(n, 0.0f),
        started_(1, 0) {}
  void step(std::span<float> params, std::span<const float> grads, double lr) {
    const auto flr = static_cast<float>(lr);
    const bool first = started_[0] == 0;
    started_[0] = 1;
    for (size_t i = 0; i < params.size(); ++i) {
      float g = grads[i];
      if (momentum_ != 0.0f) {
        buf_[i] = first ? g : momentum_ * buf_[i] + g;
        g = nesterov_ ? g + momentum_ * buf_[i] : buf_[i];
      }
      params[i] += -flr * g;
    }
  }
  std::vector<BufferView> state_buffers() {
    return {view_of("sgd_momentum", buf_, StatePart::Optimizer),
            view_of("sgd_started", started_, StatePart::Optimizer)};
  }

 private:
  float momentum_;
  bool nesterov_;
  std::vector<float> buf_;
  std::vector<uint8_t> started_;
};

}  // namespace lockstep::kernels
