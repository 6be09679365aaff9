#pragma once
// Array sine/cosine through Highway's vector math (contrib/math: max error
// 3 ULP on [-39000, 39000]), compiled for the build's ISA only (static
// dispatch), so the bits are fixed for a given build. Used by the `fast`
// physics; the `exact` physics calls glibc's scalar functions.
//
// Every element goes through the same vector code, the tail included (it is
// padded into a full vector), so a value never depends on where a shard or
// chunk boundary falls.
#include <cstddef>

namespace lockstep::vmath {

void sin(const double* x, double* out, size_t n);
void cos(const double* x, double* out, size_t n);
void sincos(const double* x, double* sin_out, double* cos_out, size_t n);
// sin and cos for angles known to be small: Taylor polynomials through x^13
// and x^14 (truncation error < 1e-21 for |x| <= kSmallAngle, so the result is
// within a few ULP of the correctly rounded value; tests measure the bound
// against glibc). Elements outside [-kSmallAngle, kSmallAngle] are computed by
// sincos() above, decided per element, so a value never depends on its
// neighbours.
inline constexpr double kSmallAngle = 0.25;
void sincos_small(const double* x, double* sin_out, double* cos_out, size_t n);

// Smallest and largest argument for which the 3-ULP bound holds.
inline constexpr double kValidRange = 39000.0;

}  // namespace lockstep::vmath
