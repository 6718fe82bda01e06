// Geometry of the IRL dual: Gauss-Legendre rules, Fisher matrices, the exact Hessian against
// finite differences, Lemma 3.8 (delta = beta H^{-1} grad G) and Proposition 3.4
// (theta* = theta - Hbar^{-1} grad G), and the condition numbers of the two-state case.
#include "rkhs/irl/geometry.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "testing/address_space_limit.hpp"

namespace geometry_test {

using rkhs::irl::DualEvaluation;
using rkhs::irl::EvaluateDual;

rkhs::irl::DualOptions Exact() { return rkhs::irl::DualOptions::Exact(1e-14); }

rkhs::tabular::TabularMdp Kakade() {
  return rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9));
}

// A small Garnet case whose expert is soft-optimal for the Garnet's reward scaled by 3.
rkhs::tabular::TabularMdp GarnetCase() {
  rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(6, 2, 3, 4, 0.8);
  mdp.theta *= 3.0;
  mdp.beta = 0.5;
  return rkhs::irl::WithSoftOptimalExpert(mdp);
}

TEST(GaussLegendre, IntegratesPolynomialsOfDegreeTwoNMinusOneExactly) {
  const auto two = rkhs::irl::GaussLegendre(2);
  EXPECT_NEAR(two.nodes(0), 0.5 - 0.5 / std::sqrt(3.0), 1e-15);
  EXPECT_NEAR(two.nodes(1), 0.5 + 0.5 / std::sqrt(3.0), 1e-15);
  for (int n : {1, 3, 8, 17, 40}) {
    const auto q = rkhs::irl::GaussLegendre(n);
    EXPECT_NEAR(q.weights.sum(), 1.0, 1e-14);
    for (int k = 0; k <= 2 * n - 1; ++k) {
      const double integral = (q.weights.array() * q.nodes.array().pow(k)).sum();
      EXPECT_NEAR(integral, 1.0 / (k + 1), 1e-14) << "n " << n << " degree " << k;
    }
    // Degree 2n is not exact (so the test can tell rules apart); its error, (n!)^4 /
    // ((2n+1) ((2n)!)^2) ... falls below round-off beyond n ~ 5, so check the small rules.
    if (n <= 3) {
      const double over = (q.weights.array() * q.nodes.array().pow(2 * n)).sum();
      EXPECT_GT(std::abs(over - 1.0 / (2 * n + 1)), 1e-4) << "n " << n;
    }
  }
  EXPECT_THROW(rkhs::irl::GaussLegendre(0), rkhs::Error);
}

TEST(Fisher, OneHotFisherIsTheMultinomialCovarianceWithTheConstantNullDirection) {
  const auto mdp = Kakade();
  const Eigen::MatrixXd f = rkhs::irl::FisherInformation(mdp, mdp.expert_occupancy);
  const Eigen::VectorXd p = rkhs::irl::FlattenStateAction(mdp.expert_occupancy);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) EXPECT_NEAR(f(i, j), (i == j ? p(i) : 0.0) - p(i) * p(j), 1e-16);
  EXPECT_LE((f * Eigen::VectorXd::Ones(4)).norm(), 1e-16);
  const Eigen::MatrixXd u = rkhs::irl::IdentifiableSubspace(mdp);
  ASSERT_EQ(u.cols(), 3);
  EXPECT_LE((u.transpose() * u - Eigen::MatrixXd::Identity(3, 3)).norm(), 1e-14);
  EXPECT_LE((u.transpose() * Eigen::VectorXd::Ones(4)).norm(), 1e-14);
}

// d rho / d r: symmetric (it is the Hessian of (1 - gamma) E_mu0[V]) and equal to central
// differences of the occupancy (h = 1e-6: error ~h^2 + 1e-16 / h ~ 1e-10).
TEST(Hessian, OccupancyJacobianIsSymmetricAndMatchesFiniteDifferences) {
  const auto mdp = GarnetCase();
  const Eigen::VectorXd theta = Eigen::VectorXd::LinSpaced(12, -1.0, 1.0);
  const DualEvaluation e = EvaluateDual(mdp, theta, Exact());
  const Eigen::MatrixXd j = rkhs::irl::OccupancyJacobian(mdp, e);
  EXPECT_LE((j - j.transpose()).lpNorm<Eigen::Infinity>(), 1e-14);
  const double h = 1e-6;
  for (int k = 0; k < 12; ++k) {
    Eigen::VectorXd tp = theta, tm = theta;
    tp(k) += h;
    tm(k) -= h;
    const Eigen::VectorXd fd = rkhs::irl::FlattenStateAction(
        (EvaluateDual(mdp, tp, Exact()).occupancy - EvaluateDual(mdp, tm, Exact()).occupancy) /
        (2 * h));
    EXPECT_LE((fd - j.col(k)).lpNorm<Eigen::Infinity>(), 1e-8) << "column " << k;
  }
}

TEST(Hessian, DualHessianMatchesFiniteDifferencesOfTheGradient) {
  for (bool features : {false, true}) {
    auto mdp = GarnetCase();
    if (features) {
      std::mt19937 rng(5);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      mdp.features.resize(12, 4);
      for (int i = 0; i < 12; ++i)
        for (int k = 0; k < 4; ++k) mdp.features(i, k) = u(rng);
      mdp.theta = Eigen::VectorXd::Zero(4);
    }
    const Eigen::VectorXd theta = Eigen::VectorXd::LinSpaced(mdp.feature_dim(), -0.5, 0.8);
    const Eigen::MatrixXd hess = rkhs::irl::DualHessian(mdp, EvaluateDual(mdp, theta, Exact()));
    const double h = 1e-6;
    Eigen::MatrixXd fd(hess.rows(), hess.cols());
    for (Eigen::Index k = 0; k < theta.size(); ++k) {
      Eigen::VectorXd tp = theta, tm = theta;
      tp(k) += h;
      tm(k) -= h;
      fd.col(k) =
          (EvaluateDual(mdp, tp, Exact()).gradient - EvaluateDual(mdp, tm, Exact()).gradient) /
          (2 * h);
    }
    EXPECT_LE((fd - hess).norm() / hess.norm(), 1e-6) << "features " << features;
  }
}

// Lemma 3.8: grad G = H (delta / beta) exactly, H the integral FIM from rho_hat to rho_pi. With
// Gauss-Legendre of order 32 the integrand (analytic in tau) is resolved to round-off, so the
// residual is ~1e-15; order 1 (the midpoint rule) leaves an O(|delta|^3) error that the test
// must see, else it would not be testing the integral.
TEST(Geometry, Lemma38FunctionalDirectionIsBetaHInverseGradient) {
  for (const auto& mdp : {Kakade(), GarnetCase()}) {
    const Eigen::VectorXd theta = Eigen::VectorXd::Zero(mdp.feature_dim());
    const DualEvaluation e = EvaluateDual(mdp, theta, Exact());
    const Eigen::VectorXd delta = rkhs::irl::FunctionalDirection(mdp, e);
    const Eigen::MatrixXd u = rkhs::irl::IdentifiableSubspace(mdp);
    const double g = e.gradient.norm();
    ASSERT_GT(g, 1e-2);
    const Eigen::MatrixXd h32 = rkhs::irl::IntegralFim(mdp, e.target_occupancy, e.occupancy, 32);
    EXPECT_LE((h32 * delta / mdp.beta - e.gradient).norm() / g, 1e-12);
    // The same as beta H^{-1} grad G on the identifiable subspace.
    const Eigen::VectorXd ng = mdp.beta * rkhs::irl::SubspaceSolve(h32, u, e.gradient);
    EXPECT_LE((u.transpose() * (ng - delta)).norm() / delta.norm(), 1e-10);
    const Eigen::MatrixXd h1 = rkhs::irl::IntegralFim(mdp, e.target_occupancy, e.occupancy, 1);
    EXPECT_GT((h1 * delta / mdp.beta - e.gradient).norm() / g, 1e-4);
  }
}

// The write-up's Assumption 3.1 with general (not one-hot) features on a 6-state, 2-action
// Garnet: rho_E ∝ exp(Psi phi_E) and rho_pi ∝ exp(Psi phi_rho), so log(rho_E / rho_pi) = Psi
// (phi_E - phi_rho) + log(Z_rho / Z_E). The functional direction must be delta = theta -
// beta (phi_E - phi_rho) = beta (phi_rho - phi_hat), phi_hat = phi_E - theta / beta the natural
// parameter of rho_hat ∝ rho_E exp(-r / beta), and Lemma 3.8 must hold: grad G = E_rho_pi[psi] -
// E_rho_hat[psi] = H delta / beta. Random features (the constant not in their span): a plain
// least-squares projection adds log(Z_rho / Z_E) Psi^+ 1, which G sees. Features containing the
// constant: the offset maps to a null direction, so only the identifiable part (U) is compared.
// Tolerances: delta is one least-squares solve of a well-conditioned 12 x 4 system (1e-12
// relative); H by Gauss-Legendre of order 32 on an analytic integrand is exact to round-off
// (1e-12 relative, as in the one-hot test above).
TEST(Geometry, Lemma38AndTheFunctionalDirectionHoldWithGeneralFeatures) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> z(0.0, 1.0);
  const int S = 6, A = 2, d = 4;
  for (bool with_constant : {false, true}) {
    rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(S, A, 3, 4, 0.8);
    Eigen::MatrixXd psi(S * A, d);
    for (Eigen::Index i = 0; i < psi.size(); ++i) psi.data()[i] = z(rng);
    if (with_constant) psi.col(0).setOnes();
    mdp.features = psi;
    mdp.beta = 0.7;
    auto ef = [&](const Eigen::VectorXd& phi) {
      const Eigen::VectorXd w = (psi * phi).array().exp().matrix();
      return Eigen::MatrixXd(rkhs::irl::UnflattenStateAction(w / w.sum(), S, A));
    };
    Eigen::VectorXd phi_e(d), phi_rho(d), theta(d);
    for (int k = 0; k < d; ++k) {
      phi_e(k) = 1.5 * z(rng);
      phi_rho(k) = 0.5 * z(rng);
      theta(k) = z(rng);
    }
    mdp.theta = theta;
    mdp.expert_occupancy = ef(phi_e);
    DualEvaluation e;
    e.theta = theta;
    e.occupancy = ef(phi_rho);
    const Eigen::VectorXd phi_hat = phi_e - theta / mdp.beta;
    const Eigen::VectorXd expect = mdp.beta * (phi_rho - phi_hat);
    const Eigen::VectorXd delta = rkhs::irl::FunctionalDirection(mdp, e);
    const Eigen::MatrixXd u = rkhs::irl::IdentifiableSubspace(mdp);
    EXPECT_EQ(u.cols(), with_constant ? d - 1 : d);
    EXPECT_LE((u.transpose() * (delta - expect)).norm() / expect.norm(), 1e-12)
        << (with_constant ? "features with the constant" : "random features");
    // Lemma 3.8 with the gradient written out from the two exponential families.
    const Eigen::MatrixXd rho_hat = ef(phi_hat);
    const Eigen::VectorXd grad = rkhs::irl::FeatureExpectation(mdp, e.occupancy) -
                                 rkhs::irl::FeatureExpectation(mdp, rho_hat);
    const Eigen::MatrixXd h = rkhs::irl::IntegralFim(mdp, rho_hat, e.occupancy, 32);
    EXPECT_LE((h * delta / mdp.beta - grad).norm() / grad.norm(), 1e-12)
        << (with_constant ? "features with the constant" : "random features");
    // rho_hat as the dual defines it, rho_E exp(-r / beta) normalized, is that family.
    Eigen::MatrixXd t =
        mdp.expert_occupancy.array() * (-rkhs::irl::RewardsOf(mdp, theta).array() / mdp.beta).exp();
    t /= t.sum();
    EXPECT_LE((t - rho_hat).cwiseAbs().maxCoeff(), 1e-14);
  }
}

// Proposition 3.4: theta* = theta - Hbar^{-1} grad G(theta) with the integral Hessian from
// theta* to theta (on the identifiable subspace; Newton leaves the constant component alone).
TEST(Geometry, Proposition34IntegralHessianStepLandsOnTheMinimizer) {
  for (const auto& mdp : {Kakade(), GarnetCase()}) {
    const Eigen::VectorXd theta = Eigen::VectorXd::LinSpaced(mdp.feature_dim(), 1.0, -1.0);
    const auto star = rkhs::irl::MinimizeDualNewton(mdp, theta);
    ASSERT_TRUE(star.converged()) << star.BriefReport();
    const Eigen::MatrixXd hbar = rkhs::irl::IntegralHessian(mdp, star.theta, theta, 32, Exact());
    const Eigen::MatrixXd u = rkhs::irl::IdentifiableSubspace(mdp);
    const DualEvaluation e = EvaluateDual(mdp, theta, Exact());
    const Eigen::VectorXd predicted = theta - rkhs::irl::SubspaceSolve(hbar, u, e.gradient);
    ASSERT_GT((theta - star.theta).norm(), 0.1);
    EXPECT_LE((predicted - star.theta).norm() / (theta - star.theta).norm(), 1e-9);
    // The Hessian at theta alone (one Newton step) does not land there.
    const Eigen::VectorXd newton =
        theta - rkhs::irl::SubspaceSolve(rkhs::irl::DualHessian(mdp, e), u, e.gradient);
    EXPECT_GT((newton - star.theta).norm() / (theta - star.theta).norm(), 1e-4);
  }
}

TEST(Geometry, TwoStateConditionNumbersAreConsistent) {
  const auto mdp = Kakade();
  const Eigen::VectorXd theta = Eigen::VectorXd::Zero(4);
  const auto star = rkhs::irl::MinimizeDualNewton(mdp, theta);
  ASSERT_TRUE(star.converged());
  const auto g = rkhs::irl::AnalyzeGeometry(mdp, theta, star.theta);
  EXPECT_EQ(g.subspace_dimension, 3);
  EXPECT_GE(g.kappa_hbar, 1.0);
  EXPECT_GE(g.kappa_preconditioned, 1.0);
  EXPECT_NEAR(g.contraction_hbar, (g.kappa_hbar - 1) / (g.kappa_hbar + 1), 1e-15);
  EXPECT_NEAR(g.kappa_hbar, g.hbar_eigenvalues(2) / g.hbar_eigenvalues(0), 1e-12);
  EXPECT_GT(g.hbar_eigenvalues(0), 0.0);
  EXPECT_NEAR(g.alpha_star, 2.0 / (g.hbar_eigenvalues(0) + g.hbar_eigenvalues(2)), 1e-12);
  EXPECT_GT(g.changing_norm_factor, 0.0);
  // The write-up's claim on this MDP: the functional update is better conditioned than GD.
  EXPECT_LT(g.kappa_preconditioned, g.kappa_hbar);
}

}  // namespace geometry_test

// Hardening, item 6: dense geometry at S A = 20000 (each matrix 3.2 GB) is refused by its memory
// estimate when it cannot fit, before allocating (it reached 7.1 GB and std::bad_alloc).
namespace rkhs::irl {
namespace geometry_test {

TEST(GeometryMemory, DenseMatricesThatCannotFitAreRefusedBeforeAllocating) {
  if (!testing::AddressSpaceLimit::Supported()) GTEST_SKIP() << "AddressSanitizer";
  const tabular::TabularMdp mdp = tabular::Garnet(5000, 4, 2, 1);
  const Eigen::MatrixXd rho = Eigen::MatrixXd::Constant(5000, 4, 1.0 / 20000);
  const testing::AddressSpaceLimit limit(std::uint64_t{2} << 30);
  ASSERT_TRUE(limit.active());
  try {
    (void)FisherInformation(mdp, rho);
    ADD_FAILURE() << "not refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("FisherInformation (S * A = 20000 pairs, 2 dense "
                                         "matrices of (S A)^2 doubles): needs about 6.4 GB"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace geometry_test
}  // namespace rkhs::irl
