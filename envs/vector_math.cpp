#include "envs/vector_math.h"

#include <cmath>

#include <hwy/contrib/math/math-inl.h>
#include <hwy/highway.h>

namespace lockstep::vmath {
namespace hn = hwy::HWY_NAMESPACE;

namespace {

template <class Op>
void map(const double* x, double* out, size_t n, Op op) {
  const hn::ScalableTag<double> d;
  const size_t lanes = hn::Lanes(d);
  size_t i = 0;
  for (; i + lanes <= n; i += lanes) hn::StoreU(op(d, hn::LoadU(d, x + i)), d, out + i);
  if (i < n) {
    HWY_ALIGN double pad[HWY_MAX_BYTES / sizeof(double)] = {};
    for (size_t k = 0; i + k < n; ++k) pad[k] = x[i + k];
    hn::Store(op(d, hn::Load(d, pad)), d, pad);
    for (size_t k = 0; i + k < n; ++k) out[i + k] = pad[k];
  }
}

}  // namespace

void sin(const double* x, double* out, size_t n) {
  map(x, out, n, [](auto d, auto v) { return hn::Sin(d, v); });
}

void cos(const double* x, double* out, size_t n) {
  map(x, out, n, [](auto d, auto v) { return hn::Cos(d, v); });
}

void sincos(const double* x, double* sin_out, double* cos_out, size_t n) {
  sin(x, sin_out, n);
  cos(x, cos_out, n);
}

void sincos_small(const double* x, double* sin_out, double* cos_out, size_t n) {
  // 1/k! as doubles; the polynomial is a plain loop the compiler vectorises.
  constexpr double s3 = -1.0 / 6, s5 = 1.0 / 120, s7 = -1.0 / 5040, s9 = 1.0 / 362880,
                   s11 = -1.0 / 39916800, s13 = 1.0 / 6227020800;
  constexpr double c2 = -1.0 / 2, c4 = 1.0 / 24, c6 = -1.0 / 720, c8 = 1.0 / 40320,
                   c10 = -1.0 / 3628800, c12 = 1.0 / 479001600, c14 = -1.0 / 87178291200;
  int outside = 0;  // an int OR, not &&: no control flow, so the loop vectorises
  for (size_t k = 0; k < n; ++k) {
    const double v = x[k], v2 = v * v;
    sin_out[k] = v + v * v2 * (s3 + v2 * (s5 + v2 * (s7 + v2 * (s9 + v2 * (s11 + v2 * s13)))));
    cos_out[k] =
        1.0 + v2 * (c2 + v2 * (c4 + v2 * (c6 + v2 * (c8 + v2 * (c10 + v2 * (c12 + v2 * c14))))));
    outside |= static_cast<int>(std::fabs(v) > kSmallAngle);
  }
  if (!outside) return;
  for (size_t k = 0; k < n; ++k) {
    if (!(std::fabs(x[k]) > kSmallAngle)) continue;
    double s, c;
    sincos(&x[k], &s, &c, 1);
    sin_out[k] = s;
    cos_out[k] = c;
  }
}

}  // namespace lockstep::vmath
