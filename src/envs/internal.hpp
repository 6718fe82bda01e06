// Private helpers shared by the environment implementations (not installed, not public).
#pragma once

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs::internal {

using base::Fail;

/// Smallest float32 >= x, as a double: the declared bound of a float32 Box.
double Float32Above(double x);

/// The registry entries, one per environment, defined next to each environment
/// (cartpole.cpp, acrobot.cpp, bandit.cpp) and listed once in registry.cpp.
EnvironmentEntry CartPoleEntry();
EnvironmentEntry AcrobotEntry();
EnvironmentEntry BanditEntry();

}  // namespace rkhs::envs::internal
