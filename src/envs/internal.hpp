// Private helpers shared by the environment implementations (not installed, not public).
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs::internal {

using base::Fail;

/// Smallest float32 >= x, as a double: the declared bound of a float32 Box.
double Float32Above(double x);

/// CartPole's termination test and reward for a new state (shared by both backends).
rl::StepOutcome CartPoleOutcome(const CartPoleParams& p, const Eigen::Vector4d& state);

/// Acrobot's termination test and reward for a new state (shared by both backends).
rl::StepOutcome AcrobotOutcome(const AcrobotParams& p, const Eigen::Vector4d& state);
/// Acrobot's observation (cos t1, sin t1, cos t2, sin t2, dt1, dt2), float32-rounded if asked.
void AcrobotObservation(const AcrobotParams& p, const Eigen::Vector4d& state,
                        Eigen::Ref<Eigen::VectorXd> obs);
/// Wraps the angles and clips the velocities once per decision step (Gymnasium's order).
void AcrobotWrapAndClip(const AcrobotParams& p, Eigen::Vector4d& state);
/// The torque of `action` (-1, 0, +1), plus U(-noise, noise) if torque_noise_max > 0.
double AcrobotTorque(const AcrobotParams& p, int action, std::mt19937_64& rng);
/// Acrobot's reset draw: U[low, high) per component, then rounded to float32.
Eigen::Vector4d AcrobotResetState(const AcrobotParams& p, std::mt19937_64& rng);

}  // namespace rkhs::envs::internal
