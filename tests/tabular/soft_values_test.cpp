// Soft value iteration and soft policy iteration against the soft Bellman equation, each other,
// closed forms (zero reward: V = log A / (1 - gamma)) and reward-shaping invariance.
#include "rkhs/tabular/soft_values.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace soft_values_test {

using rkhs::tabular::SoftValueMethod;
using rkhs::tabular::SoftValueOptions;
using rkhs::tabular::SolveSoftValues;
using rkhs::tabular::Termination;

SoftValueOptions Options(SoftValueMethod method, double tolerance) {
  SoftValueOptions o;
  o.method = method;
  o.tolerance = tolerance;
  return o;
}

TEST(SoftValues, DefaultOptionsAreValidAndBadOnesAreNamed) {
  std::string why;
  EXPECT_TRUE(SoftValueOptions{}.IsValid(&why)) << why;
  SoftValueOptions o;
  o.tolerance = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("tolerance = 0"), std::string::npos) << why;
}

// Zero reward: every action is worth the same, so V = log A + gamma V, V = log A / (1 - gamma),
// and the policy is uniform. Closed form, to the solver's tolerance.
TEST(SoftValues, ZeroRewardGivesTheClosedForm) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(20, 3, 4, 1, 0.9);
  const Eigen::MatrixXd r = Eigen::MatrixXd::Zero(20, 3);
  for (SoftValueMethod m : {SoftValueMethod::kValueIteration, SoftValueMethod::kPolicyIteration}) {
    const auto sv = SolveSoftValues(mdp, r, Options(m, 1e-12));
    ASSERT_TRUE(sv.report.converged()) << sv.report.BriefReport();
    EXPECT_LE((sv.v.array() - std::log(3.0) / 0.1).abs().maxCoeff(), 1e-11);
    EXPECT_LE((sv.policy.array() - 1.0 / 3.0).abs().maxCoeff(), 1e-12);
  }
}

// The stopping rule guarantees |V - V*| <= tol, hence |T V - V| <= (1 + gamma) tol. V* is taken
// from policy iteration at 1e-13 (quadratic convergence to round-off).
TEST(SoftValues, ValueIterationSatisfiesTheSoftBellmanEquationToItsTolerance) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(40, 4, 5, 7, 0.95);
  const Eigen::MatrixXd r = 3.0 * mdp.Rewards();
  const auto exact = SolveSoftValues(mdp, r, Options(SoftValueMethod::kPolicyIteration, 1e-13));
  ASSERT_TRUE(exact.report.converged()) << exact.report.BriefReport();
  EXPECT_LE(exact.report.iterations, 20) << "Newton should converge in a few steps";
  // |V| ~ 90 here: 1e-11 is ~700 ulp, certifiable; 1e-12 would be at the round-off floor.
  for (double tol : {1e-4, 1e-8, 1e-11}) {
    const auto vi = SolveSoftValues(mdp, r, Options(SoftValueMethod::kValueIteration, tol));
    ASSERT_TRUE(vi.report.converged()) << vi.report.BriefReport();
    EXPECT_LE(vi.report.error_bound, tol);
    EXPECT_LE(rkhs::tabular::SoftBellmanResidual(mdp, r, vi.v), (1.0 + mdp.gamma) * tol);
    EXPECT_LE((vi.v - exact.v).lpNorm<Eigen::Infinity>(), tol + 1e-12) << "tol " << tol;
    // A loose tolerance must actually be loose (the test would pass a solver that ignores it
    // only if it also ran to round-off; the iteration count tells them apart).
    if (tol == 1e-4) {
      EXPECT_GT((vi.v - exact.v).lpNorm<Eigen::Infinity>(), 1e-12);
    }
    // pi = exp(Q - V) with Q = r + gamma P V, rows summing to 1.
    EXPECT_LE((vi.policy.rowwise().sum().array() - 1.0).abs().maxCoeff(), 1e-14);
  }
  EXPECT_LE(rkhs::tabular::SoftBellmanResidual(mdp, r, exact.v), 1e-12);
}

TEST(SoftValues, HugeRewardsNeitherOverflowNorLoseThePolicy) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::KakadeTwoStateMdp(0.9);
  const Eigen::MatrixXd r = 1e4 * mdp.Rewards();  // exp(1e5) overflows without the shift
  const auto sv = SolveSoftValues(mdp, r, Options(SoftValueMethod::kPolicyIteration, 1e-6));
  ASSERT_TRUE(sv.report.converged()) << sv.report.BriefReport();
  EXPECT_TRUE(sv.policy.allFinite());
  EXPECT_TRUE(sv.log_policy.allFinite());
  // The greedy policy: move from state 0 (action 1), stay in state 1 (action 0).
  EXPECT_NEAR(sv.policy(0, 1), 1.0, 1e-12);
  EXPECT_NEAR(sv.policy(1, 0), 1.0, 1e-12);
}

TEST(SoftValues, AnIterationCapIsReportedNotHidden) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(10, 2, 3, 2, 0.99);
  SoftValueOptions o = Options(SoftValueMethod::kValueIteration, 1e-12);
  o.max_iterations = 3;
  const auto sv = SolveSoftValues(mdp, mdp.Rewards(), o);
  EXPECT_EQ(sv.report.termination, Termination::kMaxIterations);
  EXPECT_EQ(sv.report.iterations, 3);
  EXPECT_GT(sv.report.error_bound, 1e-12);
}

// Ng et al. (1999): r' = r + c + gamma E[Phi(s')] - Phi(s) has the same soft-optimal policy,
// with V' = V + c / (1 - gamma) - Phi.
TEST(SoftValues, PotentialShapingAndConstantsLeaveThePolicyUnchanged) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(25, 3, 4, 9, 0.9);
  const Eigen::MatrixXd r = mdp.Rewards();
  const Eigen::VectorXd phi = Eigen::VectorXd::LinSpaced(25, -2.0, 3.0).array().sin() * 4.0;
  const Eigen::VectorXd pphi = mdp.transitions * phi;  // row s * A + a
  Eigen::MatrixXd shaped = r;
  const double c = 1.7;
  for (int s = 0; s < 25; ++s)
    for (int a = 0; a < 3; ++a) shaped(s, a) += c + mdp.gamma * pphi(mdp.Row(s, a)) - phi(s);
  const auto o = Options(SoftValueMethod::kPolicyIteration, 1e-13);
  const auto base = SolveSoftValues(mdp, r, o);
  const auto other = SolveSoftValues(mdp, shaped, o);
  ASSERT_TRUE(base.report.converged() && other.report.converged());
  EXPECT_LE((base.policy - other.policy).lpNorm<Eigen::Infinity>(), 1e-12);
  const Eigen::VectorXd expected = base.v.array() + c / (1.0 - mdp.gamma) - phi.array();
  EXPECT_LE((other.v - expected).lpNorm<Eigen::Infinity>(), 1e-11);
  // A reward change that is not a shaping does change the policy (the check can fail).
  Eigen::MatrixXd bumped = r;
  bumped(0, 0) += 0.5;
  EXPECT_GT((SolveSoftValues(mdp, bumped, o).policy - base.policy).lpNorm<Eigen::Infinity>(),
            1e-3);
}

TEST(SoftValues, BadRewardsAreRejectedNamingStateAndAction) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::KakadeTwoStateMdp(0.9);
  Eigen::MatrixXd r = mdp.Rewards();
  r(1, 0) = std::nan("");
  try {
    SolveSoftValues(mdp, r);
    FAIL();
  } catch (const rkhs::Error& e) {
    EXPECT_NE(std::string(e.what()).find("(state 1, action 0)"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SolveSoftValues(mdp, Eigen::MatrixXd::Zero(3, 2)), rkhs::Error);
}

}  // namespace soft_values_test
