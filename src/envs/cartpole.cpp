// CartPole-v1: the shared spec and parameter checks, and the analytic backend (Gymnasium's
// equations; explicit Euler by default).
#include "rkhs/envs/cartpole.hpp"

#include <cmath>
#include <limits>

#include "internal.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

using internal::Fail;
using internal::Float32Above;

double internal::Float32Above(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return static_cast<double>(f);
}

rl::StepOutcome internal::CartPoleOutcome(const CartPoleParams& p, const Eigen::Vector4d& state) {
  const double x = state(0), theta = state(2);
  rl::StepOutcome out;
  out.terminated = x < -p.x_threshold || x > p.x_threshold || theta < -p.theta_threshold_radians ||
                   theta > p.theta_threshold_radians;
  if (p.sutton_barto_reward) {
    out.reward = out.terminated ? -1.0 : 0.0;
  } else {
    out.reward = 1.0;  // also on the terminating step
  }
  return out;
}

bool CartPoleParams::IsValid(std::string* why) const {
  const auto positive = [&](double v, const char* field) {
    return std::isfinite(v) && v > 0.0 ? true : Fail(why, FieldValue(field, v) + ": must be > 0");
  };
  if (!positive(masscart, "masscart") || !positive(masspole, "masspole") ||
      !positive(length, "length") || !positive(tau, "tau") ||
      !positive(x_threshold, "x_threshold") ||
      !positive(theta_threshold_radians, "theta_threshold_radians")) {
    return false;
  }
  if (!std::isfinite(gravity)) return Fail(why, FieldValue("gravity", gravity) + ": not finite");
  if (!std::isfinite(force_mag)) {
    return Fail(why, FieldValue("force_mag", force_mag) + ": not finite");
  }
  if (!(reset_low < reset_high) || !std::isfinite(reset_low) || !std::isfinite(reset_high)) {
    return Fail(why, FieldValue("reset_low", reset_low) + ", " +
                         FieldValue("reset_high", reset_high) + ": need low < high, finite");
  }
  return true;
}

rl::EnvSpec CartPoleSpec(const CartPoleParams& params, const std::string& backend) {
  rl::EnvSpec spec;
  spec.name = "cartpole";
  spec.backend = backend;
  spec.obs_dim = 4;
  spec.state_dim = 4;
  spec.num_actions = 2;
  spec.state_names = {"x", "x_dot", "theta", "theta_dot"};
  spec.dt = params.tau;
  const double inf = std::numeric_limits<double>::infinity();
  // Gymnasium: high = [2 x_threshold, inf, 2 theta_threshold, inf] as float32.
  const double x_bound = Float32Above(2 * params.x_threshold);
  const double theta_bound = Float32Above(2 * params.theta_threshold_radians);
  spec.obs_high = Eigen::Vector4d(x_bound, inf, theta_bound, inf);
  spec.obs_low = -spec.obs_high;
  spec.reward_threshold = 475.0;
  return spec;
}

CartPoleAccelerations CartPoleDynamics(const CartPoleParams& p, double theta, double theta_dot,
                                       double force) {
  // Gymnasium's operation order (total_mass, polemass_length computed as it does).
  const double total_mass = p.masspole + p.masscart;
  const double polemass_length = p.masspole * p.length;
  const double costheta = std::cos(theta);
  const double sintheta = std::sin(theta);
  const double temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
  const double thetaacc = (p.gravity * sintheta - costheta * temp) /
                          (p.length * (4.0 / 3.0 - p.masspole * costheta * costheta / total_mass));
  const double xacc = temp - polemass_length * thetaacc * costheta / total_mass;
  return {xacc, thetaacc};
}

bool CartPole::Options::IsValid(std::string* why) const {
  if (!params.IsValid(why)) return false;
  if (substeps < 1) return Fail(why, FieldValue("substeps", substeps) + ": must be >= 1");
  return true;
}

CartPole::CartPole(Options options) : options_(std::move(options)), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("CartPole: " + why);
  spec_ = CartPoleSpec(options_.params, "analytic");
}

Eigen::VectorXd CartPole::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd CartPole::Reset() {
  for (int i = 0; i < 4; ++i) {
    state_(i) = base::UniformReal(rng_, options_.params.reset_low, options_.params.reset_high);
  }
  ready_ = true;
  terminated_ = false;
  return Observation();
}

void CartPole::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 4, "state");
  state_ = state;
  ready_ = true;
  terminated_ = false;
}

Eigen::VectorXd CartPole::Observation() const {
  Eigen::VectorXd obs = state_;
  if (options_.params.float32_observations) obs = obs.unaryExpr(&rl::RoundToFloat32);
  return obs;
}

std::unique_ptr<rl::Environment> CartPole::Clone() const { return std::make_unique<CartPole>(*this); }

void CartPole::CheckCanStep(int action) const {
  rl::CheckAction(action, 2);
  if (!ready_) throw Error("cartpole: Step before Reset");
  if (terminated_) throw Error("cartpole: Step after a terminal step; call Reset");
}

rl::StepOutcome CartPole::Advance(int action) {
  CheckCanStep(action);
  const CartPoleParams& p = options_.params;
  const double force = action == 1 ? p.force_mag : -p.force_mag;
  const double h = options_.substeps == 1 ? p.tau : p.tau / options_.substeps;
  double x = state_(0), x_dot = state_(1), theta = state_(2), theta_dot = state_(3);
  for (int k = 0; k < options_.substeps; ++k) {
    const CartPoleAccelerations acc = CartPoleDynamics(p, theta, theta_dot, force);
    if (options_.integrator == Integrator::kEuler) {
      x = x + h * x_dot;
      x_dot = x_dot + h * acc.x_acc;
      theta = theta + h * theta_dot;
      theta_dot = theta_dot + h * acc.theta_acc;
    } else {
      x_dot = x_dot + h * acc.x_acc;
      x = x + h * x_dot;
      theta_dot = theta_dot + h * acc.theta_acc;
      theta = theta + h * theta_dot;
    }
  }
  state_ = Eigen::Vector4d(x, x_dot, theta, theta_dot);
  return Finish();
}

rl::StepOutcome CartPole::Finish() {
  const rl::StepOutcome out = internal::CartPoleOutcome(options_.params, state_);
  terminated_ = out.terminated;
  return out;
}

rl::StepOutcome CartPole::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != 4) throw Error(FieldValue("obs size", obs.size()) + ": must be 4");
  const rl::StepOutcome out = Advance(action);
  if (options_.params.float32_observations) {
    obs = state_.unaryExpr(&rl::RoundToFloat32);
  } else {
    obs = state_;
  }
  return out;
}

}  // namespace rkhs::envs
