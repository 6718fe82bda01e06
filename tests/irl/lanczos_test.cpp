// Lanczos with full reorthogonalization against Eigen's dense eigensolvers, the projected PCG,
// and the geometry's lanczos path against the dense AnalyzeGeometry on small MDPs.
#include "rkhs/irl/lanczos.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "testing/address_space_limit.hpp"

namespace rkhs::irl {
namespace lanczos_test {

using tabular::TabularMdp;

Eigen::MatrixXd RandomMatrix(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Eigen::MatrixXd m(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) m(i, j) = g(rng);
  return m;
}

// A random SPD matrix with eigenvalues spread over [1, 1e3].
Eigen::MatrixXd RandomSpd(int n, unsigned seed) {
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(RandomMatrix(n, seed));
  const Eigen::MatrixXd q = qr.householderQ();
  const Eigen::VectorXd ev = (Eigen::VectorXd::LinSpaced(n, 0.0, 3.0).array() * std::log(10.0)).exp().matrix();
  return q * ev.asDiagonal() * q.transpose();
}

double Relative(double a, double b) { return std::abs(a - b) / std::abs(b); }

// With full reorthogonalization Lanczos on d <= ~100 reaches the extreme eigenvalues to
// round-off (the residual |beta_k e_k^T y| bounds their error, and on an n x n matrix the run
// ends at n steps at the latest with Q_n spanning the space); 1e-11 relative leaves room for the
// dense solvers' own round-off ~1e-13 kappa.
TEST(Lanczos, ExtremeEigenvaluesOfARandomSpdMatrixEqualTheDenseSolver) {
  const int n = 60;
  const Eigen::MatrixXd a = RandomSpd(n, 3);
  const VectorOperator apply = [&a](const Eigen::VectorXd& v) { return Eigen::VectorXd(a * v); };
  // The references are the dense geometry's eigensolvers (Eigen's SelfAdjointEigenSolver and
  // GeneralizedSelfAdjointEigenSolver on U^T A U, U^T B U), called through the library: an
  // instantiation of Eigen's solver in this unity batch of tests can be the copy the linker keeps
  // for the library too, and the discriminator's Newton fit, a test at its round-off floor, then
  // moved across its 1e-12 stop.
  const Eigen::MatrixXd identity = Eigen::MatrixXd::Identity(n, n);
  const Eigen::VectorXd dense = SubspaceEigenvalues(a, identity);
  LanczosOptions o;
  o.tolerance = 1e-12;
  const LanczosReport r = LanczosExtremeEigenvalues(apply, n, Eigen::MatrixXd(n, 0), o);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_NEAR(r.lambda_min(), dense(0), 1e-11 * dense(0));
  EXPECT_NEAR(r.lambda_max(), dense(n - 1), 1e-11 * dense(n - 1));
  EXPECT_LE(r.steps, n);

  // On the complement of a null direction: A restricted to U = 1^perp (U^T A U).
  const Eigen::MatrixXd null = Eigen::MatrixXd::Constant(n, 1, 1.0 / std::sqrt(double(n)));
  Eigen::MatrixXd u = Eigen::HouseholderQR<Eigen::MatrixXd>(null).householderQ();
  u = u.rightCols(n - 1).eval();
  const Eigen::VectorXd restricted = SubspaceEigenvalues(a, u);
  const LanczosReport p = LanczosExtremeEigenvalues(apply, n, null, o);
  ASSERT_TRUE(p.converged()) << p.message;
  EXPECT_NEAR(p.lambda_min(), restricted(0), 1e-11 * restricted(0));
  EXPECT_NEAR(p.lambda_max(), restricted(n - 2), 1e-11 * restricted(n - 2));
  EXPECT_GT(std::abs(p.lambda_min() - dense(0)), 1e-6);  // the null direction mattered
}

TEST(Lanczos, ExtremeGeneralizedEigenvaluesOfARandomPencilEqualTheDenseSolver) {
  const int n = 50;
  Eigen::MatrixXd a = RandomMatrix(n, 5);
  a = (0.5 * (a + a.transpose())).eval();  // symmetric, indefinite
  const Eigen::MatrixXd b = RandomSpd(n, 7);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(b);
  const Eigen::VectorXd dense =
      GeneralizedSubspaceEigenvalues(a, b, Eigen::MatrixXd::Identity(n, n));
  LanczosOptions o;
  o.tolerance = 1e-12;
  const LanczosReport r = LanczosExtremeEigenvalues(
      [&a](const Eigen::VectorXd& v) { return Eigen::VectorXd(a * v); }, n, Eigen::MatrixXd(n, 0),
      o, [&b](const Eigen::VectorXd& v) { return Eigen::VectorXd(b * v); },
      [&ldlt](const Eigen::VectorXd& v) { return Eigen::VectorXd(ldlt.solve(v)); });
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_LE(Relative(r.lambda_min(), dense(0)), 1e-10);
  EXPECT_LE(Relative(r.lambda_max(), dense(n - 1)), 1e-10);
  // Every reported value is an eigenvalue of the pencil.
  for (Eigen::Index i = 0; i < r.ConvergedValues(o.tolerance).size(); ++i) {
    const double v = r.ConvergedValues(o.tolerance)(i);
    EXPECT_LE((dense.array() - v).abs().minCoeff(), 1e-9 * dense.cwiseAbs().maxCoeff()) << v;
  }
}

// Well-separated extremes converge long before n steps; a cap below that is reported as
// max-iterations, not as converged.
TEST(Lanczos, StopsWhenBothExtremesConvergeAndReportsAnExhaustedCap) {
  const int n = 2000;
  Eigen::VectorXd diag = Eigen::VectorXd::LinSpaced(n, 2.0, 3.0);
  diag(0) = 1.0;
  diag(n - 1) = 5.0;
  const VectorOperator apply = [&diag](const Eigen::VectorXd& v) {
    return Eigen::VectorXd(diag.cwiseProduct(v));
  };
  const LanczosReport r = LanczosExtremeEigenvalues(apply, n, Eigen::MatrixXd(n, 0));
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_LT(r.steps, 100);
  EXPECT_NEAR(r.lambda_min(), 1.0, 1e-12);
  EXPECT_NEAR(r.lambda_max(), 5.0, 1e-12);
  EXPECT_LE(r.residuals(0), 1e-8 * 1.0);
  LanczosOptions capped;
  capped.max_steps = 5;
  const LanczosReport c = LanczosExtremeEigenvalues(apply, n, Eigen::MatrixXd(n, 0), capped);
  EXPECT_EQ(c.termination, tabular::Termination::kMaxIterations);
  EXPECT_EQ(c.steps, 5);
  EXPECT_NE(c.message.find("max_steps = 5"), std::string::npos) << c.message;
}

TEST(Lanczos, BadOptionsAreRefusedWithTheFieldsName) {
  const VectorOperator id = [](const Eigen::VectorXd& v) { return v; };
  LanczosOptions o;
  o.max_steps = 0;
  try {
    (void)LanczosExtremeEigenvalues(id, 4, Eigen::MatrixXd(4, 0), o);
    ADD_FAILURE() << "not refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_steps = 0"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)LanczosExtremeEigenvalues(id, 4, Eigen::MatrixXd(4, 0), {}, id), Error);
}

// The basis (max_steps x d doubles) is refused by its memory estimate before it is allocated.
TEST(Lanczos, ABasisThatCannotFitIsRefusedBeforeAllocating) {
  if (!testing::AddressSpaceLimit::Supported()) GTEST_SKIP() << "AddressSanitizer";
  const Eigen::Index d = 4'000'000;
  LanczosOptions o;
  o.max_steps = 500;  // 500 x 4e6 doubles = 16 GB
  const testing::AddressSpaceLimit limit(std::uint64_t{2} << 30);
  ASSERT_TRUE(limit.active());
  int products = 0;
  const VectorOperator id = [&products](const Eigen::VectorXd& v) {
    ++products;
    return v;
  };
  try {
    (void)LanczosExtremeEigenvalues(id, d, Eigen::MatrixXd(d, 0), o);
    ADD_FAILURE() << "not refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("lanczos (500 basis vectors of d = 4000000 doubles): "
                                         "needs about 16"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(products, 0);
}

// Projected PCG with an exact diagonal-plus-rank-2 matrix: D^{-1} A = I + rank 2, so it ends in
// at most 3 iterations (+1 for the projection's round-off), at the dense solution on U.
TEST(Lanczos, ProjectedPcgSolvesDiagonalPlusLowRankInRankPlusOneIterations) {
  const int n = 40;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.5, 2.0);
  Eigen::VectorXd d(n), p1(n), p2(n), b(n);
  for (int i = 0; i < n; ++i) {
    d(i) = u(rng);
    p1(i) = u(rng);
    p2(i) = u(rng);
    b(i) = u(rng) - 1.0;
  }
  p1 /= p1.sum();
  p2 /= p2.sum();
  // 0.5 (diag(p1) - p1 p1^T) + 0.5 (diag(p2) - p2 p2^T): an integral FIM of two nodes.
  const Eigen::MatrixXd a = 0.5 * (Eigen::MatrixXd(p1.asDiagonal()) - p1 * p1.transpose()) +
                            0.5 * (Eigen::MatrixXd(p2.asDiagonal()) - p2 * p2.transpose());
  const Eigen::VectorXd diag = 0.5 * (p1 + p2);
  const Eigen::MatrixXd null = Eigen::MatrixXd::Constant(n, 1, 1.0 / std::sqrt(double(n)));
  const PcgResult cg = PreconditionedConjugateGradient(
      [&a](const Eigen::VectorXd& v) { return Eigen::VectorXd(a * v); }, diag, b,
      1e-12 * ProjectOut(null, b).norm(), 100, null);
  ASSERT_TRUE(cg.converged);
  EXPECT_LE(cg.products, 4);
  Eigen::MatrixXd basis = Eigen::HouseholderQR<Eigen::MatrixXd>(null).householderQ();
  basis = basis.rightCols(n - 1).eval();
  const Eigen::VectorXd reference = SubspaceSolve(a, basis, b);
  EXPECT_LE((cg.x - reference).norm(), 1e-10 * reference.norm());
  EXPECT_LE(std::abs(cg.x.sum()), 1e-12 * cg.x.norm());  // in U
}

// ---- the geometry's lanczos path against the dense one

TabularMdp Kakade() { return WithSoftOptimalExpert(tabular::KakadeTwoStateMdp(0.9)); }

TabularMdp GarnetCase(int features) {
  TabularMdp mdp = tabular::Garnet(6, 2, 3, 4, 0.8);
  mdp.theta *= 3.0;
  mdp.beta = 0.5;
  if (features > 0) {
    std::mt19937 rng(2);
    std::uniform_real_distribution<double> n(-1.0, 1.0);
    mdp.features.resize(12, features);
    for (int i = 0; i < 12; ++i)
      for (int k = 0; k < features; ++k) mdp.features(i, k) = n(rng);
    mdp.theta = Eigen::VectorXd::LinSpaced(features, -1.0, 1.0);
  }
  return WithSoftOptimalExpert(mdp);
}

TabularMdp GridCase(int w, int h) {
  tabular::GridworldOptions g;
  g.width = w;
  g.height = h;
  TabularMdp grid = tabular::Gridworld(g);
  grid.initial.setConstant(1.0 / grid.num_states);
  return WithSoftOptimalExpert(grid);
}

// The lanczos path equals the dense AnalyzeGeometry to 1e-8 relative on the two-state MDP, a
// Garnet (one-hot and 5 general features) and a 5 x 4 gridworld, with factorized and with
// factorization-free products. Tolerance: Lanczos with full reorthogonalization on d <= ~100
// reaches the extreme eigenvalues to round-off (at most d steps, lanczos.tolerance 1e-12 on the
// residuals); the rest is the products' solves — factorized ones are exact to round-off, the
// Anderson ones are bounded at product_tolerance 1e-13 and the occupancies at 1e-13 in l1
// (relative errors <= 1e-13 / min rho ~ 1e-10 here), so 1e-8 is a margin of 100 over them.
TEST(GeometryLanczos, EqualsTheDenseGeometryWithBothProductModes) {
  struct Case {
    std::string name;
    TabularMdp mdp;
  };
  const std::vector<Case> cases = {{"two-state", Kakade()},
                                   {"garnet", GarnetCase(0)},
                                   {"garnet features", GarnetCase(5)},
                                   {"gridworld 5x4", GridCase(5, 4)}};
  for (const auto& [name, mdp] : cases) {
    const Eigen::VectorXd theta = Eigen::VectorXd::Zero(mdp.feature_dim());
    const DualNewtonReport star = MinimizeDualNewton(mdp, theta);
    ASSERT_TRUE(star.converged()) << name;
    GeometryOptions dense;
    dense.quadrature_order = 8;
    dense.dual = DualOptions::Exact(1e-14);
    const GeometryReport want = AnalyzeGeometry(mdp, theta, star.theta, dense);
    for (const bool iterative : {false, true}) {
      GeometryOptions o = dense;
      o.method = GeometryMethod::kLanczos;
      o.lanczos.tolerance = 1e-12;
      if (iterative) {
        o.dual.occupancy.method = tabular::OccupancyMethod::kAnderson;
        o.dual.occupancy.tolerance = 1e-13;
        o.product_tolerance = 1e-13;
      }
      const GeometryReport got = AnalyzeGeometry(mdp, theta, star.theta, o);
      const std::string what = name + (iterative ? " (anderson products)" : " (factorized)");
      ASSERT_TRUE(got.converged()) << what << ": " << got.hbar_lanczos.message << " "
                                   << got.preconditioned_lanczos.message;
      EXPECT_EQ(got.subspace_dimension, want.subspace_dimension) << what;
      EXPECT_LE(Relative(got.kappa_hbar, want.kappa_hbar), 1e-8) << what;
      EXPECT_LE(Relative(got.kappa_preconditioned, want.kappa_preconditioned), 1e-8) << what;
      EXPECT_LE(Relative(got.alpha_star, want.alpha_star), 1e-8) << what;
      EXPECT_LE(Relative(got.epsilon_star, want.epsilon_star), 1e-8) << what;
      EXPECT_LE(Relative(got.changing_norm_factor, want.changing_norm_factor), 1e-8) << what;
      EXPECT_LE((got.next_theta - want.next_theta).norm(), 1e-8 * want.next_theta.norm()) << what;
      // The reported Ritz values are eigenvalues of the dense Hbar on U.
      for (Eigen::Index i = 0; i < got.hbar_eigenvalues.size(); ++i)
        EXPECT_LE((want.hbar_eigenvalues.array() - got.hbar_eigenvalues(i)).abs().minCoeff(),
                  1e-8 * want.hbar_eigenvalues.maxCoeff())
            << what;
      EXPECT_GT(got.hessian_products, 0);
      EXPECT_EQ(got.product_sweeps > 0, iterative) << what;
    }
  }
}

TEST(GeometryLanczos, BadOptionsAreRefusedWithTheFieldsName) {
  const TabularMdp mdp = Kakade();
  const Eigen::VectorXd theta = Eigen::VectorXd::Zero(4);
  for (const auto& [key, value] : {std::pair<std::string, std::string>{"lanczos.max_steps", "0"},
                                   {"lanczos.tolerance", "0"},
                                   {"product_tolerance", "0"},
                                   {"max_cg_iterations", "0"}}) {
    GeometryOptions o;
    o.method = GeometryMethod::kLanczos;
    GeometryOptions::Schema().Set(o, key, value);
    try {
      (void)AnalyzeGeometry(mdp, theta, theta, o);
      ADD_FAILURE() << key << " not refused";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("geometry: " + key + " = 0"), std::string::npos)
          << e.what();
    }
  }
  GeometryOptions o;
  EXPECT_THROW(GeometryOptions::Schema().Set(o, "method", "qr"), Error);
  GeometryOptions::Schema().Set(o, "method", "lanczos");
  EXPECT_EQ(o.method, GeometryMethod::kLanczos);
}

}  // namespace lanczos_test
}  // namespace rkhs::irl
