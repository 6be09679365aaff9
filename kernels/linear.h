#pragma once
// One dense layer's forward pass, y = f(x W + b) + offset, batch-major (x is
// rows x depth, W depth x units, both row-major). Two implementations that
// give the same bits (a test checks it for every activation and many shapes):
//   - register-tiled: a tile of outputs is accumulated in registers over the
//     whole depth, gets its bias and activation there and is stored once;
//     used when the width is a whole number of packets and W fits in L1;
//   - Eigen: the output rows start as copies of the bias, Eigen's GEMM
//     accumulates into them, then one pass applies the activation.
// Both add the bias to an FMA chain over k that starts from zero, and apply
// the activation with Eigen's packet math, hence the same bits.
#include <cstddef>

#include "kernels/activation.h"

namespace lockstep::kernels {

// Eigen's GEMM splits the depth into blocks whose length it derives from the
// cache sizes it reads off the CPU, and every block boundary rounds a partial
// sum: left alone, a deep layer's bits (MinAtar's 1600-deep dense layer)
// would depend on the machine. This fixes the sizes Eigen assumes (L1 48 KiB,
// so depth blocks of 408 floats), making the bits the build's alone. Called
// before main by the kernels' own initialiser; idempotent.
void fix_gemm_blocking();

// Picks the faster of the two for the shape.
void fused_linear(const float* x, const float* w, const float* bias, float* y, size_t rows,
                  size_t depth, size_t units, Activation act, float offset);

// The two paths, for tests and benchmarks. `tiled` requires
// `tiled_supported(units)`.
bool tiled_supported(size_t units);
void fused_linear_tiled(const float* x, const float* w, const float* bias, float* y, size_t rows,
                        size_t depth, size_t units, Activation act, float offset);
void fused_linear_eigen(const float* x, const float* w, const float* bias, float* y, size_t rows,
                        size_t depth, size_t units, Activation act, float offset);

}  // namespace lockstep::kernels
