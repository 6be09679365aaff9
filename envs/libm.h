#pragma once
// glibc's math functions, called for real through volatile function pointers.
//   pow: Python's `x**2` is libm pow(x, 2.0), which differs from x*x in the
//     last bit for ~0.08% of inputs, and compilers fold std::pow(x, 2.0) into
//     x*x even with -fno-builtin.
//   sin, cos: compilers fuse sin(x) and cos(x) of one x into sincos(x), and
//     sanitizer builds route sincos through an interceptor; separate calls
//     reach the same glibc entry points in every build (Racing's). glibc's
//     sincos gave sin's and cos's bits in 20M draws here, so this changes none.
#include <math.h>

namespace lockstep::libm {

inline double (*volatile const pow_ptr)(double, double) = ::pow;
inline float (*volatile const powf_ptr)(float, float) = ::powf;
inline double (*volatile const sin_ptr)(double) = ::sin;
inline double (*volatile const cos_ptr)(double) = ::cos;

inline double pow(double x, double y) {
  return pow_ptr(x, y);
}
inline float powf(float x, float y) {
  return powf_ptr(x, y);
}
inline double sin(double x) {
  return sin_ptr(x);
}
inline double cos(double x) {
  return cos_ptr(x);
}

}  // namespace lockstep::libm
