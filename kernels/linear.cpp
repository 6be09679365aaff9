#include "kernels/linear.h"

#include <Eigen/Core>
#include <algorithm>
#include <type_traits>

namespace lockstep::kernels {

void fix_gemm_blocking() {
  static const bool fixed = [] {
    Eigen::setCpuCacheSizes(48 * 1024, 1024 * 1024, 32 * 1024 * 1024);
    return true;
  }();
  (void)fixed;
}

namespace {

// Before main, so before any thread runs a GEMM.
const bool gemm_blocking_fixed = (fix_gemm_blocking(), true);

namespace pk = Eigen::internal;
using Packet = pk::packet_traits<float>::type;
constexpr size_t kLanes = sizeof(Packet) / sizeof(float);

template <Activation A>
Packet activate_packet(Packet z) {
  const Packet zero = pk::pzero(z), one = pk::pset1<Packet>(1.0f);
  if constexpr (A == Activation::Identity) return z;
  if constexpr (A == Activation::ReLU) return pk::pmax(z, zero);
  if constexpr (A == Activation::Tanh) return pk::ptanh(z);
  if constexpr (A == Activation::ELU) return pk::pselect(pk::pcmp_lt(zero, z), z, pk::pexpm1(z));
  if constexpr (A == Activation::Sigmoid)
    return pk::pdiv(one, pk::padd(one, pk::pexp(pk::pnegate(z))));
  if constexpr (A == Activation::Softplus)  // max(z, 0) + log1p(exp(-|z|)): stable for any z
    return pk::padd(pk::pmax(z, zero), pk::plog1p(pk::pexp(pk::pnegate(pk::pabs(z)))));
  return z;
}

template <Activation A>
void activate_as(float* y, size_t n, float offset) {
  if (A == Activation::Identity && offset == 0.0f) return;
  const Packet shift = pk::pset1<Packet>(offset);
  size_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    pk::pstoreu(y + i, pk::padd(activate_packet<A>(pk::ploadu<Packet>(y + i)), shift));
  if (i < n) {
    alignas(64) float z[kLanes] = {};
    std::copy(y + i, y + n, z);
    pk::pstore(z, pk::padd(activate_packet<A>(pk::pload<Packet>(z)), shift));
    std::copy(z, z + (n - i), y + i);
  }
}

// Calls f(std::integral_constant<Activation, A>{}) for the activation A = act,
// so each activation gets its own compiled loop.
template <class F>
void with_activation(Activation act, F&& f) {
  using A = Activation;
  switch (act) {
    case A::Identity:
      return f(std::integral_constant<A, A::Identity>{});
    case A::ReLU:
      return f(std::integral_constant<A, A::ReLU>{});
    case A::Tanh:
      return f(std::integral_constant<A, A::Tanh>{});
    case A::ELU:
      return f(std::integral_constant<A, A::ELU>{});
    case A::Sigmoid:
      return f(std::integral_constant<A, A::Sigmoid>{});
    case A::Softplus:
      return f(std::integral_constant<A, A::Softplus>{});
  }
}

// The register-tiled fused layer, for layers whose width is a whole number of
// packets: a tile of R rows x C packets of outputs is accumulated in registers
// over the whole depth (one FMA chain per output, from zero, in k order), then
// gets its bias and activation and is stored once. The output is never read
// back, so a layer costs one pass over it instead of three.
template <Activation A, int R, int C>
void fused_tile(const float* x, size_t depth, const float* w, size_t units, const float* bias,
                float* y, float offset) {
  Packet acc[R][C];
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) acc[r][c] = pk::pset1<Packet>(0.0f);
  for (size_t k = 0; k < depth; ++k) {
    Packet wk[C];
    for (int c = 0; c < C; ++c) wk[c] = pk::ploadu<Packet>(w + k * units + c * kLanes);
    for (int r = 0; r < R; ++r) {
      const Packet xr = pk::pset1<Packet>(x[r * depth + k]);
      for (int c = 0; c < C; ++c) acc[r][c] = pk::pmadd(xr, wk[c], acc[r][c]);
    }
  }
  // As activate_as: no shift for a plain linear layer (adding 0 would turn -0 into +0).
  const bool shifted = A != Activation::Identity || offset != 0.0f;
  const Packet shift = pk::pset1<Packet>(offset);
  for (int c = 0; c < C; ++c) {
    const Packet b = pk::ploadu<Packet>(bias + c * kLanes);
    for (int r = 0; r < R; ++r) {
      Packet out = activate_packet<A>(pk::padd(b, acc[r][c]));
      if (shifted) out = pk::padd(out, shift);
      pk::pstoreu(y + r * units + c * kLanes, out);
    }
  }
}

// Rows in blocks of kTileRows (the remainder one block of fewer), units in
// tiles of two packets and at most one of one.
constexpr int kTileRows = 6;  // 6 x 2 accumulators + 2 weights + 1 broadcast fit 16 registers

template <Activation A, int R>
void fused_row_block(const float* x, size_t depth, const float* w, size_t units, const float* bias,
                     float* y, float offset) {
  size_t col = 0;
  for (; col + 2 * kLanes <= units; col += 2 * kLanes)
    fused_tile<A, R, 2>(x, depth, w + col, units, bias + col, y + col, offset);
  if (col < units) fused_tile<A, R, 1>(x, depth, w + col, units, bias + col, y + col, offset);
}

template <Activation A>
void fused_tiled(const float* x, const float* w, const float* bias, float* y, size_t rows,
                 size_t depth, size_t units, float offset) {
  size_t r = 0;
  for (; r + kTileRows <= rows; r += kTileRows)
    fused_row_block<A, kTileRows>(x + r * depth, depth, w, units, bias, y + r * units, offset);
  const auto tail = [&]<int R>() {
    fused_row_block<A, R>(x + r * depth, depth, w, units, bias, y + r * units, offset);
  };
  switch (rows - r) {
    case 5:
      return tail.template operator()<5>();
    case 4:
      return tail.template operator()<4>();
    case 3:
      return tail.template operator()<3>();
    case 2:
      return tail.template operator()<2>();
    case 1:
      return tail.template operator()<1>();
    default:
      return;
  }
}

}  // namespace

bool tiled_supported(size_t units) {
  return units > 0 && units % kLanes == 0;
}

void fused_linear_tiled(const float* x, const float* w, const float* bias, float* y, size_t rows,
                        size_t depth, size_t units, Activation act, float offset) {
  with_activation(act, [&](auto a) {
    fused_tiled<decltype(a)::value>(x, w, bias, y, rows, depth, units, offset);
  });
}

void fused_linear_eigen(const float* x, const float* w, const float* bias, float* y, size_t rows,
                        size_t depth, size_t units, Activation act, float offset) {
  using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Map = Eigen::Map<RowMatrix>;
  using ConstMap = Eigen::Map<const RowMatrix>;
  const auto n = static_cast<Eigen::Index>(units);
  Map(y, rows, units).rowwise() =
      Eigen::Map<const Eigen::RowVectorXf>(bias, n);  // inline, no memmove
  Map(y, rows, units).noalias() += ConstMap(x, rows, depth) * ConstMap(w, depth, units);
  with_activation(act, [&](auto a) { activate_as<decltype(a)::value>(y, rows * units, offset); });
}

// The tiled kernel reads W from memory once per tile, so it wins while W stays
// in L1 and loses to Eigen's packed GEMM once W outgrows it (bench/RESULTS.md,
// Kernels, compares the two on the PPO nets' layers).
constexpr size_t kTiledMaxWeightBytes = 32 * 1024;

void fused_linear(const float* x, const float* w, const float* bias, float* y, size_t rows,
                  size_t depth, size_t units, Activation act, float offset) {
  if (tiled_supported(units) && depth * units * sizeof(float) <= kTiledMaxWeightBytes)
    fused_linear_tiled(x, w, bias, y, rows, depth, units, act, offset);
  else
    fused_linear_eigen(x, w, bias, y, rows, depth, units, act, offset);
}

}  // namespace lockstep::kernels
