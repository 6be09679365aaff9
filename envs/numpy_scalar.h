#pragma once
// Gymnasium's Python code mixes np.float32, np.float64 and Python floats, and
// the result type of each operation (hence its rounding) follows NumPy's
// promotion rules:
//   NumPy >= 2 (NEP 50): a Python float is "weak" - next to an np.float32 it is
//     rounded to float32 and the operation is done in float32, comparisons too.
//   NumPy 1: any operation of a NumPy scalar with a Python scalar is float64.
// `Scalar` carries a value with its Python type, so a step function can be
// written as the Python reads and still round exactly where NumPy does.
#include <cstdint>

#include "engine/vector_env.h"

namespace lockstep::envs {

enum class PyType : uint8_t { Float32, Float64, PyFloat };

struct Scalar {
  double value;
  PyType type;
};

struct NumpyRules {
  NumpySemantics semantics;

  PyType result(PyType a, PyType b) const {
    if (a == b) return a;
    if (semantics == NumpySemantics::V1) return PyType::Float64;
    if (a == PyType::Float64 || b == PyType::Float64) return PyType::Float64;
    return PyType::Float32;  // np.float32 with a weak Python float
  }
  static float f32(double v) { return static_cast<float>(v); }

  Scalar add(Scalar a, Scalar b) const {
    const PyType t = result(a.type, b.type);
    if (t == PyType::Float32) return {f32(f32(a.value) + f32(b.value)), t};
    return {a.value + b.value, t};
  }
  Scalar sub(Scalar a, Scalar b) const {
    const PyType t = result(a.type, b.type);
    if (t == PyType::Float32) return {f32(f32(a.value) - f32(b.value)), t};
    return {a.value - b.value, t};
  }
  Scalar mul(Scalar a, Scalar b) const {
    const PyType t = result(a.type, b.type);
    if (t == PyType::Float32) return {f32(f32(a.value) * f32(b.value)), t};
    return {a.value * b.value, t};
  }
  bool greater(Scalar a, Scalar b) const {
    if (result(a.type, b.type) == PyType::Float32) return f32(a.value) > f32(b.value);
    return a.value > b.value;
  }
  bool less(Scalar a, Scalar b) const { return greater(b, a); }
  bool greater_equal(Scalar a, Scalar b) const {
    if (result(a.type, b.type) == PyType::Float32) return f32(a.value) >= f32(b.value);
    return a.value >= b.value;
  }
  bool equal(Scalar a, Scalar b) const {
    if (result(a.type, b.type) == PyType::Float32) return f32(a.value) == f32(b.value);
    return a.value == b.value;
  }
};

inline Scalar py(double v) {
  return {v, PyType::PyFloat};
}

}  // namespace lockstep::envs
