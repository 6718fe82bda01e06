// Acrobot-v1: the shared spec and helpers, and the analytic backend (Gymnasium's "book"
// dynamics and its single RK4 step, evaluated in Gymnasium's operation order).
#include "rkhs/envs/acrobot.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "internal.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {

using internal::Fail;

namespace {
constexpr double kPi = std::numbers::pi;
}  // namespace

bool AcrobotParams::IsValid(std::string* why) const {
  const auto positive = [&](double v, const char* field) {
    return std::isfinite(v) && v > 0.0 ? true : Fail(why, FieldValue(field, v) + ": must be > 0");
  };
  if (!positive(link_length_1, "link_length_1") || !positive(link_length_2, "link_length_2") ||
      !positive(link_mass_1, "link_mass_1") || !positive(link_mass_2, "link_mass_2") ||
      !positive(link_com_pos_1, "link_com_pos_1") || !positive(link_com_pos_2, "link_com_pos_2") ||
      !positive(link_moi, "link_moi") || !positive(max_vel_1, "max_vel_1") ||
      !positive(max_vel_2, "max_vel_2") || !positive(dt, "dt")) {
    return false;
  }
  if (!std::isfinite(gravity)) return Fail(why, FieldValue("gravity", gravity) + ": not finite");
  if (!(torque_noise_max >= 0.0) || !std::isfinite(torque_noise_max)) {
    return Fail(why, FieldValue("torque_noise_max", torque_noise_max) + ": must be >= 0");
  }
  if (!(reset_low < reset_high) || !std::isfinite(reset_low) || !std::isfinite(reset_high)) {
    return Fail(why, FieldValue("reset_low", reset_low) + ", " +
                         FieldValue("reset_high", reset_high) + ": need low < high, finite");
  }
  return true;
}

rl::EnvSpec AcrobotSpec(const AcrobotParams& params, const std::string& backend) {
  rl::EnvSpec spec;
  spec.name = "acrobot";
  spec.backend = backend;
  spec.obs_dim = 6;
  spec.state_dim = 4;
  spec.num_actions = 3;
  spec.state_names = {"theta1", "theta2", "dtheta1", "dtheta2"};
  spec.dt = params.dt;
  spec.obs_high.resize(6);
  spec.obs_high << 1.0, 1.0, 1.0, 1.0, internal::Float32Above(params.max_vel_1),
      internal::Float32Above(params.max_vel_2);
  spec.obs_low = -spec.obs_high;
  spec.reward_threshold = -100.0;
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
  if (p.book_dynamics) {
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

rl::StepOutcome internal::AcrobotOutcome(const AcrobotParams& p, const Eigen::Vector4d& s) {
  (void)p;  // the goal height (l1 = l2 = 1) is Gymnasium's constant 1.0
  rl::StepOutcome out;
  out.terminated = -std::cos(s(0)) - std::cos(s(1) + s(0)) > 1.0;
  out.reward = out.terminated ? 0.0 : -1.0;
  return out;
}

void internal::AcrobotObservation(const AcrobotParams& p, const Eigen::Vector4d& s,
                                  Eigen::Ref<Eigen::VectorXd> obs) {
  obs << std::cos(s(0)), std::sin(s(0)), std::cos(s(1)), std::sin(s(1)), s(2), s(3);
  if (p.float32_observations) obs = obs.unaryExpr(&rl::RoundToFloat32);
}

void internal::AcrobotWrapAndClip(const AcrobotParams& p, Eigen::Vector4d& s) {
  s(0) = AcrobotWrap(s(0));
  s(1) = AcrobotWrap(s(1));
  s(2) = std::min(std::max(s(2), -p.max_vel_1), p.max_vel_1);
  s(3) = std::min(std::max(s(3), -p.max_vel_2), p.max_vel_2);
}

double internal::AcrobotTorque(const AcrobotParams& p, int action, std::mt19937_64& rng) {
  double torque = static_cast<double>(action - 1);  // AVAIL_TORQUE = [-1, 0, +1]
  if (p.torque_noise_max > 0.0) {
    torque += base::UniformReal(rng, -p.torque_noise_max, p.torque_noise_max);
  }
  return torque;
}

Eigen::Vector4d internal::AcrobotResetState(const AcrobotParams& p, std::mt19937_64& rng) {
  Eigen::Vector4d s;
  for (int i = 0; i < 4; ++i) s(i) = rl::RoundToFloat32(base::UniformReal(rng, p.reset_low, p.reset_high));
  return s;
}

bool Acrobot::Options::IsValid(std::string* why) const {
  if (!params.IsValid(why)) return false;
  if (substeps < 1) return Fail(why, FieldValue("substeps", substeps) + ": must be >= 1");
  return true;
}

Acrobot::Acrobot(Options options) : options_(std::move(options)), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("Acrobot: " + why);
  spec_ = AcrobotSpec(options_.params, "analytic");
}

Eigen::VectorXd Acrobot::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd Acrobot::Reset() {
  state_ = internal::AcrobotResetState(options_.params, rng_);
  ready_ = true;
  terminated_ = false;
  return Observation();
}

void Acrobot::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 4, "state");
  state_ = state;
  ready_ = true;
  terminated_ = false;
}

Eigen::VectorXd Acrobot::Observation() const {
  Eigen::VectorXd obs(6);
  internal::AcrobotObservation(options_.params, state_, obs);
  return obs;
}

std::unique_ptr<rl::Environment> Acrobot::Clone() const { return std::make_unique<Acrobot>(*this); }

rl::StepOutcome Acrobot::Advance(int action) {
  rl::CheckAction(action, 3);
  if (!ready_) throw Error("acrobot: Step before Reset");
  if (terminated_) throw Error("acrobot: Step after a terminal step; call Reset");
  const AcrobotParams& p = options_.params;
  const double torque = internal::AcrobotTorque(p, action, rng_);
  // Gymnasium's rk4 over t = [0, dt]: dt = t[1] - t[0], dt2 = dt / 2; here `substeps` such steps.
  const double dt = options_.substeps == 1 ? p.dt : p.dt / options_.substeps;
  const double dt2 = dt / 2.0;
  const double dt6 = dt / 6.0;
  Eigen::Vector4d y = state_;
  for (int k = 0; k < options_.substeps; ++k) {
    const Eigen::Vector4d k1 = AcrobotDerivatives(p, y, torque);
    const Eigen::Vector4d k2 = AcrobotDerivatives(p, y + dt2 * k1, torque);
    const Eigen::Vector4d k3 = AcrobotDerivatives(p, y + dt2 * k2, torque);
    const Eigen::Vector4d k4 = AcrobotDerivatives(p, y + dt * k3, torque);
    y = y + dt6 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  internal::AcrobotWrapAndClip(p, y);
  state_ = y;
  const rl::StepOutcome out = internal::AcrobotOutcome(p, state_);
  terminated_ = out.terminated;
  return out;
}

rl::StepOutcome Acrobot::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != 6) throw Error(FieldValue("obs size", obs.size()) + ": must be 6");
  const rl::StepOutcome out = Advance(action);
  internal::AcrobotObservation(options_.params, state_, obs);
  return out;
}

}  // namespace rkhs::envs
