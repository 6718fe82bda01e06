// Acrobot: the analytic backend against independently derived values (hand-computed
// accelerations at rest, the Lagrangian mass-matrix form, the exact RK4 polynomial in the
// linear regime, energy conservation, periodicity, mirror symmetry), and the Box2D backend
// against a finely sub-stepped integration of the same equations.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {
namespace acrobot_test {

constexpr double kPi = std::numbers::pi;

Eigen::Vector4d S(double t1, double t2, double w1, double w2) { return {t1, t2, w1, w2}; }

Acrobot MakeAnalytic(int substeps = 1) {
  Acrobot::Options o;
  o.substeps = substeps;
  return Acrobot(o);
}

// The two-link pendulum's equations from its Lagrangian in mass-matrix form (Spong 1995, "The
// swing up control problem for the Acrobot"): M(q) q_acc + h(q, q_dot) = (0, tau) with
//   M = [[d1, d2], [d2, m2 lc2^2 + I2]],
//   h1 = -m2 l1 lc2 sin(t2) (2 w1 w2 + w2^2) + (m1 lc1 + m2 l1) g sin(t1) + m2 lc2 g sin(t1 + t2),
//   h2 =  m2 l1 lc2 sin(t2) w1^2 + m2 lc2 g sin(t1 + t2).
Eigen::Vector2d LagrangianAccelerations(const AcrobotParams& p, const Eigen::Vector4d& s,
                                        double tau) {
  const double m1 = p.link_mass_1, m2 = p.link_mass_2, l1 = p.link_length_1;
  const double lc1 = p.link_com_pos_1, lc2 = p.link_com_pos_2, i = p.link_moi, g = p.gravity;
  const double t1 = s(0), t2 = s(1), w1 = s(2), w2 = s(3);
  const double d1 =
      m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * std::cos(t2)) + 2 * i;
  const double d2 = m2 * (lc2 * lc2 + l1 * lc2 * std::cos(t2)) + i;
  Eigen::Matrix2d mass;
  mass << d1, d2, d2, m2 * lc2 * lc2 + i;
  const Eigen::Vector2d h(
      -m2 * l1 * lc2 * std::sin(t2) * (2 * w1 * w2 + w2 * w2) +
          (m1 * lc1 + m2 * l1) * g * std::sin(t1) + m2 * lc2 * g * std::sin(t1 + t2),
      m2 * l1 * lc2 * std::sin(t2) * w1 * w1 + m2 * lc2 * g * std::sin(t1 + t2));
  return mass.partialPivLu().solve(Eigen::Vector2d(0.0, tau) - h);
}

TEST(AcrobotAnalytic, AccelerationsAtRestMatchHandComputedValues) {
  // At s = 0 with torque +1: cos 0 = 1, so d1 = 0.25 + (1 + 0.25 + 1) + 1 + 1 = 4.5,
  // d2 = (0.25 + 0.5) + 1 = 1.75, and gravity vanishes (phi1 = phi2 = 0 up to cos(-pi/2) =
  // 6.1e-17). Then ddtheta2 = 1 / (1.25 - 1.75^2 / 4.5) = 4.5 / 2.5625 = 72/41 and
  // ddtheta1 = -(1.75 * 72/41) / 4.5 = -28/41. Tolerance 1e-14: the cos(-pi/2) residue times
  // g (m1 lc1 + m2 l1) = 14.7, plus round-off.
  const Eigen::Vector4d ds = AcrobotDerivatives(AcrobotParams{}, S(0, 0, 0, 0), 1.0);
  EXPECT_EQ(ds(0), 0.0);
  EXPECT_EQ(ds(1), 0.0);
  EXPECT_NEAR(ds(2), -28.0 / 41.0, 1e-14);
  EXPECT_NEAR(ds(3), 72.0 / 41.0, 1e-14);
}

TEST(AcrobotAnalytic, BookDynamicsEqualTheLagrangianMassMatrixForm) {
  // Tolerance 1e-12 relative: the 2x2 system is well conditioned (det M >= 1.25 * 2.25 - ...
  // > 2 for all theta2) and both sides are a few dozen roundings of O(100) numbers.
  const AcrobotParams p;
  std::mt19937_64 rng = rkhs::base::MakeGenerator(1);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector4d s(rkhs::base::UniformReal(rng, -kPi, kPi),
                            rkhs::base::UniformReal(rng, -kPi, kPi),
                            rkhs::base::UniformReal(rng, -4 * kPi, 4 * kPi),
                            rkhs::base::UniformReal(rng, -9 * kPi, 9 * kPi));
    const double tau = static_cast<double>(rkhs::base::UniformInt(rng, 3) - 1);
    const Eigen::Vector4d ds = AcrobotDerivatives(p, s, tau);
    const Eigen::Vector2d ref = LagrangianAccelerations(p, s, tau);
    EXPECT_EQ(ds(0), s(2));
    EXPECT_EQ(ds(1), s(3));
    EXPECT_NEAR(ds(2), ref(0), 1e-12 * (1 + std::abs(ref(0))));
    EXPECT_NEAR(ds(3), ref(1), 1e-12 * (1 + std::abs(ref(1))));
  }
  // The "nips" variant drops the -m2 l1 lc2 w1^2 sin(t2) term: it differs where that is large.
  AcrobotParams nips;
  nips.dynamics = AcrobotEquations::kNips;
  const Eigen::Vector4d s = S(0.3, 1.0, 5.0, 0.0);
  EXPECT_GT(std::abs(AcrobotDerivatives(nips, s, 0)(3) - AcrobotDerivatives(p, s, 0)(3)), 1.0);
}

TEST(AcrobotAnalytic, OneStepIsASingleRk4StepOfPointTwoSeconds) {
  // Near rest the dynamics are linear, x_dot = A x with A = [[0, I], [-M0^{-1} K, 0]],
  // M0 = [[4.5, 1.75], [1.75, 1.25]] and the gravity stiffness K = [[19.6, 4.9], [4.9, 4.9]]
  // (potential 14.7 (1 - cos t1) + 4.9 (1 - cos(t1 + t2))). One classical RK4 step of h on a
  // linear system is exactly x1 = (I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24) x0. From
  // |x0| = 1e-6 the nonlinear terms are O(|x0|^3): relative 1e-12; tolerance 1e-9 relative.
  // Two RK4 steps of 0.1 s (or Euler) would differ by ~(hA)^5/120 ~ 1e-3 relative: detected.
  Eigen::Matrix2d m0, k;
  m0 << 4.5, 1.75, 1.75, 1.25;
  k << 19.6, 4.9, 4.9, 4.9;
  Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
  a.topRightCorner<2, 2>() = Eigen::Matrix2d::Identity();
  a.bottomLeftCorner<2, 2>() = -m0.inverse() * k;
  for (int substeps : {1, 4}) {
    const Eigen::Matrix4d ha = (0.2 / substeps) * a;
    const Eigen::Matrix4d step =
        Eigen::Matrix4d::Identity() + ha + ha * ha / 2 + ha * ha * ha / 6 + ha * ha * ha * ha / 24;
    Eigen::Matrix4d propagator = Eigen::Matrix4d::Identity();
    for (int i = 0; i < substeps; ++i) propagator = step * propagator;
    const Eigen::Vector4d x0 = 1e-6 * S(0.3, -0.5, 0.8, 0.2);
    Acrobot env = MakeAnalytic(substeps);
    env.SetState(x0);
    env.Step(1);  // zero torque
    const Eigen::Vector4d expected = propagator * x0;
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(env.raw_state()(i), expected(i), 1e-9 * expected.norm())
          << "substeps " << substeps << " component " << i;
    }
  }
}

TEST(AcrobotAnalytic, FineSubstepsConserveEnergyWithZeroTorque) {
  // RK4 with h = 1 ms: energy error ~ h^4 per unit time, ~1e-10 relative over 10 s; tolerance
  // 1e-8 relative. Gymnasium's single 0.2 s step drifts by orders of magnitude more.
  const AcrobotParams p;
  const Eigen::Vector4d s0 = S(1.0, 0.5, 0.0, 0.0);  // |dtheta| stays below the clips
  const double e0 = AcrobotEnergy(p, s0);
  auto drift = [&](int substeps) {
    Acrobot env = MakeAnalytic(substeps);
    env.SetState(s0);
    double worst = 0.0;
    for (int t = 0; t < 50; ++t) {
      env.Step(1);
      worst = std::max(worst, std::abs(AcrobotEnergy(p, env.raw_state()) - e0));
    }
    return worst / std::abs(e0);
  };
  const double fine = drift(200);
  const double gymnasium = drift(1);
  std::printf("relative energy drift over 10 s: 200 sub-steps %.3g, Gymnasium's 1 step %.3g\n",
              fine, gymnasium);
  EXPECT_LT(fine, 1e-8);
  EXPECT_GT(gymnasium, 1e3 * fine);
}

TEST(AcrobotAnalytic, SubstepsConvergeAtFourthOrder) {
  // Doubling the sub-steps divides the RK4 error by ~16: |x_100 - x_200| / |x_200 - x_400|.
  auto run = [](int substeps) {
    Acrobot env = MakeAnalytic(substeps);
    env.SetState(S(1.0, -0.5, 1.0, 2.0));
    for (int t = 0; t < 5; ++t) env.Step(t % 3);
    return Eigen::Vector4d(env.raw_state());
  };
  const Eigen::Vector4d x25 = run(25), x50 = run(50), x100 = run(100);
  const double ratio = (x25 - x50).norm() / (x50 - x100).norm();
  EXPECT_GT(ratio, 12.0);
  EXPECT_LT(ratio, 20.0);
}

TEST(AcrobotAnalytic, WrapsAnglesAndClipsVelocitiesAfterTheStep) {
  // The dynamics are 2 pi periodic in both angles: starting at theta1 = 3.0 or 3.0 - 2 pi gives
  // the same wrapped state (to round-off of the shifted arguments, 1e-12).
  Acrobot a = MakeAnalytic(), b = MakeAnalytic();
  a.SetState(S(3.0, 2.5, 4.0, 3.0));
  b.SetState(S(3.0 - 2 * kPi, 2.5 - 2 * kPi, 4.0, 3.0));
  a.Step(2);
  b.Step(2);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(a.raw_state()(i), b.raw_state()(i), 1e-12);
  EXPECT_LE(a.raw_state()(0), kPi);
  EXPECT_GE(a.raw_state()(0), -kPi);
  EXPECT_LT(a.raw_state()(0), 0.0) << "theta1 crossed +pi and was wrapped";
  // A state beyond the velocity limits comes back clipped to exactly 4 pi and -9 pi.
  Acrobot c = MakeAnalytic();
  c.SetState(S(0.0, 0.0, 20.0, -40.0));
  c.Step(1);
  EXPECT_EQ(c.raw_state()(2), 4 * kPi);
  EXPECT_EQ(c.raw_state()(3), -9 * kPi);
  EXPECT_EQ(AcrobotWrap(3 * kPi + 0.5), kPi + 0.5 - 2 * kPi);
}

TEST(AcrobotAnalytic, MirroredStateAndTorqueGiveTheMirroredTrajectory) {
  // (theta, dtheta, torque) -> -(theta, dtheta, torque) is a symmetry of the equations.
  // Gymnasium's cos(x - pi/2) form is not bit-symmetric (x - pi/2 and -x - pi/2 round
  // differently), so equality holds to round-off amplified by 10 steps of chaos: 1e-10.
  Acrobot a = MakeAnalytic(), b = MakeAnalytic();
  const Eigen::Vector4d s0 = S(0.4, -0.2, 1.0, -0.5);
  a.SetState(s0);
  b.SetState(-s0);
  std::mt19937_64 rng = rkhs::base::MakeGenerator(4);
  for (int t = 0; t < 10; ++t) {
    const int action = rkhs::base::UniformInt(rng, 3);
    a.Step(action);
    b.Step(2 - action);
    for (int i = 0; i < 4; ++i) {
      ASSERT_NEAR(a.raw_state()(i), -b.raw_state()(i), 1e-10) << "step " << t;
    }
  }
}

TEST(AcrobotAnalytic, ResetStateIsFloat32AndObservationIsItsTrigonometry) {
  Acrobot env;
  const Eigen::VectorXd obs = env.Reset(12);
  const Eigen::Vector4d s = env.raw_state();
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(s(i), static_cast<double>(static_cast<float>(s(i))));
    EXPECT_GE(s(i), -0.1);
    EXPECT_LT(s(i), 0.1);
  }
  EXPECT_EQ(obs(0), rkhs::rl::RoundToFloat32(std::cos(s(0))));
  EXPECT_EQ(obs(1), rkhs::rl::RoundToFloat32(std::sin(s(0))));
  EXPECT_EQ(obs(2), rkhs::rl::RoundToFloat32(std::cos(s(1))));
  EXPECT_EQ(obs(3), rkhs::rl::RoundToFloat32(std::sin(s(1))));
  EXPECT_EQ(obs(4), s(2));
  EXPECT_EQ(obs(5), s(3));
  // After a step the state is float64 (no longer float32 values in general).
  env.Step(2);
  const Eigen::Vector4d s1 = env.raw_state();
  EXPECT_NE(s1(2), static_cast<double>(static_cast<float>(s1(2))));
}

TEST(AcrobotAnalytic, TorqueNoiseComesFromTheEnvironmentGenerator) {
  Acrobot::Options o;
  o.params.torque_noise_max = 0.5;
  Acrobot a(o), b(o), quiet;
  a.Reset(3);
  b.Reset(3);
  quiet.Reset(3);
  a.Step(1);
  b.Step(1);
  quiet.Step(1);
  EXPECT_EQ(a.raw_state(), b.raw_state());      // same seed, same noise
  EXPECT_NE(a.raw_state(), quiet.raw_state());  // the noise acted
}

// ---- Box2D against a fine integration of the same equations ---------------------------------

Acrobot FineTwin() { return MakeAnalytic(200); }

AcrobotBox2d MakeBox2d(int substeps) {
  AcrobotBox2d::Options o;
  o.substeps = substeps;
  return AcrobotBox2d(o);
}

// Largest deviation over `steps` decision steps from many states of the given scale: angle
// differences wrapped, velocity differences relative to 1 + |v|.
double WorstDeviation(int substeps, double scale, int steps, int trials) {
  std::mt19937_64 rng = rkhs::base::MakeGenerator(7);
  AcrobotBox2d box = MakeBox2d(substeps);
  Acrobot twin = FineTwin();
  double worst = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    Eigen::VectorXd s0(4);
    s0 << rkhs::base::UniformReal(rng, -scale, scale), rkhs::base::UniformReal(rng, -scale, scale),
        rkhs::base::UniformReal(rng, -2 * scale, 2 * scale),
        rkhs::base::UniformReal(rng, -2 * scale, 2 * scale);
    box.SetState(s0);
    twin.SetState(s0);
    for (int t = 0; t < steps; ++t) {
      const int action = rkhs::base::UniformInt(rng, 3);
      const bool box_done = box.Step(action).terminated;
      const bool twin_done = twin.Step(action).terminated;
      const Eigen::Vector4d b = box.raw_state(), r = twin.raw_state();
      for (int i = 0; i < 2; ++i) worst = std::max(worst, std::abs(AcrobotWrap(b(i) - r(i))));
      for (int i = 2; i < 4; ++i)
        worst = std::max(worst, std::abs(b(i) - r(i)) / (1 + std::abs(r(i))));
      if (box_done || twin_done) break;
    }
  }
  return worst;
}

TEST(AcrobotBox2d, TracksAFineIntegrationOverShortHorizons) {
  // Five decision steps (1 s) from 100 states. Box2D's scheme is first order (semi-implicit
  // Euler with a velocity-level joint projection), so the deviation falls ~linearly with the
  // sub-step. Measured with the defaults (10 sub-steps, 4 velocity iterations): 8.9e-3 near
  // rest (scale 0.1), 1.04e-1 at scale 1 (angles up to 1 rad, speeds up to 2 rad/s); 20
  // sub-steps halve it (5.2e-2). Tolerances: the measured values with a margin of ~2. Gymnasium's
  // own single RK4 step is no closer to the exact ODE at speed (docs/environments.md, "Facts an
  // implementation must get right", 4), so the reference is the 200-sub-step twin.
  const double near_rest = WorstDeviation(10, 0.1, 5, 100);
  const double moderate = WorstDeviation(10, 1.0, 5, 100);
  const double moderate_fine = WorstDeviation(20, 1.0, 5, 100);
  std::printf(
      "box2d vs fine RK4, 5 steps: scale 0.1: %.3g; scale 1: %.3g (10 sub-steps), %.3g (20)\n",
      near_rest, moderate, moderate_fine);
  EXPECT_LT(near_rest, 2e-2);
  EXPECT_LT(moderate, 2e-1);
  EXPECT_LT(moderate_fine, 0.7 * moderate);
  EXPECT_GT(moderate_fine, 0.3 * moderate);  // first order: about half
}

TEST(AcrobotBox2d, ZeroTorqueApproximatelyConservesEnergy) {
  // Box2D's velocity projection removes energy at a rate ~ h omega^2 (it never adds any).
  // From (1.0, 0.5, 0, 0), measured relative losses: over 1 s 0.55% (10 sub-steps) and 0.18%
  // (40); over 10 s 18% and 4.2% (the swing speeds up, and the loss grows with omega^2).
  // Checked: over 1 s the default loses less than 1.5%, it is a loss (never a gain), and it
  // shrinks at least ~linearly with the sub-step.
  const AcrobotParams p;
  const Eigen::Vector4d s0 = S(1.0, 0.5, 0.0, 0.0);
  const double e0 = AcrobotEnergy(p, s0);
  auto loss = [&](int substeps, int steps) {
    AcrobotBox2d env = MakeBox2d(substeps);
    env.SetState(s0);
    for (int t = 0; t < steps; ++t) env.Step(1);
    return (e0 - AcrobotEnergy(p, env.raw_state())) / std::abs(e0);
  };
  const double loss10_1s = loss(10, 5), loss40_1s = loss(40, 5);
  const double loss10_10s = loss(10, 50), loss40_10s = loss(40, 50);
  std::printf("box2d relative energy loss: 1 s: %.3g (10 sub-steps), %.3g (40); 10 s: %.3g, %.3g\n",
              loss10_1s, loss40_1s, loss10_10s, loss40_10s);
  EXPECT_GT(loss10_1s, 0.0);
  EXPECT_LT(loss10_1s, 0.015);
  EXPECT_LT(loss40_1s, 0.5 * loss10_1s);
  EXPECT_LT(loss40_10s, 0.5 * loss10_10s);
}

TEST(AcrobotBox2d, InertiaIsGymnasiumsAndNotARods) {
  // With I = 1 about the centre (Gymnasium) rather than m L^2 / 12 = 1/12 (a box shape), the
  // small-oscillation frequencies differ by a factor > 1.5; the first step from a tilted rest
  // state must match the fine twin's to the short-horizon tolerance above.
  AcrobotBox2d box = MakeBox2d(40);
  Acrobot twin = FineTwin();
  box.SetState(S(0.3, 0.0, 0.0, 0.0));
  twin.SetState(S(0.3, 0.0, 0.0, 0.0));
  box.Step(1);
  twin.Step(1);
  EXPECT_NEAR(box.raw_state()(2), twin.raw_state()(2), 5e-3);
  EXPECT_NEAR(box.raw_state()(0), twin.raw_state()(0), 2e-3);
}

TEST(AcrobotBox2d, TooFewSubstepsAreRejected) {
  // Box2D caps rotation at pi/2 per b2World::Step: 5 sub-steps of 0.04 s allow 39 rad/s < 13 pi.
  AcrobotBox2d::Options o;
  o.substeps = 5;
  try {
    AcrobotBox2d env(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("substeps = 5"), std::string::npos) << e.what();
  }
  o.substeps = 6;
  EXPECT_NO_THROW(AcrobotBox2d{o});
}

// ---- Acrobot-v1's episode semantics on both backends (as the registry builds them) ------------

// Torque along the elbow's velocity dtheta2 pumps energy in: it reaches the goal in about 90
// steps with the analytic and 110 with the box2d backend.
int Pump(const Eigen::VectorXd& obs) { return obs(5) > 0.0 ? 2 : 0; }

EnvOptions OnBackend(const std::string& backend) {
  EnvOptions o;
  o.backend = backend;
  return o;
}

TEST(AcrobotEpisodes, PumpingEndsEveryEpisodeWithMinusOneRewardsUntilTheTerminalZero) {
  for (const std::string backend : {"analytic", "box2d"}) {
    auto env = MakeEnvironment("acrobot", OnBackend(backend));
    const rl::EnvSpec& spec = env->spec();
    for (int episode = 0; episode < 10; ++episode) {
      Eigen::VectorXd obs = env->Reset(300 + episode);
      bool terminated = false;
      for (int t = 1; t <= 500 && !terminated; ++t) {
        const rl::StepResult r = env->Step(Pump(obs));
        terminated = r.terminated;
        ASSERT_EQ(r.reward, terminated ? 0.0 : -1.0) << backend << " step " << t;
        ASSERT_FALSE(r.truncated) << backend << " step " << t;
        // Fast states stay inside the declared bounds (the velocities are clipped).
        for (int i = 0; i < spec.obs_dim; ++i) {
          ASSERT_GE(r.obs(i), spec.obs_low(i)) << backend << " step " << t << " obs " << i;
          ASSERT_LE(r.obs(i), spec.obs_high(i)) << backend << " step " << t << " obs " << i;
        }
        obs = r.obs;
      }
      EXPECT_TRUE(terminated) << backend << " episode " << episode;
    }
  }
}

TEST(AcrobotEpisodes, ZeroTorqueIsTruncatedAtStep500AndATerminalLastStepCarriesBothFlags) {
  for (const std::string backend : {"analytic", "box2d"}) {
    auto env = MakeEnvironment("acrobot", OnBackend(backend));
    // From a reset state near the bottom, energy conservation keeps the tip far below the goal.
    env->Reset(21);
    for (int t = 1; t <= 500; ++t) {
      const rl::StepResult r = env->Step(1);
      ASSERT_FALSE(r.terminated) << backend << " step " << t;
      ASSERT_EQ(r.truncated, t == 500) << backend << " step " << t;
    }
    EnvOptions o = OnBackend(backend);
    o.max_episode_steps = 0;
    rl::TimeLimit one_step(MakeEnvironment("acrobot", o), 1);
    one_step.SetState(S(kPi, 0.0, 0.0, 0.0));  // both links up: tip height 2 > 1
    const rl::StepResult r = one_step.Step(1);
    EXPECT_TRUE(r.terminated) << backend;
    EXPECT_TRUE(r.truncated) << backend;
  }
}

}  // namespace acrobot_test
}  // namespace rkhs::envs
