// Reward updates on the two-state case: each converges to G*, the trust-region step meets its
// KL bound, explicit identity features reproduce the one-hot path (the projection is exact),
// the grid search returns the best grid step, and zero occupancies are refused by name.
#include "rkhs/irl/reward_update.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "testing/spectra.hpp"

namespace reward_update_test {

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
// lambda_max(Hbar) ~ 2.5, natural-occupancy at 0.5). The seed's natural step has a fixed Fisher
// length and is tested on its own below.
TEST(RewardUpdate, EveryRuleConvergesToTheNewtonMinimum) {
  const auto mdp = Kakade();
  const double g_star = GStar(mdp);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(4);
  for (const auto& [rule, step] :
       {std::pair{UpdateRule::kFunctional, 0.5}, std::pair{UpdateRule::kVanilla, 1.5},
        std::pair{UpdateRule::kNaturalOccupancy, 0.3}, std::pair{UpdateRule::kTrustRegion, 0.05}}) {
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
  for (UpdateRule rule :
       {UpdateRule::kFunctional, UpdateRule::kNatural, UpdateRule::kNaturalOccupancy}) {
    const auto a = RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), g_star, Options(rule, 0.3, 10));
    const auto b = RunRewardUpdates(explicit_features, Eigen::VectorXd::Zero(4), g_star,
                                    Options(rule, 0.3, 10));
    ASSERT_EQ(a.records.size(), b.records.size());
    for (std::size_t i = 0; i < a.records.size(); ++i)
      EXPECT_NEAR(a.records[i].gap, b.records[i].gap, 1e-12);
    EXPECT_LE((a.theta - b.theta).lpNorm<Eigen::Infinity>(), 1e-10);
  }
}

// A small Garnet case whose expert is soft-optimal for the Garnet's reward scaled by 3.
rkhs::tabular::TabularMdp GarnetCase() {
  rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(6, 2, 3, 4, 0.8);
  mdp.theta *= 3.0;
  mdp.beta = 0.5;
  return rkhs::irl::WithSoftOptimalExpert(mdp);
}

rkhs::irl::DualOptions Exact() { return rkhs::irl::DualOptions::Exact(1e-14); }

// F(theta) = E_rho[s s^T] with the score s = grad_theta log rho_theta by central differences of
// the occupancy (independent of the analytic Jacobian).
Eigen::MatrixXd FiniteDifferenceRewardFisher(const rkhs::tabular::TabularMdp& mdp,
                                             const Eigen::VectorXd& theta, double h) {
  const Eigen::Index d = theta.size();
  const Eigen::VectorXd rho =
      rkhs::irl::FlattenStateAction(rkhs::irl::EvaluateDual(mdp, theta, Exact()).occupancy);
  Eigen::MatrixXd score(rho.size(), d);
  for (Eigen::Index k = 0; k < d; ++k) {
    Eigen::VectorXd tp = theta, tm = theta;
    tp(k) += h;
    tm(k) -= h;
    const Eigen::VectorXd rp =
        rkhs::irl::FlattenStateAction(rkhs::irl::EvaluateDual(mdp, tp, Exact()).occupancy);
    const Eigen::VectorXd rm =
        rkhs::irl::FlattenStateAction(rkhs::irl::EvaluateDual(mdp, tm, Exact()).occupancy);
    score.col(k) = (rp.array().log() - rm.array().log()).matrix() / (2.0 * h);
  }
  return score.transpose() * rho.asDiagonal() * score;
}

// Seed 000's natural gradient: M = F(theta), the Fisher information of the occupancy in the
// reward parameters, and the step -eps M^+ grad G / sqrt(grad G^T M^+ grad G). The analytic F
// (from the exact occupancy Jacobian) matches central differences of log rho: with h = 1e-5 the
// truncation error is O(h^2 |d^3 log rho|) ~ 1e-10 and the soft-value tolerance 1e-14 / h adds
// ~1e-9, so 1e-6 relative is loose by three orders. F annihilates the potential-shaping
// directions r = gamma P phi - phi (the policy and rho do not change), so it has rank S A - S for
// one-hot features, not S A - 1 like Cov_rho[psi]. The first natural iterate is theta0 - eps
// F_fd^+ grad G / sqrt(grad G^T F_fd^+ grad G) (relative 1e-5: F_fd's <= 1e-6 error, amplified
// by the pseudo-inverse's smallest kept eigenvalue, 0.09 of the largest on the two-state case by
// NumPy), has Fisher length eps (1e-9: the step is formed from the same F), and differs from the
// natural-occupancy step Cov^-1 grad G (the control: the two metrics are not the same).
TEST(RewardUpdate, NaturalUsesTheRewardFisherAndTheNormalizedStep) {
  for (const auto& mdp : {Kakade(), GarnetCase()}) {
    const int S = mdp.num_states, A = mdp.num_actions;
    const Eigen::Index d = mdp.feature_dim();
    Eigen::VectorXd theta0 = Eigen::VectorXd::LinSpaced(d, -1.0, 1.5);
    const auto e = rkhs::irl::EvaluateDual(mdp, theta0, Exact());
    const Eigen::MatrixXd f = rkhs::irl::RewardFisherInformation(mdp, e);
    const Eigen::MatrixXd f_fd = FiniteDifferenceRewardFisher(mdp, theta0, 1e-5);
    EXPECT_LE((f - f_fd).norm() / f.norm(), 1e-6);
    // Every shaping direction is a null direction; the rank is S A - S.
    std::mt19937_64 rng(3);
    std::normal_distribution<double> z(0.0, 1.0);
    Eigen::VectorXd phi(S);
    for (int s = 0; s < S; ++s) phi(s) = z(rng);
    const Eigen::VectorXd pphi = mdp.transitions * phi;
    Eigen::VectorXd shaping(S * A);
    for (int s = 0; s < S; ++s)
      for (int a = 0; a < A; ++a) shaping(s * A + a) = mdp.gamma * pphi(mdp.Row(s, a)) - phi(s);
    EXPECT_LE((f * shaping).norm(), 1e-10 * f.norm() * shaping.norm());
    const Eigen::VectorXd lambda = rkhs::testing::SymmetricEigenvalues(f);
    int rank = 0;
    for (Eigen::Index k = 0; k < lambda.size(); ++k) rank += lambda(k) > 1e-9 * lambda.maxCoeff();
    EXPECT_EQ(rank, S * A - S);
    // The first iterate of the seed's step against the finite-difference metric.
    const double eps = 0.2;
    RewardUpdateOptions o = Options(UpdateRule::kNatural, eps, 1);
    o.dual = Exact();
    const auto r = RunRewardUpdates(mdp, theta0, 0.0, o);
    ASSERT_EQ(r.records.size(), 2u) << r.BriefReport();
    const Eigen::VectorXd dir = rkhs::irl::PseudoInverseSolve(f_fd, e.gradient);
    const Eigen::VectorXd expect = theta0 - eps * dir / std::sqrt(e.gradient.dot(dir));
    EXPECT_LE((r.theta - expect).norm() / (expect - theta0).norm(), 1e-5);
    const Eigen::VectorXd step = r.theta - theta0;
    EXPECT_NEAR(std::sqrt(step.dot(f * step)), eps, 1e-9);
    EXPECT_LT(r.records[1].dual, r.records[0].dual);  // a descent step
    // Over 20 steps the iterates never leave theta0 + (the shaping directions)^perp: F's range
    // is that complement, so the shaping part of theta, which G depends on, is never updated
    // (why `natural` stalls above G*; the stall equals G's minimum on that affine subspace, a
    // SciPy check in docs/results/irl_tabular_geometry.md). 1e-10: round-off of 20 steps.
    Eigen::MatrixXd shapings(S * A, S);
    for (int k = 0; k < S; ++k) {
      const Eigen::VectorXd pk = mdp.transitions * Eigen::VectorXd::Unit(S, k);
      for (int s = 0; s < S; ++s)
        for (int a = 0; a < A; ++a)
          shapings(s * A + a, k) = mdp.gamma * pk(mdp.Row(s, a)) - (s == k ? 1.0 : 0.0);
    }
    RewardUpdateOptions many = Options(UpdateRule::kNatural, eps, 20);
    many.dual = Exact();
    const auto run = RunRewardUpdates(mdp, theta0, 0.0, many);
    ASSERT_EQ(run.records.size(), 21u) << run.BriefReport();
    const Eigen::MatrixXd q =
        shapings.householderQr().householderQ() * Eigen::MatrixXd::Identity(S * A, S);
    EXPECT_LE((q.transpose() * (run.theta - theta0)).norm(), 1e-10 * (run.theta - theta0).norm());
    RewardUpdateOptions occ = Options(UpdateRule::kNaturalOccupancy, eps, 1);
    occ.dual = Exact();
    const auto other = RunRewardUpdates(mdp, theta0, 0.0, occ);
    EXPECT_GT((other.theta - r.theta).norm(), 1e-3 * step.norm());
  }
}

// The write-up's bound on the policy mirror-descent deviation term: with the trust region
// E_{rho_{i+1}} KL(pi_{i+1} || pi_i) <= zeta, K = KL(rho_{i+1}(s) || rho_i(s)) <= gamma / (1 -
// gamma) E_{rho_{i+1}} KL(pi_{i+1} || pi_i) <= gamma zeta / (1 - gamma). K is first checked
// against a KL of the two occupancies computed here from a fresh evaluation of both iterates
// (1e-12: both are the same sums of the same solves to 1e-14), then against both bounds at
// every iteration on both cases (1e-12 absolute slack: the KLs are sums of O(1) terms in
// double precision).
TEST(RewardUpdate, TrustRegionStateOccupancyKlMeetsTheWriteUpsBound) {
  for (const auto& mdp : {Kakade(), GarnetCase()}) {
    const double g = mdp.gamma / (1.0 - mdp.gamma);
    const Eigen::VectorXd theta0 = Eigen::VectorXd::Zero(mdp.feature_dim());
    {
      RewardUpdateOptions o = Options(UpdateRule::kTrustRegion, 0.01, 1);
      o.dual = Exact();
      const auto one = RunRewardUpdates(mdp, theta0, 0.0, o);
      ASSERT_EQ(one.records.size(), 2u) << one.BriefReport();
      const Eigen::VectorXd p = rkhs::irl::EvaluateDual(mdp, one.theta, Exact()).state_occupancy;
      const Eigen::VectorXd q = rkhs::irl::EvaluateDual(mdp, theta0, Exact()).state_occupancy;
      const double k = (p.array() * (p.array() / q.array()).log()).sum();
      EXPECT_NEAR(one.records[1].state_kl, k, 1e-12);
      EXPECT_GT(k, 0.0);
    }
    for (double zeta : {1e-3, 1e-2, 1e-1}) {
      RewardUpdateOptions o = Options(UpdateRule::kTrustRegion, zeta, 30);
      o.dual = Exact();
      const auto r = RunRewardUpdates(mdp, theta0, 0.0, o);
      ASSERT_NE(r.termination, rkhs::tabular::Termination::kNumericalFailure) << r.BriefReport();
      EXPECT_DOUBLE_EQ(r.state_kl_bound, g * zeta);
      double worst = 0.0;
      for (std::size_t i = 1; i < r.records.size(); ++i) {
        const auto& it = r.records[i];
        EXPECT_LE(it.state_kl, g * it.kl + 1e-12) << "zeta " << zeta << " iteration " << i;
        EXPECT_LE(it.state_kl, r.state_kl_bound + 1e-12) << "zeta " << zeta << " iteration " << i;
        worst = std::max(worst, it.state_kl / r.state_kl_bound);
      }
      std::printf("gamma %.2f zeta %g: max K / K_bound = %.4f\n", mdp.gamma, zeta, worst);
    }
  }
  // Other rules report no bound.
  EXPECT_TRUE(std::isnan(RunRewardUpdates(Kakade(), Eigen::VectorXd::Zero(4), 0.0,
                                          Options(UpdateRule::kFunctional, 0.5, 1))
                             .state_kl_bound));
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
  EXPECT_NO_THROW(
      RunRewardUpdates(mdp, Eigen::VectorXd::Zero(4), 0.0, Options(UpdateRule::kVanilla, 1.0, 3)));
}

}  // namespace reward_update_test
