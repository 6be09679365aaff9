#pragma once
// The activations a layer can apply (kernels/network.cpp computes them with
// Eigen's packet math, and their derivatives from the layer's output).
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

}  // namespace lockstep::kernels
