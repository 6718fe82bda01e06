// Gymnasium's Pendulum-v1 and its reference swing-up controller; see the header.
#include "rkhs/envs/pendulum.hpp"

#include <cmath>
#include <numbers>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/continuous_registry.hpp"

namespace rkhs::envs {

const base::OptionSchema<PendulumParameters>& PendulumParameters::Schema() {
  using P = PendulumParameters;
  const auto positive = base::FiniteAbove(0.0);
  static const auto schema =
      base::OptionSchema<P>()
          .Add("g", &P::g, "[m/s^2] gravitational acceleration", base::Finite())
          .Add("m", &P::m, "[kg] mass of the rod", positive)
          .Add("l", &P::l, "[m] length of the rod", positive)
          .Add("dt", &P::dt, "[s] one step (semi-implicit Euler)", positive)
          .Add("max_speed", &P::max_speed, "[rad/s] |thdot| is clipped to this", positive)
          .Add("max_torque", &P::max_torque, "[N m] the action box is [-max_torque, max_torque]",
               positive)
          .Add("initial", &P::initial,
               "initial state: uniform (Gymnasium: th in [-pi, pi), thdot in [-1, 1)) or bottom "
               "(swing-up: th = pi + bottom_angle_std N(0,1), thdot = bottom_speed_std N(0,1))")
          .Add("bottom_angle_std", &P::bottom_angle_std,
               "[rad] initial = bottom: standard deviation of th around pi",
               base::FiniteAtLeast(0.0))
          .Add("bottom_speed_std", &P::bottom_speed_std,
               "[rad/s] initial = bottom: standard deviation of thdot around 0",
               base::FiniteAtLeast(0.0))
          .Add("float32_observations", &P::float32_observations,
               "round observations to float32 (Gymnasium); the state stays float64");
  return schema;
}

double PendulumAngleNormalize(double x) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  double r = std::fmod(x + std::numbers::pi, kTwoPi);
  if (r < 0.0) r += kTwoPi;  // Python's % is non-negative for a positive modulus
  if (r >= kTwoPi) r -= kTwoPi;
  return r - std::numbers::pi;
}

double PendulumEnergy(const PendulumParameters& p, double th, double thdot) {
  return 0.5 * (p.m * p.l * p.l / 3.0) * thdot * thdot + p.m * p.g * 0.5 * p.l * std::cos(th);
}

Pendulum::Pendulum(PendulumParameters params) : p_(params), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!p_.IsValid(&why)) throw Error("pendulum: " + why);
  spec_.name = "pendulum";
  spec_.backend = "analytic";
  spec_.obs_dim = 3;
  spec_.obs_low = Eigen::Vector3d(-1.0, -1.0, -p_.max_speed);
  spec_.obs_high = Eigen::Vector3d(1.0, 1.0, p_.max_speed);
  if (p_.float32_observations && static_cast<double>(static_cast<float>(p_.max_speed)) !=
                                     p_.max_speed) {  // float32-rounded outward
    const float up = std::nextafter(static_cast<float>(p_.max_speed), INFINITY);
    spec_.obs_low(2) = -static_cast<double>(up);
    spec_.obs_high(2) = static_cast<double>(up);
  }
  spec_.action_dim = 1;
  spec_.action_low = Eigen::VectorXd::Constant(1, -p_.max_torque);
  spec_.action_high = Eigen::VectorXd::Constant(1, p_.max_torque);
  spec_.state_dim = 2;
  spec_.state_names = {"th", "thdot"};
  spec_.dt = p_.dt;
}

Eigen::VectorXd Pendulum::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd Pendulum::Reset() {
  if (p_.initial == PendulumInitial::kUniform) {
    th_ = base::UniformReal(rng_, -std::numbers::pi, std::numbers::pi);
    thdot_ = base::UniformReal(rng_, -1.0, 1.0);
  } else {
    // One Box-Muller pair: two independent standard normals.
    const double u1 = 1.0 - base::Uniform01(rng_);  // (0, 1]
    const double u2 = base::Uniform01(rng_);
    const double r = std::sqrt(-2.0 * std::log(u1));
    th_ = std::numbers::pi + p_.bottom_angle_std * r * std::cos(2.0 * std::numbers::pi * u2);
    thdot_ = p_.bottom_speed_std * r * std::sin(2.0 * std::numbers::pi * u2);
  }
  ready_ = true;
  return Observation();
}

rl::StepOutcome Pendulum::StepInto(const Eigen::Ref<const Eigen::VectorXd>& action,
                                   Eigen::Ref<Eigen::VectorXd> obs) {
  if (!ready_) throw Error("pendulum: Step before Reset / SetState");
  if (obs.size() != spec_.obs_dim)
    throw Error("pendulum: obs has " + std::to_string(obs.size()) + " entries, need 3");
  const double u = rl::ClipAction(action, spec_)(0);
  const double th = th_, thdot = thdot_;
  const double an = PendulumAngleNormalize(th);
  const double cost = an * an + 0.1 * thdot * thdot + 0.001 * (u * u);
  double new_thdot =
      thdot + (3.0 * p_.g / (2.0 * p_.l) * std::sin(th) + 3.0 / (p_.m * p_.l * p_.l) * u) * p_.dt;
  new_thdot = std::clamp(new_thdot, -p_.max_speed, p_.max_speed);
  th_ = th + new_thdot * p_.dt;
  thdot_ = new_thdot;
  obs = Observation();
  rl::StepOutcome out;
  out.reward = -cost;
  return out;
}

void Pendulum::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 2, "state");
  th_ = state(0);
  thdot_ = state(1);
  ready_ = true;
}

Eigen::VectorXd Pendulum::Observation() const {
  const bool round = p_.float32_observations;
  const auto f = [round](double v) { return round ? rl::RoundToFloat32(v) : v; };
  Eigen::VectorXd o(3);
  o << f(std::cos(th_)), f(std::sin(th_)), f(thdot_);
  return o;
}

std::unique_ptr<rl::ContinuousEnvironment> Pendulum::Clone() const {
  return std::make_unique<Pendulum>(*this);
}

// ---- the reference controller ------------------------------------------------------------------

PendulumSwingUpController::PendulumSwingUpController(const PendulumParameters& p,
                                                     double switch_angle)
    : p_(p), switch_angle_(switch_angle) {
  if (!(switch_angle > 0.0) || !(switch_angle < std::numbers::pi))
    throw Error(FieldValue("switch_angle", switch_angle) + ": must be in (0, pi)");
  // The step linearized at the top: w' = w + (a x + b u) dt, x' = x + w' dt.
  const double a = 3.0 * p.g / (2.0 * p.l), b = 3.0 / (p.m * p.l * p.l), dt = p.dt;
  Eigen::Matrix2d am;
  am << 1.0 + a * dt * dt, dt, a * dt, 1.0;
  const Eigen::Vector2d bm(b * dt * dt, b * dt);
  const Eigen::Matrix2d q = Eigen::Vector2d(1.0, 0.1).asDiagonal();
  const double r = 0.001;
  // The discrete Riccati recursion iterated to its fixed point (the LQR of the infinite horizon).
  Eigen::Matrix2d pm = q;
  for (int i = 0; i < 100000; ++i) {
    const double s = r + bm.dot(pm * bm);
    const Eigen::RowVector2d k = (bm.transpose() * pm * am) / s;
    const Eigen::Matrix2d next = q + am.transpose() * pm * am - (am.transpose() * pm * bm) * k;
    const double change = (next - pm).cwiseAbs().maxCoeff();
    pm = 0.5 * (next + next.transpose());
    if (change <= 1e-12 * (1.0 + pm.cwiseAbs().maxCoeff())) break;
  }
  gain_ = (bm.transpose() * pm * am) / (r + bm.dot(pm * bm));
}

double PendulumSwingUpController::Act(const Eigen::Ref<const Eigen::VectorXd>& obs) const {
  if (obs.size() != 3) throw Error("PendulumSwingUpController: obs must have 3 entries");
  const double th = std::atan2(obs(1), obs(0)), thdot = obs(2);  // th in [-pi, pi], 0 upright
  double u = 0.0;
  if (std::abs(th) < switch_angle_) {
    u = -gain_.dot(Eigen::Vector2d(th, thdot));
  } else {
    const double e_top = p_.m * p_.g * 0.5 * p_.l;
    if (PendulumEnergy(p_, th, thdot) < e_top) u = thdot >= 0.0 ? p_.max_torque : -p_.max_torque;
  }
  return std::clamp(u, -p_.max_torque, p_.max_torque);
}

ContinuousEnvironmentEntry PendulumEntry() {
  ContinuousEnvironmentEntry e;
  e.name = "pendulum";
  e.description =
      "Pendulum-v1 (Gymnasium): swing a rod up and balance it with a bounded torque at the pivot "
      "(continuous action)";
  e.parameters = EnvParameterSchema::Of<PendulumParameters>();
  e.backend_description = "Gymnasium's equations, one semi-implicit Euler step of dt";
  e.make = [](const EnvParameters& values) -> std::unique_ptr<rl::ContinuousEnvironment> {
    return std::make_unique<Pendulum>(ReadParameters<PendulumParameters>(values));
  };
  e.max_episode_steps = 200;
  return e;
}

}  // namespace rkhs::envs
