// rkhs/envs/acrobot.hpp — Acrobot-v1 (Sutton 1996, "Generalization in reinforcement learning:
// successful examples using sparse coarse coding"; Sutton & Barto 1998 "book" dynamics;
// Gymnasium's Acrobot-v1, see docs/environments.md, "Constants"): the task AcrobotTask, combined
// with two dynamics by ClassicControl (classic_control.hpp):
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
#include <numbers>
#include <random>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/classic_control.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

/// Gymnasium's `book_or_nips` switch of the Acrobot equations.
enum class AcrobotEquations {
  kBook,  ///< "book": Sutton & Barto's dynamics (Gymnasium's default)
  kNips,  ///< "nips": drops the -m2 l1 lc2 dtheta1^2 sin(theta2) term of ddtheta2
};
constexpr auto EnumNamesOf(AcrobotEquations) {
  return base::EnumTable<AcrobotEquations, 2>{
      "acrobot dynamics", {{{AcrobotEquations::kBook, "book"}, {AcrobotEquations::kNips, "nips"}}}};
}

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
  /// Which equations of motion: "book" (Sutton & Barto; Gymnasium's default) or "nips".
  AcrobotEquations dynamics = AcrobotEquations::kBook;
  double reset_low = -0.1;  ///< initial state ~ U[reset_low, reset_high) per component
  double reset_high = 0.1;
  /// Round observations to float32 (Gymnasium); the state stays float64.
  bool float32_observations = true;

  /// Every field with its key (the field name), a one-line description and its rule (positive
  /// lengths, masses, inertia, velocity limits and step; finite gravity; torque_noise_max >= 0;
  /// reset_low < reset_high).
  static const base::OptionSchema<AcrobotParams>& Schema();
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

/// Everything the registry's "acrobot" reads (the `[env]` keys of a config besides name,
/// backend and max_episode_steps; rkhs.make's keywords): the task's constants and settings
/// (AcrobotParams), and the integration settings, where 0, -1 and empty keep the backend's
/// default (analytic: one RK4 step, Gymnasium exactly; box2d: 10 sub-steps, 4 velocity and 0
/// position iterations per b2World::Step). The Box2D backend does not read `dynamics` (its
/// physics is Box2D's, not the book or nips equations).
struct AcrobotParameters : AcrobotParams {
  int substeps = 0;              ///< integration sub-steps per decision step; 0 the default
  std::string integrator;        ///< analytic: "rk4" (the only one) or empty
  int velocity_iterations = 0;   ///< box2d solver iterations per b2World::Step; 0 the default
  int position_iterations = -1;  ///< box2d; -1 the default

  /// AcrobotParams' fields (same keys) and the four integration settings above.
  static const base::OptionSchema<AcrobotParameters>& Schema();
};

struct EnvironmentEntry;  // rkhs/envs/registry.hpp
/// Acrobot's registry entry (both backends, AcrobotParameters, TimeLimit 500, threshold -100).
EnvironmentEntry AcrobotEntry();

/// ds/dt = (dtheta1, dtheta2, ddtheta1, ddtheta2) for a held torque (Gymnasium's `_dsdt`,
/// evaluated with its exact operation order, including cos(a - pi/2) for sin(a)).
Eigen::Vector4d AcrobotDerivatives(const AcrobotParams& p, const Eigen::Vector4d& s, double torque);
/// Total mechanical energy [J] (kinetic + potential, zero potential at the pivot's height) of
/// the two-link pendulum with the parameters' masses and inertias. Conserved with zero torque.
double AcrobotEnergy(const AcrobotParams& p, const Eigen::Vector4d& s);
/// Wraps x into [-pi, pi] by adding / subtracting 2 pi repeatedly (Gymnasium's `wrap`).
double AcrobotWrap(double x);

/// The Acrobot-v1 task: the Task part of ClassicControl (see classic_control.hpp for the role
/// of each member). State (theta1, theta2, dtheta1, dtheta2).
struct AcrobotTask {
  using Params = AcrobotParams;
  struct Box2dWorld;  // the pivot, the two links and their joints (src/envs/acrobot_box2d.cpp)

  static constexpr const char* kName = "acrobot";
  static constexpr const char* kGymnasiumId = "Acrobot-v1";  ///< Gymnasium's registration
  static constexpr int kObsDim = 6;
  static constexpr int kNumActions = 3;
  /// Gymnasium's registration of Acrobot-v1: TimeLimit(500) and the "solved" return -100.
  static constexpr int kMaxEpisodeSteps = 500;
  static constexpr double kRewardThreshold = -100.0;
  /// b2World::Step calls per 0.2 s decision step. Box2D caps a body's rotation at pi/2 per
  /// b2World::Step, and link 2's absolute speed reaches 4 pi + 9 pi = 40.8 rad/s, so at least
  /// 6 are needed; default 10 (0.02 s), the accuracy / speed trade-off measured in
  /// docs/environments.md (Box2D's velocity projection loses energy at a rate proportional to
  /// the step). With warm starting across the sub-steps, 4 velocity iterations lose ~0.5% of the
  /// energy per simulated second against ~0.4% for 8-20 (the rest is the scheme's own
  /// dissipation).
  static constexpr int kBox2dSubsteps = 10;

  /// [s] the decision step dt.
  static double TimeStep(const Params& p) { return p.dt; }
  /// obs bounds +-(1, 1, 1, 1, max_vel_1, max_vel_2), float32-rounded outward.
  static rl::EnvSpec Spec(const Params& p, const std::string& backend);
  /// U[reset_low, reset_high) per component, then rounded to float32 (as Gymnasium).
  static State4 ResetState(const Params& p, std::mt19937_64& rng);
  /// The torque of `action` (-1, 0, +1) [N m], plus U(-noise, noise) if torque_noise_max > 0.
  static double Control(const Params& p, int action, std::mt19937_64& rng);
  /// Wraps the angles into [-pi, pi] and clips the velocities once per decision step, after the
  /// integration (Gymnasium's order).
  static void AfterIntegration(const Params& p, State4& s);
  /// Terminated when -cos(theta1) - cos(theta1 + theta2) > 1 (strict); reward -1 per
  /// non-terminal step, 0 on the terminal one.
  static rl::StepOutcome Outcome(const Params& p, const State4& s);
  /// (cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2), unrounded.
  static void Observe(const Params& p, const State4& s, Eigen::Ref<Eigen::VectorXd> obs);
  /// AcrobotDerivatives, for Rk4Dynamics.
  static State4 Derivatives(const Params& p, const State4& s, double torque) {
    return AcrobotDerivatives(p, s, torque);
  }
  /// Box2D's maximum rotation per b2World::Step (pi/2) must bound link 2's largest absolute
  /// speed: (max_vel_1 + max_vel_2) * dt / substeps <= pi/2; "" if it does.
  static std::string CheckBox2d(const Params& p, int substeps);
};

/// The analytic backend: Gymnasium's "book" equations, one RK4 step of 0.2 s per decision step
/// (`substeps` for a finer integration of the same ODE).
using Acrobot = ClassicControl<AcrobotTask, Rk4Dynamics<AcrobotTask>>;
/// The Box2D backend (Box2dDynamics; the world is described at the top of this file).
using AcrobotBox2d = ClassicControl<AcrobotTask, Box2dDynamics<AcrobotTask>>;

RKHS_ENVS_EXTERN_CLASSIC_CONTROL(AcrobotTask, Rk4Dynamics);

}  // namespace rkhs::envs
