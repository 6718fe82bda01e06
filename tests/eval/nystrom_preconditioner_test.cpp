// The Nystrom preconditioner of gmres / bicgstab (preconditioner = nystrom): its Woodbury apply
// against a dense inverse built entry by entry, its exactness with every pair as a landmark, the
// preconditioned solves against DenseLU, the products it saves, and the refused options.
#include "solvers/nystrom_preconditioner.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "make_kernel.hpp"
#include "problem.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "testing/spectra.hpp"

namespace rkhs::eval {
namespace nystrom_preconditioner_test {

using kernels::KernelType;
using kernels::StateActionKernel;
using Options = FixedPointKrr::Options;

Options PreconditionedOptions(SolverType solver, int landmarks, double lambda, double gamma) {
  Options o;
  o.solver = solver;
  o.lambda = lambda;
  o.gamma = gamma;
  o.standardize = true;
  o.preconditioner = Preconditioner::kNystrom;
  o.landmarks = landmarks;
  o.landmark_selection = LandmarkSelection::kUniform;
  return o;
}

// The sorted problem's A = K + lambda n I - gamma C and the preconditioner's
// P = lambda n I + (Phi - gamma Phi') K_zz^-1 Phi^T, entry by entry with
// StateActionKernel::operator() (no Gram code, no whitening, no chunks).
struct HandMatrices {
  Eigen::MatrixXd A, P;
};

HandMatrices ByHand(const internal::KrrProblem& p, const StateActionKernel& k,
                    const std::vector<Eigen::Index>& landmarks, double lambda_n, double gamma) {
  const Eigen::Index n = p.n, m = static_cast<Eigen::Index>(landmarks.size());
  auto w = [&](Eigen::Index i) { return Eigen::VectorXd(p.states.row(i).transpose()); };
  auto next = [&](Eigen::Index i) { return Eigen::VectorXd(p.next_states.row(i).transpose()); };
  // C's row i against the pair (s, a): sum_b (1 - done_i) pi(b | s'_i) k((s'_i, b), (s, a)).
  auto c_entry = [&](Eigen::Index i, const Eigen::VectorXd& s, int a) {
    double c = 0.0;
    for (int b = 0; b < p.num_actions; ++b)
      if (p.next_weights(i, b) != 0.0) c += p.next_weights(i, b) * k(next(i), b, s, a);
    return c;
  };
  HandMatrices h;
  h.A.resize(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j)
      h.A(i, j) = k(w(i), p.actions[i], w(j), p.actions[j]) + (i == j ? lambda_n : 0.0) -
                  gamma * c_entry(i, w(j), p.actions[j]);
  Eigen::MatrixXd Phi(n, m), U(n, m), Kzz(m, m);
  for (Eigen::Index l = 0; l < m; ++l) {
    const Eigen::Index z = landmarks[l];
    for (Eigen::Index i = 0; i < n; ++i) {
      Phi(i, l) = k(w(i), p.actions[i], w(z), p.actions[z]);
      U(i, l) = Phi(i, l) - gamma * c_entry(i, w(z), p.actions[z]);
    }
    for (Eigen::Index q = 0; q < m; ++q)
      Kzz(q, l) = k(w(landmarks[q]), p.actions[landmarks[q]], w(z), p.actions[z]);
  }
  h.P = lambda_n * Eigen::MatrixXd::Identity(n, n) + U * Kzz.fullPivLu().solve(Phi.transpose());
  return h;
}

// P^-1 applied to the columns of the identity: the preconditioner's inverse as a dense matrix.
Eigen::MatrixXd DenseInverse(const internal::NystromPreconditioner& pre) {
  const Eigen::Index n = pre.size();
  Eigen::MatrixXd inv(n, n);
  Eigen::VectorXd y(n);
  for (Eigen::Index j = 0; j < n; ++j) {
    pre.Apply(Eigen::VectorXd::Unit(n, j), y);
    inv.col(j) = y;
  }
  return inv;
}

double TwoNormCondition(const Eigen::MatrixXd& M) {
  const Eigen::VectorXd s = rkhs::testing::SingularValues(M);
  return s[0] / s[s.size() - 1];
}

// The Woodbury apply (features recomputed per chunk, whitening on m-vectors, LU of the Nystrom
// system) equals the explicit dense inverse of lambda n I + U V^T built by hand, in both
// next-action forms. Both are backward stable solves of the same P: they agree to
// ~cond(P) * 1e-16 relative; cond(P) < 1e4 is asserted, so 1e-11 has a margin of 10.
TEST(NystromPreconditioner, WoodburyApplyEqualsTheDenseInverse) {
  const base::Transitions data = envs::MakeCartPoleLikeTransitions(160, 41);
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  for (const NextActionForm form : {NextActionForm::kExpected, NextActionForm::kSampled}) {
    Options o = PreconditionedOptions(SolverType::kGmres, 30, 1e-3, 0.9);
    o.next_action = form;
    const internal::KrrProblem p = internal::BuildProblem(data, k, form, true);
    const double lambda_n = o.lambda * static_cast<double>(p.n);
    double evaluations = 0.0;
    const internal::NystromPreconditioner pre(p, k.state_kernel(), o, lambda_n, &evaluations);
    ASSERT_EQ(pre.landmarks(), 30);
    const HandMatrices h = ByHand(p, k, pre.system().landmarks, lambda_n, o.gamma);
    const double cond = TwoNormCondition(h.P);
    ASSERT_LT(cond, 1e4);
    const Eigen::MatrixXd reference = h.P.fullPivLu().inverse();
    const Eigen::MatrixXd inv = DenseInverse(pre);
    EXPECT_LT((inv - reference).norm() / reference.norm(), 1e-11)
        << base::EnumName(form) << ", cond(P) = " << cond;
    EXPECT_GT(pre.KernelEvaluationsPerApply(), 0.0);
  }
}

// With every pair as a landmark the Nystrom factors are exact: Psi Psi^T = K, Psi' Psi^T = C,
// so P = A and A P^-1 = I + E with E rounding only. GMRES's residual after k steps is at most
// ||p(A P^-1) r|| with p(z) = (1 - z)^k, i.e. <= ||E||^k ||r||: k = ceil(log tol / log ||E||)
// Arnoldi products reach the tolerance, plus one product for the true residual. ||E|| is
// measured here (dense A P^-1 - I) and the bound asserted for dense and matrix-free GMRES.
TEST(NystromPreconditioner, EveryPairAsLandmarkMakesItExact) {
  const base::Transitions data = envs::MakeCartPoleLikeTransitions(200, 42);
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 0.7);
  const Options o = PreconditionedOptions(SolverType::kGmres, 200, 1e-3, 0.9);
  const internal::KrrProblem p = internal::BuildProblem(data, k, o.next_action, true);
  const double lambda_n = o.lambda * static_cast<double>(p.n);
  double evaluations = 0.0;
  const internal::NystromPreconditioner pre(p, k.state_kernel(), o, lambda_n, &evaluations);
  ASSERT_EQ(pre.landmarks(), p.n) << "a landmark was dropped as dependent";
  const HandMatrices h = ByHand(p, k, pre.system().landmarks, lambda_n, o.gamma);
  EXPECT_LT((h.P - h.A).norm() / h.A.norm(), 1e-12);  // the factors are exact
  const Eigen::MatrixXd E = h.A * DenseInverse(pre) - Eigen::MatrixXd::Identity(p.n, p.n);
  const double e = rkhs::testing::SingularValues(E)[0];
  ASSERT_LT(e, 0.1);
  for (const bool matrix_free : {false, true}) {
    Options g = o;
    g.tolerance = 1e-10;
    g.matrix_free = matrix_free;
    FixedPointKrr krr(g);
    const SolveReport rep = krr.Fit(data, k);
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    const int bound = static_cast<int>(std::ceil(std::log(g.tolerance) / std::log(e))) + 1;
    EXPECT_LE(rep.iterations, bound) << "||E|| = " << e << ": " << rep.BriefReport();
    EXPECT_EQ(rep.preconditioner, "nystrom");
    EXPECT_EQ(rep.landmarks, p.n);
  }
}

// Preconditioned GMRES and BiCGSTAB, dense and matrix-free, double and single precision, with
// 40 landmarks (an inexact preconditioner), reach the DenseLU coefficients: at tolerance 1e-12
// and cond < 1e4 (asserted) the coefficients' relative error is <= cond * 1e-12 < 1e-8.
TEST(NystromPreconditioner, PreconditionedSolvesEqualDenseLu) {
  const base::Transitions data = envs::MakeCartPoleLikeTransitions(500, 43);
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  Options base = PreconditionedOptions(SolverType::kDenseLu, 40, 2e-3, 0.9);
  base.preconditioner = Preconditioner::kNone;
  FixedPointKrr lu(base);
  ASSERT_TRUE(lu.Fit(data, k).converged);
  ASSERT_LT(lu.report().condition_estimate, 1e4);
  const Eigen::VectorXd& reference = lu.expansion().coefficients;
  struct Mode {
    bool matrix_free;
    MatrixFreePrecision precision;
  };
  for (const SolverType s :
       SolversWhere([](const SolverCapabilities& c) { return c.preconditioner; }))
    for (const Mode mode :
         {Mode{false, MatrixFreePrecision::kDouble}, Mode{true, MatrixFreePrecision::kDouble},
          Mode{true, MatrixFreePrecision::kSingle}}) {
      Options o = PreconditionedOptions(s, 40, 2e-3, 0.9);
      o.tolerance = 1e-12;
      o.matrix_free = mode.matrix_free;
      o.matrix_free_precision = mode.precision;
      FixedPointKrr krr(o);
      const SolveReport rep = krr.Fit(data, k);
      ASSERT_TRUE(rep.converged) << rep.BriefReport();
      EXPECT_LE(rep.relative_residual, 1e-12);
      EXPECT_LT((krr.expansion().coefficients - reference).norm() / reference.norm(), 1e-8)
          << rep.BriefReport();
      EXPECT_EQ(rep.preconditioner, "nystrom");
      EXPECT_EQ(rep.landmarks, 40);
      EXPECT_GT(rep.preconditioner_seconds, 0.0);
      // One application per product with A (the Krylov ones), one per recovered solution.
      EXPECT_GE(rep.preconditioner_applies, rep.iterations / 2) << rep.BriefReport();
      EXPECT_NE(rep.message.find("right-preconditioned by nystrom"), std::string::npos);
    }
}

// Where the ridge is small (lambda n = 0.012) plain GMRES needs many products; 300 landmarks
// capture K's spectrum above lambda n, leaving A P^-1 close to I: the reports' product counts
// differ by a large factor (asserted >= 5), both solves reaching the same coefficients.
TEST(NystromPreconditioner, CutsTheProductsByALargeFactor) {
  const base::Transitions data = envs::MakeCartPoleLikeTransitions(1200, 44);
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  Options plain = PreconditionedOptions(SolverType::kGmres, 300, 1e-5, 0.99);
  plain.preconditioner = Preconditioner::kNone;
  plain.tolerance = 1e-8;
  plain.max_iterations = 5000;
  Options pre = plain;
  pre.preconditioner = Preconditioner::kNystrom;
  pre.landmark_selection = LandmarkSelection::kKMeansPlusPlus;
  FixedPointKrr a(plain), b(pre);
  const SolveReport ra = a.Fit(data, k), rb = b.Fit(data, k);
  ASSERT_TRUE(ra.converged) << ra.BriefReport();
  ASSERT_TRUE(rb.converged) << rb.BriefReport();
  EXPECT_EQ(ra.preconditioner, "none");
  EXPECT_EQ(ra.preconditioner_applies, 0);
  EXPECT_GE(ra.iterations, 5 * rb.iterations)
      << "plain: " << ra.BriefReport() << "\npreconditioned: " << rb.BriefReport();
  const Eigen::VectorXd& x = a.expansion().coefficients;
  EXPECT_LT((b.expansion().coefficients - x).norm() / x.norm(), 1e-4);
}

// The preconditioner's partial sums are over fixed chunks and partitions, its rows owned by one
// task each: 1 and 3 threads give bit-identical coefficients (n above the 8192 rows where its
// loops go parallel).
TEST(NystromPreconditioner, ResultDoesNotDependOnTheThreadCount) {
  const base::Transitions data = envs::MakeCartPoleLikeTransitions(9000, 45);
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  Options o = PreconditionedOptions(SolverType::kGmres, 100, 1e-3, 0.99);
  o.matrix_free = true;
  o.matrix_free_precision = MatrixFreePrecision::kSingle;
  o.tolerance = 1e-8;
  Eigen::VectorXd first;
  int products = 0;
  for (const int threads : {1, 3}) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    FixedPointKrr krr(o);
    const SolveReport rep = krr.Fit(data, k);
    omp_set_num_threads(saved);
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    if (threads == 1) {
      first = krr.expansion().coefficients;
      products = rep.iterations;
    } else {
      EXPECT_EQ(rep.iterations, products);
      EXPECT_TRUE(krr.expansion().coefficients == first);
    }
  }
}

// preconditioner = nystrom with a solver that takes none is refused, naming the field and the
// solver; an unknown name is refused naming the field.
TEST(NystromPreconditioner, BadOptionsNameTheField) {
  for (const SolverType s :
       SolversWhere([](const SolverCapabilities& c) { return !c.preconditioner; })) {
    const Options o = PreconditionedOptions(s, 10, 1e-3, 0.9);
    std::string why;
    EXPECT_FALSE(o.IsValid(&why)) << base::EnumName(s);
    EXPECT_NE(why.find("preconditioner = nystrom"), std::string::npos) << why;
    EXPECT_NE(why.find(std::string(base::EnumName(s))), std::string::npos) << why;
    EXPECT_THROW(FixedPointKrr{o}, Error);
  }
  for (const SolverType s :
       SolversWhere([](const SolverCapabilities& c) { return c.preconditioner; })) {
    std::string why;
    EXPECT_TRUE(PreconditionedOptions(s, 10, 1e-3, 0.9).IsValid(&why)) << why;
  }
  Options o;
  try {
    Options::Schema().Set(o, "preconditioner", "jacobi");
    ADD_FAILURE() << "accepted preconditioner = jacobi";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("preconditioner"), std::string::npos) << e.what();
  }
  Options::Schema().Set(o, "preconditioner", "nystrom");
  EXPECT_EQ(o.preconditioner, Preconditioner::kNystrom);
}

}  // namespace nystrom_preconditioner_test
}  // namespace rkhs::eval
