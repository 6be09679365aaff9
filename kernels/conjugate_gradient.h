#pragma once
// Conjugate gradient for A x = b, A symmetric positive definite and known
// only through its product v -> A v (TRPO's damped Fisher matrix). Vectors
// are float; dot products are summed serially in double, so the iterates are
// the same bits for any thread count (the product's own reductions decide
// the rest).
#include <algorithm>
#include <cstddef>
#include <span>
#include <vector>

namespace lockstep::kernels {

inline double dot(std::span<const float> a, std::span<const float> b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += static_cast<double>(a[i]) * b[i];
  return sum;
}

// The solver's work vectors, sized once (no allocation per solve).
struct CgBuffers {
  std::vector<float> residual, direction, product;
  void resize(size_t n) {
    residual.resize(n);
    direction.resize(n);
    product.resize(n);
  }
};

// x = the iterate after at most max_iterations steps from x = 0, stopping
// early once |r|^2 < residual_tol (or the curvature p^T A p is not positive);
// returns the iterations run. a_times(v, out) writes out = A v.
template <class Product>
size_t conjugate_gradient(Product&& a_times, std::span<const float> b, std::span<float> x,
                          size_t max_iterations, double residual_tol, CgBuffers& cg) {
  std::fill(x.begin(), x.end(), 0.0f);
  std::copy(b.begin(), b.end(), cg.residual.begin());  // r = b - A 0
  std::copy(b.begin(), b.end(), cg.direction.begin());
  double rr = dot(cg.residual, cg.residual);
  size_t iterations = 0;
  while (iterations < max_iterations && rr >= residual_tol) {
    a_times(std::span<const float>(cg.direction), std::span<float>(cg.product));
    const double curvature = dot(cg.direction, cg.product);
    if (!(curvature > 0)) break;
    const auto alpha = static_cast<float>(rr / curvature);
    for (size_t i = 0; i < x.size(); ++i) {
      x[i] += alpha * cg.direction[i];
      cg.residual[i] -= alpha * cg.product[i];
    }
    ++iterations;
    const double rr_next = dot(cg.residual, cg.residual);
    const auto beta = static_cast<float>(rr_next / rr);
    rr = rr_next;
    for (size_t i = 0; i < x.size(); ++i) cg.direction[i] = cg.residual[i] + beta * cg.direction[i];
  }
  return iterations;
}

}  // namespace lockstep::kernels
