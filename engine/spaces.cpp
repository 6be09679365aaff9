#include "engine/spaces.h"

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <sstream>

namespace lockstep {

const char* dtype_name(Dtype dtype) {
  switch (dtype) {
    case Dtype::Float32:
      return "float32";
    case Dtype::Float64:
      return "float64";
    case Dtype::Int32:
      return "int32";
    case Dtype::Int64:
      return "int64";
    case Dtype::UInt8:
      return "uint8";
    case Dtype::UInt32:
      return "uint32";
    case Dtype::UInt64:
      return "uint64";
    case Dtype::Bool:
      return "bool";
  }
  return "?";
}

size_t dtype_size(Dtype dtype) {
  switch (dtype) {
    case Dtype::Float32:
    case Dtype::Int32:
    case Dtype::UInt32:
      return 4;
    case Dtype::Float64:
    case Dtype::Int64:
    case Dtype::UInt64:
      return 8;
    case Dtype::UInt8:
    case Dtype::Bool:
      return 1;
  }
  return 0;
}

Space Space::discrete(int64_t n) {
  Space s;
  s.kind = Kind::Discrete;
  s.n = n;
  return s;
}

Space Space::box(std::vector<double> low, std::vector<double> high, Dtype dtype) {
  Space s;
  s.kind = Kind::Box;
  s.shape = {low.size()};
  s.low = std::move(low);
  s.high = std::move(high);
  s.dtype = dtype;
  return s;
}

double Space::largest_high() const {
  return high.empty() ? 0.0 : *std::max_element(high.begin(), high.end());
}

float byte_float_scale(const Space& observations) {
  const double high = observations.largest_high();
  return high > 1.0 ? static_cast<float>(1.0 / high) : 1.0f;
}

size_t Space::flat_size() const {
  if (kind == Kind::Discrete) return 1;
  size_t size = 1;
  for (size_t d : shape) size *= d;
  return size;
}

static void number(std::ostringstream& out, double v, Dtype dtype) {
  if (std::isinf(v)) {
    out << (v > 0 ? "inf" : "-inf");
    return;
  }
  char buf[32];
  if (dtype != Dtype::Float32 && dtype != Dtype::Float64) {  // integer boxes print as NumPy's
    std::snprintf(buf, sizeof buf, "%.0f", v);
    out << buf;
    return;
  }
  const bool f32 = dtype == Dtype::Float32;
  std::snprintf(buf, sizeof buf, f32 ? "%.8g" : "%.17g",
                f32 ? static_cast<double>(static_cast<float>(v)) : v);
  out << buf;
  if (!std::strpbrk(buf, ".e")) out << ".0";
}

static void bounds(std::ostringstream& out, const std::vector<double>& values, Dtype dtype) {
  bool uniform = !values.empty();
  for (double v : values) uniform = uniform && v == values.front();
  if (uniform) {
    number(out, values.front(), dtype);
    return;
  }
  out << '[';
  for (size_t i = 0; i < values.size(); ++i) {
    if (i) out << ' ';
    number(out, values[i], dtype);
  }
  out << ']';
}

std::string Space::describe() const {
  std::ostringstream out;
  if (kind == Kind::Discrete) {
    out << "Discrete(" << n << ")";
    return out.str();
  }
  out << "Box(";
  bounds(out, low, dtype);
  out << ", ";
  bounds(out, high, dtype);
  out << ", (";
  for (size_t i = 0; i < shape.size(); ++i) out << (i ? ", " : "") << shape[i];
  if (shape.size() == 1) out << ',';
  out << "), " << dtype_name(dtype) << ")";
  return out.str();
}

}  // namespace lockstep
