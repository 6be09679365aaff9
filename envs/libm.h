#pragma once
// glibc's pow, called for real. Python's `x**2` is libm pow(x, 2.0), which
// differs from x*x in the last bit for ~0.08% of inputs, and compilers fold
// std::pow(x, 2.0) into x*x even with -fno-builtin. A volatile function pointer
// keeps the call.
#include <math.h>

namespace lockstep::libm {

inline double (*volatile const pow_ptr)(double, double) = ::pow;
inline float (*volatile const powf_ptr)(float, float) = ::powf;

inline double pow(double x, double y) {
  return pow_ptr(x, y);
}
inline float powf(float x, float y) {
  return powf_ptr(x, y);
}

}  // namespace lockstep::libm
