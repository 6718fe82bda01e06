// rkhs/envs/pendulum.hpp — Gymnasium's Pendulum-v1 (classic control; docs/environments.md,
// "Pendulum-v1"), the first environment with a continuous action: it implements
// rl::ContinuousEnvironment (rl/continuous_environment.hpp), not the discrete rl::Environment,
// and is registered in the parallel table of continuous_registry.hpp.
//
// State s = (th, thdot) [rad, rad/s], th = 0 upright (th is not wrapped). One step with the torque
// u = clip(a, -max_torque, max_torque) [N m] (semi-implicit Euler, Gymnasium's order):
//     reward  = -(angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2)      (the state BEFORE the step)
//     thdot'  = clip(thdot + (3 g / (2 l) sin th + 3 / (m l^2) u) dt, -max_speed, max_speed)
//     th'     = th + thdot' dt
// angle_normalize(x) = ((x + pi) mod 2 pi) - pi (Python's non-negative mod). Never terminates;
// TimeLimit 200. Observation (cos th, sin th, thdot), float32-rounded by default, declared bounds
// +-(1, 1, max_speed). Reset: `initial = "uniform"` (Gymnasium: th ~ U[-pi, pi), thdot ~
// U[-1, 1)) or `initial = "bottom"` (the swing-up task: th = pi + bottom_angle_std N(0, 1),
// thdot = bottom_speed_std N(0, 1), Box-Muller normals from the env generator).
//
// The physics is a uniform rod of mass m and length l on a frictionless pivot (moment of inertia
// m l^2 / 3 about the pivot); its energy PendulumEnergy = (1/2)(m l^2 / 3) thdot^2 +
// m g (l / 2) cos th is conserved by the ODE with zero torque (the discrete map keeps it within
// O(dt) without drift: semi-implicit Euler is symplectic). Box2D is not used: a single rod on a
// pivot has a closed-form ODE and Gymnasium's integrator is part of the task's definition, so a
// Box2D twin would only approximate the same map.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <random>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/continuous_environment.hpp"

namespace rkhs::envs {

/// The initial-state distribution of Pendulum.
enum class PendulumInitial {
  kUniform,  ///< Gymnasium: th ~ U[-pi, pi), thdot ~ U[-1, 1)
  kBottom,   ///< swing-up: th = pi + sd_th N(0,1), thdot = sd_w N(0,1)
};
constexpr auto EnumNamesOf(PendulumInitial) {
  return base::EnumTable<PendulumInitial, 2>{
      "pendulum initial state",
      {{{PendulumInitial::kUniform, "uniform"}, {PendulumInitial::kBottom, "bottom"}}}};
}

/// Pendulum's constants (Gymnasium Pendulum-v1's defaults) and reset settings.
struct PendulumParameters {
  double g = 10.0;          ///< [m/s^2] gravity
  double m = 1.0;           ///< [kg] rod mass
  double l = 1.0;           ///< [m] rod length
  double dt = 0.05;         ///< [s] one step
  double max_speed = 8.0;   ///< [rad/s] |thdot| clip
  double max_torque = 2.0;  ///< [N m] |u| clip (the action box)
  PendulumInitial initial = PendulumInitial::kUniform;
  double bottom_angle_std = 0.1;  ///< [rad] initial = bottom: std of th around pi
  double bottom_speed_std = 0.1;  ///< [rad/s] initial = bottom: std of thdot around 0
  bool float32_observations = true;

  static const base::OptionSchema<PendulumParameters>& Schema();
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

/// ((x + pi) mod 2 pi) - pi with the non-negative mod (Gymnasium's angle_normalize): [-pi, pi).
double PendulumAngleNormalize(double x);
/// (1/2)(m l^2 / 3) thdot^2 + m g (l / 2) cos th [J]: m g l / 2 upright at rest.
double PendulumEnergy(const PendulumParameters& p, double th, double thdot);

struct ContinuousEnvironmentEntry;  // rkhs/envs/continuous_registry.hpp
/// Pendulum's entry of the continuous table (PendulumParameters, TimeLimit 200, no threshold).
ContinuousEnvironmentEntry PendulumEntry();

class Pendulum final : public rl::ContinuousEnvironment {
 public:
  explicit Pendulum(PendulumParameters params = {});
  const rl::ContinuousEnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(const Eigen::Ref<const Eigen::VectorXd>& action,
                           Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return Eigen::Vector2d(th_, thdot_); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::ContinuousEnvironment> Clone() const override;
  const PendulumParameters& params() const { return p_; }

 private:
  PendulumParameters p_;
  rl::ContinuousEnvSpec spec_;
  std::mt19937_64 rng_;
  double th_ = 0.0, thdot_ = 0.0;
  bool ready_ = false;
};

/// The reference swing-up controller: energy pumping u = max_torque sgn(thdot) while the energy
/// is below the upright energy m g l / 2 (u = 0 once it is reached), and near the top
/// (|angle_normalize(th)| < switch_angle) the infinite-horizon discrete LQR of the step's
/// linearization at the upright position (th'' = (3 g / 2 l) th + (3 / m l^2) u through the
/// semi-implicit Euler map) with the reward's own weights Q = diag(1, 0.1), R = 0.001; every
/// torque clipped to +-max_torque.
class PendulumSwingUpController {
 public:
  explicit PendulumSwingUpController(const PendulumParameters& p, double switch_angle = 0.6);
  /// The torque at observation (cos th, sin th, thdot).
  double Act(const Eigen::Ref<const Eigen::VectorXd>& obs) const;
  /// The LQR gain K (u = -K (angle, thdot)).
  const Eigen::RowVector2d& lqr_gain() const { return gain_; }

 private:
  PendulumParameters p_;
  double switch_angle_;
  Eigen::RowVector2d gain_;
};

}  // namespace rkhs::envs
