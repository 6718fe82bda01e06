// rkhs/acrobot.hpp — Acrobot-v1 (Sutton 1996, "Generalization in reinforcement learning:
// successful examples using sparse coarse coding"; Sutton & Barto 1998 "book" dynamics;
// Gymnasium's Acrobot-v1, see ../shared/envs-spec.md), with two backends:
//
//   Acrobot        analytic: Gymnasium's "book" equations, ONE classical RK4 step of 0.2 s per
//                  decision step (substeps = 1, Gymnasium exactly), or `substeps` RK4 steps of
//                  0.2 / substeps for a finer integration of the same ODE. Angles are wrapped
//                  into [-pi, pi] and velocities clipped once per decision step, after the
//                  integration. float64 state, except that the reset state is rounded to
//                  float32 as in Gymnasium.
//   AcrobotBox2d   Box2D 2.4: two links of length 1, mass 1, centre of mass at 0.5 and moment of
//                  inertia 1 about the centre of mass (set explicitly as mass data), on revolute
//                  joints (pivot fixed in the world; elbow between the links); the torque acts
//                  as +tau on link 2 and -tau on link 1 during every sub-step; wrapping and
//                  clipping once per decision step as above.
//
// State s = (theta1, theta2, dtheta1, dtheta2) [rad, rad/s]; theta1 = 0 is link 1 hanging
// down, theta2 is link 2's angle RELATIVE to link 1. Actions 0, 1, 2 apply torque -1, 0, +1
// [N m] at the elbow. Terminates when -cos(theta1) - cos(theta1 + theta2) > 1 (strict, new
// state). Reward -1 per non-terminal step, 0 on the terminal one. Observation (cos theta1,
// sin theta1, cos theta2, sin theta2, dtheta1, dtheta2), float32-rounded by default; declared
// bounds +-(1, 1, 1, 1, 4 pi, 9 pi) (float32-rounded outward).
#pragma once

#include <Eigen/Dense>
#include <memory>
#include <numbers>
#include <random>
#include <string>

#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

/// Physical constants and task settings, with Gymnasium Acrobot-v1's defaults.
struct AcrobotParams {
  double link_length_1 = 1.0;   ///< [m] l1
  double link_length_2 = 1.0;   ///< [m] l2 (enters only the goal test / the Box2D geometry)
  double link_mass_1 = 1.0;     ///< [kg] m1
  double link_mass_2 = 1.0;     ///< [kg] m2
  double link_com_pos_1 = 0.5;  ///< [m] lc1, pivot to link 1's centre of mass
  double link_com_pos_2 = 0.5;  ///< [m] lc2, elbow to link 2's centre of mass
  double link_moi = 1.0;        ///< [kg m^2] I1 = I2, about each centre of mass
  double gravity = 9.8;         ///< [m/s^2]
  double max_vel_1 = 4 * std::numbers::pi;  ///< [rad/s] |dtheta1| clip
  double max_vel_2 = 9 * std::numbers::pi;  ///< [rad/s] |dtheta2| clip
  double dt = 0.2;                          ///< [s] one decision step
  double torque_noise_max = 0.0;  ///< [N m] torque += U(-n, n) from the env generator if > 0
  /// "book" dynamics (Sutton & Barto; Gymnasium's default) or "nips" (drops the
  /// -m2 l1 lc2 dtheta1^2 sin(theta2) term of ddtheta2).
  bool book_dynamics = true;
  double reset_low = -0.1;  ///< initial state ~ U[reset_low, reset_high) per component
  double reset_high = 0.1;
  /// Round observations to float32 (Gymnasium); the state stays float64.
  bool float32_observations = true;

  bool IsValid(std::string* why) const;
};

/// ds/dt = (dtheta1, dtheta2, ddtheta1, ddtheta2) for a held torque (Gymnasium's `_dsdt`,
/// evaluated with its exact operation order, including cos(a - pi/2) for sin(a)).
Eigen::Vector4d AcrobotDerivatives(const AcrobotParams& p, const Eigen::Vector4d& s, double torque);
/// Total mechanical energy [J] (kinetic + potential, zero potential at the pivot's height) of
/// the two-link pendulum with the parameters' masses and inertias. Conserved with zero torque.
double AcrobotEnergy(const AcrobotParams& p, const Eigen::Vector4d& s);
/// Wraps x into [-pi, pi] by adding / subtracting 2 pi repeatedly (Gymnasium's `wrap`).
double AcrobotWrap(double x);

/// The analytic backend.
class Acrobot final : public rl::Environment {
 public:
  struct Options {
    AcrobotParams params;
    /// RK4 steps per decision step. 1 = Gymnasium exactly; 50-200 integrate the ODE to ~1e-8
    /// over a step (for comparisons with the Box2D backend and energy checks).
    int substeps = 1;
    bool IsValid(std::string* why) const;
  };

  Acrobot() : Acrobot(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit Acrobot(Options options);

  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return state_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;

  /// Fast path: advances the state without copying an observation. Same checks as StepInto.
  rl::StepOutcome Advance(int action);
  const Eigen::Vector4d& raw_state() const { return state_; }
  const Options& options() const { return options_; }

 private:
  Options options_;
  rl::EnvSpec spec_;
  std::mt19937_64 rng_;
  Eigen::Vector4d state_ = Eigen::Vector4d::Zero();
  bool ready_ = false;
  bool terminated_ = false;
};

/// The Box2D backend. As for CartPoleBox2d, the reduced state is the source of truth: each
/// decision step places both bodies exactly on the joints from (theta1, theta2, dtheta1,
/// dtheta2), runs `substeps` b2World::Step calls with the torque applied, reads the angles and
/// angular velocities back, then wraps and clips. Joint impulses restart from zero at every
/// decision step, so the step is a function of (state, action): Clone and SetState are exact and
/// runs are deterministic.
class AcrobotBox2d final : public rl::Environment {
 public:
  struct Options {
    AcrobotParams params;
    /// b2World::Step calls per 0.2 s decision step. Box2D caps a body's rotation at pi/2 per
    /// b2World::Step, and link 2's absolute speed reaches 4 pi + 9 pi = 40.8 rad/s, so at least
    /// 6 are needed; default 10 (0.02 s), the accuracy / speed trade-off measured in
    /// docs/environments.md (Box2D's velocity projection loses energy at a rate proportional
    /// to the step).
    int substeps = 10;
    /// Solver iterations per b2World::Step; joint impulses are warm-started across the
    /// sub-steps of a decision step (and reset at its start). Defaults 4 / 0: with warm
    /// starting, 4 velocity iterations lose ~0.5% of the energy per simulated second against
    /// ~0.4% for 8-20 (the rest is the scheme's own dissipation); position correction is not
    /// needed because the bodies are re-placed on the joints every decision step.
    int velocity_iterations = 4;
    int position_iterations = 0;
    bool IsValid(std::string* why) const;
  };

  AcrobotBox2d() : AcrobotBox2d(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit AcrobotBox2d(Options options);
  ~AcrobotBox2d() override;
  AcrobotBox2d(const AcrobotBox2d&) = delete;
  AcrobotBox2d& operator=(const AcrobotBox2d&) = delete;

  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return state_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;

  /// Fast path (see Acrobot::Advance).
  rl::StepOutcome Advance(int action);
  const Eigen::Vector4d& raw_state() const { return state_; }
  const Options& options() const { return options_; }

 private:
  struct World;

  Options options_;
  rl::EnvSpec spec_;
  std::unique_ptr<World> world_;
  std::mt19937_64 rng_;
  Eigen::Vector4d state_ = Eigen::Vector4d::Zero();
  bool ready_ = false;
  bool terminated_ = false;
};

/// The spec shared by both backends.
rl::EnvSpec AcrobotSpec(const AcrobotParams& params, const std::string& backend);

}  // namespace rkhs::envs
