// testing/box2d_cartpole.hpp — CartPole on its Box2D backend (Gymnasium's semantics), as the
// learning tests train on it.
#pragma once

#include <memory>

#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::testing {

/// MakeEnvironment("cartpole") with backend = box2d and the other options at their defaults.
inline std::unique_ptr<rl::Environment> MakeBox2dCartPole() {
  envs::EnvOptions options;
  options.backend = "box2d";
  return envs::MakeEnvironment("cartpole", options);
}

}  // namespace rkhs::testing
