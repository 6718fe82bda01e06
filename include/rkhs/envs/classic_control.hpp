// rkhs/envs/classic_control.hpp — the one classic-control environment: a Task (what the problem
// is) combined with a Dynamics (how its physics is integrated), implementing rl::Environment
// once for CartPole and Acrobot on every backend (cartpole.hpp, acrobot.hpp).
//
//   Task      the problem: its Params struct (Gymnasium's constants and task settings), the
//             spec, the reset draw, the control of an action (a force or torque, possibly noisy),
//             what happens once per decision step after the integration (Acrobot's angle
//             wrapping and velocity clipping), the outcome (reward, termination) of a new state,
//             the observation, and the equations of motion the analytic integrators read.
//   Dynamics  the integration of one decision step of Task::TimeStep(params) seconds with the
//             control held: EulerDynamics (explicit or semi-implicit Euler, Gymnasium's
//             CartPole schemes), Rk4Dynamics (classical RK4, Gymnasium's Acrobot scheme) and
//             Box2dDynamics (a Box2D 2.4 world that the task builds; Box2D stays private to
//             src/envs).
//
// ClassicControl<Task, Dynamics> owns the episode bookkeeping (a Reset or SetState must come
// before the first step; no step after a terminal one), the argument checks, the float32
// rounding of observations, the generator and Clone, and the fast Advance path the benchmarks
// use. Every state has four float64 components; the Dynamics sees only (params, options, state,
// control), so a decision step is a function of the state, the action and (for noisy controls)
// the environment's generator: Clone and SetState are exact.
//
// The four instantiations are compiled once, in src/envs (explicit instantiation); other
// translation units only declare them (RKHS_ENVS_EXTERN_CLASSIC_CONTROL at the end of this
// file, used by each task's header).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <random>

#include <string>
#include "rkhs/envs/limits.hpp"

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

/// The state of every classic-control task (four float64 numbers; see each task for the layout).
using State4 = Eigen::Vector4d;

// ---- Dynamics
// ------------------------------------------------------------------------------------

/// The two Euler schemes of Gymnasium's CartPole (`kinematics_integrator`).
enum class EulerScheme {
  kExplicit,      ///< "euler": positions advance with the old velocities (Gymnasium's default)
  kSemiImplicit,  ///< "semi-implicit": velocities first, then positions with the new velocities
};
constexpr auto EnumNamesOf(EulerScheme) {
  return base::EnumTable<EulerScheme, 2>{
      "integrator",
      {{{EulerScheme::kExplicit, "euler"}, {EulerScheme::kSemiImplicit, "semi-implicit"}}}};
}

/// Euler integration of a mechanical system whose state is (q0, q0_dot, q1, q1_dot): the task
/// provides `Eigen::Vector2d Task::Accelerations(params, state, control)` = (q0_ddot, q1_ddot).
template <typename Task>
class EulerDynamics {
 public:
  static constexpr const char* kBackend = "analytic";
  struct Options {
    /// Gymnasium's default explicit Euler reproduces CartPole-v1 to round-off.
    EulerScheme integrator = EulerScheme::kExplicit;
    /// Sub-steps of TimeStep / substeps per decision step, the control held. 1 = Gymnasium.
    int substeps = 1;

    static const base::OptionSchema<Options>& Schema() {
      static const auto schema =
          base::OptionSchema<Options>()
              .Add("integrator", &Options::integrator,
                   "euler (Gymnasium's explicit Euler) or semi-implicit (velocities first)")
              .Add("substeps", &Options::substeps, "integration sub-steps per decision step",
                   base::InRange(1, limits::kSubsteps));
      return schema;
    }
  };

  EulerDynamics(const typename Task::Params&, const Options&) {}
  /// No constraint between the options and the task's parameters.
  static std::string Check(const typename Task::Params&, const Options&) { return {}; }
  /// Advances `state` by one decision step with `control` held.
  void Integrate(const typename Task::Params& params, const Options& options, State4& state,
                 double control);
};

/// Classical 4th-order Runge-Kutta on ds/dt = Task::Derivatives(params, state, control)
/// (Gymnasium's `rk4` over [0, dt]; `substeps` such steps of dt / substeps).
template <typename Task>
class Rk4Dynamics {
 public:
  static constexpr const char* kBackend = "analytic";
  struct Options {
    /// RK4 steps per decision step. 1 = Gymnasium exactly; 50-200 integrate the ODE to ~1e-8
    /// over a step (comparisons with the Box2D backend, energy checks).
    int substeps = 1;

    static const base::OptionSchema<Options>& Schema() {
      static const auto schema = base::OptionSchema<Options>().Add(
          "substeps", &Options::substeps, "RK4 steps per decision step",
          base::InRange(1, limits::kSubsteps));
      return schema;
    }
  };

  Rk4Dynamics(const typename Task::Params&, const Options&) {}
  static std::string Check(const typename Task::Params&, const Options&) { return {}; }
  void Integrate(const typename Task::Params& params, const Options& options, State4& state,
                 double control);
};

/// A Box2D 2.4 world built by the task (`Task::Box2dWorld`, defined in src/envs): the reduced
/// state is the source of truth. Every decision step places the bodies exactly on the joints'
/// constraint manifold from the state, runs `substeps` b2World::Step calls with the control
/// applied during each, and reads the state back (float values, stored as double). Joint
/// impulses restart from zero at each decision step and are warm-started across its sub-steps,
/// so no hidden state is carried between steps. A copy builds a fresh world.
template <typename Task>
class Box2dDynamics {
 public:
  static constexpr const char* kBackend = "box2d";
  struct Options {
    /// b2World::Step calls per decision step (the task's default, see its header).
    int substeps = Task::kBox2dSubsteps;
    /// Solver iterations per b2World::Step. Defaults 4 / 0: more change the trajectory by less
    /// than the discretisation error and cost time (docs/environments.md); position correction
    /// is not needed because the bodies are re-placed on the joints every decision step.
    int velocity_iterations = 4;
    int position_iterations = 0;

    static const base::OptionSchema<Options>& Schema() {
      static const auto schema =
          base::OptionSchema<Options>()
              .Add("substeps", &Options::substeps, "b2World::Step calls per decision step",
                   base::InRange(1, limits::kSubsteps))
              .Add("velocity_iterations", &Options::velocity_iterations,
                   "Box2D velocity solver iterations per b2World::Step",
                   base::InRange(1, limits::kSolverIterations))
              .Add("position_iterations", &Options::position_iterations,
                   "Box2D position solver iterations per b2World::Step",
                   base::InRange(0, limits::kSolverIterations));
      return schema;
    }
  };

  Box2dDynamics(const typename Task::Params& params, const Options& options);
  Box2dDynamics(const Box2dDynamics& other);
  Box2dDynamics& operator=(const Box2dDynamics& other);
  Box2dDynamics(Box2dDynamics&&) noexcept;
  Box2dDynamics& operator=(Box2dDynamics&&) noexcept;
  ~Box2dDynamics();

  /// The task's constraint between its parameters and the Box2D options ("" if none is
  /// violated), e.g. Box2D's maximum rotation per b2World::Step for Acrobot.
  static std::string Check(const typename Task::Params& params, const Options& options);
  void Integrate(const typename Task::Params& params, const Options& options, State4& state,
                 double control);

 private:
  std::unique_ptr<typename Task::Box2dWorld> world_;
};

// ---- the environment
// -----------------------------------------------------------------------------

/// One classic-control environment: Task and Dynamics as described at the top of this file.
template <typename Task, typename Dynamics>
class ClassicControl final : public rl::Environment {
 public:
  using TaskType = Task;
  using DynamicsType = Dynamics;
  using Params = typename Task::Params;
  /// The dynamics' options (substeps, integrator or solver iterations) and the task's
  /// parameters.
  struct Options : Dynamics::Options {
    Params params;
    /// Params and dynamics options each valid, and compatible with each other.
    bool IsValid(std::string* why) const;
  };

  ClassicControl() : ClassicControl(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit ClassicControl(Options options);

  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return state_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;
  /// The state, the generator and the episode flags ("classic.state", "classic.rng",
  /// "classic.ready", "classic.terminated"); the dynamics carry nothing between steps.
  void TransferState(base::StateArchive& ar) override;
  /// Task::ResetState with the parameters' reset range replaced by [low, high).
  Eigen::VectorXd ResetInRange(std::optional<std::uint64_t> seed, double low, double high) override;

  /// Fast path for benchmarks and vectorised callers: advances the state (no observation
  /// copy) and returns the reward and the termination flag. Same checks as StepInto.
  rl::StepOutcome Advance(int action);
  /// The float64 state (see the task for its layout).
  const State4& raw_state() const { return state_; }
  const Options& options() const { return options_; }

 private:
  void CheckCanStep(int action) const;
  void WriteObservation(Eigen::Ref<Eigen::VectorXd> obs) const;

  Options options_;
  rl::EnvSpec spec_;
  Dynamics dynamics_;
  std::mt19937_64 rng_;
  State4 state_ = State4::Zero();
  bool ready_ = false;       // a Reset / SetState happened
  bool terminated_ = false;  // the last step was terminal
};

}  // namespace rkhs::envs

/// Declares (extern template, inside namespace rkhs::envs) the explicit instantiations of task
/// Task's two backends, compiled once in src/envs: ClassicControl with the analytic dynamics
/// template Analytic (EulerDynamics or Rk4Dynamics) and with Box2dDynamics.
#define RKHS_ENVS_EXTERN_CLASSIC_CONTROL(Task, Analytic)      \
  extern template class Analytic<Task>;                       \
  extern template class Box2dDynamics<Task>;                  \
  extern template class ClassicControl<Task, Analytic<Task>>; \
  extern template class ClassicControl<Task, Box2dDynamics<Task>>
