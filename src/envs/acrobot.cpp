// Acrobot-v1: the task (spec, parameter schema, reset, control, outcome, observation, equations)
// and the analytic backend (Gymnasium's "book"
// dynamics and its single RK4 step, evaluated in Gymnasium's operation order).
#include "rkhs/envs/acrobot.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "classic_control_impl.hpp"
#include "classic_entry.hpp"
#include "internal.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

namespace {
constexpr double kPi = std::numbers::pi;
}  // namespace

const base::OptionSchema<AcrobotParams>& AcrobotParams::Schema() {
  using P = AcrobotParams;
  const auto positive = base::FiniteAbove(0.0);
  static const auto schema = internal::AddResetAndObservationFields(
      base::OptionSchema<P>()
          .Add("link_length_1", &P::link_length_1, "[m] length of link 1", positive)
          .Add("link_length_2", &P::link_length_2, "[m] length of link 2", positive)
          .Add("link_mass_1", &P::link_mass_1, "[kg] mass of link 1", positive)
          .Add("link_mass_2", &P::link_mass_2, "[kg] mass of link 2", positive)
          .Add("link_com_pos_1", &P::link_com_pos_1, "[m] pivot to link 1's centre of mass",
               positive)
          .Add("link_com_pos_2", &P::link_com_pos_2, "[m] elbow to link 2's centre of mass",
               positive)
          .Add("link_moi", &P::link_moi, "[kg m^2] moment of inertia of each link about its centre",
               positive)
          .Add("gravity", &P::gravity, "[m/s^2] gravitational acceleration", base::Finite())
          .Add("max_vel_1", &P::max_vel_1, "[rad/s] |dtheta1| is clipped to this", positive)
          .Add("max_vel_2", &P::max_vel_2, "[rad/s] |dtheta2| is clipped to this", positive)
          .Add("dt", &P::dt, "[s] one decision step", positive)
          .Add("torque_noise_max", &P::torque_noise_max,
               "[N m] uniform noise U(-n, n) added to every torque", base::FiniteAtLeast(0.0))
          .Add("dynamics", &P::dynamics, "equations of motion: book (Sutton & Barto) or nips"));
  return schema;
}

rl::EnvSpec AcrobotTask::Spec(const Params& params, const std::string& backend) {
  rl::EnvSpec spec = internal::ClassicSpec<AcrobotTask>(
      backend, {"theta1", "theta2", "dtheta1", "dtheta2"}, params.dt);
  spec.obs_high.resize(6);
  spec.obs_high << 1.0, 1.0, 1.0, 1.0, internal::Float32Above(params.max_vel_1),
      internal::Float32Above(params.max_vel_2);
  spec.obs_low = -spec.obs_high;
  return spec;
}

double AcrobotWrap(double x) {
  // Gymnasium's wrap(x, -pi, pi): diff = M - m = 2 pi.
  const double m = -kPi, big_m = kPi, diff = big_m - m;
  while (x > big_m) x = x - diff;
  while (x < m) x = x + diff;
  return x;
}

Eigen::Vector4d AcrobotDerivatives(const AcrobotParams& p, const Eigen::Vector4d& s,
                                   double torque) {
  // Gymnasium's _dsdt, term by term in its evaluation order (Python's left-to-right products).
  const double m1 = p.link_mass_1, m2 = p.link_mass_2, l1 = p.link_length_1;
  const double lc1 = p.link_com_pos_1, lc2 = p.link_com_pos_2;
  const double i1 = p.link_moi, i2 = p.link_moi, g = p.gravity;
  const double a = torque;
  const double theta1 = s(0), theta2 = s(1), dtheta1 = s(2), dtheta2 = s(3);
  const double d1 =
      m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * std::cos(theta2)) + i1 + i2;
  const double d2 = m2 * (lc2 * lc2 + l1 * lc2 * std::cos(theta2)) + i2;
  const double phi2 = m2 * lc2 * g * std::cos(theta1 + theta2 - kPi / 2.0);
  const double phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * std::sin(theta2) -
                      2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * std::sin(theta2) +
                      (m1 * lc1 + m2 * l1) * g * std::cos(theta1 - kPi / 2) + phi2;
  double ddtheta2;
  if (p.dynamics == AcrobotEquations::kBook) {
    ddtheta2 =
        (a + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * std::sin(theta2) - phi2) /
        (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
  } else {
    ddtheta2 = (a + d2 / d1 * phi1 - phi2) / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
  }
  const double ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
  return Eigen::Vector4d(dtheta1, dtheta2, ddtheta1, ddtheta2);
}

double AcrobotEnergy(const AcrobotParams& p, const Eigen::Vector4d& s) {
  const double m1 = p.link_mass_1, m2 = p.link_mass_2, l1 = p.link_length_1;
  const double lc1 = p.link_com_pos_1, lc2 = p.link_com_pos_2, inertia = p.link_moi;
  const double t1 = s(0), t2 = s(1), w1 = s(2), w12 = s(2) + s(3);  // w12: link 2's absolute
  // |v2|^2 of link 2's centre of mass: l1^2 w1^2 + lc2^2 w12^2 + 2 l1 lc2 w1 w12 cos(theta2).
  const double v2_sq =
      l1 * l1 * w1 * w1 + lc2 * lc2 * w12 * w12 + 2 * l1 * lc2 * w1 * w12 * std::cos(t2);
  const double kinetic =
      0.5 * (m1 * lc1 * lc1 + inertia) * w1 * w1 + 0.5 * m2 * v2_sq + 0.5 * inertia * w12 * w12;
  // Heights below the pivot: link 1's centre at -lc1 cos t1, link 2's at -l1 cos t1 - lc2 cos t12.
  const double potential =
      -p.gravity * (m1 * lc1 * std::cos(t1) + m2 * (l1 * std::cos(t1) + lc2 * std::cos(t1 + t2)));
  return kinetic + potential;
}

rl::StepOutcome AcrobotTask::Outcome(const Params& p, const State4& s) {
  (void)p;  // the goal height (l1 = l2 = 1) is Gymnasium's constant 1.0
  rl::StepOutcome out;
  out.terminated = -std::cos(s(0)) - std::cos(s(1) + s(0)) > 1.0;
  out.reward = out.terminated ? 0.0 : -1.0;
  return out;
}

void AcrobotTask::Observe(const Params&, const State4& s, Eigen::Ref<Eigen::VectorXd> obs) {
  obs << std::cos(s(0)), std::sin(s(0)), std::cos(s(1)), std::sin(s(1)), s(2), s(3);
}

void AcrobotTask::AfterIntegration(const Params& p, State4& s) {
  s(0) = AcrobotWrap(s(0));
  s(1) = AcrobotWrap(s(1));
  s(2) = std::min(std::max(s(2), -p.max_vel_1), p.max_vel_1);
  s(3) = std::min(std::max(s(3), -p.max_vel_2), p.max_vel_2);
}

double AcrobotTask::Control(const Params& p, int action, std::mt19937_64& rng) {
  double torque = static_cast<double>(action - 1);  // AVAIL_TORQUE = [-1, 0, +1]
  if (p.torque_noise_max > 0.0) {
    torque += base::UniformReal(rng, -p.torque_noise_max, p.torque_noise_max);
  }
  return torque;
}

State4 AcrobotTask::ResetState(const Params& p, std::mt19937_64& rng) {
  State4 s;
  for (int i = 0; i < 4; ++i) {
    s(i) = rl::RoundToFloat32(base::UniformReal(rng, p.reset_low, p.reset_high));
  }
  return s;
}

const base::OptionSchema<AcrobotParameters>& AcrobotParameters::Schema() {
  static const auto schema = internal::ClassicParametersSchema<AcrobotParameters>(
      AcrobotParams::Schema(), "analytic integrator: rk4 (the only one); empty the default");
  return schema;
}

EnvironmentEntry AcrobotEntry() {
  using internal::ClassicBackend;
  // The analytic backend names its one integrator rk4; Box2D reads neither an integrator nor the
  // book / nips equations.
  EnvBackend analytic = ClassicBackend<Acrobot, AcrobotParameters>(
      "Gymnasium's book equations, one RK4 step of 0.2 s (or substeps of it)",
      EnvConstant{"integrator", base::ValueKind::kText, "rk4",
                  "classical 4th-order Runge-Kutta (Gymnasium's rk4)"});
  EnvBackend box2d = ClassicBackend<AcrobotBox2d, AcrobotParameters>(
      "Box2D 2.4: two links on revolute joints, the torque applied between them");
  box2d.ignored_keys.push_back("dynamics");
  return internal::ClassicEntry<AcrobotTask, AcrobotParameters>(
      "Acrobot-v1 (Sutton 1996): swing the tip of a two-link pendulum above a line with a torque "
      "at the elbow",
      {analytic, box2d});
}

template class Rk4Dynamics<AcrobotTask>;
template class ClassicControl<AcrobotTask, Rk4Dynamics<AcrobotTask>>;

}  // namespace rkhs::envs
