// Pendulum-v1 (analytic): the step against a hand computation of Gymnasium's equations written
// out with the default constants (3 g / (2 l) = 15, 3 / (m l^2) = 3, dt = 0.05), the reset
// distributions, clipping, determinism, the energy behaviour of the symplectic step, the
// continuous registry and the reference swing-up controller.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/continuous_registry.hpp"
#include "rkhs/envs/pendulum.hpp"

namespace rkhs::envs {
namespace pendulum_test {

constexpr double kPi = std::numbers::pi;

Eigen::VectorXd U(double u) { return Eigen::VectorXd::Constant(1, u); }

PendulumParameters Exact() {
  PendulumParameters p;
  p.float32_observations = false;
  return p;
}

// One step by hand (Gymnasium's order, the defaults' numbers): cost from the state before.
struct Hand {
  double th, thdot, reward;
};
Hand HandStep(double th, double thdot, double u) {
  u = std::min(2.0, std::max(-2.0, u));
  double a = th + kPi;
  a = a - 2.0 * kPi * std::floor(a / (2.0 * kPi)) - kPi;  // Python's (x + pi) % (2 pi) - pi
  const double reward = -(a * a + 0.1 * thdot * thdot + 0.001 * u * u);
  double w = thdot + (15.0 * std::sin(th) + 3.0 * u) * 0.05;
  w = std::min(8.0, std::max(-8.0, w));
  return {th + w * 0.05, w, reward};
}

TEST(Pendulum, StepsMatchAHandComputationOfGymnasiumsEquations) {
  Pendulum env(Exact());
  double th = 1.0, thdot = 0.5;
  env.SetState(Eigen::Vector2d(th, thdot));
  // Inside the box, beyond it on both sides (clipped to +-2), and zero.
  for (double u : {0.7, -1.5, 3.0, -5.0, 0.0, 2.0, -0.25}) {
    const Hand h = HandStep(th, thdot, u);
    const rl::StepResult r = env.Step(U(u));
    // Same operations in the same order: equal to round-off (a few ulps of O(1) numbers).
    EXPECT_NEAR(r.reward, h.reward, 1e-14);
    EXPECT_NEAR(env.state()(0), h.th, 1e-14);
    EXPECT_NEAR(env.state()(1), h.thdot, 1e-14);
    EXPECT_NEAR(r.obs(0), std::cos(h.th), 1e-15);
    EXPECT_NEAR(r.obs(1), std::sin(h.th), 1e-15);
    EXPECT_EQ(r.obs(2), env.state()(1));
    EXPECT_FALSE(r.terminated);
    EXPECT_FALSE(r.truncated);
    th = h.th;
    thdot = h.thdot;
  }
  // One step written out in numbers: th = 1, thdot = 0.5, u = 0.7:
  //   reward = -(1 + 0.025 + 0.00049) = -1.02549
  //   thdot' = 0.5 + (15 sin 1 + 2.1) 0.05 = 0.5 + 0.05 (12.62206...) = 1.131103...
  env.SetState(Eigen::Vector2d(1.0, 0.5));
  const rl::StepResult r = env.Step(U(0.7));
  EXPECT_NEAR(r.reward, -1.02549, 1e-14);
  const double w = 0.5 + (15.0 * 0.8414709848078965 + 2.1) * 0.05;
  EXPECT_NEAR(env.state()(1), w, 1e-14);
  EXPECT_NEAR(env.state()(0), 1.0 + 0.05 * w, 1e-14);
}

TEST(Pendulum, CostNormalizesTheAngleAndTheSpeedIsClipped) {
  Pendulum env(Exact());
  // th = 2 pi + 0.3 costs as 0.3; th = -3 pi + 0.2 as -pi + 0.2.
  env.SetState(Eigen::Vector2d(2.0 * kPi + 0.3, 0.0));
  EXPECT_NEAR(env.Step(U(0.0)).reward, -0.09, 1e-12);
  env.SetState(Eigen::Vector2d(-3.0 * kPi + 0.2, 0.0));
  EXPECT_NEAR(env.Step(U(0.0)).reward, -std::pow(-kPi + 0.2, 2), 1e-12);
  EXPECT_DOUBLE_EQ(PendulumAngleNormalize(kPi), -kPi);  // [-pi, pi): pi maps to -pi
  // Near the top with full speed and torque: 7.9 + (15 sin 0.1 + 6) 0.05 > 8 is clipped to 8.
  env.SetState(Eigen::Vector2d(0.1, 7.9));
  env.Step(U(2.0));
  EXPECT_EQ(env.state()(1), 8.0);
  EXPECT_NEAR(env.state()(0), 0.1 + 8.0 * 0.05, 1e-15);
}

TEST(Pendulum, ActionsAreClippedAndBadActionsRefused) {
  Pendulum a(Exact()), b(Exact());
  a.SetState(Eigen::Vector2d(0.4, -0.3));
  b.SetState(Eigen::Vector2d(0.4, -0.3));
  EXPECT_EQ(a.Step(U(7.5)).reward, b.Step(U(2.0)).reward);
  EXPECT_EQ(a.state(), b.state());
  EXPECT_EQ(a.Step(U(-1e9)).reward, b.Step(U(-2.0)).reward);
  EXPECT_EQ(a.state(), b.state());
  EXPECT_THROW(a.Step(Eigen::Vector2d(0.0, 0.0)), Error);
  EXPECT_THROW(a.Step(U(std::nan(""))), Error);
  Pendulum fresh(Exact());
  EXPECT_THROW(fresh.Step(U(0.0)), Error);  // before Reset / SetState
  EXPECT_THROW(fresh.SetState(Eigen::Vector3d(0, 0, 0)), Error);
  EXPECT_EQ(fresh.spec().action_low(0), -2.0);
  EXPECT_EQ(fresh.spec().action_high(0), 2.0);
}

TEST(Pendulum, UniformResetStaysInGymnasiumsBox) {
  Pendulum env(Exact());
  env.Reset(7);
  double mean_th = 0.0, mean_w = 0.0, lo = 1e9, hi = -1e9;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    env.Reset();
    const double th = env.state()(0), w = env.state()(1);
    ASSERT_GE(th, -kPi);
    ASSERT_LT(th, kPi);
    ASSERT_GE(w, -1.0);
    ASSERT_LT(w, 1.0);
    lo = std::min(lo, th);
    hi = std::max(hi, th);
    mean_th += th / n;
    mean_w += w / n;
  }
  // Means: sd pi / sqrt(3 n) = 0.029 and 1 / sqrt(3 n) = 0.009; 5 sd bounds. The extremes of
  // 4000 uniforms are within 0.01 of the ends except with probability e^-6.
  EXPECT_LT(std::abs(mean_th), 5 * kPi / std::sqrt(3.0 * n));
  EXPECT_LT(std::abs(mean_w), 5 / std::sqrt(3.0 * n));
  EXPECT_LT(lo, -kPi + 0.01);
  EXPECT_GT(hi, kPi - 0.01);
}

TEST(Pendulum, BottomResetIsGaussianAroundTheBottom) {
  PendulumParameters p = Exact();
  p.initial = PendulumInitial::kBottom;
  p.bottom_angle_std = 0.1;
  p.bottom_speed_std = 0.05;
  Pendulum env(p);
  env.Reset(3);
  const int n = 8000;
  double s1 = 0, s2 = 0, w1 = 0, w2 = 0, cross = 0;
  for (int i = 0; i < n; ++i) {
    env.Reset();
    const double d = env.state()(0) - kPi, w = env.state()(1);
    s1 += d;
    s2 += d * d;
    w1 += w;
    w2 += w * w;
    cross += d * w;
  }
  // Mean: sd std / sqrt(n) (5 sd bound); sample sd: relative sd 1 / sqrt(2 n) = 0.8 % (5 sd = 4 %);
  // correlation of the Box-Muller pair: sd 1 / sqrt(n) = 0.011 (5 sd).
  EXPECT_LT(std::abs(s1 / n), 5 * 0.1 / std::sqrt(n));
  EXPECT_LT(std::abs(w1 / n), 5 * 0.05 / std::sqrt(n));
  EXPECT_NEAR(std::sqrt(s2 / n), 0.1, 0.04 * 0.1);
  EXPECT_NEAR(std::sqrt(w2 / n), 0.05, 0.04 * 0.05);
  EXPECT_LT(std::abs(cross / n / (0.1 * 0.05)), 5 / std::sqrt(n));
  // Zero spreads: exactly the bottom at rest.
  p.bottom_angle_std = p.bottom_speed_std = 0.0;
  Pendulum still(p);
  still.Reset(1);
  EXPECT_EQ(still.state(), Eigen::Vector2d(kPi, 0.0));
}

TEST(Pendulum, SeedsReproduceAndClonesEvolveIdentically) {
  Pendulum a, b;
  EXPECT_EQ(a.Reset(11), b.Reset(11));
  EXPECT_NE(a.Reset(11), b.Reset(12));
  a.Reset(5);
  const Eigen::VectorXd next_a = a.Reset();
  b.Reset(5);
  EXPECT_EQ(b.Reset(), next_a);  // Reset() continues the seeded generator
  a.Reset(9);
  a.Step(U(0.3));
  auto c = a.Clone();
  for (int t = 0; t < 50; ++t) {
    const double u = std::sin(0.3 * t) * 2.5;
    const rl::StepResult ra = a.Step(U(u)), rc = c->Step(U(u));
    ASSERT_EQ(ra.obs, rc.obs);
    ASSERT_EQ(ra.reward, rc.reward);
  }
  EXPECT_EQ(a.Reset(), c->Reset());  // the generator was copied too
  // SetState then the same actions: the same trajectory.
  Pendulum d(Exact()), e(Exact());
  d.SetState(Eigen::Vector2d(2.0, -1.0));
  e.Reset(4);
  e.SetState(Eigen::Vector2d(2.0, -1.0));
  for (int t = 0; t < 20; ++t) ASSERT_EQ(d.Step(U(1.0)).obs, e.Step(U(1.0)).obs);
  // float32 observations by default.
  Pendulum f;
  const Eigen::VectorXd o = f.Reset(2);
  for (int i = 0; i < 3; ++i) {
    const float rounded = static_cast<float>(o(i));
    EXPECT_EQ(o(i), static_cast<double>(rounded)) << std::hexfloat << o(i) << " " << rounded;
  }
}

TEST(Pendulum, ZeroTorqueKeepsTheEnergyWithoutDrift) {
  PendulumParameters p = Exact();
  Pendulum env(p);
  // A swing of amplitude 1 rad about the bottom (far from the speed clip: peak speed
  // sqrt(2 * 15 (1 - cos 1)) = 3.7 < 8).
  env.SetState(Eigen::Vector2d(kPi - 1.0, 0.0));
  const double e0 = PendulumEnergy(p, kPi - 1.0, 0.0), e_min = PendulumEnergy(p, kPi, 0.0);
  const double swing = e0 - e_min;
  double worst_first = 0.0, worst_last = 0.0, mean_first = 0.0, mean_last = 0.0;
  const int n = 20000, window = 2000;
  for (int t = 0; t < n; ++t) {
    env.Step(U(0.0));
    const double de = PendulumEnergy(p, env.state()(0), env.state()(1)) - e0;
    if (t < window) {
      worst_first = std::max(worst_first, std::abs(de));
      mean_first += de / window;
    }
    if (t >= n - window) {
      worst_last = std::max(worst_last, std::abs(de));
      mean_last += de / window;
    }
  }
  // Semi-implicit Euler is symplectic: the energy oscillates by O(omega dt) of the swing energy
  // (omega dt = sqrt(15) 0.05 = 0.19; the oscillator's exact invariant differs from the energy
  // by omega dt / 2 = 10 % of it) and does not drift. Explicit Euler would multiply the swing
  // energy by (1 + omega^2 dt^2)^n ~ e^740 over these steps; a drift of 1 % of the swing over
  // 18000 steps would show in the windows' means.
  EXPECT_LT(worst_first, 0.15 * swing);
  EXPECT_LT(worst_last, 0.15 * swing);
  EXPECT_LT(std::abs(mean_last - mean_first), 0.01 * swing);
  EXPECT_GT(worst_first, 0.0);  // the energy is not exactly conserved by the discrete map
}

TEST(ContinuousRegistry, BuildsPendulumWithItsTimeLimitAndRefusesBadParameters) {
  auto env = MakeContinuousEnvironment("pendulum");
  EXPECT_EQ(env->spec().max_episode_steps, 200);
  EXPECT_EQ(env->spec().action_dim, 1);
  env->Reset(0);
  int steps = 0;
  for (;;) {
    const rl::StepResult r = env->Step(U(0.0));
    ++steps;
    ASSERT_FALSE(r.terminated);
    if (r.truncated) break;
  }
  EXPECT_EQ(steps, 200);
  EXPECT_EQ(MakeContinuousEnvironment("pendulum", {}, 0)->spec().max_episode_steps, 0);
  EXPECT_EQ(MakeContinuousEnvironment("pendulum", {{"max_torque", "3"}}, 50)->spec().action_high(0),
            3.0);
  auto message = [](auto f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([] {
              MakeContinuousEnvironment("pendulum", {{"m", "-1"}});
            }).find("m = -1"),
            std::string::npos);
  EXPECT_NE(message([] {
              MakeContinuousEnvironment("pendulum", {{"mass", "1"}});
            }).find("mass"),
            std::string::npos);
  EXPECT_NE(message([] {
              MakeContinuousEnvironment("pendulum", {{"initial", "top"}});
            }).find("initial"),
            std::string::npos);
  EXPECT_NE(message([] { MakeContinuousEnvironment("cartpole"); }).find("cartpole"),
            std::string::npos);
  const nlohmann::json j = nlohmann::json::parse(ContinuousEnvSpecJson("pendulum"));
  EXPECT_EQ(j["action_low"][0], -2.0);
  EXPECT_EQ(j["obs_high"][2], 8.0);
  EXPECT_EQ(j["parameters"]["g"], 10.0);
  EXPECT_EQ(j["parameters"]["initial"], "uniform");
  EXPECT_EQ(j["max_episode_steps"], 200);
}

TEST(PendulumSwingUpController, LqrGainSolvesTheRiccatiEquationAndStabilizesTheTop) {
  const PendulumParameters p = Exact();
  const PendulumSwingUpController c(p);
  // The linearized step (written out: a = 15, b = 3, dt = 0.05) and the cost weights.
  Eigen::Matrix2d a;
  a << 1.0 + 15.0 * 0.0025, 0.05, 15.0 * 0.05, 1.0;
  const Eigen::Vector2d b(3.0 * 0.0025, 3.0 * 0.05);
  const Eigen::RowVector2d k = c.lqr_gain();
  // Closed loop A - B K is stable, and K is the minimizer of the one-step Bellman equation of the
  // value x^T P x with P from the closed-loop Lyapunov equation P = Q + K^T R K + (A-BK)^T P (A-BK)
  // (solved here by iterating it, independently of the Riccati recursion in the controller):
  // R K = B^T P (A - B K) at the optimum.
  const Eigen::Matrix2d acl = a - b * k;
  // Its spectral radius from the characteristic polynomial l^2 - tr l + det (a closed form: no
  // EigenSolver, whose complex instantiation alone took 17 s of this file's compile time).
  const double tr = acl.trace(), det = acl.determinant(), disc = tr * tr - 4.0 * det;
  const double radius = disc < 0.0 ? std::sqrt(det)  // complex pair: |l|^2 = det
                                   : (std::abs(tr) + std::sqrt(disc)) / 2.0;
  EXPECT_LT(radius, 1.0);
  const Eigen::Matrix2d q = Eigen::Vector2d(1.0, 0.1).asDiagonal();
  Eigen::Matrix2d pm = Eigen::Matrix2d::Zero();
  for (int i = 0; i < 200000; ++i) pm = q + 0.001 * k.transpose() * k + acl.transpose() * pm * acl;
  const Eigen::RowVector2d stationarity = 0.001 * k - b.transpose() * pm * acl;
  // Stationarity to 1e-6 of the gain's size (the Riccati fixed point is reached to 1e-12
  // relative; the Lyapunov iteration converges geometrically at the closed-loop rate).
  EXPECT_LT(stationarity.cwiseAbs().maxCoeff(), 1e-6 * k.cwiseAbs().maxCoeff());
}

TEST(PendulumSwingUpController, SwingsUpFromTheBottomAndBalances) {
  PendulumParameters p = Exact();
  p.initial = PendulumInitial::kBottom;
  Pendulum env(p);
  const PendulumSwingUpController c(p);
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    Eigen::VectorXd obs = env.Reset(seed);
    for (int t = 0; t < 200; ++t) obs = env.Step(U(c.Act(obs))).obs;
    // After 200 steps (10 s) the rod is upright and nearly at rest.
    EXPECT_LT(std::abs(PendulumAngleNormalize(env.state()(0))), 0.05) << "seed " << seed;
    EXPECT_LT(std::abs(env.state()(1)), 0.2) << "seed " << seed;
  }
}

}  // namespace pendulum_test
}  // namespace rkhs::envs
