#pragma once
// Weight initialisers, all drawn from one Philox stream per layer, so weights
// depend only on (seed, network name, layer).
#include <cstdint>
#include <span>
#include <string>

#include "engine/rng.h"

namespace lockstep::kernels {

enum class Init {
  XavierUniform,  // U(-a, a), a = gain * sqrt(6 / (fan_in + fan_out))
  XavierNormal,   // N(0, gain^2 * 2 / (fan_in + fan_out))
  He,             // N(0, 2 / fan_in): variance scaling 2, fan_in
  Orthogonal,     // QR of a Gaussian matrix, times gain (PyTorch / CleanRL)
  Uniform,        // U(low, high)
  Constant,       // every value = low
};
Init parse_init(const std::string& name);

struct InitSpec {
  Init kind = Init::Orthogonal;
  float gain = 1.0f;  // Xavier, Orthogonal
  float low = 0.0f;   // Uniform bounds; Constant value
  float high = 0.0f;
};

// The stream of layer `layer` of network `network` for `seed`.
RngStream init_stream(uint64_t seed, const std::string& network, uint32_t layer, uint32_t part);

// Fills a fan_in x fan_out matrix stored row-major (row = input unit).
void initialise(std::span<float> values, size_t fan_in, size_t fan_out, const InitSpec& spec,
                RngStream& rng);

}  // namespace lockstep::kernels
