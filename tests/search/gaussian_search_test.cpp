// REPS and MORE (rkhs/search/gaussian_search.hpp, episodic_search.hpp) against independent
// references: the weights' KL computed directly, central differences of the duals, the closed
// form of the Gaussian KL by Monte Carlo, a noise-free quadratic recovered by the regression,
// and convergence to the known optimum of a rotated ill-conditioned quadratic.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/gaussian_search.hpp"

namespace rkhs::search {
namespace gaussian_search_test {

Eigen::VectorXd RandomReturns(int n, std::uint64_t seed, double scale) {
  auto rng = base::MakeGenerator(seed);
  return StandardNormals(n, 1, rng).col(0) * scale;
}

// KL(w || uniform) computed directly from the normalized weights exp(R_i / eta) (no shift).
double DirectWeightsKl(const Eigen::VectorXd& r, double eta) {
  Eigen::VectorXd w = (r.array() / eta).exp();
  w /= w.sum();
  double kl = 0.0;
  for (double wi : w)
    if (wi > 0.0) kl += wi * std::log(wi * r.size());
  return kl;
}

TEST(Reps, DualMinimizerMeetsTheKlConstraint) {
  // Returns of scale 3 (so exp(R / eta) with eta ~ 1 is well inside double range for the direct
  // reference). At an interior minimum g'(eta) = eps - KL(w || uniform) = 0; NLopt stops at
  // xtol_rel 1e-12 on eta, and |dKL/deta| = O(1 / eta) here, so 1e-6 is a loose tolerance.
  for (double eps : {0.05, 0.3, 1.0, 2.0}) {
    const Eigen::VectorXd r = RandomReturns(200, 7, 3.0);
    const RepsDual d = SolveRepsDual(r, eps);
    ASSERT_FALSE(d.at_lower_bound) << eps;
    EXPECT_NEAR(DirectWeightsKl(r, d.eta), eps, 1e-6) << "eps " << eps;
    EXPECT_NEAR(d.weights_kl, eps, 1e-6);
    // It is a minimum: g is larger at eta (1 +- 1e-3).
    EXPECT_LT(d.dual, RepsDualValue(r, eps, d.eta * 1.001));
    EXPECT_LT(d.dual, RepsDualValue(r, eps, d.eta * 0.999));
  }
}

TEST(Reps, DualIsEquivariantUnderAffineReturns) {
  // g for returns a R + b has minimizer a eta: the weights (and their KL) are unchanged.
  const Eigen::VectorXd r = RandomReturns(50, 3, 1.0);
  const RepsDual d1 = SolveRepsDual(r, 0.4);
  const RepsDual d2 = SolveRepsDual((1e4 * r.array() + 123.0).matrix(), 0.4);
  // NLopt stops on xtol_rel 1e-12 / ftol_rel 1e-15 of each problem: the minimizers agree to
  // ~1e-8 relative (measured 1.3e-8), the weights' KL to ~1e-8 (measured 8e-9).
  EXPECT_NEAR(d2.eta / d1.eta, 1e4, 1e4 * 1e-6);
  EXPECT_NEAR(d2.weights_kl, d1.weights_kl, 1e-7);
}

TEST(Reps, UnreachableBoundGoesToThePointMass) {
  // KL(w || uniform) <= log N: with eps = log N + 1 eta goes to its lower bound and the weights
  // concentrate on the best sample.
  const Eigen::VectorXd r = RandomReturns(20, 5, 1.0);
  const RepsDual d = SolveRepsDual(r, std::log(20.0) + 1.0);
  EXPECT_TRUE(d.at_lower_bound);
  EXPECT_NEAR(d.weights_kl, std::log(20.0), 1e-9);
}

TEST(Reps, BadInputIsRefused) {
  EXPECT_THROW(SolveRepsDual(Eigen::VectorXd::Ones(1), 0.1), Error);
  EXPECT_THROW(SolveRepsDual(Eigen::VectorXd::Ones(3), 0.0), Error);
  Eigen::VectorXd r = Eigen::VectorXd::Ones(3);
  r(1) = std::nan("");
  EXPECT_THROW(SolveRepsDual(r, 0.1), Error);
}

TEST(Gaussian, KlAndEntropyMatchMonteCarlo) {
  // KL(p || q) = E_p[log p - log q]: 2e5 samples give a standard error ~ sqrt(Var / n) ~ 3e-3
  // here; 5 standard errors.
  Gaussian p{Eigen::Vector2d(0.3, -0.2), (Eigen::Matrix2d() << 1.5, 0.4, 0.4, 0.7).finished()};
  Gaussian q{Eigen::Vector2d(-0.1, 0.5), (Eigen::Matrix2d() << 1.0, -0.2, -0.2, 2.0).finished()};
  auto logpdf = [](const Gaussian& g, const Eigen::Vector2d& x) {
    const Eigen::Vector2d e = x - g.mean;
    return -0.5 * e.dot(g.covariance.inverse() * e) - std::log(2 * M_PI) -
           0.5 * std::log(g.covariance.determinant());
  };
  auto rng = base::MakeGenerator(11);
  const int n = 200000;
  const Eigen::MatrixXd z = StandardNormals(2, n, rng);
  const Eigen::Matrix2d l = p.covariance.llt().matrixL();
  double kl = 0.0, h = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d x = p.mean + l * z.col(i);
    kl += logpdf(p, x) - logpdf(q, x);
    h -= logpdf(p, x);
  }
  EXPECT_NEAR(KlDivergence(p, q), kl / n, 0.015);
  EXPECT_NEAR(Entropy(p), h / n, 0.015);
  EXPECT_NEAR(KlDivergence(p, p), 0.0, 1e-12);
}

TEST(RepsUpdate, IsTheWeightedMaximumLikelihoodFit) {
  Gaussian g{Eigen::VectorXd::Zero(3), Eigen::MatrixXd::Identity(3, 3)};
  auto rng = base::MakeGenerator(2);
  const Eigen::MatrixXd x = StandardNormals(3, 40, rng);
  const Eigen::VectorXd r = -x.colwise().squaredNorm().transpose();
  const RepsStep step = RepsUpdate(g, x, r, 0.5);
  const Eigen::VectorXd w = RepsWeights(r, step.dual.eta);
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(3);
  for (int i = 0; i < 40; ++i) mean += w(i) * x.col(i);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(3, 3);
  for (int i = 0; i < 40; ++i) cov += w(i) * (x.col(i) - mean) * (x.col(i) - mean).transpose();
  EXPECT_LT((step.next.mean - mean).norm(), 1e-12);
  EXPECT_LT((step.next.covariance - cov).norm(), 1e-12);
  EXPECT_NEAR(step.kl, KlDivergence(step.next, g), 1e-12);
}

TEST(More, RegressionRecoversANoiseFreeQuadratic) {
  // 3-D: 10 coefficients, 60 exact samples, ridge 0: the fit is exact to round-off.
  QuadraticModel truth;
  truth.a = (Eigen::Matrix3d() << -1.0, 0.2, 0.1, 0.2, -2.0, 0.3, 0.1, 0.3, -0.5).finished();
  truth.b = Eigen::Vector3d(0.5, -1.0, 0.25);
  truth.c = 3.0;
  auto rng = base::MakeGenerator(4);
  const Eigen::MatrixXd z = StandardNormals(3, 60, rng);
  Eigen::VectorXd y(60);
  for (int i = 0; i < 60; ++i) y(i) = truth.Evaluate(z.col(i));
  const QuadraticModel fit = FitQuadraticModel(z, y, 0.0);
  EXPECT_LT((fit.a - truth.a).norm(), 1e-9);
  EXPECT_LT((fit.b - truth.b).norm(), 1e-9);
  EXPECT_NEAR(fit.c, truth.c, 1e-9);
  // Fewer samples than coefficients: the dual (kernel) form with a ridge still interpolates
  // nearly (ridge 1e-10 relative): residuals below 1e-6.
  const QuadraticModel under = FitQuadraticModel(z.leftCols(8), y.head(8), 1e-10);
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(under.Evaluate(z.col(i)), y(i), 1e-6);
}

TEST(More, DualGradientIsTheConstraintSlack) {
  // Central differences with step 1e-5 (truncation O(h^2 g''') ~ 1e-9, round-off ~ 1e-11 / h).
  QuadraticModel m;
  m.a = (Eigen::Matrix2d() << -0.8, 0.3, 0.3, 0.4).finished();  // indefinite
  m.b = Eigen::Vector2d(0.7, -0.4);
  m.c = 0.1;
  const double eps = 0.3, floor = 2.0;
  const double eta = 2.5, omega = 0.7, h = 1e-5;
  double ge = 0.0, go = 0.0;
  MoreDualValue(m, eps, floor, eta, omega, &ge, &go);
  const double fe = (MoreDualValue(m, eps, floor, eta + h, omega) -
                     MoreDualValue(m, eps, floor, eta - h, omega)) /
                    (2 * h);
  const double fo = (MoreDualValue(m, eps, floor, eta, omega + h) -
                     MoreDualValue(m, eps, floor, eta, omega - h)) /
                    (2 * h);
  EXPECT_NEAR(ge, fe, 1e-6);
  EXPECT_NEAR(go, fo, 1e-6);
  // Outside eta I - 2A > 0 the dual is +inf.
  EXPECT_TRUE(std::isinf(MoreDualValue(m, eps, floor, 0.5, omega)));
}

TEST(More, DualSolutionSatisfiesTheConstraints) {
  // An indefinite model: the KL constraint is active at the minimizer (|KL - eps| <= 1e-6, the
  // solver's tolerance on a smooth convex 2-D problem) and the entropy stays above its floor.
  QuadraticModel m;
  m.a = (Eigen::Matrix2d() << -0.8, 0.3, 0.3, 0.4).finished();
  m.b = Eigen::Vector2d(0.7, -0.4);
  m.c = 0.0;
  const double h0 = 1.0 + std::log(2 * M_PI);  // H(N(0, I_2))
  for (double beta : {0.05, 0.5}) {
    const MoreDual d = SolveMoreDual(m, 0.2, h0 - beta);
    EXPECT_NEAR(d.kl, 0.2, 1e-6) << beta;
    EXPECT_GE(d.entropy, h0 - beta - 1e-6);
    // The closed-form next distribution has that KL and entropy.
    const Gaussian q{Eigen::Vector2d::Zero(), Eigen::Matrix2d::Identity()};
    EXPECT_NEAR(KlDivergence(d.next, q), d.kl, 1e-9);
    EXPECT_NEAR(Entropy(d.next), d.entropy, 1e-9);
    // It maximizes E[R_hat] among Gaussians with KL <= eps (random perturbations of the mean
    // inside the constraint do not do better): E[R_hat] = tr(A Sigma) + m^T A m + b^T m + c.
    auto expected = [&](const Gaussian& g) {
      return (m.a * g.covariance).trace() + g.mean.dot(m.a * g.mean) + m.b.dot(g.mean) + m.c;
    };
    auto rng = base::MakeGenerator(9);
    for (int t = 0; t < 50; ++t) {
      Gaussian other = d.next;
      other.mean += 0.05 * StandardNormals(2, 1, rng).col(0);
      if (KlDivergence(other, q) <= 0.2 && Entropy(other) >= h0 - beta) {
        EXPECT_LE(expected(other), expected(d.next) + 1e-9);
      }
    }
  }
  // Without an entropy constraint only eta is solved; omega = 0.
  const MoreDual free = SolveMoreDual(m, 0.2, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(free.omega, 0.0);
  EXPECT_NEAR(free.kl, 0.2, 1e-6);
}

// The rotated quadratic of condition 100 in 10-D from mu_0 = 0, sigma_0 = 1: the distance to the
// optimum starts at sqrt(10) = 3.16. Iteration budgets fixed for seed 0, stated from the runs
// (README "REPS and MORE"): MORE reaches 1e-3 in 6 iterations (its quadratic model is exact
// here), REPS with eps 0.2 and 200 samples reaches 1e-3 in 52; the budgets leave >= 1.5x margin.
// REPS is sensitive: with eps 0.5 and 100 samples its ML refit collapses the variance and it
// stalls at distance 0.28 (the limitation seed 003 names), so the test pins the working setting.
// The search `o` for the optimum of the rotated quadratic (10-D, condition 100, seed 1), to the
// target distance 1e-3 (set here): its summary.
EpisodicSearchSummary SearchTheRotatedQuadratic(EpisodicSearchOptions o) {
  RotatedQuadratic f(10, 100.0, 1);
  o.target_distance = 1e-3;
  return RunEpisodicSearch(f, o);
}

// One algorithm's setting for the rotated quadratic, and the KL bound its steps meet: MORE's
// update is closed form (the KL reached = the dual's KL, at most epsilon); REPS's weights meet the
// bound exactly (the ML refit's Gaussian KL differs, reported).
struct QuadraticCase {
  const char* name;
  EpisodicSearchOptions options;
  bool weights_meet_the_bound;  // REPS: dual_kl = epsilon; MORE: kl <= epsilon
};

class ReachesTheQuadraticOptimum : public ::testing::TestWithParam<QuadraticCase> {};

TEST_P(ReachesTheQuadraticOptimum, WithinTheKlBound) {
  const QuadraticCase& c = GetParam();
  const EpisodicSearchSummary s = SearchTheRotatedQuadratic(c.options);
  ASSERT_TRUE(s.iterations_to_target.has_value()) << s.message << " distance " << s.final_distance;
  EXPECT_LE(s.final_distance, 1e-3);
  for (const auto& it : s.iterations) {
    if (c.weights_meet_the_bound)
      EXPECT_NEAR(it.dual_kl, c.options.epsilon, 1e-6);
    else
      EXPECT_LE(it.kl, c.options.epsilon + 1e-6);
  }
}

INSTANTIATE_TEST_SUITE_P(EpisodicSearch, ReachesTheQuadraticOptimum,
                         ::testing::Values(QuadraticCase{"more",
                                                         {.algorithm = SearchAlgorithm::kMore,
                                                          .samples_per_iteration = 40,
                                                          .max_iterations = 15,
                                                          .epsilon = 0.5,
                                                          .entropy_loss = 0.5,
                                                          .reuse_iterations = 2},
                                                         false},
                                           QuadraticCase{"reps",
                                                         {.algorithm = SearchAlgorithm::kReps,
                                                          .samples_per_iteration = 200,
                                                          .max_iterations = 80,
                                                          .epsilon = 0.2},
                                                         true}),
                         [](const ::testing::TestParamInfo<QuadraticCase>& param_info) {
                           return std::string(param_info.param.name);
                         });

TEST(EpisodicSearch, IsDeterministicForASeed) {
  Rosenbrock f(2);
  EpisodicSearchOptions o;
  o.max_iterations = 5;
  o.target_distance = 0.0;
  const auto a = RunEpisodicSearch(f, o), b = RunEpisodicSearch(f, o);
  EXPECT_EQ(a.final.mean, b.final.mean);
  EXPECT_EQ(a.iterations.back().evaluations, 5 * o.samples_per_iteration);
}

}  // namespace gaussian_search_test
}  // namespace rkhs::search
