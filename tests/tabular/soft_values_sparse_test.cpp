// Soft policy iteration on the reusable UMFPACK factorization (tabular::OccupancySolver) and the
// threaded value-iteration sweep, against value iteration to its guaranteed bound, Eigen's
// SparseLU policy evaluation and the serial sweep.
// Anderson-accelerated soft value iteration and the Anderson occupancy solve, against soft policy
// iteration (Newton, sparse LU) and the dense LU occupancy: each method guarantees a bound (sup
// norm on V, l1 on rho), so the comparisons use the reported bounds, not tuned tolerances.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace soft_values_sparse_test {

using rkhs::tabular::OccupancyMethod;
using rkhs::tabular::OccupancyOptions;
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

// The `irl scale` gridworld's start: mu0 uniform.
TabularMdp UniformStartGrid(int w, int h, double gamma = 0.95) {
  rkhs::tabular::GridworldOptions g;
  g.width = w;
  g.height = h;
  g.gamma = gamma;
  TabularMdp mdp = rkhs::tabular::Gridworld(g);
  mdp.initial.setConstant(1.0 / mdp.num_states);
  return mdp;
}

struct Case {
  std::string name;
  TabularMdp mdp;
  Eigen::MatrixXd r;
};

std::vector<Case> Cases() {
  std::vector<Case> cases;
  for (unsigned seed : {1u, 2u}) {
    TabularMdp g = rkhs::tabular::Garnet(300, 3, 4, seed, seed == 2 ? 0.99 : 0.9);
    Eigen::MatrixXd r = RandomRewards(g, seed);
    cases.push_back({"garnet " + std::to_string(seed), std::move(g), std::move(r)});
  }
  {
    TabularMdp g = UniformStartGrid(30, 20);
    Eigen::MatrixXd r = g.Rewards() + 0.3 * RandomRewards(g, 9);
    cases.push_back({"gridworld 30x20", std::move(g), std::move(r)});
  }
  return cases;
}

// Anderson's V is within its reported bound of V*, and so within bound + the reference's bound of
// soft policy iteration's V (Newton on Eigen's SparseLU to 1e-11; at gamma 0.99 it certifies
// only ~1e-9, which it reports). Cold and warm-started (the IRL loop's case: a perturbed reward).
TEST(AndersonSoftValues, EqualNewtonToTheBoundsColdAndWarm) {
  for (const Case& c : Cases()) {
    const auto ref =
        SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kPolicyIteration, 1e-11));
    ASSERT_TRUE(ref.report.converged()) << c.name << ": " << ref.report.BriefReport();
    for (double tol : {1e-6, 1e-9}) {
      const auto aa = SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kAnderson, tol));
      ASSERT_TRUE(aa.report.converged()) << c.name << ": " << aa.report.BriefReport();
      EXPECT_EQ(aa.report.method, SoftValueMethod::kAnderson);
      EXPECT_LE(aa.report.error_bound, tol) << c.name;
      EXPECT_LE((aa.v - ref.v).lpNorm<Eigen::Infinity>(), tol + ref.report.error_bound)
          << c.name << " tol " << tol;
      // The residual of the returned V: |T V - V| <= (1 + gamma) |V - V*|.
      EXPECT_LE(rkhs::tabular::SoftBellmanResidual(c.mdp, c.r, aa.v),
                (1.0 + c.mdp.gamma) * (tol + 1e-12))
          << c.name;
    }
    const Eigen::MatrixXd r2 = c.r + 0.05 * RandomRewards(c.mdp, 77);
    const auto ref2 = SolveSoftValues(c.mdp, r2, Options(SoftValueMethod::kPolicyIteration, 1e-11));
    const auto warm =
        SolveSoftValues(c.mdp, r2, Options(SoftValueMethod::kAnderson, 1e-9), &ref.v);
    ASSERT_TRUE(warm.report.converged()) << c.name << ": " << warm.report.BriefReport();
    EXPECT_LE((warm.v - ref2.v).lpNorm<Eigen::Infinity>(), 1e-9 + ref2.report.error_bound)
        << c.name;
  }
}

// The mixing is what it claims to be: on the gridworld (gamma 0.95) and the gamma = 0.99 Garnet,
// from the same start and to the same guarantee, fewer sweeps than plain value iteration (whose
// error falls by ~gamma per sweep: ~400 and ~2000 sweeps here).
TEST(AndersonSoftValues, NeedsFewerSweepsThanValueIterationForTheSameBound) {
  for (const Case& c : Cases()) {
    if (c.mdp.gamma < 0.95) continue;
    const auto vi = SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kValueIteration, 1e-9));
    const auto aa = SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kAnderson, 1e-9));
    ASSERT_TRUE(vi.report.converged() && aa.report.converged()) << c.name;
    EXPECT_LT(2 * aa.report.iterations, vi.report.iterations)
        << c.name << ": anderson " << aa.report.iterations << ", value iteration "
        << vi.report.iterations;
  }
}

// The mixer is serial and the sweep's blocks are fixed: one and two threads give the same bits.
TEST(AndersonSoftValues, IsBitIdenticalForOneAndTwoThreads) {
  const TabularMdp grid = UniformStartGrid(260, 260);  // 67600 states: two sweep blocks
  ASSERT_GT(grid.num_states, SoftValueOptions::kSweepBlock);
  const Eigen::MatrixXd r = grid.Rewards() + 0.3 * RandomRewards(grid, 4);
  const auto one = SolveSoftValues(grid, r, Options(SoftValueMethod::kAnderson, 1e-8, 1));
  const auto two = SolveSoftValues(grid, r, Options(SoftValueMethod::kAnderson, 1e-8, 2));
  ASSERT_TRUE(one.report.converged()) << one.report.BriefReport();
  EXPECT_EQ(one.report.iterations, two.report.iterations);
  EXPECT_TRUE(one.v == two.v);
}

// The Anderson occupancy is within its l1 bound of the dense LU's (exact to round-off, cond_1 <=
// (1 + gamma) / (1 - gamma)), for the soft-optimal policy of each case, cold and warm-started from
// another policy's occupancy; it sums to 1 and is non-negative.
TEST(AndersonOccupancy, EqualsTheDenseLuOccupancyToItsBound) {
  for (const Case& c : Cases()) {
    const auto sv = SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kPolicyIteration, 1e-11));
    OccupancyOptions dense;
    dense.method = OccupancyMethod::kDenseLu;
    const Eigen::VectorXd ref =
        rkhs::tabular::DiscountedStateOccupancy(c.mdp, sv.policy, dense);
    const double ref_error = 1e-13;  // LU: ~cond_1 (<= 199) ulps of |rho|_1 = 1
    OccupancyOptions aa;
    aa.method = OccupancyMethod::kAnderson;
    for (double tol : {1e-8, 1e-12}) {
      aa.tolerance = tol;
      const Eigen::VectorXd rho = rkhs::tabular::DiscountedStateOccupancy(c.mdp, sv.policy, aa);
      EXPECT_LE((rho - ref).lpNorm<1>(), tol + ref_error) << c.name << " tol " << tol;
      EXPECT_GE(rho.minCoeff(), 0.0) << c.name;
      EXPECT_NEAR(rho.sum(), 1.0, tol + 1e-13) << c.name;
    }
    // Warm start from the uniform policy's occupancy.
    const Eigen::MatrixXd uniform =
        Eigen::MatrixXd::Constant(c.mdp.num_states, c.mdp.num_actions, 1.0 / c.mdp.num_actions);
    const Eigen::VectorXd start = rkhs::tabular::DiscountedStateOccupancy(c.mdp, uniform, dense);
    aa.tolerance = 1e-12;
    const Eigen::VectorXd warm =
        rkhs::tabular::DiscountedStateOccupancy(c.mdp, sv.policy, aa, &start);
    EXPECT_LE((warm - ref).lpNorm<1>(), 1e-12 + ref_error) << c.name;
  }
}

// Both transition systems by Anderson sweeps, b of both signs, against the dense LU solves of
// (I - gamma P_pi) x = b and (I - gamma P_pi^T) x = b: within the guaranteed bound (sup norm,
// resp. l1) plus the LU's own round-off (cond <= (1 + gamma) / (1 - gamma) <= 199 ulps of |x|).
TEST(AndersonTransitionSystem, BothSystemsEqualTheDenseLuSolvesToTheirBounds) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  for (const Case& c : Cases()) {
    const auto sv = SolveSoftValues(c.mdp, c.r, Options(SoftValueMethod::kPolicyIteration, 1e-11));
    const int ns = c.mdp.num_states;
    Eigen::MatrixXd p_pi = Eigen::MatrixXd::Zero(ns, ns);
    for (int s = 0; s < ns; ++s)
      for (int a = 0; a < c.mdp.num_actions; ++a)
        for (TabularMdp::SparseMatrix::InnerIterator it(c.mdp.transitions, c.mdp.Row(s, a)); it;
             ++it)
          p_pi(s, it.col()) += sv.policy(s, a) * it.value();
    Eigen::VectorXd b(ns);
    for (int s = 0; s < ns; ++s) b(s) = n(rng);
    for (bool transpose : {false, true}) {
      const Eigen::MatrixXd m =
          Eigen::MatrixXd::Identity(ns, ns) - c.mdp.gamma * (transpose ? Eigen::MatrixXd(p_pi.transpose()) : p_pi);
      const Eigen::VectorXd ref = m.partialPivLu().solve(b);
      auto norm = [transpose](const Eigen::VectorXd& v) {
        return transpose ? v.lpNorm<1>() : v.lpNorm<Eigen::Infinity>();
      };
      for (double tol : {1e-6, 1e-11}) {
        rkhs::tabular::TransitionSolveOptions o;
        o.tolerance = tol * norm(ref);
        int sweeps = 0;
        const Eigen::VectorXd x = rkhs::tabular::SolveTransitionSystemAnderson(
            c.mdp, sv.policy, b, transpose, o, nullptr, &sweeps, "test");
        EXPECT_LE(norm(x - ref), o.tolerance + 199 * 4e-16 * norm(ref))
            << c.name << (transpose ? " transposed" : "") << " tol " << tol;
        EXPECT_GT(sweeps, 0);
        // Warm-started at the answer: one sweep.
        const Eigen::VectorXd again = rkhs::tabular::SolveTransitionSystemAnderson(
            c.mdp, sv.policy, b, transpose, o, &ref, &sweeps, "test");
        EXPECT_EQ(sweeps, 1) << c.name;
        EXPECT_LE(norm(again - ref), o.tolerance + 199 * 4e-16 * norm(ref));
      }
    }
  }
}

// A cap that cannot reach the tolerance is an error naming the key and the bound reached, not a
// silently inexact occupancy; bad option values name their key.
TEST(AndersonOccupancy, ACapBelowTheToleranceIsAnErrorNamingTheKey) {
  const TabularMdp grid = UniformStartGrid(30, 20, 0.99);
  const Eigen::MatrixXd uniform =
      Eigen::MatrixXd::Constant(grid.num_states, grid.num_actions, 0.25);
  OccupancyOptions aa;
  aa.method = OccupancyMethod::kAnderson;
  aa.max_iterations = 3;
  try {
    rkhs::tabular::DiscountedStateOccupancy(grid, uniform, aa);
    FAIL() << "three sweeps reached 1e-12 at gamma 0.99";
  } catch (const rkhs::Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("occupancy.max_iterations"), std::string::npos) << what;
    EXPECT_NE(what.find("above occupancy.tolerance"), std::string::npos) << what;
  }
  aa.max_iterations = 1000;
  aa.tolerance = 0.0;
  std::string why;
  EXPECT_FALSE(aa.IsValid(&why));
  EXPECT_NE(why.find("tolerance"), std::string::npos) << why;
  aa.tolerance = 1e-12;
  aa.anderson_depth = 0;
  EXPECT_FALSE(aa.IsValid(&why));
  EXPECT_NE(why.find("anderson_depth"), std::string::npos) << why;
}

}  // namespace soft_values_sparse_test
