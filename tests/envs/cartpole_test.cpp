// CartPole: the analytic backend against independently derived values (exact rational first
// steps, the Lagrangian mass-matrix form of the equations, mirror symmetry), and the Box2D
// backend against its analytic twins.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {
namespace cartpole_test {

CartPole MakeAnalytic(EulerScheme integrator, int substeps = 1, bool wide = false) {
  CartPole::Options o;
  o.integrator = integrator;
  o.substeps = substeps;
  if (wide) {  // no termination, to follow a trajectory for as long as a test wants
    o.params.x_threshold = 1e9;
    o.params.theta_threshold_radians = 1e9;
  }
  return CartPole(o);
}

CartPoleBox2d::Options WideBox2d(int substeps = 1) {
  CartPoleBox2d::Options o;
  o.substeps = substeps;
  o.params.x_threshold = 1e9;
  o.params.theta_threshold_radians = 1e9;
  return o;
}

Eigen::VectorXd State(double x, double x_dot, double theta, double theta_dot) {
  Eigen::VectorXd s(4);
  s << x, x_dot, theta, theta_dot;
  return s;
}

// Accelerations from the Lagrangian in mass-matrix form (an independent derivation): with the
// pole a uniform rod of half-length l (inertia 4/3 m l^2 about its pivot),
//   [ M          m l cos t  ] [x_acc    ]   [ F + m l sin t theta_dot^2 ]
//   [ m l cos t  4/3 m l^2  ] [theta_acc] = [ m g l sin t               ].
Eigen::Vector2d LagrangianAccelerations(const CartPoleParams& p, double theta, double theta_dot,
                                        double force) {
  const double m = p.masspole, l = p.length, total = p.masscart + p.masspole;
  Eigen::Matrix2d mass;
  mass << total, m * l * std::cos(theta), m * l * std::cos(theta), 4.0 / 3.0 * m * l * l;
  const Eigen::Vector2d rhs(force + m * l * std::sin(theta) * theta_dot * theta_dot,
                            m * p.gravity * l * std::sin(theta));
  return mass.partialPivLu().solve(rhs);
}

// Each of env's raw state components (x, x_dot, theta, theta_dot) within 1e-15 of `expected`'s.
void ExpectRawStateNear(const CartPole& env, const Eigen::Vector4d& expected) {
  const Eigen::Vector4d s = env.raw_state();
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(s(i), expected(i), 1e-15) << "component " << i;
}

TEST(CartPoleAnalytic, FirstTwoEulerStepsFromRestMatchHandComputedRationals) {
  // From s = 0 with F = +10: sin 0 = 0, cos 0 = 1, so
  //   temp      = 10 / 1.1                               = 100/11
  //   theta_acc = (0 - 100/11) / (0.5 (4/3 - 0.1/1.1))   = -(100/11) / (41/66) = -600/41
  //   x_acc     = 100/11 - 0.05 (-600/41) / 1.1          = 400/41
  // Euler step 1: x = 0, x_dot = 0.02 * 400/41 = 8/41, theta = 0, theta_dot = -12/41.
  // Step 2: theta is still 0, so the accelerations repeat: x = 0.02 * 8/41 = 4/1025,
  // x_dot = 16/41, theta = 0.02 * (-12/41) = -6/1025, theta_dot = -24/41.
  // Tolerance 1e-15: a handful of double roundings of numbers of order 1.
  CartPole env = MakeAnalytic(EulerScheme::kExplicit);
  env.SetState(State(0, 0, 0, 0));
  env.Step(1);
  const Eigen::Vector4d s1 = env.raw_state();
  EXPECT_EQ(s1(0), 0.0);
  EXPECT_NEAR(s1(1), 8.0 / 41.0, 1e-15);
  EXPECT_EQ(s1(2), 0.0);
  EXPECT_NEAR(s1(3), -12.0 / 41.0, 1e-15);
  env.Step(1);
  ExpectRawStateNear(env, {4.0 / 1025.0, 16.0 / 41.0, -6.0 / 1025.0, -24.0 / 41.0});
}

TEST(CartPoleAnalytic, FirstSemiImplicitStepUpdatesPositionsWithNewVelocities) {
  // Same accelerations as above; the positions use the new velocities:
  // x = 0.02 * 8/41 = 4/1025 and theta = 0.02 * (-12/41) = -6/1025 already after one step.
  CartPole env = MakeAnalytic(EulerScheme::kSemiImplicit);
  env.SetState(State(0, 0, 0, 0));
  env.Step(1);
  ExpectRawStateNear(env, {4.0 / 1025.0, 8.0 / 41.0, -6.0 / 1025.0, -12.0 / 41.0});
}

TEST(CartPoleAnalytic, EquationsMatchTheLagrangianMassMatrixForm) {
  // Gymnasium's closed form eliminates x_acc by hand; the 2x2 solve is another route to the
  // same accelerations. Tolerance 1e-12 relative: both are a few roundings of O(10) numbers.
  const CartPoleParams p;
  std::mt19937_64 rng = rkhs::base::MakeGenerator(1);
  for (int i = 0; i < 1000; ++i) {
    const double theta = rkhs::base::UniformReal(rng, -1.5, 1.5);
    const double theta_dot = rkhs::base::UniformReal(rng, -5.0, 5.0);
    const double force = i % 2 ? p.force_mag : -p.force_mag;
    const CartPoleAccelerations a = CartPoleDynamics(p, theta, theta_dot, force);
    const Eigen::Vector2d ref = LagrangianAccelerations(p, theta, theta_dot, force);
    EXPECT_NEAR(a.x_acc, ref(0), 1e-12 * (1 + std::abs(ref(0))));
    EXPECT_NEAR(a.theta_acc, ref(1), 1e-12 * (1 + std::abs(ref(1))));
  }
}

TEST(CartPoleAnalytic, FiftyEulerStepsMatchAnIndependentEulerIntegration) {
  // Explicit Euler on the mass-matrix accelerations, written out here, against the env over
  // 50 steps (1 s) from many states. Differences start at round-off (1e-16) and grow with the
  // upright pole's instability (rate sqrt(g / (4/3 l)) ~ 3.8/s, so ~e^4 over 1 s): 1e-12.
  const CartPoleParams p;
  std::mt19937_64 rng = rkhs::base::MakeGenerator(2);
  double worst = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    CartPole env = MakeAnalytic(EulerScheme::kExplicit, 1, true);
    Eigen::Vector4d ref;
    for (int i = 0; i < 4; ++i) ref(i) = rkhs::base::UniformReal(rng, -0.2, 0.2);
    env.SetState(ref);
    for (int t = 0; t < 50; ++t) {
      const int action = rkhs::base::UniformInt(rng, 2);
      const double force = action == 1 ? p.force_mag : -p.force_mag;
      const Eigen::Vector2d acc = LagrangianAccelerations(p, ref(2), ref(3), force);
      ref = Eigen::Vector4d(ref(0) + p.tau * ref(1), ref(1) + p.tau * acc(0),
                            ref(2) + p.tau * ref(3), ref(3) + p.tau * acc(1));
      env.Step(action);
      worst = std::max(worst, (env.raw_state() - ref).cwiseAbs().maxCoeff());
    }
  }
  EXPECT_LT(worst, 1e-12);
}

TEST(CartPoleAnalytic, MirroredStateAndActionGiveTheMirroredTrajectoryExactly) {
  // The equations are odd in (x, x_dot, theta, theta_dot, F) and IEEE arithmetic is exactly
  // sign-symmetric (sin(-t) = -sin(t) in glibc, cos even), so the mirror is exact: no tolerance.
  for (auto integrator : {EulerScheme::kExplicit, EulerScheme::kSemiImplicit}) {
    CartPole a = MakeAnalytic(integrator, 1, true);
    CartPole b = MakeAnalytic(integrator, 1, true);
    const Eigen::VectorXd s0 = State(0.1, -0.3, 0.07, 0.4);
    a.SetState(s0);
    b.SetState(-s0);
    std::mt19937_64 rng = rkhs::base::MakeGenerator(3);
    for (int t = 0; t < 200; ++t) {
      const int action = rkhs::base::UniformInt(rng, 2);
      a.Step(action);
      b.Step(1 - action);
      ASSERT_EQ(a.raw_state(), Eigen::Vector4d(-b.raw_state())) << "step " << t;
    }
  }
}

TEST(CartPoleAnalytic, SubstepsConvergeToTheOde) {
  // K sub-steps of a first-order scheme: error ~ C / K, so K = 200 and K = 400 differ by about
  // half the K = 200 error, and Euler and semi-implicit agree ever better.
  auto run = [](EulerScheme integrator, int substeps) {
    CartPole env = MakeAnalytic(integrator, substeps, true);
    env.SetState(State(0.0, 0.2, 0.1, -0.2));
    for (int t = 0; t < 10; ++t) env.Step(t % 3 == 0 ? 0 : 1);
    return Eigen::Vector4d(env.raw_state());
  };
  const double gap_coarse =
      (run(EulerScheme::kExplicit, 10) - run(EulerScheme::kSemiImplicit, 10)).norm();
  const double gap_fine =
      (run(EulerScheme::kExplicit, 400) - run(EulerScheme::kSemiImplicit, 400)).norm();
  EXPECT_LT(gap_fine, gap_coarse / 30.0);  // 40x finer: first order gives ~1/40
  EXPECT_GT(gap_fine, gap_coarse / 60.0);
}

TEST(CartPoleAnalytic, SuttonBartoRewardIsZeroThenMinusOneOnTermination) {
  CartPole::Options o;
  o.params.sutton_barto_reward = true;
  CartPole env(o);
  env.SetState(State(2.3, 1.0, 0.0, 0.0));
  rkhs::rl::StepResult r = env.Step(1);
  int steps = 1;
  while (!r.terminated) {
    EXPECT_EQ(r.reward, 0.0);
    r = env.Step(1);
    ++steps;
  }
  EXPECT_EQ(r.reward, -1.0);
  EXPECT_LE(steps, 10);
}

TEST(CartPoleAnalytic, ObservationIsTheStateRoundedToFloat32) {
  CartPole env;
  env.Reset(4);
  env.Step(1);
  const Eigen::VectorXd obs = env.Observation();
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(obs(i), static_cast<double>(static_cast<float>(env.raw_state()(i))));
  }
  EXPECT_NE(Eigen::VectorXd(env.raw_state()), obs);  // the state itself is float64
  CartPole::Options o;
  o.params.float32_observations = false;
  CartPole exact(o);
  exact.Reset(4);
  exact.Step(1);
  EXPECT_EQ(exact.Observation(), Eigen::VectorXd(env.raw_state()));
}

TEST(CartPoleAnalytic, TerminationIsStrictOnTheNewState) {
  // From rest at x = 2.4 the Euler step keeps x = 2.4 + 0.02 * 0 = 2.4 exactly: not terminal
  // (|x| > 2.4 is strict); one ulp further out is. Likewise for theta.
  const CartPoleParams p;
  CartPole env;
  env.SetState(State(p.x_threshold, 0.0, 0.0, 0.0));
  EXPECT_FALSE(env.Step(1).terminated);
  env.SetState(State(std::nextafter(p.x_threshold, 3.0), 0.0, 0.0, 0.0));
  EXPECT_TRUE(env.Step(1).terminated);
  env.SetState(State(0.0, 0.0, -p.theta_threshold_radians, 0.0));
  EXPECT_FALSE(env.Step(0).terminated);
  env.SetState(State(0.0, 0.0, std::nextafter(-p.theta_threshold_radians, -1.0), 0.0));
  EXPECT_TRUE(env.Step(0).terminated);
}

// ---- Box2D against its analytic twins ---------------------------------------------------------

Eigen::Vector4d RunTen(rkhs::rl::Environment& env, const Eigen::VectorXd& s0, int action) {
  env.SetState(s0);
  for (int t = 0; t < 10; ++t) env.Step(action);
  return Eigen::Vector4d(env.state());
}

TEST(CartPoleBox2d, ReproducesTheSpecReferenceCheck) {
  // docs/environments.md, "What the Box2D backends must be": from theta = 0.05 at rest, ten steps
  // of +10 N. The twins' values are given to 5 decimals (tolerance 5e-6 = half a unit of the last
  // digit).
  const Eigen::VectorXd s0 = State(0.0, 0.0, 0.05, 0.0);
  CartPole euler = MakeAnalytic(EulerScheme::kExplicit, 1, true);
  CartPole semi = MakeAnalytic(EulerScheme::kSemiImplicit, 1, true);
  const Eigen::Vector4d e = RunTen(euler, s0, 1);
  const Eigen::Vector4d si = RunTen(semi, s0, 1);
  EXPECT_NEAR(e(0), 0.17525, 5e-6);
  EXPECT_NEAR(e(2), -0.20627, 5e-6);
  EXPECT_NEAR(si(0), 0.21448, 5e-6);
  EXPECT_NEAR(si(2), -0.27137, 5e-6);
  // The spec's run (20 velocity / 10 position iterations, one b2World::Step per decision step,
  // bodies left free-running) put Box2D at x = 0.21443, theta = -0.27080: 5e-5 and 6e-4 from
  // the semi-implicit twin. This backend re-places the bodies on the joint manifold at every
  // decision step and lands closer: measured x = 0.21454, theta = -0.27138 (6e-5, 1e-5 off).
  // Tolerance 3e-4, below the spec's expectation of ~1e-3 over ten steps.
  CartPoleBox2d::Options o = WideBox2d();
  o.velocity_iterations = 20;
  o.position_iterations = 10;
  CartPoleBox2d box(o);
  const Eigen::Vector4d b = RunTen(box, s0, 1);
  EXPECT_NEAR(b(0), si(0), 3e-4);
  EXPECT_NEAR(b(2), si(2), 3e-4);
  // ... and a few 1e-2 from Gymnasium's explicit Euler (0.039 in x, 0.065 in theta here).
  EXPECT_GT(std::abs(b(0) - e(0)), 1e-2);
  EXPECT_GT(std::abs(b(2) - e(2)), 1e-2);
}

TEST(CartPoleBox2d, OneStepDiffersFromExplicitEulerByTauSquaredTimesAcceleration) {
  // Semi-implicit positions: x' = x + tau (x_dot + tau x_acc) = Euler's x' + tau^2 x_acc (same
  // for theta); velocities agree to first order. Box2D must show exactly this offset, up to
  // float round-off and its velocity-level joint projection: measured worst 1.1e-4 over 200
  // states (against offsets up to 6.7e-3, i.e. the tau^2 term explains 98% of the gap);
  // tolerance 2.5e-4.
  const CartPoleParams p;
  std::mt19937_64 rng = rkhs::base::MakeGenerator(5);
  CartPoleBox2d box;
  CartPole euler = MakeAnalytic(EulerScheme::kExplicit);
  double worst = 0.0, offset_scale = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd s0(4);
    s0 << rkhs::base::UniformReal(rng, -1, 1), rkhs::base::UniformReal(rng, -1, 1),
        rkhs::base::UniformReal(rng, -0.15, 0.15), rkhs::base::UniformReal(rng, -1, 1);
    const int action = rkhs::base::UniformInt(rng, 2);
    box.SetState(s0);
    box.Step(action);
    euler.SetState(s0);
    euler.Step(action);
    const CartPoleAccelerations acc =
        CartPoleDynamics(p, s0(2), s0(3), action == 1 ? p.force_mag : -p.force_mag);
    const double tau2 = p.tau * p.tau;
    const Eigen::Vector4d d = box.raw_state() - euler.raw_state();
    worst =
        std::max({worst, std::abs(d(0) - tau2 * acc.x_acc), std::abs(d(2) - tau2 * acc.theta_acc),
                  std::abs(d(1)), std::abs(d(3)) * p.tau});
    offset_scale =
        std::max({offset_scale, tau2 * std::abs(acc.x_acc), tau2 * std::abs(acc.theta_acc)});
  }
  std::printf("one step: worst deviation from the tau^2 acc offset %.3g (offsets up to %.3g)\n",
              worst, offset_scale);
  EXPECT_GT(offset_scale, 3e-3);  // the offset itself is ~4e-3 to 7e-3 (docs/environments.md)
  EXPECT_LT(worst, 2.5e-4);
}

TEST(CartPoleBox2d, TracksTheSemiImplicitTwinOverTenStepsFromManyStates) {
  // 200 states around upright, random actions, ten steps (0.2 s). Box2D differs from the
  // semi-implicit twin by its velocity-level joint projection (first order in the step) and
  // float arithmetic; from Gymnasium's Euler by the scheme itself (order tau^2 acc per step).
  // Measured (defaults: 4 velocity / 0 position iterations), max over 200 runs of the largest
  // state component: 1 sub-step 2.7e-2 (positions 1.6e-3, mean 2.0e-3), 2 sub-steps 1.0e-2
  // (positions 5.9e-4, mean 7.1e-4): halving the step halves the error, as a first-order
  // projection error should. Against explicit Euler the mean is 3e-2. Tolerances: the measured
  // maxima with a margin of about 2 (see docs/environments.md).
  std::mt19937_64 rng = rkhs::base::MakeGenerator(6);
  for (int substeps : {1, 2}) {
    CartPoleBox2d box(WideBox2d(substeps));
    CartPole semi = MakeAnalytic(EulerScheme::kSemiImplicit, substeps, true);
    CartPole euler = MakeAnalytic(EulerScheme::kExplicit, 1, true);
    double worst_semi = 0.0, sum_semi = 0.0, sum_euler = 0.0, worst_pos = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
      Eigen::VectorXd s0(4);
      s0 << rkhs::base::UniformReal(rng, -1, 1), rkhs::base::UniformReal(rng, -1, 1),
          rkhs::base::UniformReal(rng, -0.15, 0.15), rkhs::base::UniformReal(rng, -1, 1);
      box.SetState(s0);
      semi.SetState(s0);
      euler.SetState(s0);
      for (int t = 0; t < 10; ++t) {
        const int action = rkhs::base::UniformInt(rng, 2);
        box.Step(action);
        semi.Step(action);
        euler.Step(action);
      }
      const Eigen::Vector4d dd = (box.raw_state() - semi.raw_state()).cwiseAbs();
      worst_pos = std::max({worst_pos, dd(0), dd(2)});
      const double es = dd.maxCoeff();
      worst_semi = std::max(worst_semi, es);
      sum_semi += es;
      sum_euler += (box.raw_state() - euler.raw_state()).cwiseAbs().maxCoeff();
    }
    EXPECT_LT(worst_semi, substeps == 1 ? 5e-2 : 2e-2) << "substeps " << substeps;
    EXPECT_LT(worst_pos, substeps == 1 ? 2.5e-3 : 1e-3) << "substeps " << substeps;
    EXPECT_LT(sum_semi * 10.0, sum_euler) << "Box2D is much closer to the semi-implicit twin";
    std::printf(
        "substeps %d: max |box2d - semi-implicit| = %.3g (positions %.3g), mean %.3g; mean |box2d "
        "- euler| = %.3g\n",
        substeps, worst_semi, worst_pos, sum_semi / 200, sum_euler / 200);
  }
}

TEST(CartPoleBox2d, ClonesAndSetStateAreExact) {
  CartPoleBox2d a;
  a.Reset(3);
  for (int t = 0; t < 5; ++t) a.Step(t % 2);
  auto b = a.Clone();
  CartPoleBox2d c;
  c.SetState(a.state());
  for (int t = 0; t < 20; ++t) {
    a.Step(t % 2);
    b->Step(t % 2);
    c.Step(t % 2);
    ASSERT_EQ(a.state(), b->state());
    ASSERT_EQ(a.state(), c.state());
  }
}

TEST(CartPoleBox2d, InvalidOptionsAreRejected) {
  CartPoleBox2d::Options o;
  o.substeps = 0;
  EXPECT_THROW(CartPoleBox2d{o}, Error);
  CartPole::Options a;
  a.params.masspole = -1;
  try {
    CartPole env(a);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("masspole = -1"), std::string::npos) << e.what();
  }
}

// ---- CartPole-v1's episode semantics on both backends (as the registry builds them) -----------

// A PD balance controller: push toward the side the pole falls to, with a weak pull of the cart
// back to the centre. It keeps both backends alive for 500 steps from every reset state.
int Balance(const Eigen::VectorXd& obs) {
  const double u = 0.05 * obs(0) + 0.1 * obs(1) + 10.0 * obs(2) + 2.0 * obs(3);
  return u > 0.0 ? 1 : 0;
}

EnvOptions OnBackend(const std::string& backend) {
  EnvOptions o;
  o.backend = backend;
  return o;
}

TEST(CartPoleEpisodes, ABalancedPoleIsTruncatedAtStep500AndNeverTerminated) {
  for (const std::string backend : {"analytic", "box2d"}) {
    auto env = MakeEnvironment("cartpole", OnBackend(backend));
    EXPECT_EQ(env->spec().max_episode_steps, 500);
    for (int round = 0; round < 2; ++round) {  // the count restarts at every reset
      Eigen::VectorXd obs = env->Reset(21 + round);
      for (int t = 1; t <= 500; ++t) {
        const rl::StepResult r = env->Step(Balance(obs));
        ASSERT_FALSE(r.terminated) << backend << " step " << t << ": the balancing policy failed";
        ASSERT_EQ(r.truncated, t == 500) << backend << " step " << t;
        ASSERT_EQ(r.reward, 1.0);
        obs = r.obs;
      }
    }
  }
}

TEST(CartPoleEpisodes, RewardIsOneOnEveryStepIncludingTheTerminalOne) {
  for (const std::string backend : {"analytic", "box2d"}) {
    auto env = MakeEnvironment("cartpole", OnBackend(backend));
    std::mt19937_64 rng = rkhs::base::MakeGenerator(17, 1);
    int terminal_episodes = 0;
    for (int episode = 0; episode < 10; ++episode) {
      env->Reset(300 + episode);
      for (int t = 1; t <= 500; ++t) {
        const rl::StepResult r = env->Step(rkhs::base::UniformInt(rng, 2));
        ASSERT_EQ(r.reward, 1.0) << backend << " step " << t;
        if (r.terminated) ++terminal_episodes;
        if (r.terminated || r.truncated) break;
      }
    }
    // The random policy ends every episode by termination (so terminal rewards were seen).
    EXPECT_EQ(terminal_episodes, 10) << backend;
  }
}

TEST(CartPoleEpisodes, ATerminalLastStepCarriesBothFlags) {
  for (const std::string backend : {"analytic", "box2d"}) {
    EnvOptions o = OnBackend(backend);
    o.max_episode_steps = 0;
    rl::TimeLimit one_step(MakeEnvironment("cartpole", o), 1);
    one_step.SetState(State(2.399, 1.0, 0.0, 0.0));  // x passes 2.4 within one step
    const rl::StepResult r = one_step.Step(1);
    EXPECT_TRUE(r.terminated) << backend;
    EXPECT_TRUE(r.truncated) << backend;
  }
}

}  // namespace cartpole_test
}  // namespace rkhs::envs
