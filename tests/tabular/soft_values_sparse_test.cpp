// Soft policy iteration on the reusable UMFPACK factorization (tabular::OccupancySolver) and the
// threaded value-iteration sweep, against value iteration to its guaranteed bound, Eigen's
// SparseLU policy evaluation and the serial sweep.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace soft_values_sparse_test {

using rkhs::tabular::OccupancySolver;
using rkhs::tabular::SoftValueMethod;
using rkhs::tabular::SoftValueOptions;
using rkhs::tabular::SolveSoftValues;
using rkhs::tabular::TabularMdp;

SoftValueOptions Options(SoftValueMethod method, double tolerance, int threads = 1) {
  SoftValueOptions o;
  o.method = method;
  o.tolerance = tolerance;
  o.threads = threads;
  return o;
}

TabularMdp Grid(int w, int h) {
  rkhs::tabular::GridworldOptions g;
  g.width = w;
  g.height = h;
  return rkhs::tabular::Gridworld(g);
}

// A random reward of scale 3 (large enough that the soft-optimal policy is far from uniform).
Eigen::MatrixXd RandomRewards(const TabularMdp& mdp, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 3.0);
  Eigen::MatrixXd r(mdp.num_states, mdp.num_actions);
  for (int s = 0; s < mdp.num_states; ++s)
    for (int a = 0; a < mdp.num_actions; ++a) r(s, a) = n(rng);
  return r;
}

// The transposed solve of the solver's factorization is policy evaluation: it equals Eigen's
// SparseLU evaluation (an independent factorization) to round-off. Both solve a system with
// cond_inf <= (1 + gamma) / (1 - gamma) = 39 and |V| ~ 60, so 1e-11 is ~1000 ulp of |V| times the
// condition number's share.
TEST(SparseSoftValues, TheFactorizationsTransposedSolveIsPolicyEvaluation) {
  const TabularMdp mdp = rkhs::tabular::Garnet(300, 4, 5, 3, 0.95);
  OccupancySolver solver(mdp);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 3; ++k) {
    Eigen::MatrixXd pi(mdp.num_states, mdp.num_actions);
    for (int s = 0; s < mdp.num_states; ++s)
      for (int a = 0; a < mdp.num_actions; ++a) pi(s, a) = k == 1 && a > 0 ? 0.0 : u(rng);
    pi = pi.array().colwise() / pi.rowwise().sum().array();
    const Eigen::MatrixXd r = RandomRewards(mdp, 10 + k);
    solver.Factorize(pi);
    const Eigen::VectorXd b = (pi.array() * r.array()).rowwise().sum();
    const Eigen::VectorXd v = solver.SolveEvaluation(b);
    const Eigen::VectorXd ref = rkhs::tabular::EvaluatePolicy(mdp, pi, r).v;
    EXPECT_LT((v - ref).lpNorm<Eigen::Infinity>(), 1e-11) << "policy " << k;
    // The same factorization's plain solve is the occupancy system.
    const Eigen::VectorXd rho = solver.SolveState(pi);
    const Eigen::VectorXd rho_ref = rkhs::tabular::DiscountedStateOccupancy(mdp, pi);
    EXPECT_LT((rho - rho_ref).lpNorm<Eigen::Infinity>(), 1e-14) << "policy " << k;
  }
  // SolveState on the factorized policy did not factorize again.
  EXPECT_EQ(solver.factorizations(), 3);
}

// Newton on the sparse factorization = value iteration to the bound: both guarantee
// |V - V*|_inf <= tol, so they differ by at most tol_newton + tol_vi; checked on random Garnets
// (several seeds, gamma 0.9-0.99) and on the gridworld, warm-started and cold. Every Newton step
// reuses the solver's one symbolic analysis (a numeric factorization per step).
TEST(SparseSoftValues, NewtonOnTheFactorizationEqualsValueIterationToTheBound) {
  struct Case {
    TabularMdp mdp;
    Eigen::MatrixXd r;
  };
  std::vector<Case> cases;
  for (unsigned seed : {1u, 2u, 3u}) {
    TabularMdp g = rkhs::tabular::Garnet(200, 3, 4, seed, seed == 3 ? 0.99 : 0.9);
    Eigen::MatrixXd r = RandomRewards(g, seed);
    cases.push_back({std::move(g), std::move(r)});
  }
  {
    TabularMdp g = Grid(20, 15);
    Eigen::MatrixXd r = g.Rewards() + 0.3 * RandomRewards(g, 9);
    cases.push_back({std::move(g), std::move(r)});
  }
  const double tol_newton = 1e-11, tol_vi = 1e-9;
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const TabularMdp& mdp = cases[c].mdp;
    OccupancySolver solver(mdp);
    const auto newton = SolveSoftValues(
        mdp, cases[c].r, Options(SoftValueMethod::kPolicyIteration, tol_newton), nullptr, &solver);
    ASSERT_TRUE(newton.report.converged()) << newton.report.BriefReport();
    EXPECT_EQ(solver.factorizations(), newton.report.iterations) << "case " << c;
    const auto vi =
        SolveSoftValues(mdp, cases[c].r, Options(SoftValueMethod::kValueIteration, tol_vi));
    ASSERT_TRUE(vi.report.converged()) << vi.report.BriefReport();
    // The guarantees as reported: at gamma = 0.99 (|V| ~ 300) 1e-11 is below what the Newton
    // solve can certify (its residual stops at ~cond = 199 times ulps of |V|, ~1e-11, and the
    // bound is gamma / (1 - gamma) = 99 times that), so it reports the bound it reached (8.5e-10
    // measured); at gamma = 0.9 the tolerance is met.
    const double bn = newton.report.error_bound, bv = vi.report.error_bound;
    EXPECT_LE(bv, tol_vi);
    EXPECT_LE(bn, mdp.gamma > 0.95 ? 2e-9 : tol_newton) << "case " << c;
    EXPECT_LE((newton.v - vi.v).lpNorm<Eigen::Infinity>(), bn + bv) << "case " << c;
    // The policies: log pi = Q - V moves by at most (1 + gamma) |dV| per entry.
    EXPECT_LE((newton.log_policy - vi.log_policy).lpNorm<Eigen::Infinity>(), 2.0 * (bn + bv))
        << "case " << c;
    // The same Newton without the solver (Eigen's SparseLU each step): the same bound.
    const auto plain =
        SolveSoftValues(mdp, cases[c].r, Options(SoftValueMethod::kPolicyIteration, tol_newton));
    EXPECT_LE((newton.v - plain.v).lpNorm<Eigen::Infinity>(), bn + plain.report.error_bound)
        << "case " << c;
    // Warm-started from a perturbed reward's values (the IRL loop's start): still within the
    // bound, in fewer steps than cold.
    const Eigen::MatrixXd r2 = cases[c].r + 0.05 * RandomRewards(mdp, 77);
    const auto cold = SolveSoftValues(
        mdp, r2, Options(SoftValueMethod::kPolicyIteration, tol_newton), nullptr, &solver);
    const auto warm = SolveSoftValues(
        mdp, r2, Options(SoftValueMethod::kPolicyIteration, tol_newton), &newton.v, &solver);
    const auto vi2 = SolveSoftValues(mdp, r2, Options(SoftValueMethod::kValueIteration, tol_vi));
    ASSERT_TRUE(warm.report.converged()) << warm.report.BriefReport();
    EXPECT_LE((warm.v - vi2.v).lpNorm<Eigen::Infinity>(),
              warm.report.error_bound + vi2.report.error_bound)
        << "case " << c;
    EXPECT_LE(warm.report.iterations, cold.report.iterations) << "case " << c;
  }
}

// The threaded sweep computes every state's value by the same operations as the serial one
// (fixed blocks of kSweepBlock states), so the iterates, the sweep count and the bound are
// bit-identical for any thread count. Sizes above one block (65536 states), so
// that two threads do share the work.
TEST(SparseSoftValues, ThreadedValueIterationIsBitIdenticalToTheSerialSweep) {
  const TabularMdp grid = Grid(260, 260);  // 67600 states: two blocks
  const TabularMdp garnet = rkhs::tabular::Garnet(70000, 2, 3, 4, 0.9);
  for (const TabularMdp* mdp : {&grid, &garnet}) {
    ASSERT_GT(mdp->num_states, SoftValueOptions::kSweepBlock);
    const Eigen::MatrixXd r = RandomRewards(*mdp, 3);
    {
      SoftValueOptions o = Options(SoftValueMethod::kValueIteration, 1e-8, 1);
      const auto serial = SolveSoftValues(*mdp, r, o);
      o.threads = 2;
      const auto threaded = SolveSoftValues(*mdp, r, o);
      ASSERT_TRUE(serial.report.converged()) << serial.report.BriefReport();
      EXPECT_EQ(serial.report.iterations, threaded.report.iterations);
      EXPECT_EQ(serial.report.error_bound, threaded.report.error_bound);
      EXPECT_TRUE(serial.v == threaded.v);
      // And the sweep solves the soft Bellman equation: |T V - V| <= (1 + gamma) |V - V*|.
      EXPECT_LE(rkhs::tabular::SoftBellmanResidual(*mdp, r, threaded.v), (1.0 + mdp->gamma) * 1e-8);
    }
  }
}

}  // namespace soft_values_sparse_test
