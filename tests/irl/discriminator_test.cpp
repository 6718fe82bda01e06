// The kernel logistic-regression discriminator against closed forms: the log density ratio of
// two Gaussians (1-D and 4-D), and the objective's gradient and Hessian against finite differences.
#include "rkhs/irl/discriminator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"

namespace rkhs::irl {
namespace discriminator_test {

Eigen::MatrixXd Gaussian(Eigen::Index n, const Eigen::VectorXd& mean, double sd,
                         std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z(0.0, 1.0);
  Eigen::MatrixXd X(n, mean.size());
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index k = 0; k < mean.size(); ++k) X(i, k) = mean(k) + sd * z(rng);
  return X;
}

KernelDiscriminator FitStates(const Eigen::MatrixXd& expert, const Eigen::MatrixXd& agent,
                              double bandwidth, int landmarks) {
  kernels::KernelParams p;
  p.bandwidth = bandwidth;
  const kernels::StateActionKernel k(kernels::Kernel(p), 1);
  DiscriminatorOptions o;
  o.landmarks = landmarks;
  o.l2_min = 1e-5;
  o.l2_max = 1e-1;
  o.l2_points = 5;
  return KernelDiscriminator::Fit(k, kernels::Standardizer::Identity(expert.cols()), expert,
                                  Eigen::VectorXi::Zero(expert.rows()), agent,
                                  Eigen::VectorXi::Zero(agent.rows()), o, 7);
}

// 1-D: expert N(0, 1), agent N(1, 1.5^2); log rho_E / rho_A = -x^2/2 + (x-1)^2/4.5 + log 1.5.
TEST(Discriminator, RecoversGaussianLogRatio1D) {
  const Eigen::VectorXd m0 = Eigen::VectorXd::Zero(1), m1 = Eigen::VectorXd::Ones(1);
  const KernelDiscriminator D =
      FitStates(Gaussian(2000, m0, 1.0, 1), Gaussian(2000, m1, 1.5, 2), 1.0, 200);
  EXPECT_TRUE(D.report().converged) << D.report().BriefReport();
  const Eigen::VectorXd x = Eigen::VectorXd::LinSpaced(26, -1.0, 1.5);
  const Eigen::VectorXd h = D.Logit(x, Eigen::VectorXi::Zero(x.size()));
  double worst = 0.0;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double exact = -0.5 * x(i) * x(i) + (x(i) - 1) * (x(i) - 1) / 4.5 + std::log(1.5);
    worst = std::max(worst, std::abs(h(i) - exact));
  }
  // Over [-1, 1.5], where both densities exceed 0.6 of their peaks (the exact ratio spans
  // [-0.16, 0.46] there... going to -0.59 at x = 1.5), a 2 x 2000-sample estimate has a
  // statistical error of ~0.05-0.1; the L2 chosen by held-out loss shrinks toward a constant,
  // a bias that grows toward the ends (0.24 at x = -1.5 and 2). 0.2 is ~2x the max error
  // measured with these seeds (see the test log); a constant h misses by 0.45.
  EXPECT_LT(worst, 0.2) << D.report().BriefReport();
  std::printf("1-D: max |h - log ratio| on [-1, 1.5] = %.4f; %s\n", worst,
              D.report().BriefReport().c_str());
}

// 4-D: expert N(0, I), agent N(mu, I), mu = (0.7, -0.4, 0, 0); log ratio = -mu.x + |mu|^2 / 2.
TEST(Discriminator, RecoversGaussianLogRatio4D) {
  Eigen::VectorXd mu(4);
  mu << 0.7, -0.4, 0.0, 0.0;
  const Eigen::MatrixXd E = Gaussian(2000, Eigen::VectorXd::Zero(4), 1.0, 3);
  const Eigen::MatrixXd A = Gaussian(2000, mu, 1.0, 4);
  const KernelDiscriminator D = FitStates(E, A, 2.0, 300);
  EXPECT_TRUE(D.report().converged) << D.report().BriefReport();
  // Error measured on fresh points from the mixture (where the estimator has data).
  Eigen::MatrixXd T(1000, 4);
  T << Gaussian(500, Eigen::VectorXd::Zero(4), 1.0, 5), Gaussian(500, mu, 1.0, 6);
  const Eigen::VectorXd h = D.Logit(T, Eigen::VectorXi::Zero(T.rows()));
  const Eigen::VectorXd exact = (-(T * mu)).array() + 0.5 * mu.squaredNorm();
  const double rmse = std::sqrt((h - exact).squaredNorm() / static_cast<double>(T.rows()));
  const double spread = std::sqrt((exact.array() - exact.mean()).square().mean());
  // The exact ratio has a standard deviation of |mu| = 0.81 over the mixture; 0.3 (a relative
  // error of ~37%) is ~1.5x the RMSE measured with these seeds: in 4-D the Gaussian kernel
  // with 300 landmarks and 4000 samples is shrunk toward 0 noticeably. A discriminator that
  // learned nothing (h = const) has RMSE = spread = 0.81.
  EXPECT_LT(rmse, 0.3) << D.report().BriefReport();
  std::printf("4-D: RMSE %.4f against a ratio spread of %.4f; %s\n", rmse, spread,
              D.report().BriefReport().c_str());
}

// A warm-started fit (the ridge centred at a prior theta_0 on the same features) is the minimum of
// J(theta) + 1/2 sum_j l2_j (theta_j - theta_0j)^2: at the returned theta the gradient of the
// unpenalized objective (ClassObjective, logistic, with l2 = 0) equals -l2 (theta - theta_0), to
// the Newton tolerance; with a very large ridge the fit stays at the prior, and without a prior (or
// at prior 0) it is the ordinary fit.
TEST(Discriminator, AWarmStartedFitMinimizesTheRidgeCentredAtThePrior) {
  const Eigen::VectorXd m0 = Eigen::VectorXd::Zero(2), m1 = Eigen::VectorXd::Constant(2, 0.8);
  const Eigen::MatrixXd E1 = Gaussian(300, m0, 1.0, 21), A1 = Gaussian(300, m1, 1.0, 22);
  const Eigen::MatrixXd E2 = Gaussian(300, m0, 1.0, 23), A2 = Gaussian(300, -m1, 1.0, 24);
  kernels::KernelParams kp;
  kp.bandwidth = 1.0;
  const kernels::StateActionKernel k(kernels::Kernel(kp), 1);
  const auto standardizer = kernels::Standardizer::Identity(2);
  const Eigen::VectorXi zeros = Eigen::VectorXi::Zero(300);
  DiscriminatorOptions o;
  o.landmarks = 40;
  o.l2_points = 1;
  o.l2_min = 1e-2;
  // Newton's stop |grad|_inf <= 1e-10: above the round-off floor of the gradient (a sum of 600
  // class-weighted terms; with a 1e-12 stop one build's fit ended at 1.7e-12 and reported no
  // convergence, depending on how Eigen's kernels were inlined), below the 1e-9 asserted on the
  // stationarity.
  o.tolerance = 1e-10;
  const KernelDiscriminator first =
      KernelDiscriminator::Fit(k, standardizer, E1, zeros, A1, zeros, o, 3);
  const NystromFeatureMap& map = first.feature_map();
  const Eigen::VectorXd& prior = first.theta();
  ASSERT_EQ(prior.size(), map.dim() + 1);
  const KernelDiscriminator warm = KernelDiscriminator::Fit(k, standardizer, E2, zeros, A2, zeros,
                                                            o, 4, std::nullopt, &map, &prior);
  EXPECT_TRUE(warm.report().converged) << warm.report().BriefReport();
  // The design of the second fit: features of expert then agent states, and the bias column.
  Eigen::MatrixXd S(600, 2);
  S << E2, A2;
  Eigen::MatrixXd X(600, map.dim() + 1);
  X.leftCols(map.dim()) = map.Map(S, Eigen::VectorXi::Zero(600));
  X.col(map.dim()).setOnes();
  Eigen::VectorXd y(600);
  y << Eigen::VectorXd::Ones(300), Eigen::VectorXd::Zero(300);
  Eigen::VectorXd l2 = Eigen::VectorXd::Constant(X.cols(), 1e-2);
  l2(map.dim()) = 0.0;  // the bias is not penalized
  Eigen::VectorXd g;
  ClassObjective({X, y, Eigen::VectorXd(), Eigen::VectorXd::Zero(X.cols())}, warm.theta(), &g,
                 nullptr);
  const Eigen::VectorXd stationarity = g + (l2.array() * (warm.theta() - prior).array()).matrix();
  // Newton stops at |grad|_inf <= 1e-10 of the objective in delta; the same gradient here.
  EXPECT_LT(stationarity.cwiseAbs().maxCoeff(), 1e-9);
  // It differs from the fit centred at 0 on the same data and features (the check can fail).
  const KernelDiscriminator cold =
      KernelDiscriminator::Fit(k, standardizer, E2, zeros, A2, zeros, o, 4, std::nullopt, &map);
  EXPECT_GT((cold.theta() - warm.theta()).cwiseAbs().maxCoeff(), 1e-3);
  // A prior of zeros is the cold fit (the same Newton path from the same start).
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(prior.size());
  const KernelDiscriminator at_zero = KernelDiscriminator::Fit(
      k, standardizer, E2, zeros, A2, zeros, o, 4, std::nullopt, &map, &zero);
  EXPECT_LT((at_zero.theta() - cold.theta()).cwiseAbs().maxCoeff(), 1e-12);
  // A huge ridge keeps the weights at the prior (the bias alone moves).
  o.l2_min = o.l2_max = 1e8;
  const KernelDiscriminator stiff = KernelDiscriminator::Fit(k, standardizer, E2, zeros, A2, zeros,
                                                             o, 4, std::nullopt, &map, &prior);
  EXPECT_LT((stiff.theta().head(map.dim()) - prior.head(map.dim())).cwiseAbs().maxCoeff(), 1e-6);
  // A prior needs the features it was fitted on.
  EXPECT_THROW(KernelDiscriminator::Fit(k, standardizer, E2, zeros, A2, zeros, o, 4, std::nullopt,
                                        nullptr, &prior),
               Error);
}

TEST(Discriminator, ObjectiveGradientAndHessianMatchFiniteDifferences) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> z(0.0, 1.0);
  const Eigen::Index n = 40, p = 6;
  Eigen::MatrixXd X(n, p);
  Eigen::VectorXd y(n), o(n), l2(p), theta(p);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index k = 0; k < p; ++k) X(i, k) = z(rng);
    y(i) = i % 3 == 0 ? 1.0 : 0.0;
    o(i) = 0.3 * z(rng);
  }
  for (Eigen::Index k = 0; k < p; ++k) {
    l2(k) = 0.1 * (k + 1);
    theta(k) = 0.5 * z(rng);
  }
  Eigen::VectorXd g;
  Eigen::MatrixXd H;
  ClassObjective({X, y, o, l2}, theta, &g, &H);
  const double e = 1e-5;
  for (Eigen::Index k = 0; k < p; ++k) {
    Eigen::VectorXd tp = theta, tm = theta;
    tp(k) += e;
    tm(k) -= e;
    Eigen::VectorXd gp, gm;
    const double fd = (ClassObjective({X, y, o, l2}, tp, &gp, nullptr) -
                       ClassObjective({X, y, o, l2}, tm, &gm, nullptr)) /
                      (2 * e);
    // Central differences: truncation error ~ e^2 |J'''| ~ 1e-10, round-off ~ 1e-16 / e.
    EXPECT_NEAR(g(k), fd, 1e-8) << "gradient " << k;
    for (Eigen::Index j = 0; j < p; ++j)
      EXPECT_NEAR(H(j, k), (gp(j) - gm(j)) / (2 * e), 1e-8) << "Hessian " << j << "," << k;
  }
}

TEST(Discriminator, NewtonReachesTheOptimum) {
  // At the returned theta the gradient vanishes (to the tolerance), and no perturbation
  // decreases J (strict convexity: the stationary point is the minimum).
  const Eigen::MatrixXd E = Gaussian(300, Eigen::VectorXd::Zero(2), 1.0, 21);
  const Eigen::MatrixXd A = Gaussian(300, Eigen::VectorXd::Ones(2), 1.0, 22);
  Eigen::MatrixXd X(600, 3);
  X << E, Eigen::VectorXd::Ones(300), A, Eigen::VectorXd::Ones(300);
  Eigen::VectorXd y(600);
  y << Eigen::VectorXd::Ones(300), Eigen::VectorXd::Zero(300);
  Eigen::VectorXd l2(3);
  l2 << 1e-3, 1e-3, 0.0;
  int it = 0;
  bool ok = false;
  double gn = 0;
  const Eigen::VectorXd th =
      FitClassObjective({X, y, Eigen::VectorXd(), l2}, 1e-12, 50, &it, &ok, &gn);
  EXPECT_TRUE(ok);
  EXPECT_LE(gn, 1e-12);
  EXPECT_LT(it, 15);  // quadratic convergence: a handful of steps
  const double J = ClassObjective({X, y, Eigen::VectorXd(), l2}, th, nullptr, nullptr);
  for (int k = 0; k < 3; ++k)
    for (double s : {-1e-3, 1e-3}) {
      Eigen::VectorXd t = th;
      t(k) += s;
      EXPECT_GT(ClassObjective({X, y, Eigen::VectorXd(), l2}, t, nullptr, nullptr), J);
    }
  // Unit covariances: the exact log ratio is linear in x, so the linear model is well specified;
  // true ratio is -1.x + 1, so the slopes approach -1 (statistical error ~0.1 at n = 300).
  EXPECT_NEAR(th(0), -1.0, 0.3);
  EXPECT_NEAR(th(1), -1.0, 0.3);
}

TEST(Discriminator, RejectsBadInput) {
  const Eigen::MatrixXd E = Gaussian(10, Eigen::VectorXd::Zero(2), 1.0, 1);
  const kernels::StateActionKernel k(kernels::Kernel(kernels::KernelParams{}), 1);
  DiscriminatorOptions o;
  o.l2_min = 1.0;
  o.l2_max = 0.1;
  EXPECT_THROW(
      KernelDiscriminator::Fit(k, kernels::Standardizer::Identity(2), E, Eigen::VectorXi::Zero(10),
                               E, Eigen::VectorXi::Zero(10), o, 0),
      Error);
  EXPECT_THROW(
      KernelDiscriminator::Fit(k, kernels::Standardizer::Identity(2), E, Eigen::VectorXi::Zero(10),
                               E.topRows(1), Eigen::VectorXi::Zero(1), DiscriminatorOptions{}, 0),
      Error);
}

}  // namespace discriminator_test
}  // namespace rkhs::irl
