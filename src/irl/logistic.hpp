// The logistic link of the discriminators (discriminator.cpp, continuous_irl.cpp), private to irl.
#pragma once

#include <cmath>

namespace rkhs::irl::internal {

/// log(1 + exp(z)) without overflow.
inline double Softplus(double z) {
  return z > 0 ? z + std::log1p(std::exp(-z)) : std::log1p(std::exp(z));
}

/// 1 / (1 + exp(-z)) without overflow.
inline double Sigmoid(double z) {
  return z >= 0 ? 1.0 / (1.0 + std::exp(-z)) : std::exp(z) / (1.0 + std::exp(z));
}

}  // namespace rkhs::irl::internal
