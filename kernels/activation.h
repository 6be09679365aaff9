#pragma once
// Activations with derivatives written in terms of the output y = f(z), so a
// layer's backward pass needs only what its forward pass stored.
#include <cmath>
#include <string>

#include "engine/error.h"

namespace lockstep::kernels {

enum class Activation { Identity, ReLU, Tanh, ELU, Sigmoid, Softplus };

inline Activation parse_activation(const std::string& name) {
  if (name == "identity" || name == "linear") return Activation::Identity;
  if (name == "relu") return Activation::ReLU;
  if (name == "tanh") return Activation::Tanh;
  if (name == "elu") return Activation::ELU;
  if (name == "sigmoid") return Activation::Sigmoid;
  if (name == "softplus") return Activation::Softplus;
  throw InputError("unknown activation '" + name +
                   "' (known: identity, relu, tanh, elu, sigmoid, softplus)");
}

// `offset` is added after the activation (softplus + 0.1 is the book's PPO
// sigma head); the derivative subtracts it again.
inline float activate(Activation a, float z, float offset) {
  switch (a) {
    case Activation::Identity:
      return z + offset;
    case Activation::ReLU:
      return (z > 0.0f ? z : 0.0f) + offset;
    case Activation::Tanh:
      return std::tanh(z) + offset;
    case Activation::ELU:
      return (z > 0.0f ? z : std::expm1(z)) + offset;  // alpha = 1
    case Activation::Sigmoid:
      return 1.0f / (1.0f + std::exp(-z)) + offset;
    case Activation::Softplus:  // log(1 + e^z), stable for large |z|
      return (z > 0.0f ? z + std::log1p(std::exp(-z)) : std::log1p(std::exp(z))) + offset;
  }
  return z;
}

// df/dz from y = f(z) + offset. ReLU at 0 takes the subgradient 0 (as PyTorch).
inline float derivative(Activation a, float y, float offset) {
  const float f = y - offset;
  switch (a) {
    case Activation::Identity:
      return 1.0f;
    case Activation::ReLU:
      return f > 0.0f ? 1.0f : 0.0f;
    case Activation::Tanh:
      return 1.0f - f * f;
    case Activation::ELU:
      return f > 0.0f ? 1.0f : f + 1.0f;
    case Activation::Sigmoid:
      return f * (1.0f - f);
    case Activation::Softplus:
      return -std::expm1(-f);  // sigmoid(z) = 1 - e^-f
  }
  return 1.0f;
}

}  // namespace lockstep::kernels
