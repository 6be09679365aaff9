#pragma once
// Action distributions, one sample (row) at a time, templated on the scalar
// so tests can check the float code against double-precision differences.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>

namespace lockstep::kernels {

// --- Categorical from logits ------------------------------------------------

// log_softmax, stable for large logits: (z - max) - log(sum exp(z - max)).
// The shift is subtracted first (exact for nearby logits); adding it to the
// log-sum instead would round at the logits' magnitude (1e4 -> ~1e-3 off).
template <class T>
void log_softmax(const T* logits, size_t n, T* log_p) {
  T m = logits[0];
  for (size_t j = 1; j < n; ++j) m = std::max(m, logits[j]);
  T sum = 0;
  for (size_t j = 0; j < n; ++j) sum += std::exp(logits[j] - m);
  const T log_sum = std::log(sum);
  for (size_t j = 0; j < n; ++j) log_p[j] = (logits[j] - m) - log_sum;
}

// Inverse-CDF sample from log-probabilities with a uniform u in [0, 1).
template <class T>
size_t categorical_sample(const T* log_p, size_t n, double u) {
  double cumulative = 0;
  for (size_t j = 0; j + 1 < n; ++j) {
    cumulative += std::exp(static_cast<double>(log_p[j]));
    if (u < cumulative) return j;
  }
  return n - 1;
}

template <class T>
T categorical_entropy(const T* log_p, size_t n) {
  T h = 0;
  for (size_t j = 0; j < n; ++j) h -= std::exp(log_p[j]) * log_p[j];
  return h;
}

// d log p(a) / d logits = onehot(a) - p
template <class T>
void categorical_log_prob_grad(const T* log_p, size_t n, size_t action, T* grad) {
  for (size_t j = 0; j < n; ++j) grad[j] = (j == action ? T(1) : T(0)) - std::exp(log_p[j]);
}

// dH / d logits_j = -p_j (log p_j + H)
template <class T>
void categorical_entropy_grad(const T* log_p, size_t n, T* grad) {
  const T h = categorical_entropy(log_p, n);
  for (size_t j = 0; j < n; ++j) grad[j] = -std::exp(log_p[j]) * (log_p[j] + h);
}

// KL(p || q) = sum p (log p - log q); its gradient with respect to q's logits is q - p.
template <class T>
T categorical_kl(const T* log_p, const T* log_q, size_t n) {
  T kl = 0;
  for (size_t j = 0; j < n; ++j) kl += std::exp(log_p[j]) * (log_p[j] - log_q[j]);
  return kl;
}
template <class T>
void categorical_kl_grad_q(const T* log_p, const T* log_q, size_t n, T* grad_q_logits) {
  for (size_t j = 0; j < n; ++j) grad_q_logits[j] = std::exp(log_q[j]) - std::exp(log_p[j]);
}

// --- Diagonal Gaussian ----------------------------------------------------------
// Parameterised by mean and log standard deviation per dimension; the log-std
// may be a state-independent parameter (CleanRL) or a network head. For a head
// that outputs sigma itself (the book: softplus + 0.1), the gradient with
// respect to sigma is the log-std gradient divided by sigma.

template <class T>
constexpr T kHalfLog2Pi = T(0.91893853320467274178);  // 0.5 * log(2 pi)

template <class T>
T gaussian_log_prob(const T* mean, const T* log_std, const T* action, size_t d) {
  T lp = 0;
  for (size_t k = 0; k < d; ++k) {
    const T z = (action[k] - mean[k]) * std::exp(-log_std[k]);
    lp += T(-0.5) * z * z - log_std[k] - kHalfLog2Pi<T>;
  }
  return lp;
}

// d log p / d mean = (a - mu) / sigma^2;  d log p / d log_std = z^2 - 1
template <class T>
void gaussian_log_prob_grad(const T* mean, const T* log_std, const T* action, size_t d,
                            T* grad_mean, T* grad_log_std) {
  for (size_t k = 0; k < d; ++k) {
    const T inv_std = std::exp(-log_std[k]);
    const T z = (action[k] - mean[k]) * inv_std;
    grad_mean[k] = z * inv_std;
    grad_log_std[k] = z * z - T(1);
  }
}

// H = sum (0.5 + 0.5 log(2 pi) + log_std); dH / d log_std = 1
template <class T>
T gaussian_entropy(const T* log_std, size_t d) {
  T h = 0;
  for (size_t k = 0; k < d; ++k) h += T(0.5) + kHalfLog2Pi<T> + log_std[k];
  return h;
}

// KL(N0 || N1) per dimension: log(s1/s0) + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2
template <class T>
T gaussian_kl(const T* mean0, const T* log_std0, const T* mean1, const T* log_std1, size_t d) {
  T kl = 0;
  for (size_t k = 0; k < d; ++k) {
    const T var0 = std::exp(T(2) * log_std0[k]), var1 = std::exp(T(2) * log_std1[k]);
    const T dm = mean0[k] - mean1[k];
    kl += log_std1[k] - log_std0[k] + (var0 + dm * dm) / (T(2) * var1) - T(0.5);
  }
  return kl;
}
// Gradient of KL(N0 || N1) with respect to N1's mean and log-std.
template <class T>
void gaussian_kl_grad_1(const T* mean0, const T* log_std0, const T* mean1, const T* log_std1,
                        size_t d, T* grad_mean1, T* grad_log_std1) {
  for (size_t k = 0; k < d; ++k) {
    const T var0 = std::exp(T(2) * log_std0[k]), var1 = std::exp(T(2) * log_std1[k]);
    const T dm = mean0[k] - mean1[k];
    grad_mean1[k] = -dm / var1;
    grad_log_std1[k] = T(1) - (var0 + dm * dm) / var1;
  }
}

// --- Tanh-squashed Gaussian (SAC) -------------------------------------------------
// Reparameterised: u = mean + exp(log_std) eps with eps ~ N(0, 1) drawn
// outside, y = tanh(u) in (-1, 1); the action is scale y + bias. The
// log-density of y (SB3's, in the squashed space: the constant log scale is
// left out, as is its effect on the temperature's target):
//   log pi(y) = sum_k [-eps_k^2 / 2 - log_std_k - log(2 pi) / 2 - log(1 - y_k^2 + 1e-6)].
template <class T>
constexpr T kSquashEps = T(1e-6);

template <class T>
T squashed_gaussian_sample(const T* mean, const T* log_std, const T* eps, size_t d, T* y) {
  T lp = 0;
  for (size_t k = 0; k < d; ++k) {
    y[k] = std::tanh(mean[k] + std::exp(log_std[k]) * eps[k]);
    lp += T(-0.5) * eps[k] * eps[k] - log_std[k] - kHalfLog2Pi<T> -
          std::log(T(1) - y[k] * y[k] + kSquashEps<T>);
  }
  return lp;
}

// The pathwise gradient (eps held fixed) of L = sum_k d_y[k] y_k + d_log_prob log pi(y)
// with respect to mean and log_std: dy/du = 1 - y^2, du/dmean = 1,
// du/dlog_std = exp(log_std) eps; d log pi/du = 2 y (1 - y^2) / (1 - y^2 + 1e-6),
// and log pi's own -log_std adds -1 to d/dlog_std.
template <class T>
void squashed_gaussian_backward(const T* log_std, const T* eps, const T* y, size_t d, const T* d_y,
                                T d_log_prob, T* grad_mean, T* grad_log_std) {
  for (size_t k = 0; k < d; ++k) {
    const T slope = T(1) - y[k] * y[k];
    const T d_u = d_y[k] * slope + d_log_prob * T(2) * y[k] * slope / (slope + kSquashEps<T>);
    grad_mean[k] = d_u;
    grad_log_std[k] = d_u * std::exp(log_std[k]) * eps[k] - d_log_prob;
  }
}

}  // namespace lockstep::kernels
