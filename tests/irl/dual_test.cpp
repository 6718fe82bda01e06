// The IRL dual G(theta): closed forms at theta = 0, central finite differences of its gradient,
// invariance to constant shifts, the functional update's fixed point, and G* against an
// independent SciPy BFGS minimization.
#include "rkhs/irl/dual.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace dual_test {

using rkhs::irl::DualEvaluation;
using rkhs::irl::DualOptions;
using rkhs::irl::EvaluateDual;

// G to round-off: soft policy iteration to 1e-14.
DualOptions Exact() { return DualOptions::Exact(1e-14); }

// A Garnet MDP with a random positive expert occupancy and, optionally, random features.
rkhs::tabular::TabularMdp RandomCase(int features, unsigned seed) {
  rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(8, 3, 3, seed, 0.9);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.1, 1.0), n(-1.0, 1.0);
  mdp.expert_occupancy.resize(8, 3);
  for (int s = 0; s < 8; ++s)
    for (int a = 0; a < 3; ++a) mdp.expert_occupancy(s, a) = u(rng);
  mdp.expert_occupancy /= mdp.expert_occupancy.sum();
  mdp.beta = 0.7;
  if (features > 0) {
    mdp.features.resize(24, features);
    for (int i = 0; i < 24; ++i)
      for (int k = 0; k < features; ++k) mdp.features(i, k) = n(rng);
  }
  mdp.theta.resize(mdp.feature_dim());
  for (Eigen::Index k = 0; k < mdp.theta.size(); ++k) mdp.theta(k) = n(rng);
  mdp.Validate();
  return mdp;
}

// At theta = 0: the policy is uniform, V = log A / (1 - gamma), G = (1 - gamma) mu0 . V +
// beta log sum rho_E = log 2 (two actions), and rho_hat = rho_E, so grad G = rho_pi - rho_E.
TEST(Dual, KakadeAtZeroMatchesTheClosedForm) {
  const auto mdp = rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9));
  const DualEvaluation e = EvaluateDual(mdp, Eigen::VectorXd::Zero(4), Exact());
  ASSERT_TRUE(e.has_dual);
  EXPECT_NEAR(e.dual, std::log(2.0), 1e-14);
  EXPECT_LE((e.occupancy.array() - 0.25).abs().maxCoeff(), 1e-14);
  const Eigen::VectorXd expected =
      Eigen::VectorXd::Constant(4, 0.25) - rkhs::irl::FlattenStateAction(mdp.expert_occupancy);
  EXPECT_LE((e.gradient - expected).lpNorm<Eigen::Infinity>(), 1e-14);
  // The expert (soft-optimal for theta = (1, 0, 2, 0)) mostly stays in state 1; the numbers
  // from an independent NumPy soft value iteration.
  EXPECT_NEAR(mdp.expert_occupancy(1, 0), 0.84814480374, 1e-10);
  EXPECT_NEAR(mdp.expert_occupancy(0, 0), 0.05044734885916875, 1e-12);
}

// Central differences with h = 1e-5: truncation ~h^2 |G'''| ~ 1e-10 and round-off ~1e-16 / h =
// 1e-11, so a relative error of 1e-6 has a margin of 10^3 yet catches any wrong term (a missing
// beta, a wrong sign, a missing occupancy normalization are all O(1)).
TEST(Dual, GradientMatchesCentralFiniteDifferences) {
  for (int features : {0, 5}) {
    const auto mdp = RandomCase(features, 3u + static_cast<unsigned>(features));
    const DualEvaluation e = EvaluateDual(mdp, mdp.theta, Exact());
    const double h = 1e-5;
    Eigen::VectorXd fd(mdp.theta.size());
    for (Eigen::Index k = 0; k < fd.size(); ++k) {
      Eigen::VectorXd tp = mdp.theta, tm = mdp.theta;
      tp(k) += h;
      tm(k) -= h;
      fd(k) = (EvaluateDual(mdp, tp, Exact()).dual - EvaluateDual(mdp, tm, Exact()).dual) / (2 * h);
    }
    ASSERT_GT(e.gradient.norm(), 1e-3);
    EXPECT_LE((fd - e.gradient).norm() / e.gradient.norm(), 1e-6) << "features " << features;
  }
}

TEST(Dual, IsInvariantToAConstantAddedToTheReward) {
  const auto mdp = RandomCase(0, 5);
  const DualEvaluation a = EvaluateDual(mdp, mdp.theta, Exact());
  const DualEvaluation b = EvaluateDual(mdp, (mdp.theta.array() + 2.5).matrix(), Exact());
  EXPECT_NEAR(a.dual, b.dual, 1e-12);
  EXPECT_LE((a.gradient - b.gradient).lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_LE((a.values.policy - b.values.policy).lpNorm<Eigen::Infinity>(), 1e-12);
}

// The functional update's fixed point theta = beta log(rho_E / rho_pi) has rho_hat ∝ rho_E
// exp(-theta / beta) = rho_pi: the agent matches the regularized target (grad G = 0). (The
// agent does not match rho_E itself: the entropy term keeps rho_pi* != rho_E; at the optimum of
// the two-state case rho_pi* = rho_hat, which the test checks.) G there is not above G at
// perturbed theta, and it equals the Newton minimum.
TEST(Dual, FunctionalFixedPointMatchesTheTargetAndMinimizesG) {
  const auto mdp = rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9));
  rkhs::irl::RewardUpdateOptions o;
  o.rule = rkhs::irl::UpdateRule::kFunctional;
  o.step = 0.5;
  o.iterations = 200;
  o.dual = Exact();
  const auto run = rkhs::irl::RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), 0.0, o);
  const DualEvaluation e = EvaluateDual(mdp, run.theta, Exact());
  // A fixed point: the update direction vanishes.
  EXPECT_LE(rkhs::irl::FunctionalDirection(mdp, e).lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_LE((e.occupancy - e.target_occupancy).lpNorm<Eigen::Infinity>(), 1e-13);
  EXPECT_LE(e.gradient.lpNorm<Eigen::Infinity>(), 1e-13);
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 20; ++k) {
    Eigen::VectorXd p(4);
    for (int i = 0; i < 4; ++i) p(i) = n(rng);
    for (double scale : {1e-3, 1e-1, 1.0}) {
      EXPECT_GE(EvaluateDual(mdp, run.theta + scale * p, Exact()).dual, e.dual - 1e-15);
    }
  }
  const auto newton = rkhs::irl::MinimizeDualNewton(mdp, Eigen::VectorXd::Zero(4));
  ASSERT_TRUE(newton.converged()) << newton.BriefReport();
  EXPECT_NEAR(newton.dual, e.dual, 1e-14);
}

// G* of the two-state case (gamma 0.9, beta 1, mu0 = (1/2, 1/2), expert soft-optimal for
// (1, 0, 2, 0)) from an independent implementation: NumPy soft value iteration and
// scipy.optimize.minimize(method="BFGS", gtol=1e-12) gave 0.346631650404876 and theta* =
// (-0.0305598, -0.0660669, 0.7805598, -0.6839331) (+ any constant). BFGS's gradient tolerance
// bounds its G error by ~1e-14.
TEST(DualNewton, MatchesAnIndependentQuasiNewtonMinimum) {
  const auto mdp = rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9));
  const auto r = rkhs::irl::MinimizeDualNewton(mdp, Eigen::VectorXd::Zero(4));
  ASSERT_TRUE(r.converged()) << r.BriefReport();
  EXPECT_LE(r.iterations, 15);
  EXPECT_NEAR(r.dual, 0.346631650404876, 1e-12);
  Eigen::Vector4d ref(-0.030559786672968426, -0.0660668565677369, 0.7805597866739307,
                      -0.6839331434332698);
  // Compare up to the constant shift (the null direction).
  const Eigen::Vector4d diff = r.theta - ref;
  EXPECT_LE((diff.array() - diff.mean()).abs().maxCoeff(), 1e-6);
}

TEST(Dual, WithoutAnExpertThereIsNoDualAndTheUpdatesRefuse) {
  const auto mdp = rkhs::tabular::KakadeTwoStateMdp(0.9);
  const DualEvaluation e = EvaluateDual(mdp, mdp.theta);
  EXPECT_FALSE(e.has_dual);
  EXPECT_NEAR(e.occupancy.sum(), 1.0, 1e-14);
  EXPECT_THROW(rkhs::irl::MinimizeDualNewton(mdp, mdp.theta), rkhs::Error);
  EXPECT_THROW(rkhs::irl::RunRewardUpdates(mdp, mdp.theta, 0.0), rkhs::Error);
}

}  // namespace dual_test
