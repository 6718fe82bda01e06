// rkhs/cartpole.hpp — CartPole-v1 (Barto, Sutton & Anderson 1983, "Neuronlike adaptive elements
// that can solve difficult learning control problems"; Gymnasium's CartPole-v1, see
// ../shared/envs-spec.md), with two backends:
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
#include <memory>
#include <numbers>
#include <random>
#include <string>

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

  bool IsValid(std::string* why) const;
};

/// Right-hand side of the CartPole ODE (the frictionless equations Gymnasium uses; Florian 2007,
/// "Correct equations for the dynamics of the cart-pole system", without friction).
struct CartPoleAccelerations {
  double x_acc;      ///< [m/s^2]
  double theta_acc;  ///< [rad/s^2]
};
CartPoleAccelerations CartPoleDynamics(const CartPoleParams& p, double theta, double theta_dot,
                                       double force);

/// The analytic backend.
class CartPole final : public rl::Environment {
 public:
  enum class Integrator {
    kEuler,         ///< explicit Euler: positions advance with the old velocities (Gymnasium)
    kSemiImplicit,  ///< velocities first, then positions with the new velocities
  };
  struct Options {
    CartPoleParams params;
    Integrator integrator = Integrator::kEuler;  ///< Gymnasium's default
    /// Sub-steps of tau / substeps per decision step (the force is held). 1 = Gymnasium.
    int substeps = 1;
    bool IsValid(std::string* why) const;
  };

  CartPole() : CartPole(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit CartPole(Options options);

  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return state_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;

  /// Fast path for benchmarks and vectorised callers: advances the state (no observation
  /// copy) and returns the reward and the termination flag. Same checks as StepInto.
  rl::StepOutcome Advance(int action);
  /// The float64 state (x, x_dot, theta, theta_dot).
  const Eigen::Vector4d& raw_state() const { return state_; }
  const Options& options() const { return options_; }

 private:
  void CheckCanStep(int action) const;
  rl::StepOutcome Finish();

  Options options_;
  rl::EnvSpec spec_;
  std::mt19937_64 rng_;
  Eigen::Vector4d state_ = Eigen::Vector4d::Zero();
  bool ready_ = false;       // a Reset / SetState happened
  bool terminated_ = false;  // the last step was terminal
};

/// The Box2D backend. The reduced state (x, x_dot, theta, theta_dot) is the source of truth:
/// every decision step writes it into the two bodies (positions placed exactly on the joints'
/// constraint manifold), runs `substeps` b2World::Step calls and reads it back from the bodies
/// (float values, stored as double). Joint impulses restart from zero at every decision step
/// (warm starting only across its sub-steps), so the step is a function of the state and the
/// action alone: Clone and SetState are exact, and runs are deterministic.
class CartPoleBox2d final : public rl::Environment {
 public:
  struct Options {
    CartPoleParams params;
    /// b2World::Step calls per 0.02 s decision step. Default 1: the error against the
    /// semi-implicit analytic twin is dominated by Box2D's velocity-level joint projection
    /// (first order in the step), ~1e-3 over ten steps (docs/environments.md); 2 halves it at
    /// twice the cost.
    int substeps = 1;
    /// Solver iterations per b2World::Step. Defaults 4 / 0: more change the trajectory by less
    /// than the discretisation error above and cost time (docs/environments.md); position
    /// correction is not needed because the bodies are re-placed on the joints every decision
    /// step.
    int velocity_iterations = 4;
    int position_iterations = 0;
    bool IsValid(std::string* why) const;
  };

  CartPoleBox2d() : CartPoleBox2d(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit CartPoleBox2d(Options options);
  ~CartPoleBox2d() override;
  CartPoleBox2d(const CartPoleBox2d&) = delete;
  CartPoleBox2d& operator=(const CartPoleBox2d&) = delete;

  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return state_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;

  /// Fast path (see CartPole::Advance).
  rl::StepOutcome Advance(int action);
  const Eigen::Vector4d& raw_state() const { return state_; }
  const Options& options() const { return options_; }

 private:
  struct World;  // the b2World and its bodies (Box2D stays out of public headers)

  Options options_;
  rl::EnvSpec spec_;
  std::unique_ptr<World> world_;
  std::mt19937_64 rng_;
  Eigen::Vector4d state_ = Eigen::Vector4d::Zero();
  bool ready_ = false;
  bool terminated_ = false;
};

/// The spec shared by both backends ("cartpole", backend name).
rl::EnvSpec CartPoleSpec(const CartPoleParams& params, const std::string& backend);

}  // namespace rkhs::envs
