// Reward updates on the two-state case: each converges to G*, the trust-region step meets its
// KL bound, explicit identity features reproduce the one-hot path (the projection is exact),
// the grid search returns the best grid step, and zero occupancies are refused by name.
#include "rkhs/irl/reward_update.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace {

using rkhs::irl::RewardUpdateOptions;
using rkhs::irl::RunRewardUpdates;
using rkhs::irl::UpdateRule;

rkhs::tabular::TabularMdp Kakade() {
  return rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9));
}

double GStar(const rkhs::tabular::TabularMdp& mdp) {
  const auto r = rkhs::irl::MinimizeDualNewton(mdp, Eigen::VectorXd::Zero(mdp.feature_dim()));
  EXPECT_TRUE(r.converged()) << r.BriefReport();
  return r.dual;
}

RewardUpdateOptions Options(UpdateRule rule, double step, int iterations) {
  RewardUpdateOptions o;
  o.rule = rule;
  o.step = step;
  o.iterations = iterations;
  return o;
}

TEST(RewardUpdate, DefaultOptionsAreValid) {
  std::string why;
  EXPECT_TRUE(RewardUpdateOptions{}.IsValid(&why)) << why;
  EXPECT_TRUE(rkhs::irl::DualOptions{}.IsValid(&why)) << why;
  EXPECT_TRUE(rkhs::irl::DualNewtonOptions{}.IsValid(&why)) << why;
  EXPECT_TRUE(rkhs::irl::GeometryOptions{}.IsValid(&why)) << why;
  EXPECT_TRUE(rkhs::tabular::OccupancyOptions{}.IsValid(&why)) << why;
  // Nested keys are published once, under their prefix.
  EXPECT_TRUE(RewardUpdateOptions::Schema().Has("dual.soft.tolerance"));
  EXPECT_TRUE(RewardUpdateOptions::Schema().Has("dual.occupancy.method"));
  RewardUpdateOptions o;
  o.step = -1.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("step = -1"), std::string::npos) << why;
}

// Gaps are >= 0 up to the soft-value tolerance (1e-12 default, times 1 - gamma in G), and every
// rule reaches 1e-8 in 200 iterations at a stable step (the grid search of `rkhs irl converge`
// finds the best steps 0.42, 1.78, 0.42 and 0.056 nats; vanilla diverges beyond 2 /
// lambda_max(Hbar) ~ 2.5, natural at 0.5).
TEST(RewardUpdate, EveryRuleConvergesToTheNewtonMinimum) {
  const auto mdp = Kakade();
  const double g_star = GStar(mdp);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(4);
  for (const auto& [rule, step] : {std::pair{UpdateRule::kFunctional, 0.5},
                                   std::pair{UpdateRule::kVanilla, 1.5},
                                   std::pair{UpdateRule::kNatural, 0.3},
                                   std::pair{UpdateRule::kTrustRegion, 0.05}}) {
    const auto r = RunRewardUpdates(mdp, zero, g_star, Options(rule, step, 200));
    EXPECT_EQ(r.termination, rkhs::tabular::Termination::kConverged) << r.BriefReport();
    ASSERT_EQ(r.records.size(), 201u) << r.BriefReport();
    EXPECT_NEAR(r.records[0].gap, std::log(2.0) - g_star, 1e-12);
    for (const auto& it : r.records) EXPECT_GE(it.gap, -1e-12) << r.BriefReport();
    EXPECT_GE(r.iterations_to_tol, 1);
    EXPECT_LE(r.records[static_cast<std::size_t>(r.iterations_to_tol)].gap, 1e-8);
    EXPECT_GT(r.records[static_cast<std::size_t>(r.iterations_to_tol - 1)].gap, 1e-8);
  }
}

TEST(RewardUpdate, VanillaWithAHugeStepIsReportedAsDiverged) {
  const auto mdp = Kakade();
  const auto r = RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), GStar(mdp),
                                  Options(UpdateRule::kVanilla, 1e13, 5));
  EXPECT_EQ(r.termination, rkhs::tabular::Termination::kDiverged) << r.BriefReport();
}

// Every trust-region step has E_{rho_{i+1}} KL(pi_{i+1} || pi_i) <= zeta, and reaches at least
// zeta (1 - kl_rtol) unless the full step eps = max_step already fits.
TEST(RewardUpdate, TrustRegionStepMeetsItsKlBound) {
  const auto mdp = Kakade();
  const double g_star = GStar(mdp);
  for (double zeta : {1e-3, 1e-2, 1e-1}) {
    RewardUpdateOptions o = Options(UpdateRule::kTrustRegion, zeta, 30);
    const auto r = RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), g_star, o);
    ASSERT_NE(r.termination, rkhs::tabular::Termination::kNumericalFailure) << r.BriefReport();
    int bounded = 0;
    for (std::size_t i = 1; i < r.records.size(); ++i) {
      const auto& it = r.records[i];
      EXPECT_LE(it.kl, zeta * (1.0 + 1e-12)) << "zeta " << zeta << " iteration " << i;
      EXPECT_GT(it.step, 0.0);
      EXPECT_LE(it.step, o.max_step);
      if (it.step < o.max_step) {
        ++bounded;
        EXPECT_GE(it.kl, zeta * (1.0 - o.kl_rtol)) << "zeta " << zeta << " iteration " << i;
      }
    }
    if (zeta == 1e-3) {
      EXPECT_GT(bounded, 0) << "the smallest bound must be active";
    }
  }
}

// Identity features given explicitly go through the least-squares projection, one-hot
// features do not: the projection of a function already in span psi is exact, so both give the
// same iterates.
TEST(RewardUpdate, ExplicitIdentityFeaturesReproduceTheOneHotPath) {
  const auto mdp = Kakade();
  auto explicit_features = mdp;
  explicit_features.features = Eigen::MatrixXd::Identity(4, 4);
  const double g_star = GStar(mdp);
  for (UpdateRule rule : {UpdateRule::kFunctional, UpdateRule::kNatural}) {
    const auto a = RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), g_star, Options(rule, 0.3, 10));
    const auto b = RunRewardUpdates(explicit_features, Eigen::VectorXd::Zero(4), g_star,
                                    Options(rule, 0.3, 10));
    ASSERT_EQ(a.records.size(), b.records.size());
    for (std::size_t i = 0; i < a.records.size(); ++i)
      EXPECT_NEAR(a.records[i].gap, b.records[i].gap, 1e-12);
    EXPECT_LE((a.theta - b.theta).lpNorm<Eigen::Infinity>(), 1e-10);
  }
}

TEST(RewardUpdate, StepSearchReturnsTheBestGridStep) {
  const auto mdp = Kakade();
  const double g_star = GStar(mdp);
  const auto s = rkhs::irl::SearchBestStep(mdp, Eigen::VectorXd::Zero(4), g_star,
                                           Options(UpdateRule::kFunctional, 1.0, 40));
  ASSERT_EQ(s.steps.size(), s.iterations_to_tol.size());
  ASSERT_GE(s.best.iterations_to_tol, 0);
  for (std::size_t i = 0; i < s.steps.size(); ++i) {
    if (s.iterations_to_tol[i] >= 0) {
      EXPECT_GE(s.iterations_to_tol[i], s.best.iterations_to_tol);
    }
  }
  EXPECT_EQ(s.best.step, s.best_step);
  // Steps well beyond 2 make the functional update oscillate without converging.
  EXPECT_LT(s.best_step, 2.0);
}

TEST(RewardUpdate, ZeroOccupanciesAreRefusedNamingStateAndAction) {
  auto mdp = Kakade();
  mdp.expert_occupancy(1, 1) = 0.0;
  mdp.expert_occupancy /= mdp.expert_occupancy.sum();
  try {
    RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), 0.0, Options(UpdateRule::kFunctional, 0.5, 3));
    FAIL();
  } catch (const rkhs::Error& e) {
    EXPECT_NE(std::string(e.what()).find("(state 1, action 1)"), std::string::npos) << e.what();
  }
  // The vanilla gradient needs no log-ratio: it runs.
  EXPECT_NO_THROW(RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), 0.0,
                                   Options(UpdateRule::kVanilla, 1.0, 3)));
}

}  // namespace
