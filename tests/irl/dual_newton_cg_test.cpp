// The dual's matrix-free Hessian-vector products and the Newton-CG minimizer, against the dense
// exact Hessian (itself checked by finite differences in geometry_test.cpp) and the dense Newton
// solve; and the reward-update iterates with soft values by Newton on the sparse factorization
// against value iteration.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/irl/dual.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"

namespace dual_newton_cg_test {

using rkhs::tabular::TabularMdp;

rkhs::irl::DualOptions Exact() { return rkhs::irl::DualOptions::Exact(1e-13); }

// A Garnet with a random positive expert occupancy, beta 0.7, optionally random features.
TabularMdp RandomCase(int states, int features, unsigned seed) {
  TabularMdp mdp = rkhs::tabular::Garnet(states, 3, 3, seed, 0.9);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.1, 1.0), n(-1.0, 1.0);
  mdp.expert_occupancy.resize(states, 3);
  for (int s = 0; s < states; ++s)
    for (int a = 0; a < 3; ++a) mdp.expert_occupancy(s, a) = u(rng);
  mdp.expert_occupancy /= mdp.expert_occupancy.sum();
  mdp.beta = 0.7;
  if (features > 0) {
    mdp.features.resize(states * 3, features);
    for (int i = 0; i < states * 3; ++i)
      for (int k = 0; k < features; ++k) mdp.features(i, k) = n(rng);
  }
  mdp.theta.resize(mdp.feature_dim());
  for (Eigen::Index k = 0; k < mdp.theta.size(); ++k) mdp.theta(k) = n(rng);
  mdp.Validate();
  return mdp;
}

// A gridworld with mu0 uniform and its soft-optimal expert (the `irl scale` case).
TabularMdp GridCase(int w, int h) {
  rkhs::tabular::GridworldOptions g;
  g.width = w;
  g.height = h;
  TabularMdp grid = rkhs::tabular::Gridworld(g);
  grid.initial.setConstant(1.0 / grid.num_states);
  return rkhs::irl::WithSoftOptimalExpert(grid);
}

// Hess v by two sparse solves = the dense exact Hessian times v. Both are exact formulas for the
// same matrix evaluated in double precision (the dense one through dense LU inverses of the same
// M-matrices, cond <= (1 + gamma) / (1 - gamma) = 19); 1e-11 relative is ~10^4 ulp.
TEST(DualNewtonCg, HessianVectorProductsEqualTheDenseHessian) {
  std::vector<TabularMdp> cases = {
      rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9)), RandomCase(8, 0, 1),
      RandomCase(12, 5, 2), GridCase(4, 3)};
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 1.0);
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const TabularMdp& mdp = cases[c];
    const auto e = rkhs::irl::EvaluateDual(mdp, mdp.theta, Exact());
    const Eigen::MatrixXd h = rkhs::irl::DualHessian(mdp, e);
    rkhs::tabular::OccupancySolver solver(mdp);
    for (int k = 0; k < 3; ++k) {
      Eigen::VectorXd v(mdp.feature_dim());
      for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = n(rng);
      const Eigen::VectorXd hv = rkhs::irl::DualHessianProduct(mdp, e, solver, v);
      const Eigen::VectorXd ref = h * v;
      EXPECT_LE((hv - ref).norm(), 1e-11 * ref.norm()) << "case " << c << ", vector " << k;
    }
    EXPECT_EQ(solver.factorizations(), 1) << "one factorization serves every product";
  }
}

// The factorization-free products (both solves by Anderson sweeps to the relative bound t) equal
// the factorized ones to ~t: each solve's error is <= t |x*| in its norm, and the product is
// linear in them with factors of order 1 / (1 - gamma) = 10-20 here (measured at most 3.9e-12
// relative at t = 1e-12, on the gridworld; 1e-10 is 25 times that).
TEST(DualNewtonCg, IterativeHessianProductsEqualTheFactorizedOnes) {
  std::vector<TabularMdp> cases = {RandomCase(40, 0, 5), RandomCase(30, 7, 6), GridCase(12, 9)};
  std::mt19937 rng(12);
  std::normal_distribution<double> n(0.0, 1.0);
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const TabularMdp& mdp = cases[c];
    const auto e = rkhs::irl::EvaluateDual(mdp, mdp.theta, Exact());
    rkhs::tabular::OccupancySolver solver(mdp);
    for (int k = 0; k < 3; ++k) {
      Eigen::VectorXd v(mdp.feature_dim());
      for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = n(rng);
      const Eigen::VectorXd ref = rkhs::irl::DualHessianProduct(mdp, e, solver, v);
      long long sweeps = 0;
      const Eigen::VectorXd hv =
          rkhs::irl::DualHessianProductIterative(mdp, e, v, 1e-12, 10, 100000, &sweeps);
      EXPECT_LE((hv - ref).norm(), 1e-10 * ref.norm()) << "case " << c << ", vector " << k;
      EXPECT_GT(sweeps, 2);
    }
  }
}

// G* by Newton-CG = G* by the dense Newton solve to 1e-10 relative (the brief's bar; both stop
// at |grad G|_inf <= 1e-11, where G - G* ~ |grad|^2 / lambda_min is far below 1e-12 on these
// cases). Cases: the two-state MDP (whose G* an independent SciPy BFGS fixes, dual_test.cpp),
// Garnets with one-hot and with general features, a 6 x 5 gridworld.
TEST(DualNewtonCg, GStarEqualsTheDenseNewtonSolve) {
  std::vector<TabularMdp> cases = {
      rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::KakadeTwoStateMdp(0.9)),
      rkhs::irl::WithSoftOptimalExpert(rkhs::tabular::Garnet(10, 2, 3, 0, 0.9)),
      RandomCase(8, 0, 3), RandomCase(15, 6, 4), GridCase(6, 5)};
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const TabularMdp& mdp = cases[c];
    const Eigen::VectorXd theta0 = Eigen::VectorXd::Zero(mdp.feature_dim());
    const auto dense = rkhs::irl::MinimizeDualNewton(mdp, theta0);
    ASSERT_TRUE(dense.converged()) << dense.BriefReport();
    const auto cg = rkhs::irl::MinimizeDualNewtonCg(mdp, theta0);
    ASSERT_TRUE(cg.converged()) << cg.BriefReport();
    EXPECT_LE(std::abs(cg.dual - dense.dual), 1e-10 * std::abs(dense.dual))
        << "case " << c << ": " << cg.dual << " vs " << dense.dual;
    EXPECT_LE(cg.gradient_norm, 1e-11);
    EXPECT_GT(cg.cg_iterations, 0);
  }
  int polished = 0;  // runs with the default switch that reached it
  // Factorization-free (occupancies and products by Anderson sweeps, soft values by Anderson to
  // 1e-13): the same G*, with no factorization at all (polish_gradient 0) and with the default
  // switch to factorized evaluations once |grad G|_inf <= 1e-7.
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const TabularMdp& mdp = cases[c];
    const Eigen::VectorXd theta0 = Eigen::VectorXd::Zero(mdp.feature_dim());
    const auto dense = rkhs::irl::MinimizeDualNewton(mdp, theta0);
    rkhs::irl::DualNewtonCgOptions o;
    o.newton.dual.soft.method = rkhs::tabular::SoftValueMethod::kAnderson;
    o.newton.dual.occupancy.method = rkhs::tabular::OccupancyMethod::kAnderson;
    for (double polish : {0.0, 1e-7}) {
      o.polish_gradient = polish;
      const auto it = rkhs::irl::MinimizeDualNewtonCg(mdp, theta0, o);
      ASSERT_TRUE(it.converged()) << "case " << c << ": " << it.BriefReport();
      EXPECT_LE(std::abs(it.dual - dense.dual), 1e-10 * std::abs(dense.dual))
          << "case " << c << ", polish " << polish << ": " << it.dual << " vs " << dense.dual;
      EXPECT_GT(it.product_sweeps, 0);
      if (polish == 0.0) {
        EXPECT_EQ(it.factorizations, 0);
        EXPECT_EQ(it.polish_iteration, -1);
      } else if (it.polish_iteration >= 0) {
        EXPECT_GT(it.factorizations, 0);  // the polish factorizes
        ++polished;
      }
    }
  }
  // The switch is exercised: a case whose gradient passes 1e-7 on the way (rather than jumping
  // from above it to the stop in one step) is finished factorized.
  EXPECT_GT(polished, 0);
  // The two-state case against the independent SciPy BFGS minimum.
  const auto kakade = rkhs::irl::MinimizeDualNewtonCg(cases[0], Eigen::VectorXd::Zero(4));
  EXPECT_NEAR(kakade.dual, 0.346631650404876, 1e-12);
}

// The reward-update iterates do not depend on how the soft values are solved: the functional
// update on a 30 x 30 gridworld (UMFPACK occupancy, the `irl scale` setting) with soft values by
// value iteration and by Newton on the factorization, both to 1e-11. Each G_i is then exact to
// (1 - gamma) 1e-11 plus the policy's error, and the iterates' differences stay at the level of
// the solves' tolerance (measured ~1e-12; 1e-9 leaves room for the 10 updates' amplification,
// far below the 1e-6 resolution the scale study reads).
TEST(DualNewtonCg, RewardUpdateIteratesAreUnchangedBySoftValuesByNewton) {
  const TabularMdp mdp = GridCase(30, 30);
  rkhs::irl::RewardUpdateOptions o;
  o.rule = rkhs::irl::UpdateRule::kFunctional;
  o.step = 0.2;
  o.iterations = 10;
  o.dual.occupancy.method = rkhs::tabular::OccupancyMethod::kUmfpack;
  o.dual.soft.tolerance = 1e-11;
  o.dual.soft.method = rkhs::tabular::SoftValueMethod::kValueIteration;
  const auto vi =
      rkhs::irl::RunRewardUpdates(mdp, Eigen::VectorXd::Zero(mdp.feature_dim()), 0.0, o);
  o.dual.soft.method = rkhs::tabular::SoftValueMethod::kPolicyIteration;
  const auto newton =
      rkhs::irl::RunRewardUpdates(mdp, Eigen::VectorXd::Zero(mdp.feature_dim()), 0.0, o);
  ASSERT_EQ(vi.records.size(), newton.records.size());
  for (std::size_t i = 0; i < vi.records.size(); ++i)
    EXPECT_NEAR(vi.records[i].dual, newton.records[i].dual, 1e-9) << "iteration " << i;
  EXPECT_LE((vi.theta - newton.theta).lpNorm<Eigen::Infinity>(), 1e-9);
  // Newton needs a few factorizations per solve where value iteration needs hundreds of sweeps.
  EXPECT_LE(newton.records.back().soft_iterations, 10);
}

}  // namespace dual_newton_cg_test
