// CartPole-v1: the task (spec, parameter schema, reset, outcome, observation, equations) and the
// analytic backend (Gymnasium's equations; explicit Euler by default).
#include "rkhs/envs/cartpole.hpp"

#include <cmath>
#include <limits>

#include "classic_control_impl.hpp"
#include "classic_entry.hpp"
#include "internal.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

using internal::ClassicBackend;
using internal::Float32Above;

double internal::Float32Above(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return static_cast<double>(f);
}

const base::OptionSchema<CartPoleParams>& CartPoleParams::Schema() {
  using P = CartPoleParams;
  const auto positive = base::FiniteAbove(0.0);
  static const auto schema = internal::AddResetAndObservationFields(
      base::OptionSchema<P>()
          .Add("gravity", &P::gravity, "[m/s^2] gravitational acceleration", base::Finite())
          .Add("masscart", &P::masscart, "[kg] mass of the cart", positive)
          .Add("masspole", &P::masspole, "[kg] mass of the pole", positive)
          .Add("length_half_pole", &P::length, "[m] half the pole's length (Gymnasium's length)",
               positive)
          .Add("force_mag", &P::force_mag, "[N] magnitude of the push of either action",
               base::Finite())
          .Add("tau", &P::tau, "[s] one decision step", positive)
          .Add("x_threshold", &P::x_threshold, "[m] the episode terminates when |x| exceeds it",
               positive)
          .Add("theta_threshold_radians", &P::theta_threshold_radians,
               "[rad] the episode terminates when |theta| exceeds it (12 degrees)", positive)
          .Add("sutton_barto_reward", &P::sutton_barto_reward,
               "Sutton & Barto's reward: 0 per step, -1 on termination (instead of +1 per step)"));
  return schema;
}

rl::EnvSpec CartPoleTask::Spec(const Params& params, const std::string& backend) {
  rl::EnvSpec spec = internal::ClassicSpec<CartPoleTask>(
      backend, {"x", "x_dot", "theta", "theta_dot"}, params.tau);
  const double inf = std::numeric_limits<double>::infinity();
  // Gymnasium: high = [2 x_threshold, inf, 2 theta_threshold, inf] as float32.
  const double x_bound = Float32Above(2 * params.x_threshold);
  const double theta_bound = Float32Above(2 * params.theta_threshold_radians);
  spec.obs_high = Eigen::Vector4d(x_bound, inf, theta_bound, inf);
  spec.obs_low = -spec.obs_high;
  spec.observation_is_state = true;
  return spec;
}

State4 CartPoleTask::ResetState(const Params& p, std::mt19937_64& rng) {
  State4 s;
  for (int i = 0; i < 4; ++i) s(i) = base::UniformReal(rng, p.reset_low, p.reset_high);
  return s;
}

double CartPoleTask::Control(const Params& p, int action, std::mt19937_64&) {
  return action == 1 ? p.force_mag : -p.force_mag;
}

rl::StepOutcome CartPoleTask::Outcome(const Params& p, const State4& state) {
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

void CartPoleTask::Observe(const Params&, const State4& s, Eigen::Ref<Eigen::VectorXd> obs) {
  obs = s;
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

Eigen::Vector2d CartPoleTask::Accelerations(const Params& p, const State4& s, double force) {
  const CartPoleAccelerations acc = CartPoleDynamics(p, s(2), s(3), force);
  return Eigen::Vector2d(acc.x_acc, acc.theta_acc);
}

std::string CartPoleTask::CheckBox2d(const Params&, int) { return {}; }

const base::OptionSchema<CartPoleParameters>& CartPoleParameters::Schema() {
  static const auto schema = internal::ClassicParametersSchema<CartPoleParameters>(
      CartPoleParams::Schema(), "analytic integrator: euler or semi-implicit; empty the default");
  return schema;
}

EnvironmentEntry CartPoleEntry() {
  return internal::ClassicEntry<CartPoleTask, CartPoleParameters>(
      "CartPole-v1 (Barto, Sutton & Anderson 1983): push a cart left or right to keep a pole "
      "upright",
      {ClassicBackend<CartPole, CartPoleParameters>(
           "Gymnasium's equations, explicit (or semi-implicit) Euler"),
       ClassicBackend<CartPoleBox2d, CartPoleParameters>(
           "Box2D 2.4: a cart on a prismatic joint, a uniform-rod pole on a revolute joint")});
}

template class EulerDynamics<CartPoleTask>;
template class ClassicControl<CartPoleTask, EulerDynamics<CartPoleTask>>;

}  // namespace rkhs::envs
