// The definitions of ClassicControl and of the analytic integrators (classic_control.hpp).
// Private: included only by the files that instantiate them (cartpole*.cpp, acrobot*.cpp), so
// that each instantiation is compiled once, next to its task's equations.
#pragma once

#include <string>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/envs/classic_control.hpp"

namespace rkhs::envs {

// ---- analytic integrators
// ------------------------------------------------------------------------

template <typename Task>
void EulerDynamics<Task>::Integrate(const typename Task::Params& p, const Options& options,
                                    State4& state, double control) {
  const double tau = Task::TimeStep(p);
  const double h = options.substeps == 1 ? tau : tau / options.substeps;
  // (q0, q0_dot, q1, q1_dot) = (x, x_dot, theta, theta_dot) for CartPole.
  double x = state(0), x_dot = state(1), theta = state(2), theta_dot = state(3);
  for (int k = 0; k < options.substeps; ++k) {
    const Eigen::Vector2d acc = Task::Accelerations(p, State4(x, x_dot, theta, theta_dot), control);
    if (options.integrator == EulerScheme::kExplicit) {
      x = x + h * x_dot;
      x_dot = x_dot + h * acc(0);
      theta = theta + h * theta_dot;
      theta_dot = theta_dot + h * acc(1);
    } else {
      x_dot = x_dot + h * acc(0);
      x = x + h * x_dot;
      theta_dot = theta_dot + h * acc(1);
      theta = theta + h * theta_dot;
    }
  }
  state = State4(x, x_dot, theta, theta_dot);
}

template <typename Task>
void Rk4Dynamics<Task>::Integrate(const typename Task::Params& p, const Options& options,
                                  State4& state, double control) {
  // Gymnasium's rk4 over t = [0, dt]: dt = t[1] - t[0], dt2 = dt / 2; here `substeps` such steps.
  const double step = Task::TimeStep(p);
  const double dt = options.substeps == 1 ? step : step / options.substeps;
  const double dt2 = dt / 2.0;
  const double dt6 = dt / 6.0;
  State4 y = state;
  for (int k = 0; k < options.substeps; ++k) {
    const State4 k1 = Task::Derivatives(p, y, control);
    const State4 k2 = Task::Derivatives(p, y + dt2 * k1, control);
    const State4 k3 = Task::Derivatives(p, y + dt2 * k2, control);
    const State4 k4 = Task::Derivatives(p, y + dt * k3, control);
    y = y + dt6 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  state = y;
}

// ---- the environment
// -----------------------------------------------------------------------------

namespace internal {
// The options, or rkhs::Error "cartpole (box2d): <why>" if they are invalid.
template <typename Task, typename Dynamics>
typename ClassicControl<Task, Dynamics>::Options Validated(
    typename ClassicControl<Task, Dynamics>::Options options) {
  std::string why;
  if (!options.IsValid(&why)) {
    throw Error(std::string(Task::kName) + " (" + Dynamics::kBackend + "): " + why);
  }
  return options;
}
}  // namespace internal

template <typename Task, typename Dynamics>
bool ClassicControl<Task, Dynamics>::Options::IsValid(std::string* why) const {
  if (!Params::Schema().Validate(params, why)) return false;
  const typename Dynamics::Options& dynamics = *this;
  if (!Dynamics::Options::Schema().Validate(dynamics, why)) return false;
  const std::string conflict = Dynamics::Check(params, dynamics);
  return conflict.empty() ? true : base::Fail(why, conflict);
}

template <typename Task, typename Dynamics>
ClassicControl<Task, Dynamics>::ClassicControl(Options options)
    : options_(internal::Validated<Task, Dynamics>(std::move(options))),
      spec_(Task::Spec(options_.params, Dynamics::kBackend)),
      dynamics_(options_.params, options_),
      rng_(base::MakeGenerator(0)) {}

template <typename Task, typename Dynamics>
Eigen::VectorXd ClassicControl<Task, Dynamics>::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

template <typename Task, typename Dynamics>
Eigen::VectorXd ClassicControl<Task, Dynamics>::Reset() {
  state_ = Task::ResetState(options_.params, rng_);
  ready_ = true;
  terminated_ = false;
  return Observation();
}

template <typename Task, typename Dynamics>
Eigen::VectorXd ClassicControl<Task, Dynamics>::ResetInRange(std::optional<std::uint64_t> seed,
                                                             double low, double high) {
  rl::CheckResetRange(low, high);
  if (seed) rng_ = base::MakeGenerator(*seed);
  Params p = options_.params;
  p.reset_low = low;
  p.reset_high = high;
  state_ = Task::ResetState(p, rng_);
  ready_ = true;
  terminated_ = false;
  return Observation();
}

template <typename Task, typename Dynamics>
void ClassicControl<Task, Dynamics>::TransferState(base::StateArchive& ar) {
  Eigen::VectorXd state = state_;
  ar.Field("classic.state", state);
  ar.Field("classic.rng", rng_);
  ar.Field("classic.ready", ready_);
  ar.Field("classic.terminated", terminated_);
  if (ar.loading()) {
    if (state.size() != 4)
      throw Error(ar.source() + ": classic.state has " + std::to_string(state.size()) +
                  " entries: must have 4");
    state_ = state;
  }
}

template <typename Task, typename Dynamics>
void ClassicControl<Task, Dynamics>::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 4, "state");
  state_ = state;
  ready_ = true;
  terminated_ = false;
}

template <typename Task, typename Dynamics>
void ClassicControl<Task, Dynamics>::WriteObservation(Eigen::Ref<Eigen::VectorXd> obs) const {
  Task::Observe(options_.params, state_, obs);
  if (options_.params.float32_observations) obs = obs.unaryExpr(&rl::RoundToFloat32);
}

template <typename Task, typename Dynamics>
Eigen::VectorXd ClassicControl<Task, Dynamics>::Observation() const {
  Eigen::VectorXd obs(Task::kObsDim);
  WriteObservation(obs);
  return obs;
}

template <typename Task, typename Dynamics>
std::unique_ptr<rl::Environment> ClassicControl<Task, Dynamics>::Clone() const {
  return std::make_unique<ClassicControl>(*this);
}

template <typename Task, typename Dynamics>
void ClassicControl<Task, Dynamics>::CheckCanStep(int action) const {
  rl::CheckAction(action, Task::kNumActions);
  if (!ready_) throw Error(std::string(Task::kName) + ": Step before Reset");
  if (terminated_)
    throw Error(std::string(Task::kName) + ": Step after a terminal step; call Reset");
}

template <typename Task, typename Dynamics>
rl::StepOutcome ClassicControl<Task, Dynamics>::Advance(int action) {
  CheckCanStep(action);
  const Params& p = options_.params;
  const double control = Task::Control(p, action, rng_);
  dynamics_.Integrate(p, options_, state_, control);
  Task::AfterIntegration(p, state_);
  rl::StepOutcome out = Task::Outcome(p, state_);
  // A state that left the numbers (a Box2D world started at 1e308 overflows to NaN) ends the
  // episode: NaN compares false with every threshold and would otherwise run forever.
  if (!state_.allFinite()) out.terminated = true;
  terminated_ = out.terminated;
  return out;
}

template <typename Task, typename Dynamics>
rl::StepOutcome ClassicControl<Task, Dynamics>::StepInto(int action,
                                                         Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != Task::kObsDim) {
    throw Error(FieldValue("obs size", obs.size()) + ": must be " + std::to_string(Task::kObsDim));
  }
  const rl::StepOutcome out = Advance(action);
  WriteObservation(obs);
  return out;
}

}  // namespace rkhs::envs
