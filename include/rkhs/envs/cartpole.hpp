// rkhs/envs/cartpole.hpp — CartPole-v1 (Barto, Sutton & Anderson 1983, "Neuronlike adaptive
// elements that can solve difficult learning control problems"; Gymnasium's CartPole-v1, see
// docs/environments.md, "Constants"): the task CartPoleTask, combined with two dynamics by
// ClassicControl (classic_control.hpp):
//
//   CartPole       analytic: Gymnasium's equations of motion and integrator, float64 state.
//                  With the default explicit Euler and one sub-step it reproduces Gymnasium's
//                  dynamics to round-off; "semi-implicit" is Gymnasium's alternative scheme.
//   CartPoleBox2d  Box2D 2.4: a cart body (mass 1.0) on a frictionless prismatic joint along x,
//                  a pole (uniform rod of length 2 l = 1.0, mass 0.1, I = m (2l)^2 / 12 about
//                  its centre) on a frictionless revolute joint at its lower end, at the cart's
//                  centre; gravity 9.8; the force +-10 N acts on the cart's centre during every
//                  sub-step. Box2D integrates semi-implicitly in float.
//
// State s = (x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]); theta = 0 is upright and
// positive theta leans toward +x. Action 0 pushes with -F, action 1 with +F. Reward +1 on every
// step including the terminating one (or Sutton & Barto's 0 / -1 on termination). The episode
// terminates when |x| > 2.4 or |theta| > 12 degrees (strict, on the new state). Reset draws each
// component U[-0.05, 0.05). Observation = state (rounded to float32 by default). Declared
// bounds: x +-4.8, theta +-24 degrees, velocities +-inf (float32-rounded outward).
#pragma once

#include <Eigen/Dense>
#include <numbers>
#include <random>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/envs/classic_control.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

/// Physical constants and task settings, with Gymnasium CartPole-v1's defaults.
struct CartPoleParams {
  double gravity = 9.8;      ///< [m/s^2]
  double masscart = 1.0;     ///< [kg]
  double masspole = 0.1;     ///< [kg]
  double length = 0.5;       ///< [m] HALF the pole's length (Gymnasium's "length")
  double force_mag = 10.0;   ///< [N] magnitude F of the push
  double tau = 0.02;         ///< [s] one decision step
  double x_threshold = 2.4;  ///< [m] terminate when |x| > this
  /// [rad] terminate when |theta| > this: 12 degrees = 12 * 2 pi / 360, as Gymnasium writes it.
  double theta_threshold_radians = 12 * 2 * std::numbers::pi / 360;
  double reset_low = -0.05;  ///< initial state ~ U[reset_low, reset_high) per component
  double reset_high = 0.05;
  /// Sutton & Barto's reward: 0 per step and -1 on termination (Gymnasium option).
  bool sutton_barto_reward = false;
  /// Round observations to float32 (Gymnasium); the state itself stays float64.
  bool float32_observations = true;

  /// Every field with its key (the field name; `length_half_pole` for `length`), a one-line
  /// description and its rule (positive masses, lengths, step and thresholds; finite gravity and
  /// force; reset_low < reset_high).
  static const base::OptionSchema<CartPoleParams>& Schema();
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

/// Everything the registry's "cartpole" reads (the `[env]` keys of a config besides name,
/// backend and max_episode_steps; rkhs.make's keywords): the task's constants and settings
/// (CartPoleParams), and the integration settings, where 0, -1 and empty keep the backend's
/// default (analytic: explicit Euler, 1 sub-step, Gymnasium exactly; box2d: 1 sub-step, 4
/// velocity and 0 position iterations per b2World::Step).
struct CartPoleParameters : CartPoleParams {
  int substeps = 0;              ///< integration sub-steps per decision step; 0 the default
  std::string integrator;        ///< analytic: "euler" or "semi-implicit"; empty euler
  int velocity_iterations = 0;   ///< box2d solver iterations per b2World::Step; 0 the default
  int position_iterations = -1;  ///< box2d; -1 the default

  /// CartPoleParams' fields (same keys) and the four integration settings above.
  static const base::OptionSchema<CartPoleParameters>& Schema();
};

struct EnvironmentEntry;  // rkhs/envs/registry.hpp
/// CartPole's registry entry (both backends, CartPoleParameters, TimeLimit 500, threshold 475).
EnvironmentEntry CartPoleEntry();

/// Right-hand side of the CartPole ODE (the frictionless equations Gymnasium uses; Florian 2007,
/// "Correct equations for the dynamics of the cart-pole system", without friction).
struct CartPoleAccelerations {
  double x_acc;      ///< [m/s^2]
  double theta_acc;  ///< [rad/s^2]
};
CartPoleAccelerations CartPoleDynamics(const CartPoleParams& p, double theta, double theta_dot,
                                       double force);

/// The CartPole-v1 task: the Task part of ClassicControl (see classic_control.hpp for the role
/// of each member). State (x, x_dot, theta, theta_dot); the observation is the state.
struct CartPoleTask {
  using Params = CartPoleParams;
  struct Box2dWorld;  // the cart, the pole and their joints (src/envs/cartpole_box2d.cpp)

  static constexpr const char* kName = "cartpole";
  static constexpr const char* kGymnasiumId = "CartPole-v1";  ///< Gymnasium's registration
  static constexpr int kObsDim = 4;
  static constexpr int kNumActions = 2;
  /// Gymnasium's registration of CartPole-v1: TimeLimit(500) and the "solved" return 475.
  static constexpr int kMaxEpisodeSteps = 500;
  static constexpr double kRewardThreshold = 475.0;
  /// b2World::Step calls per 0.02 s decision step. Default 1: the error against the
  /// semi-implicit analytic twin is dominated by Box2D's velocity-level joint projection (first
  /// order in the step), ~1e-3 over ten steps (docs/environments.md); 2 halves it at twice the
  /// cost.
  static constexpr int kBox2dSubsteps = 1;

  /// [s] the decision step tau.
  static double TimeStep(const Params& p) { return p.tau; }
  /// obs bounds +-(2 x_threshold, inf, 2 theta_threshold, inf) float32-rounded outward.
  static rl::EnvSpec Spec(const Params& p, const std::string& backend);
  /// Each component ~ U[reset_low, reset_high).
  static State4 ResetState(const Params& p, std::mt19937_64& rng);
  /// Action 0 pushes with -force_mag, action 1 with +force_mag [N].
  static double Control(const Params& p, int action, std::mt19937_64& rng);
  static void AfterIntegration(const Params&, State4&) {}
  /// Terminated when |x| > x_threshold or |theta| > theta_threshold (strict); reward +1 on every
  /// step including the terminating one (or Sutton & Barto's 0 / -1).
  static rl::StepOutcome Outcome(const Params& p, const State4& s);
  /// The state (unrounded; ClassicControl rounds to float32 if asked).
  static void Observe(const Params& p, const State4& s, Eigen::Ref<Eigen::VectorXd> obs);
  /// (x_acc, theta_acc) of CartPoleDynamics, for EulerDynamics.
  static Eigen::Vector2d Accelerations(const Params& p, const State4& s, double force);
  /// No constraint between the parameters and the Box2D sub-steps: "".
  static std::string CheckBox2d(const Params& p, int substeps);
};

/// The analytic backend: Gymnasium's equations with explicit Euler (or semi-implicit Euler,
/// `integrator`), `substeps` sub-steps per decision step.
using CartPole = ClassicControl<CartPoleTask, EulerDynamics<CartPoleTask>>;
/// The Box2D backend (Box2dDynamics; the world is described at the top of this file).
using CartPoleBox2d = ClassicControl<CartPoleTask, Box2dDynamics<CartPoleTask>>;

RKHS_ENVS_EXTERN_CLASSIC_CONTROL(CartPoleTask, EulerDynamics);

}  // namespace rkhs::envs
