#include "envs/vector_math.h"

#include <hwy/highway.h>
#include <hwy/contrib/math/math-inl.h>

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

}  // namespace lockstep::vmath
