// Tests of rkhs/fixed_point_krr.hpp: every solver against an independent reference (a system
// assembled entry by entry with the kernel's operator(), closed forms, the exact tabular Q^pi).
#include "rkhs/eval/fixed_point_krr.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "make_kernel.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "testing/errors.hpp"
#include "testing/spectra.hpp"
#include "testing/transitions.hpp"

namespace rkhs::eval {
namespace fixed_point_krr_test {

using kernels::Kernel;
using kernels::KernelParams;
using kernels::KernelType;
using kernels::StateActionKernel;
using Options = FixedPointKrr::Options;

double RelativeDifference(const Eigen::VectorXd& x, const Eigen::VectorXd& reference) {
  return (x - reference).norm() / reference.norm();
}

// K and C assembled entry by entry with StateActionKernel::operator(), in the data's own order:
// no Gram code, no sorting, no blocks.
struct HandSystem {
  Eigen::MatrixXd K, C;
  Eigen::MatrixXd Z;  // the (standardized) training states
  kernels::Standardizer standardizer;
};

HandSystem AssembleByHand(const rkhs::base::Transitions& data, const StateActionKernel& k,
                          NextActionForm form, bool standardize) {
  HandSystem h;
  h.standardizer = standardize ? kernels::Standardizer::Fit(data.states)
                               : kernels::Standardizer::Identity(data.dim());
  h.Z = h.standardizer.Apply(data.states);
  const Eigen::MatrixXd S = h.standardizer.Apply(data.next_states);
  const Eigen::Index n = data.size();
  h.K.resize(n, n);
  h.C.resize(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      const Eigen::VectorXd zi = h.Z.row(i).transpose(), zj = h.Z.row(j).transpose();
      const Eigen::VectorXd si = S.row(i).transpose();
      h.K(i, j) = k(zi, data.actions[i], zj, data.actions[j]);
      double c = 0.0;
      if (form == NextActionForm::kSampled) {
        c = k(si, data.next_actions[i], zj, data.actions[j]);
      } else {
        for (int b = 0; b < data.num_actions; ++b)
          c += data.next_action_probs(i, b) * k(si, b, zj, data.actions[j]);
      }
      h.C(i, j) = (1.0 - data.done[i]) * c;
    }
  }
  return h;
}

Eigen::VectorXd SolveByHand(const HandSystem& h, const rkhs::base::Transitions& data, double lambda,
                            double gamma) {
  const Eigen::Index n = data.size();
  const Eigen::MatrixXd A = h.K + lambda * n * Eigen::MatrixXd::Identity(n, n) - gamma * h.C;
  return A.fullPivLu().solve(data.rewards);
}

// The problem most tests here solve: n CartPole-like transitions (2 actions, seeded) and the
// state-action kernel of `type` with `bandwidth` on those actions. Bound as
// `const auto [data, k] = CartPoleLike(n, seed);`.
struct CartPoleLikeProblem {
  rkhs::base::Transitions data;
  StateActionKernel k;
};

CartPoleLikeProblem CartPoleLike(int n, std::uint64_t seed, KernelType type = KernelType::kGaussian,
                                 double bandwidth = 1.0) {
  return {rkhs::envs::MakeCartPoleLikeTransitions(n, seed), MakeKernel(type, bandwidth)};
}

Options BaseOptions(SolverType solver, double lambda = 0.02, double gamma = 0.9) {
  return {.lambda = lambda, .gamma = gamma, .solver = solver, .standardize = true};
}

// The report of a solve that ended as `expected`: the termination type, the converged flag
// that must agree with it, and a message saying why.
void ExpectTermination(const SolveReport& rep, Termination expected) {
  EXPECT_EQ(rep.termination, expected)
      << "expected " << base::EnumName(expected) << ", got " << rep.BriefReport();
  EXPECT_EQ(rep.converged, rep.termination == Termination::kConverged) << rep.BriefReport();
  EXPECT_FALSE(rep.message.empty());
  EXPECT_NE(rep.BriefReport().find(rep.converged ? "converged"
                                                 : std::string(base::EnumName(rep.termination))),
            std::string::npos)
      << rep.BriefReport();
}

// A FixedPointKrr with options `o` fitted to (data, k) whose solve ended as `expected`, its report
// checked as ExpectTermination does (report() reads it back).
FixedPointKrr FitExpecting(const Options& o, const rkhs::base::Transitions& data,
                           const StateActionKernel& k, Termination expected) {
  FixedPointKrr krr(o);
  ExpectTermination(krr.Fit(data, k), expected);
  return krr;
}

// `krr` fitted to (data, k): converged (asserted, and its report checked as ExpectTermination
// does), with coefficients within `tolerance` of `reference`'s (relative difference).
void ExpectFitConvergesTo(FixedPointKrr& krr, const rkhs::base::Transitions& data,
                          const StateActionKernel& k, const FixedPointKrr& reference,
                          double tolerance) {
  const SolveReport rep = krr.Fit(data, k);
  ASSERT_TRUE(rep.converged) << rep.BriefReport();
  ExpectTermination(rep, Termination::kConverged);
  EXPECT_LT(RelativeDifference(krr.expansion().coefficients, reference.expansion().coefficients),
            tolerance);
}

// v with 3 significant digits, as report messages print their figures.
std::string Sci3(double v) {
  std::ostringstream os;
  os.precision(3);
  os << v;
  return os.str();
}

// A fit of `data` with `o` on `threads` OpenMP threads (the caller's setting restored after).
FixedPointKrr FitOnThreads(const Options& o, const rkhs::base::Transitions& data,
                           const StateActionKernel& k, int threads) {
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  FixedPointKrr krr(o);
  krr.Fit(data, k);
  omp_set_num_threads(saved);
  return krr;
}

// ---------------------------------------------------------------------------------------------
// Options

TEST(FixedPointKrrOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(Options{}.IsValid(&why)) << why;
  EXPECT_NO_THROW(FixedPointKrr{Options{}});
}

TEST(FixedPointKrrOptions, InvalidFieldsAreNamedInTheError) {
  struct Case {
    const char* field;
    void (*set)(Options&);
  };
  const Case cases[] = {
      {"gamma", [](Options& o) { o.gamma = 1.0; }},
      {"gamma", [](Options& o) { o.gamma = 1.5; }},
      {"gamma", [](Options& o) { o.gamma = -0.1; }},
      {"gamma", [](Options& o) { o.gamma = std::numeric_limits<double>::quiet_NaN(); }},
      {"lambda", [](Options& o) { o.lambda = -1.0; }},
      {"lambda", [](Options& o) { o.lambda = std::numeric_limits<double>::infinity(); }},
      {"tolerance", [](Options& o) { o.tolerance = 0.0; }},
      {"max_iterations", [](Options& o) { o.max_iterations = -1; }},
      {"eta", [](Options& o) { o.eta = -0.5; }},
      {"gmres_restart", [](Options& o) { o.gmres_restart = 0; }},
      {"sparse_neighbors", [](Options& o) { o.sparse_neighbors = -3; }},
      {"landmarks", [](Options& o) { o.landmarks = 0; }},
      {"kgd_arnoldi_steps", [](Options& o) { o.kgd_arnoldi_steps = 1; }},
      {"max_condition", [](Options& o) { o.max_condition = 0.5; }},
  };
  for (const Case& c : cases) {
    Options o;
    c.set(o);
    std::string why;
    EXPECT_FALSE(o.IsValid(&why)) << c.field;
    EXPECT_NE(why.find(c.field), std::string::npos) << why;
    try {
      FixedPointKrr krr(o);
      ADD_FAILURE() << "constructor accepted invalid " << c.field;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST(FixedPointKrrOptions, NamesParseBothWays) {
  for (const SolverInfo& s : Solvers()) {
    EXPECT_EQ(base::ParseEnum<SolverType>(s.name, "solver"), s.type);
    EXPECT_EQ(base::EnumName(s.type), s.name);
    EXPECT_EQ(&SolverInfoOf(s.type), &s);
  }
  EXPECT_EQ(base::EnumNameList<SolverType>(),
            (std::vector<std::string>{"lu", "kgd", "gmres", "bicgstab", "sparse-lu", "nystrom"}));
  EXPECT_EQ(base::ParseEnum<NextActionForm>("sampled", "next_action"), NextActionForm::kSampled);
  EXPECT_EQ(base::ParseEnum<NextActionForm>("expected", "next_action"), NextActionForm::kExpected);
  EXPECT_EQ(base::ParseEnum<LandmarkSelection>("kmeans++", "landmark_selection"),
            LandmarkSelection::kKMeansPlusPlus);
  EXPECT_EQ(base::ParseEnum<LandmarkSelection>("uniform", "landmark_selection"),
            LandmarkSelection::kUniform);
  EXPECT_EQ(base::EnumNameList<Termination>(),
            (std::vector<std::string>{"converged", "max-iterations", "refused-ill-conditioned",
                                      "refused-divergent", "numerical-failure"}));
  try {
    base::ParseEnum<SolverType>("cholesky", "--solver");
    ADD_FAILURE() << "accepted solver 'cholesky'";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "--solver = 'cholesky': unknown solver (expected lu, kgd, gmres, bicgstab, "
                 "sparse-lu or nystrom)");
  }
  EXPECT_THROW(base::ParseEnum<NextActionForm>("greedy", "next_action"), Error);
  EXPECT_THROW(base::ParseEnum<LandmarkSelection>("random", "landmark_selection"), Error);
}

// Every field differs from its default, so a field missing from the schema (or read into the
// wrong member) leaves a difference behind.
Options EveryFieldChanged() {
  Options o;
  o.lambda = 0.1 + 0.2;  // needs all 17 digits
  o.gamma = 0.5;
  o.next_action = NextActionForm::kSampled;
  o.solver = SolverType::kGmres;  // matrix_free_precision = single needs a Krylov solver
  o.standardize = true;
  o.tolerance = 1.0 / 3.0 * 1e-8;
  o.max_iterations = 77;
  o.eta = 2.5e-3;
  o.kgd_auto_eta = true;
  o.kgd_arnoldi_steps = 9;
  o.max_condition = 1e9;
  o.matrix_free = true;
  o.matrix_free_precision = MatrixFreePrecision::kSingle;
  o.preconditioner = Preconditioner::kNystrom;  // needs gmres or bicgstab
  o.gmres_restart = 13;
  o.sparse_neighbors = 5;
  o.landmarks = 321;
  o.landmark_selection = LandmarkSelection::kUniform;
  o.nystrom_krylov_above = 250;
  o.seed = 18446744073709551615ULL;  // the largest seed survives the text form
  return o;
}

void ExpectSameOptions(const Options& a, const Options& b) {
  EXPECT_EQ(a.lambda, b.lambda);
  EXPECT_EQ(a.gamma, b.gamma);
  EXPECT_EQ(a.next_action, b.next_action);
  EXPECT_EQ(a.solver, b.solver);
  EXPECT_EQ(a.standardize, b.standardize);
  EXPECT_EQ(a.tolerance, b.tolerance);
  EXPECT_EQ(a.max_iterations, b.max_iterations);
  EXPECT_EQ(a.eta, b.eta);
  EXPECT_EQ(a.kgd_auto_eta, b.kgd_auto_eta);
  EXPECT_EQ(a.kgd_arnoldi_steps, b.kgd_arnoldi_steps);
  EXPECT_EQ(a.max_condition, b.max_condition);
  EXPECT_EQ(a.matrix_free, b.matrix_free);
  EXPECT_EQ(a.matrix_free_precision, b.matrix_free_precision);
  EXPECT_EQ(a.preconditioner, b.preconditioner);
  EXPECT_EQ(a.gmres_restart, b.gmres_restart);
  EXPECT_EQ(a.sparse_neighbors, b.sparse_neighbors);
  EXPECT_EQ(a.landmarks, b.landmarks);
  EXPECT_EQ(a.landmark_selection, b.landmark_selection);
  EXPECT_EQ(a.nystrom_krylov_above, b.nystrom_krylov_above);
  EXPECT_EQ(a.seed, b.seed);
}

TEST(FixedPointKrrOptions, SchemaPublishesEveryFieldAndRoundTripsThroughText) {
  const auto& schema = Options::Schema();
  // The [krr] keys of the RKHS-PPO configs, plus the fields that had no key before.
  EXPECT_EQ(schema.Keys(), (std::vector<std::string>{"lambda",
                                                     "gamma",
                                                     "next_action",
                                                     "solver",
                                                     "standardize",
                                                     "tolerance",
                                                     "max_iterations",
                                                     "eta",
                                                     "kgd_auto_eta",
                                                     "kgd_arnoldi_steps",
                                                     "max_condition",
                                                     "matrix_free",
                                                     "matrix_free_precision",
                                                     "preconditioner",
                                                     "gmres_restart",
                                                     "sparse_neighbors",
                                                     "landmarks",
                                                     "landmark_selection",
                                                     "nystrom_krylov_above",
                                                     "seed"}));
  for (const auto& f : schema.Fields()) EXPECT_FALSE(f.description.empty()) << f.key;
  const Options changed = EveryFieldChanged();
  std::string why;
  ASSERT_TRUE(changed.IsValid(&why)) << why;
  // Each field Set from its own Get, one at a time onto the defaults, then all together.
  Options all;
  for (const auto& [key, text] : schema.Values(changed)) {
    Options one;
    schema.Set(one, key, text);
    EXPECT_EQ(schema.Get(one, key), text) << key;
    schema.Set(all, key, text);
  }
  ExpectSameOptions(all, changed);
  Options back = changed;
  for (const auto& [key, text] : schema.Values(Options{})) schema.Set(back, key, text);
  ExpectSameOptions(back, Options{});
}

TEST(FixedPointKrrOptions, ValidityRulesNameTheFieldAndValue) {
  struct Case {
    const char* message;
    void (*set)(Options&);
  };
  const Case cases[] = {
      {"lambda = -1: must be >= 0", [](Options& o) { o.lambda = -1.0; }},
      {"gamma = 1: must be in [0, 1)", [](Options& o) { o.gamma = 1.0; }},
      {"tolerance = 1: must be in (0, 1)", [](Options& o) { o.tolerance = 1.0; }},
      {"max_iterations = -2: must be in [0, 10000000]", [](Options& o) { o.max_iterations = -2; }},
      {"eta = nan: must be finite", [](Options& o) { o.eta = std::nan(""); }},
      {"kgd_arnoldi_steps = 1: must be in [2, 1000]", [](Options& o) { o.kgd_arnoldi_steps = 1; }},
      {"max_condition = 0.5: must be >= 1", [](Options& o) { o.max_condition = 0.5; }},
      {"gmres_restart = 0: must be in [1, 10000]", [](Options& o) { o.gmres_restart = 0; }},
      {"sparse_neighbors = -3: must be in [0, 100000]",
       [](Options& o) { o.sparse_neighbors = -3; }},
      {"landmarks = 0: must be in [1, 1000000]", [](Options& o) { o.landmarks = 0; }},
      {"solver = 42: unknown solver", [](Options& o) { o.solver = static_cast<SolverType>(42); }},
  };
  for (const Case& c : cases) {
    Options o;
    c.set(o);
    std::string why;
    EXPECT_FALSE(o.IsValid(&why)) << c.message;
    EXPECT_EQ(why, c.message);
  }
  Options o;
  EXPECT_THROW(Options::Schema().Set(o, "solver", "cholesky"), Error);
  EXPECT_THROW(Options::Schema().Set(o, "landmarks", "1.5"), Error);
}

// ---------------------------------------------------------------------------------------------
// DenseLU against the hand-assembled system

TEST(DenseLu, SolvesTheHandAssembledSystemInBothNextActionForms) {
  const auto [data, k] = CartPoleLike(120, 11);
  for (const NextActionForm form : {NextActionForm::kSampled, NextActionForm::kExpected}) {
    Options o = BaseOptions(SolverType::kDenseLu);
    o.next_action = form;
    const FixedPointKrr krr = FitExpecting(o, data, k, Termination::kConverged);
    const SolveReport rep = krr.report();
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    const HandSystem h = AssembleByHand(data, k, form, true);
    const Eigen::VectorXd ref = SolveByHand(h, data, o.lambda, o.gamma);
    // Both are backward-stable LU solves of the same matrix: they agree to cond * 1e-16; the
    // condition estimate is asserted below 1e4, so 1e-10 leaves a 100x margin.
    ASSERT_LT(rep.condition_estimate, 1e4);
    EXPECT_LT(RelativeDifference(krr.expansion().coefficients, ref), 1e-10);
    // Q_hat at the training pairs is K beta, and at new points sum_j beta_j k(w, w_j).
    EXPECT_LT(RelativeDifference(krr.Predict(data.states, data.actions), h.K * ref), 1e-10);
    const rkhs::base::Transitions fresh = rkhs::envs::MakeCartPoleLikeTransitions(7, 99);
    const Eigen::MatrixXd Zf = h.standardizer.Apply(fresh.states);
    const Eigen::MatrixXd all = krr.PredictAllActions(fresh.states);
    for (Eigen::Index i = 0; i < 7; ++i)
      for (int a = 0; a < 2; ++a) {
        double q = 0.0;
        for (Eigen::Index j = 0; j < data.size(); ++j)
          q += ref[j] * k(Zf.row(i).transpose(), a, h.Z.row(j).transpose(), data.actions[j]);
        EXPECT_NEAR(all(i, a), q, 1e-10 * (1.0 + std::abs(q)));
      }
    EXPECT_LT(rep.relative_residual, 1e-12);
  }
}

// The fused dense assembly (column tiles within action blocks, row chunks, runs of a'_i = b in
// the sampled form, a parallel team from n = 1024) at a size that exercises all of it: 1300
// transitions, three actions of unequal counts, 10% terminal. The reference is the system
// assembled entry by entry; the LU coefficients must solve it to the LU's backward error
// (cond * 1e-16 with the condition estimate asserted below 1e4: 1e-10 leaves a 100x margin),
// and the coefficients must be bit-identical with one thread and with two.
TEST(DenseLu, FusedAssemblyEqualsTheHandSystemWithThreeActionsAndAnyThreadCount) {
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(1300, 17);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  data.num_actions = 3;
  data.next_action_probs.resize(data.size(), 3);
  for (Eigen::Index i = 0; i < data.size(); ++i) {
    const double x = u(rng);
    data.actions[i] = x < 0.5 ? 0 : (x < 0.8 ? 1 : 2);
    data.next_actions[i] = static_cast<int>(u(rng) * 3.0) % 3;
    const Eigen::Vector3d w(u(rng) + 0.1, u(rng) + 0.1, u(rng) + 0.1);
    data.next_action_probs.row(i) = (w / w.sum()).transpose();
    data.done[i] = u(rng) < 0.1 ? 1.0 : 0.0;
  }
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0, 3);
  for (const NextActionForm form : {NextActionForm::kSampled, NextActionForm::kExpected}) {
    Options o = BaseOptions(SolverType::kDenseLu);
    o.next_action = form;
    FixedPointKrr krr(o);
    const SolveReport rep = krr.Fit(data, k);
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    ASSERT_LT(rep.condition_estimate, 1e4);
    const HandSystem h = AssembleByHand(data, k, form, true);
    const Eigen::Index n = data.size();
    const Eigen::MatrixXd A = h.K + o.lambda * n * Eigen::MatrixXd::Identity(n, n) - o.gamma * h.C;
    const Eigen::VectorXd& beta = krr.expansion().coefficients;
    EXPECT_LT((A * beta - data.rewards).norm() / data.rewards.norm(), 1e-10)
        << base::EnumName(form);
    const FixedPointKrr serial = FitOnThreads(o, data, k, 1);
    EXPECT_TRUE(serial.expansion().coefficients == beta) << base::EnumName(form);
  }
}

TEST(DenseLu, TerminalTransitionsDoNotBootstrap) {
  // Make every transition terminal: then C = 0 and the fit is KRR on r whatever gamma is.
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(80, 5);
  data.done.setOnes();
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  FixedPointKrr a(BaseOptions(SolverType::kDenseLu, 0.02, 0.0));
  FixedPointKrr b(BaseOptions(SolverType::kDenseLu, 0.02, 0.95));
  ExpectTermination(a.Fit(data, k), Termination::kConverged);
  ExpectTermination(b.Fit(data, k), Termination::kConverged);
  EXPECT_LT(RelativeDifference(b.expansion().coefficients, a.expansion().coefficients), 1e-14);
}

// gamma = 0: ordinary kernel ridge regression (K + lambda n I)^{-1} r, the reference by a
// Cholesky (LLT) factorization of the hand-assembled, symmetric positive-definite K + lambda n I.
TEST(FixedPointKrr, GammaZeroReducesToOrdinaryKrr) {
  const auto [data, k] = CartPoleLike(150, 3, KernelType::kMatern52, 1.5);
  const HandSystem h = AssembleByHand(data, k, NextActionForm::kExpected, true);
  const double lambda = 0.01;
  const Eigen::Index n = data.size();
  const Eigen::MatrixXd KR = h.K + lambda * n * Eigen::MatrixXd::Identity(n, n);
  Eigen::LLT<Eigen::MatrixXd> llt(KR);
  ASSERT_EQ(llt.info(), Eigen::Success);
  const Eigen::VectorXd ref = llt.solve(data.rewards);
  // Every exact solver that takes a non-compact kernel.
  for (const SolverType s : SolversWhere(
           [](const SolverCapabilities& c) { return !c.needs_compact_kernel && !c.approximate; })) {
    SCOPED_TRACE(base::EnumName(s));
    Options o = BaseOptions(s, lambda, 0.0);
    o.tolerance = 1e-13;
    const FixedPointKrr krr = FitExpecting(o, data, k, Termination::kConverged);
    const SolveReport rep = krr.report();
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    // cond(K + lambda n I) <= 1 + n / (lambda n) = 101 here; a residual of 1e-13 (or an LU
    // solve) is then within ~1e-11 of the exact solution.
    EXPECT_LT(RelativeDifference(krr.expansion().coefficients, ref), 1e-10)
        << base::EnumName(s) << ": " << rep.BriefReport();
  }
}

// ---------------------------------------------------------------------------------------------
// Iterative solvers reach the DenseLU solution

struct IterativeCase {
  int n;
  double bandwidth;
};

class IterativeSolvers : public ::testing::TestWithParam<IterativeCase> {};

TEST_P(IterativeSolvers, ReachTheDenseLuSolution) {
  const IterativeCase c = GetParam();
  const std::uint64_t seed = 100 + static_cast<std::uint64_t>(c.n);
  SCOPED_TRACE("n = " + std::to_string(c.n) + ", bandwidth = " + std::to_string(c.bandwidth) +
               ", seed = " + std::to_string(seed));
  const auto [data, k] = CartPoleLike(c.n, seed, KernelType::kGaussian, c.bandwidth);
  const FixedPointKrr lu =
      FitExpecting(BaseOptions(SolverType::kDenseLu), data, k, Termination::kConverged);
  const SolveReport lu_rep = lu.report();
  ASSERT_TRUE(lu_rep.converged) << lu_rep.BriefReport();
  // The iterative solvers stop at relative residual 1e-12, so their error is at most
  // cond * 1e-12; with cond < 1e4 (asserted) that is 1e-8 at worst.
  ASSERT_LT(lu_rep.condition_estimate, 1e4);
  const Eigen::VectorXd& ref = lu.expansion().coefficients;
  for (const SolverType s :
       SolversWhere([](const SolverCapabilities& caps) { return caps.matrix_free; })) {
    for (const bool matrix_free : {false, true}) {
      Options o = BaseOptions(s);
      o.tolerance = 1e-12;
      o.matrix_free = matrix_free;
      o.gmres_restart = 20;  // forces restarts at these sizes
      const FixedPointKrr krr = FitExpecting(o, data, k, Termination::kConverged);
      const SolveReport rep = krr.report();
      ASSERT_TRUE(rep.converged) << rep.BriefReport();
      EXPECT_EQ(rep.message.find("(matrix-free)") != std::string::npos, matrix_free) << rep.message;
      EXPECT_LE(rep.relative_residual, 1e-12);
      EXPECT_LT(RelativeDifference(krr.expansion().coefficients, ref), 1e-8) << rep.BriefReport();
      if (s == SolverType::kKernelGd) {
        EXPECT_GT(rep.spectral_radius, 0.0);
        EXPECT_LT(rep.spectral_radius, 1.0);
        EXPECT_DOUBLE_EQ(rep.eta, 1.0 / c.n);  // the default eta = 1/n
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(SizesAndBandwidths, IterativeSolvers,
                         ::testing::Values(IterativeCase{60, 0.5}, IterativeCase{60, 2.0},
                                           IterativeCase{150, 1.0}, IterativeCase{300, 0.7},
                                           IterativeCase{300, 2.0}));

// The stored-matrix product (fixed 256-column chunks, partial vectors summed in chunk order)
// above its parallel threshold (n^2 >= 2^20): GMRES and KGD give bit-identical coefficients with
// 1 and 3 threads.
TEST(DenseOperator, ResultDoesNotDependOnTheThreadCount) {
  const auto [data, k] = CartPoleLike(1100, 8);
  for (const SolverType solver : {SolverType::kGmres, SolverType::kKernelGd}) {
    Options o = BaseOptions(solver, 0.05);
    o.max_iterations = solver == SolverType::kKernelGd ? 60 : 0;
    o.eta = solver == SolverType::kKernelGd ? 0.5 / 1100.0 : 0.0;
    const FixedPointKrr one = FitOnThreads(o, data, k, 1);
    const FixedPointKrr three = FitOnThreads(o, data, k, 3);
    EXPECT_EQ(one.report().iterations, three.report().iterations) << one.report().BriefReport();
    EXPECT_GT(one.report().iterations, 0) << one.report().BriefReport();
    EXPECT_TRUE(one.expansion().coefficients == three.expansion().coefficients)
        << base::EnumName(solver);
  }
}

TEST(MatrixFree, ResultDoesNotDependOnTheThreadCount) {
  const rkhs::base::Transitions data =
      rkhs::envs::MakeCartPoleLikeTransitions(700, 8);  // > one 256-row chunk per block
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  Options o = BaseOptions(SolverType::kGmres);
  o.matrix_free = true;
  const FixedPointKrr one = FitOnThreads(o, data, k, 1);
  const FixedPointKrr three = FitOnThreads(o, data, k, 3);
  ExpectTermination(one.report(), Termination::kConverged);
  ExpectTermination(three.report(), Termination::kConverged);
  EXPECT_EQ(one.report().iterations, three.report().iterations);
  // Bitwise: every output entry is computed by one task of fixed extent.
  EXPECT_TRUE(one.expansion().coefficients == three.expansion().coefficients);
}

TEST(KernelGd, ConvergesWithTheSampledNextActionForm) {
  const auto [data, k] = CartPoleLike(200, 21);
  Options o = BaseOptions(SolverType::kDenseLu);
  o.next_action = NextActionForm::kSampled;
  FixedPointKrr lu(o);
  ExpectTermination(lu.Fit(data, k), Termination::kConverged);
  o.solver = SolverType::kKernelGd;
  o.tolerance = 1e-12;
  FixedPointKrr kgd(o);
  ExpectFitConvergesTo(kgd, data, k, lu, 1e-8);
}

// ---------------------------------------------------------------------------------------------
// Nystrom

TEST(Nystrom, WithEveryTrainingPairAsLandmarkEqualsDenseLu) {
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(160, 4);
  // A narrow Gaussian keeps K well conditioned (asserted below): the projected system is
  // K (K + lambda n I - gamma C), whose condition number is at most the product of the two.
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 0.6);
  const HandSystem h = AssembleByHand(data, k, NextActionForm::kExpected, true);
  const Eigen::VectorXd sv = rkhs::testing::SingularValues(h.K);
  const double cond_k = sv(0) / sv.tail(1)(0);
  ASSERT_LT(cond_k, 1e3);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  ASSERT_LT(lu.report().condition_estimate, 1e3);
  const Eigen::VectorXd q_lu = lu.Predict(data.states, data.actions);
  const rkhs::base::Transitions fresh = rkhs::envs::MakeCartPoleLikeTransitions(50, 77);
  const Eigen::MatrixXd q_lu_fresh = lu.PredictAllActions(fresh.states);
  for (const LandmarkSelection sel :
       {LandmarkSelection::kUniform, LandmarkSelection::kKMeansPlusPlus}) {
    Options o = BaseOptions(SolverType::kNystrom);
    o.landmarks = 100000;  // capped at n
    o.landmark_selection = sel;
    const FixedPointKrr ny = FitExpecting(o, data, k, Termination::kConverged);
    const SolveReport rep = ny.report();
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    EXPECT_EQ(rep.landmarks, data.size());
    // The clamp is reported, not silent.
    EXPECT_NE(rep.message.find("landmarks = 100000 > n = 160: clamped to n"), std::string::npos)
        << rep.message;
    // cond(projected) <= 1e6, so its LU solve is accurate to ~1e-10 relative; 1e-8 is safe.
    EXPECT_LT(RelativeDifference(ny.Predict(data.states, data.actions), q_lu), 1e-8);
    EXPECT_LT((ny.PredictAllActions(fresh.states) - q_lu_fresh).norm() / q_lu_fresh.norm(), 1e-8);
  }
}

// The Krylov path of the whitened Nystrom system (nystrom_krylov_above = 0) against its LU path
// on the same landmarks: both solve one m x m system whose condition is that of the fixed-point
// system (asserted below 1e3 by the LU's estimate), GMRES to a relative residual of 1e-12, so
// the coefficients agree to cond x 1e-12 ~ 1e-9; 1e-8 leaves a 10x margin. An iteration cap of 2
// products ends as max-iterations.
TEST(Nystrom, KrylovPathEqualsTheLuPathAndReportsItsCap) {
  const auto [data, k] = CartPoleLike(900, 4);
  Options o = BaseOptions(SolverType::kNystrom, 0.01);
  o.landmarks = 300;
  const FixedPointKrr lu = FitExpecting(o, data, k, Termination::kConverged);
  const SolveReport lu_rep = lu.report();
  ASSERT_LT(lu_rep.condition_estimate, 1e3);
  EXPECT_NE(lu_rep.message.find("solved by LU"), std::string::npos) << lu_rep.message;
  o.nystrom_krylov_above = 0;
  o.tolerance = 1e-12;
  const FixedPointKrr gm = FitExpecting(o, data, k, Termination::kConverged);
  const SolveReport gm_rep = gm.report();
  EXPECT_NE(gm_rep.message.find("solved by GMRES"), std::string::npos) << gm_rep.message;
  EXPECT_GT(gm_rep.iterations, 0);
  EXPECT_LT(RelativeDifference(gm.expansion().coefficients, lu.expansion().coefficients), 1e-8);
  EXPECT_LT(RelativeDifference(gm.Predict(data.states, data.actions),
                               lu.Predict(data.states, data.actions)),
            1e-8);
  o.max_iterations = 2;
  FixedPointKrr capped(o);
  ExpectTermination(capped.Fit(data, k), Termination::kMaxIterations);
}

// The four state values of FourStateTabular.
constexpr double kTabularStates[4] = {0.1, 0.7, 1.3, 2.9};

// 200 transitions on 4 one-dimensional states x 2 actions (every pair 25 times), next states
// uniform, never terminal, pi(.|s') = (0.3, 0.7): a tabular repro. Its states are at
// least 0.6 / std = 0.58 apart after standardization, so any kernel of smaller support (the
// delta, a narrow Wendland) makes the fit tabular: 8 distinct pairs span the RKHS.
rkhs::base::Transitions FourStateTabular() {
  std::mt19937_64 rng(10);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int n = 200;
  rkhs::base::Transitions data;
  rkhs::testing::ResizeScalarTransitions(data, n, 2);
  data.done.setZero();
  for (int i = 0; i < n; ++i) {
    const int s = i % 4, a = (i / 4) % 2, ns = static_cast<int>(unit(rng) * 4) % 4;
    data.states(i, 0) = kTabularStates[s];
    data.next_states(i, 0) = kTabularStates[ns];
    data.actions[i] = a;
    data.rewards[i] = s + 0.5 * a + 0.1 * unit(rng);
    data.next_action_probs(i, 0) = 0.3;
    data.next_action_probs(i, 1) = 0.7;
  }
  return data;
}

// With --standardize and the delta kernel, the landmark centres and the query
// points go through one map (Standardizer::ApplyRow), so equal states compare equal. Before,
// the centres were (x - mean) * (1 / scale) and the queries (x - mean) / scale: a last-bit
// difference that made the delta kernel 0 and Q_hat 0 at such a state. Tabular data (4 states,
// 2 actions, each pair present): 8 distinct landmarks span the tabular RKHS, so Nystrom equals
// the exact solution up to rounding.
TEST(Nystrom, StandardizedDeltaKernelCentresEqualTheQueries) {
  const rkhs::base::Transitions data = FourStateTabular();
  // The case is a real one: some state maps differently under the two formulas.
  const kernels::Standardizer st = kernels::Standardizer::Fit(data.states);
  bool differs = false;
  for (const double v : kTabularStates)
    differs = differs || (v - st.mean[0]) * (1.0 / st.scale[0]) != (v - st.mean[0]) / st.scale[0];
  ASSERT_TRUE(differs);
  const StateActionKernel k = MakeKernel(KernelType::kDelta, 1.0);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu, 1e-3));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  Options o = BaseOptions(SolverType::kNystrom, 1e-3);
  o.landmarks = 8;
  FixedPointKrr ny(o);
  const SolveReport rep = ny.Fit(data, k);
  ASSERT_TRUE(rep.converged) << rep.BriefReport();
  EXPECT_EQ(rep.landmarks, 8);
  const Eigen::VectorXd q_lu = lu.Predict(data.states, data.actions);
  // Both solve the same tabular system (8 x 8 in effect), condition ~1e2: 1e-10 is generous.
  EXPECT_LT(RelativeDifference(ny.Predict(data.states, data.actions), q_lu), 1e-10);
  EXPECT_GT(ny.Predict(data.states, data.actions).cwiseAbs().minCoeff(), 0.1);
}

// The projected system is solved in whitened coordinates, so with m = n its
// condition is that of the fixed-point system, not its square. Before, both cases below were
// refused (condition estimates 1.8e14 and 3.5e14 above max_condition = 1e12; the n =
// 1200 case, on raw states) although LU solves them (estimates 70 and 6.8e4); now Nystrom with
// every pair as a landmark agrees with DenseLU to 1e-8 (the exact systems' conditions are
// asserted below 1e8, so LU itself is good to ~1e-8 relative; measured 2e-15 and 4e-13).
TEST(Nystrom, WhitenedSolveAvoidsTheSquaredConditionNumber) {
  struct Case {
    int n;
    double bandwidth, lambda;
    bool standardize;
  };
  // The last two: wide kernels, where K_zz is so ill-conditioned that 36 and 273 of the 600
  // landmarks are dropped as dependent (before: refused at estimates 7.5e19 and 4.3e21; now
  // 8.6e-10 and 1.2e-10 from DenseLU, whose estimates are 7.9e5 and 8.7e5).
  for (const Case c : {Case{1200, 1.0, 10.0 / 1200.0, false}, Case{600, 2.0, 1e-4, true},
                       Case{600, 5.0, 1e-5, true}, Case{600, 10.0, 1e-5, true}}) {
    const auto [data, k] = CartPoleLike(c.n, 0, KernelType::kGaussian, c.bandwidth);
    Options exact = BaseOptions(SolverType::kDenseLu, c.lambda, 0.99);
    exact.standardize = c.standardize;
    FixedPointKrr lu(exact);
    ASSERT_TRUE(lu.Fit(data, k).converged) << lu.report().BriefReport();
    ASSERT_LT(lu.report().condition_estimate, 1e8);
    Options o = BaseOptions(SolverType::kNystrom, c.lambda, 0.99);
    o.standardize = c.standardize;
    o.landmarks = c.n;
    FixedPointKrr ny(o);
    const SolveReport rep = ny.Fit(data, k);
    ASSERT_TRUE(rep.converged) << "n = " << c.n << ": " << rep.BriefReport();
    EXPECT_LT(rep.condition_estimate, 1e9) << rep.BriefReport();
    const Eigen::VectorXd q_lu = lu.Predict(data.states, data.actions);
    EXPECT_LT(RelativeDifference(ny.Predict(data.states, data.actions), q_lu), 1e-8)
        << "n = " << c.n << ", landmarks kept " << rep.landmarks << ": " << rep.message;
  }
}

// Repeated states make landmarks linearly dependent (K_zz singular): they are dropped, said in
// the message, and the fit still equals the exact one.
TEST(Nystrom, DependentLandmarksAreDroppedAndReported) {
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(120, 3);
  for (Eigen::Index i = 60; i < 120; ++i) {  // the second half repeats the first half's states
    data.states.row(i) = data.states.row(i - 60);
    data.actions[i] = data.actions[i - 60];
  }
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 0.6);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  Options o = BaseOptions(SolverType::kNystrom);
  o.landmarks = 120;
  FixedPointKrr ny(o);
  const SolveReport rep = ny.Fit(data, k);
  ASSERT_TRUE(rep.converged) << rep.BriefReport();
  EXPECT_EQ(rep.landmarks, 60);
  EXPECT_NE(rep.message.find("60 of 120 landmarks numerically dependent"), std::string::npos)
      << rep.message;
  EXPECT_LT(RelativeDifference(ny.Predict(data.states, data.actions),
                               lu.Predict(data.states, data.actions)),
            1e-8);
}

TEST(Nystrom, ErrorFallsAsTheNumberOfLandmarksGrows) {
  const auto [data, k] = CartPoleLike(400, 6, KernelType::kGaussian, 1.5);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu, 0.01));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  const Eigen::VectorXd q_lu = lu.Predict(data.states, data.actions);
  double previous = std::numeric_limits<double>::infinity();
  for (const int m : {8, 32, 128, 400}) {
    Options o = BaseOptions(SolverType::kNystrom, 0.01);
    o.landmarks = m;
    o.seed = 1;
    const FixedPointKrr ny = FitExpecting(o, data, k, Termination::kConverged);
    const SolveReport rep = ny.report();
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    const double err = RelativeDifference(ny.Predict(data.states, data.actions), q_lu);
    SCOPED_TRACE("m = " + std::to_string(m) + ", relative error of Q_hat " + std::to_string(err));
    // A 4x larger span must fit strictly better (seeded k-means++ landmarks; the spans are
    // not nested, so only a clear decrease is asserted, not a rate).
    EXPECT_LT(err, 0.7 * previous);
    previous = err;
  }
  EXPECT_LT(previous, 1e-8);  // m = n: the DenseLU solution itself
}

// ---------------------------------------------------------------------------------------------
// Tabular regime: delta kernel on a small MDP.
//
// With k = delta, Q_hat(s, a) = q_sa = sum of beta_j over the copies of (s, a). Writing
// N = diag(n_sa), P_pi[(s,a),(s',b)] = P(s'|s,a) pi(b|s') (empirical = true here, by
// construction) and r_bar the mean rewards, the fixed point K beta + lambda n beta - gamma C beta
// = r summed over the copies of each pair gives
//     (I - gamma P_pi + lambda D) q = r_bar,   D = n N^{-1},
// so q(lambda) -> Q^pi = (I - gamma P_pi)^{-1} r_bar, with q(lambda) - Q^pi =
// -lambda M^{-1} D Q^pi + O(lambda^2) (M = I - gamma P_pi): an O(lambda) bias with constant
// b = M^{-1} D Q^pi, and remainder ||q - Q^pi + lambda b|| <= lambda^2 ||M^{-1} D||^2 ||Q^pi||
// / (1 - lambda ||M^{-1} D||).
TEST(Tabular, DeltaKernelTendsToExactQpiWithLinearBias) {
  const int S = 4, A = 2, SA = S * A;
  const double gamma = 0.9;
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_int_distribution<int> copies(3, 6);
  // pi(b|s'), exact and strictly positive.
  Eigen::MatrixXd pi(S, A);
  for (int s = 0; s < S; ++s) {
    const double p = 0.2 + 0.6 * unit(rng);
    pi(s, 0) = p;
    pi(s, 1) = 1.0 - p;
  }
  Eigen::VectorXd r_sa(SA);
  for (int q = 0; q < SA; ++q) r_sa[q] = 2.0 * unit(rng) - 1.0;
  // Each (s, a) appears n_sa times; each copy goes to a random next state or terminates (15%).
  rkhs::base::Transitions data;
  std::vector<int> s_list, a_list, ns_list, done_list;
  Eigen::VectorXd n_sa = Eigen::VectorXd::Zero(SA);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(SA, S);  // counts, then frequencies
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) {
      const int c = copies(rng);
      for (int t = 0; t < c; ++t) {
        const bool terminal = unit(rng) < 0.15;
        const int ns = static_cast<int>(unit(rng) * S) % S;
        s_list.push_back(s);
        a_list.push_back(a);
        ns_list.push_back(ns);
        done_list.push_back(terminal ? 1 : 0);
        n_sa[s * A + a] += 1.0;
        if (!terminal) P(s * A + a, ns) += 1.0;
      }
    }
  const Eigen::Index n = static_cast<Eigen::Index>(s_list.size());
  for (int q = 0; q < SA; ++q) P.row(q) /= n_sa[q];
  rkhs::testing::ResizeScalarTransitions(data, n, A);
  for (Eigen::Index i = 0; i < n; ++i) {
    data.states(i, 0) = s_list[i];
    data.actions[i] = a_list[i];
    data.rewards[i] = r_sa[s_list[i] * A + a_list[i]];
    data.next_states(i, 0) = ns_list[i];
    data.done[i] = done_list[i];
    data.next_action_probs.row(i) = pi.row(ns_list[i]);
  }
  // Exact Q^pi and the bias constant.
  Eigen::MatrixXd P_pi = Eigen::MatrixXd::Zero(SA, SA);
  for (int q = 0; q < SA; ++q)
    for (int ns = 0; ns < S; ++ns)
      for (int b = 0; b < A; ++b) P_pi(q, ns * A + b) = P(q, ns) * pi(ns, b);
  const Eigen::MatrixXd M = Eigen::MatrixXd::Identity(SA, SA) - gamma * P_pi;
  const Eigen::VectorXd q_pi = M.partialPivLu().solve(r_sa);
  const Eigen::MatrixXd D = (static_cast<double>(n) * n_sa.cwiseInverse()).asDiagonal();
  const Eigen::MatrixXd MinvD = M.partialPivLu().solve(D);
  const Eigen::VectorXd bias = MinvD * q_pi;
  const double norm_minv_d = MinvD.operatorNorm();

  const StateActionKernel k = MakeKernel(KernelType::kDelta, 1.0, A);
  Eigen::MatrixXd pairs(SA, 1);
  Eigen::VectorXi pair_actions(SA);
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) {
      pairs(s * A + a, 0) = s;
      pair_actions[s * A + a] = a;
    }
  double previous_error = std::numeric_limits<double>::infinity();
  for (const double lambda : {1e-2, 1e-3, 1e-4, 1e-5}) {
    Options o;
    o.solver = SolverType::kDenseLu;
    o.lambda = lambda;
    o.gamma = gamma;
    o.next_action = NextActionForm::kExpected;
    FixedPointKrr krr(o);
    const SolveReport rep = krr.Fit(data, k);
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    const Eigen::VectorXd q_hat = krr.Predict(pairs, pair_actions);
    // (1) At each lambda, Q_hat is the closed form (M + lambda D)^{-1} r_bar: two LU solves of
    // systems with condition < 1e7 (asserted), so 1e-8 relative is a safe margin.
    ASSERT_LT(rep.condition_estimate, 1e7);
    const Eigen::VectorXd q_closed = (M + lambda * D).partialPivLu().solve(r_sa);
    EXPECT_LT(RelativeDifference(q_hat, q_closed), 1e-8) << "lambda = " << lambda;
    // (2) The bias is linear in lambda with the constant b derived above; the remainder bound
    // holds while lambda ||M^{-1} D|| <= 1/2, and the solver's own error (~1e-12) is negligible.
    const double error = (q_hat - q_pi).norm();
    SCOPED_TRACE("lambda = " + std::to_string(lambda) +
                 ", ||Q_hat - Q^pi|| = " + std::to_string(error) +
                 ", lambda ||b|| = " + std::to_string(lambda * bias.norm()));
    EXPECT_LT(error, previous_error);
    previous_error = error;
    if (lambda * norm_minv_d <= 0.5) {
      const double remainder = (q_hat - q_pi + lambda * bias).norm();
      EXPECT_LE(remainder, 2.0 * lambda * lambda * norm_minv_d * norm_minv_d * q_pi.norm() + 1e-10);
      EXPECT_NEAR(error / lambda, bias.norm(),
                  2.0 * lambda * norm_minv_d * norm_minv_d * q_pi.norm() + 1e-6);
    }
  }
  EXPECT_LT(previous_error, 1e-2);
}

// ---------------------------------------------------------------------------------------------
// SparseLU

TEST(SparseLu, EqualsDenseLuOnTheSameWendlandSystem) {
  const auto [data, k] = CartPoleLike(400, 12, KernelType::kWendland, 1.2);
  for (const NextActionForm form : {NextActionForm::kSampled, NextActionForm::kExpected}) {
    Options o = BaseOptions(SolverType::kDenseLu);
    o.next_action = form;
    FixedPointKrr lu(o);
    ASSERT_TRUE(lu.Fit(data, k).converged);
    o.solver = SolverType::kSparseLu;
    const FixedPointKrr sp = FitExpecting(o, data, k, Termination::kConverged);
    const SolveReport rep = sp.report();
    ASSERT_TRUE(rep.converged) << rep.BriefReport();
    // Genuinely sparse, yet more than the diagonal.
    EXPECT_LT(rep.nonzeros, data.size() * data.size() / 4);
    EXPECT_GT(rep.nonzeros, 3 * data.size());
    EXPECT_GT(rep.condition_estimate, 1.0);
    ASSERT_LT(lu.report().condition_estimate, 1e4);
    // Same matrix (the Wendland kernel is exactly zero beyond its support), two LU solves:
    // agreement to cond * 1e-16 <= 1e-12.
    EXPECT_LT(RelativeDifference(sp.expansion().coefficients, lu.expansion().coefficients), 1e-10);
  }
}

TEST(SparseLu, ReusesTheSymbolicAnalysisWhenThePatternIsUnchanged) {
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(300, 13);
  const StateActionKernel k = MakeKernel(KernelType::kWendland, 1.0);
  Options o = BaseOptions(SolverType::kSparseLu);
  FixedPointKrr sp(o);
  const SolveReport first = sp.Fit(data, k);
  ASSERT_TRUE(first.converged) << first.BriefReport();
  EXPECT_FALSE(first.symbolic_reused);
  EXPECT_NE(first.message.find("symbolic analysis computed"), std::string::npos);
  const Eigen::VectorXd beta_first = sp.expansion().coefficients;
  // Same data again: reused, and the same answer.
  const SolveReport again = sp.Fit(data, k);
  ExpectTermination(again, Termination::kConverged);
  EXPECT_TRUE(again.symbolic_reused);
  EXPECT_NE(again.message.find("symbolic analysis reused"), std::string::npos);
  EXPECT_LT(RelativeDifference(sp.expansion().coefficients, beta_first), 1e-14);
  // New rewards (same pattern): reused, and equal to DenseLU on the new problem.
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  for (Eigen::Index i = 0; i < data.size(); ++i) data.rewards[i] = normal(rng);
  const SolveReport refit = sp.Fit(data, k);
  ASSERT_TRUE(refit.converged);
  ExpectTermination(refit, Termination::kConverged);
  EXPECT_TRUE(refit.symbolic_reused);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  EXPECT_LT(RelativeDifference(sp.expansion().coefficients, lu.expansion().coefficients), 1e-10);
  // Different data: a new pattern, a new analysis.
  const SolveReport other = sp.Fit(rkhs::envs::MakeCartPoleLikeTransitions(250, 14), k);
  ExpectTermination(other, Termination::kConverged);
  EXPECT_FALSE(other.symbolic_reused);
}

TEST(SparseLu, NearestNeighbourSparsificationWithEveryNeighbourEqualsDenseLu) {
  const auto [data, k] = CartPoleLike(150, 15);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu));
  ASSERT_TRUE(lu.Fit(data, k).converged);
  Options o = BaseOptions(SolverType::kSparseLu);
  o.sparse_neighbors = 150;
  FixedPointKrr sp(o);
  ExpectFitConvergesTo(sp, data, k, lu, 1e-10);
}

// k nearest neighbours found by the grid search equal a brute-force search: the sparsified
// system is rebuilt here by hand (expected form, so each action block keeps the input order)
// and solved densely.
TEST(SparseLu, NearestNeighbourSparsificationMatchesBruteForce) {
  const auto [data, k] = CartPoleLike(200, 16, KernelType::kGaussian, 0.8);
  const int kn = 7;
  const double lambda = 0.05, gamma = 0.9;
  const HandSystem h = AssembleByHand(data, k, NextActionForm::kExpected, true);
  const Eigen::MatrixXd S = h.standardizer.Apply(data.next_states);
  const Eigen::Index n = data.size();
  auto nearest = [&](const Eigen::RowVectorXd& x, int action, Eigen::Index force) {
    std::vector<std::pair<double, Eigen::Index>> c;
    for (Eigen::Index j = 0; j < n; ++j)
      if (data.actions[j] == action) c.emplace_back((h.Z.row(j) - x).squaredNorm() / 0.64, j);
    std::sort(c.begin(), c.end());
    c.resize(kn);
    if (force >= 0 && std::none_of(c.begin(), c.end(), [&](auto& e) { return e.second == force; }))
      c.back().second = force;
    return c;
  };
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (const auto& e : nearest(h.Z.row(i), data.actions[i], i))
      A(i, e.second) += h.K(i, e.second);
    A(i, i) += lambda * n;
    if (data.done[i] != 0.0) continue;
    for (int b = 0; b < 2; ++b) {
      const double w = data.next_action_probs(i, b);
      if (w == 0.0) continue;
      for (const auto& e : nearest(S.row(i), b, -1))
        A(i, e.second) -= gamma * w * k(S.row(i).transpose(), b, h.Z.row(e.second).transpose(), b);
    }
  }
  const Eigen::VectorXd ref = A.fullPivLu().solve(data.rewards);
  Options o = BaseOptions(SolverType::kSparseLu, lambda, gamma);
  o.sparse_neighbors = kn;
  const FixedPointKrr sp = FitExpecting(o, data, k, Termination::kConverged);
  const SolveReport rep = sp.report();
  ASSERT_TRUE(rep.converged) << rep.BriefReport();
  // Rows keep kn entries of K plus up to 2 kn of C.
  EXPECT_LE(rep.nonzeros, 3 * kn * n);
  EXPECT_LT(RelativeDifference(sp.expansion().coefficients, ref), 1e-10);
}

// ---------------------------------------------------------------------------------------------
// Failure paths: loud errors on bad input, non-converged reports (never NaN) on numerical failure

TEST(FixedPointKrrFailure, RejectsNonFiniteEmptyAndMismatchedData) {
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 1.0);
  FixedPointKrr krr(BaseOptions(SolverType::kDenseLu));
  auto expect_error = [&](const rkhs::base::Transitions& d, const std::string& field,
                          const StateActionKernel& kernel) {
    try {
      krr.Fit(d, kernel);
      ADD_FAILURE() << "accepted bad data (" << field << ")";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
    // A Fit that threw leaves a report that says so, never a usable one.
    ExpectTermination(krr.report(), Termination::kNumericalFailure);
    EXPECT_NE(krr.report().message.find("no fit"), std::string::npos) << krr.report().message;
    EXPECT_THROW(krr.Predict(d.states, d.actions), Error);
  };
  const rkhs::base::Transitions good = rkhs::envs::MakeCartPoleLikeTransitions(30, 1);
  rkhs::base::Transitions nan_state = good;
  nan_state.states(3, 1) = std::numeric_limits<double>::quiet_NaN();
  expect_error(nan_state, "states", k);
  rkhs::base::Transitions nan_reward = good;
  nan_reward.rewards[4] = std::numeric_limits<double>::infinity();
  expect_error(nan_reward, "rewards", k);
  rkhs::base::Transitions nan_next = good;
  nan_next.next_states(2, 0) = std::numeric_limits<double>::quiet_NaN();
  expect_error(nan_next, "next_states", k);
  expect_error(rkhs::base::Transitions{}, "empty", k);
  rkhs::base::Transitions short_next = good;
  short_next.next_states = good.next_states.leftCols(3);
  expect_error(short_next, "next_states", k);
  rkhs::base::Transitions no_probs = good;
  no_probs.next_action_probs.resize(0, 0);
  expect_error(no_probs, "next_action_probs", k);
  // The message names the CSV columns that would supply what is missing.
  expect_error(no_probs, "add the columns pi0..pi1", k);
  expect_error(good, "num_actions", MakeKernel(KernelType::kGaussian, 1.0, 3));
  KernelParams per_dim;
  per_dim.bandwidths = Eigen::VectorXd::Ones(3);  // the states have 4 dimensions
  expect_error(good, "bandwidths", StateActionKernel(Kernel(per_dim), 2));

  Options sampled = BaseOptions(SolverType::kDenseLu);
  sampled.next_action = NextActionForm::kSampled;
  FixedPointKrr krr_sampled(sampled);
  rkhs::base::Transitions no_next_actions = good;
  no_next_actions.next_actions.resize(0);
  const std::string missing = rkhs::testing::ErrorOf([&] { krr_sampled.Fit(no_next_actions, k); });
  EXPECT_NE(missing.find("next_actions: missing"), std::string::npos) << missing;
  EXPECT_NE(missing.find("add the column 'na'"), std::string::npos) << missing;

  FixedPointKrr sparse(BaseOptions(SolverType::kSparseLu));
  try {
    sparse.Fit(good, k);
    ADD_FAILURE() << "sparse-lu accepted a Gaussian kernel without sparse_neighbors";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("compact support"), std::string::npos) << e.what();
  }
}

TEST(FixedPointKrrFailure, PredictBeforeAnyFitThrows) {
  FixedPointKrr krr;
  EXPECT_THROW(krr.Predict(Eigen::MatrixXd::Zero(2, 4), Eigen::VectorXi::Zero(2)), Error);
  EXPECT_THROW(krr.PredictAllActions(Eigen::MatrixXd::Zero(2, 4)), Error);
}

TEST(KernelGd, RefusesAStepThatWouldDivergeAndCanPickASafeOne) {
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(200, 31);
  // eta n = 200: A's largest eigenvalue is at least about lambda n = 10 (K's are up to n_a ~ n/2),
  // so |1 - eta mu_max| >= 9.
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 2.0);
  Options o = BaseOptions(SolverType::kKernelGd, 0.05);
  o.eta = 1.0;
  const FixedPointKrr kgd = FitExpecting(o, data, k, Termination::kRefusedDivergent);
  const SolveReport rep = kgd.report();
  EXPECT_EQ(rep.iterations, 0);  // refused before iterating
  EXPECT_GT(rep.spectral_radius, 1.5);
  EXPECT_NE(rep.message.find("refused"), std::string::npos) << rep.message;
  EXPECT_NE(rep.message.find("spectral radius"), std::string::npos) << rep.message;
  EXPECT_TRUE(kgd.expansion().coefficients.allFinite());
  EXPECT_THROW(kgd.Predict(data.states, data.actions), Error);

  o.kgd_auto_eta = true;
  o.tolerance = 1e-12;
  const FixedPointKrr safe = FitExpecting(o, data, k, Termination::kConverged);
  const SolveReport auto_rep = safe.report();
  ASSERT_TRUE(auto_rep.converged) << auto_rep.BriefReport();
  EXPECT_NE(auto_rep.message.find("kgd_auto_eta"), std::string::npos) << auto_rep.message;
  EXPECT_LT(auto_rep.eta, o.eta);
  EXPECT_LT(auto_rep.spectral_radius, 1.0);
  FixedPointKrr lu(BaseOptions(SolverType::kDenseLu, 0.05));
  ExpectTermination(lu.Fit(data, k), Termination::kConverged);
  // Residual 1e-12 and cond < 1e4 (asserted): within 1e-8.
  ASSERT_LT(lu.report().condition_estimate, 1e4);
  EXPECT_LT(RelativeDifference(safe.expansion().coefficients, lu.expansion().coefficients), 1e-8);
}

// With lambda = 0, A = K - gamma C has eigenvalues with real part <= 0 (here
// computed exactly, asserted; measured min Re mu = -1.35e-3), so rho(I - eta A) >= 1 but only by
// a hair for eta = 1/n (rho = 1 + 9.0e-6): the old 50-step power iteration estimated rho < 1 and
// KGD ran to its cap (100,000 steps, max-iterations). The Arnoldi estimate from r finds the
// eigenvalue and refuses before iterating, saying to increase lambda; stored or matrix-free.
TEST(KernelGd, RefusesWhenAHasAnEigenvalueWithNonPositiveRealPart) {
  // Off-policy: the evaluated policy always takes action 0, the data's actions are mixed.
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(150, 21);
  data.next_action_probs.col(0).setOnes();
  data.next_action_probs.col(1).setZero();
  const StateActionKernel k = MakeKernel(KernelType::kGaussian, 2.0);
  const double gamma = 0.99;
  const HandSystem h = AssembleByHand(data, k, NextActionForm::kExpected, true);
  const Eigen::MatrixXd A = h.K - gamma * h.C;
  const Eigen::VectorXcd mu = rkhs::testing::Eigenvalues(A);
  const double eta = 1.0 / static_cast<double>(data.size());
  double min_re = mu.real().minCoeff(), rho = 0.0;
  for (Eigen::Index i = 0; i < mu.size(); ++i) rho = std::max(rho, std::abs(1.0 - eta * mu[i]));
  ASSERT_LE(min_re, 0.0);
  ASSERT_LT(rho, 1.0 + 1e-3);  // barely above 1: invisible to a short power iteration
  for (const bool matrix_free : {false, true}) {
    SCOPED_TRACE(matrix_free ? "matrix-free" : "stored");
    Options o = BaseOptions(SolverType::kKernelGd, 0.0, gamma);
    o.matrix_free = matrix_free;
    const FixedPointKrr kgd = FitExpecting(o, data, k, Termination::kRefusedDivergent);
    const SolveReport rep = kgd.report();
    EXPECT_EQ(rep.iterations, 0);
    EXPECT_NE(rep.message.find("<= 0"), std::string::npos) << rep.message;
    EXPECT_NE(rep.message.find("increase lambda"), std::string::npos) << rep.message;
    EXPECT_TRUE(kgd.expansion().coefficients.allFinite());
  }
}

// With the PPO default lambda = 1e-4 the spectral radius is so close to 1 that the tolerance
// needs far more steps than the automatic cap: refused at once with the predicted count (1.11e5
// against the cap 100,000), not after 100,000 products. Run to the cap on purpose, it ends there
// at residual 7.6e-7 (tolerance 1e-10): the refusal was right. (Its measured mean rate,
// log(7.6e-7) / 1e5 = -1.41e-4 per step, is slower than the estimate's log rho = -2.08e-4: 40
// Arnoldi steps place the Ritz value nearest the origin above A's smallest eigenvalue, so the
// prediction is low here: it errs toward running rather than refusing.)
TEST(KernelGd, PredictsTheStepsAndRefusesEarlyWhenTheyExceedTheCap) {
  const auto [data, k] = CartPoleLike(200, 22);
  Options o = BaseOptions(SolverType::kKernelGd, 1e-4, 0.99);
  const FixedPointKrr kgd = FitExpecting(o, data, k, Termination::kMaxIterations);
  const SolveReport rep = kgd.report();
  EXPECT_EQ(rep.iterations, 0);
  EXPECT_NE(rep.message.find("refused before iterating"), std::string::npos) << rep.message;
  EXPECT_NE(rep.message.find("more than the cap 100000"), std::string::npos) << rep.message;
  EXPECT_GT(rep.predicted_iterations, 1e5);
  EXPECT_NE(rep.message.find(Sci3(rep.predicted_iterations)), std::string::npos) << rep.message;
  // The refusal is right: run to the same cap on purpose, the iteration ends there, above the
  // tolerance, and its residual fell at the estimated rate.
  o.max_iterations = 100000;
  const FixedPointKrr full = FitExpecting(o, data, k, Termination::kMaxIterations);
  const SolveReport ran = full.report();
  EXPECT_EQ(ran.iterations, 100000);
  EXPECT_GT(ran.relative_residual, o.tolerance);
  // A well-posed case is predicted within reach and converges.
  Options easy = BaseOptions(SolverType::kKernelGd, 0.05, 0.5);
  const FixedPointKrr ok = FitExpecting(easy, data, k, Termination::kConverged);
  const SolveReport good = ok.report();
  EXPECT_NE(good.message.find("predicted steps"), std::string::npos) << good.message;
}

// The case the Ritz values miss: at lambda = 1e-4 on 300 transitions, 40 Arnoldi steps place
// the Ritz value nearest the origin above A's slowest modes and predict 9.95e4 steps, under the
// cap of 100,000, so the fit starts. The residual's rate, watched every 10,000 steps, then
// extrapolates to 1.5e5 steps and the fit stops at step 20,000 instead of running to the cap.
// Run to the cap on purpose it ends there at residual 2.4e-6 (tolerance 1e-10): stopping was
// right. (Before the rate watch it ran all 100,000 steps: 1.4 s here against 0.3 s.)
TEST(KernelGd, StopsEarlyWhenTheObservedRateCannotReachTheToleranceWithinTheCap) {
  const auto [data, k] = CartPoleLike(300, 0);
  Options o = BaseOptions(SolverType::kKernelGd, 1e-4, 0.99);
  const FixedPointKrr kgd = FitExpecting(o, data, k, Termination::kMaxIterations);
  const SolveReport rep = kgd.report();
  EXPECT_GT(rep.iterations, 0);  // the spectrum estimate let it start
  EXPECT_LT(rep.iterations, 100000);
  EXPECT_EQ(rep.iterations % 10000, 0);  // at a check
  EXPECT_GT(rep.predicted_iterations, 1e5);
  EXPECT_NE(rep.message.find("stopped early"), std::string::npos) << rep.message;
  EXPECT_NE(rep.message.find("more than the cap 100000"), std::string::npos) << rep.message;
  EXPECT_TRUE(kgd.expansion().coefficients.allFinite());
  o.max_iterations = 100000;  // an explicit cap is run as asked
  const FixedPointKrr full = FitExpecting(o, data, k, Termination::kMaxIterations);
  const SolveReport ran = full.report();
  EXPECT_EQ(ran.iterations, 100000);
  EXPECT_GT(ran.relative_residual, 1e3 * o.tolerance);
}

// The predicted step count log(tolerance) / log(rho) against the steps Richardson actually took
// on fits that converge. The residual after t steps is ~ c rho^t ||r||, where c (the share of r
// on the slowest modes and their non-normal coupling) is taken as 1 by the prediction, so the
// count is off by log(c) / log(tolerance): 25% at tolerance 1e-10 allows c anywhere in
// [10^-2.5, 10^2.5]; a wrong rho (a Ritz value off the slowest mode) would be off by its
// ratio instead, unbounded. Measured: 399 / 449, 2056 / 2275 and 4303 / 4497 (0.89-0.96).
TEST(KernelGd, PredictedStepsMatchTheStepsTaken) {
  const auto [data, k] = CartPoleLike(200, 22);
  struct Case {
    double lambda, gamma;
  };
  for (const Case c : {Case{0.05, 0.5}, Case{0.01, 0.9}, Case{0.005, 0.99}}) {
    FixedPointKrr kgd(BaseOptions(SolverType::kKernelGd, c.lambda, c.gamma));
    const SolveReport rep = kgd.Fit(data, k);
    SCOPED_TRACE(rep.BriefReport());
    ExpectTermination(rep, Termination::kConverged);
    ASSERT_GT(rep.predicted_iterations, 0.0);
    EXPECT_NEAR(rep.iterations, rep.predicted_iterations, 0.25 * rep.predicted_iterations);
  }
}

TEST(KernelGd, StopsAtTheIterationCapWithANonConvergedReport) {
  const auto [data, k] = CartPoleLike(100, 32);
  for (const SolverType s : SolversWhere([](const SolverCapabilities& c) { return c.matrix_free; }))
    for (const bool matrix_free : {false, true}) {
      Options o = BaseOptions(s);
      o.max_iterations = 4;
      o.matrix_free = matrix_free;
      FixedPointKrr krr(o);
      const SolveReport rep = krr.Fit(data, k);
      SCOPED_TRACE(std::string(base::EnumName(s)) + (matrix_free ? " matrix-free" : ""));
      ExpectTermination(rep, Termination::kMaxIterations);
      EXPECT_NE(rep.message.find("not converged"), std::string::npos) << rep.message;
      EXPECT_TRUE(std::isfinite(rep.relative_residual));
      EXPECT_TRUE(krr.expansion().coefficients.allFinite());
      EXPECT_LE(rep.iterations, 4);
    }
}

// Duplicated states under the delta kernel make K singular; with lambda = 0 and gamma = 0 the
// system is K itself, and the LU's pivots include an exact zero (condition estimate inf).
rkhs::base::Transitions DuplicatedStates(std::uint64_t seed) {
  rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(40, seed);
  data.states.bottomRows(20) = data.states.topRows(20);
  data.actions.tail(20) = data.actions.head(20);
  return data;
}

TEST(FixedPointKrrFailure, SingularSystemIsRefusedAsIllConditioned) {
  // Equal rewards on the duplicates (CartPole-like data has r = 1): r is in the range of K, the
  // solve stays finite, and the infinite condition estimate refuses it.
  const rkhs::base::Transitions data = DuplicatedStates(33);
  ASSERT_TRUE(data.rewards.head(20) == data.rewards.tail(20));
  const StateActionKernel k = MakeKernel(KernelType::kDelta, 1.0);
  Options o = BaseOptions(SolverType::kDenseLu, 0.0, 0.0);
  const FixedPointKrr krr = FitExpecting(o, data, k, Termination::kRefusedIllConditioned);
  const SolveReport rep = krr.report();
  EXPECT_EQ(rep.condition_estimate, std::numeric_limits<double>::infinity());
  EXPECT_NE(rep.message.find("ill-conditioned"), std::string::npos) << rep.message;
  EXPECT_TRUE(krr.expansion().coefficients.allFinite());
  EXPECT_THROW(krr.Predict(data.states, data.actions), Error);
  // Nystrom on all 40 pairs drops the 20 duplicates (dependent landmarks) and solves the
  // well-posed projected problem: r is in the range, so Q_hat interpolates it.
  Options on = BaseOptions(SolverType::kNystrom, 0.0, 0.0);
  on.landmark_selection = LandmarkSelection::kUniform;
  on.landmarks = 40;
  const FixedPointKrr ny = FitExpecting(on, data, k, Termination::kConverged);
  const SolveReport nrep = ny.report();
  EXPECT_EQ(nrep.landmarks, 20);
  EXPECT_LT((ny.Predict(data.states, data.actions) - data.rewards).norm(), 1e-12);
}

TEST(FixedPointKrrFailure, NonFiniteCoefficientsAreANumericalFailureAndReplacedByZero) {
  // Different rewards on the duplicates: r is outside the range of K and the LU's zero pivot
  // turns the coefficients non-finite. (nystrom solves the normal equations Phi^T Phi alpha =
  // Phi^T r, which stay consistent: it is refused as above instead.)
  rkhs::base::Transitions data = DuplicatedStates(33);
  data.rewards.tail(20).array() += 1.0;
  const StateActionKernel k = MakeKernel(KernelType::kDelta, 1.0);
  const FixedPointKrr krr = FitExpecting(BaseOptions(SolverType::kDenseLu, 0.0, 0.0), data, k,
                                         Termination::kNumericalFailure);
  const SolveReport rep = krr.report();
  EXPECT_NE(rep.message.find("singular"), std::string::npos) << rep.message;
  EXPECT_NE(rep.message.find("non-finite coefficients replaced by 0"), std::string::npos)
      << rep.message;
  EXPECT_TRUE(krr.expansion().coefficients.isZero(0.0));
  EXPECT_THROW(krr.Predict(data.states, data.actions), Error);
}

// The same singular system for sparse-lu: a Wendland kernel on duplicated states has two equal
// rows in K, so UMFPACK's numeric factorization fails.
TEST(FixedPointKrrFailure, SingularSparseSystemIsANumericalFailure) {
  const rkhs::base::Transitions data = DuplicatedStates(33);
  const StateActionKernel k = MakeKernel(KernelType::kWendland, 1.0);
  const FixedPointKrr sp = FitExpecting(BaseOptions(SolverType::kSparseLu, 0.0, 0.0), data, k,
                                        Termination::kNumericalFailure);
  const SolveReport rep = sp.report();
  EXPECT_NE(rep.message.find("singular"), std::string::npos) << rep.message;
  EXPECT_TRUE(sp.expansion().coefficients.allFinite());
  EXPECT_THROW(sp.Predict(data.states, data.actions), Error);
}

// Every direct solver withholds the coefficients of a system whose condition estimate exceeds
// max_condition: with max_condition = 1 every system but a multiple of I is refused.
TEST(FixedPointKrrFailure, DirectSolversRefuseAnIllConditionedSystem) {
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(120, 34);
  const StateActionKernel wendland = MakeKernel(KernelType::kWendland, 1.2);
  for (const SolverType s : SolversWhere([](const SolverCapabilities& c) { return c.direct; })) {
    SCOPED_TRACE(base::EnumName(s));
    Options o = BaseOptions(s);
    o.landmarks = 60;
    const FixedPointKrr fine = FitExpecting(o, data, wendland, Termination::kConverged);
    const SolveReport ok = fine.report();
    ASSERT_GT(ok.condition_estimate, 1.0);
    o.max_condition = 1.0;
    const FixedPointKrr strict =
        FitExpecting(o, data, wendland, Termination::kRefusedIllConditioned);
    const SolveReport rep = strict.report();
    EXPECT_NE(rep.message.find("ill-conditioned"), std::string::npos) << rep.message;
    // The same system was solved: the same condition estimate, only the verdict differs.
    EXPECT_EQ(rep.condition_estimate, ok.condition_estimate);
    EXPECT_THROW(strict.Predict(data.states, data.actions), Error);
  }
}

// A step eta slightly above 2 / mu_max(A) makes I - eta A expand the top eigenvector by
// |1 - eta mu_max| = 1.1 per step while every other mode contracts. A two-step power
// iteration from a random start sees mostly the contracting bulk and lets the iteration start;
// the residual watch then stops it once the top mode has grown past 1e4 ||r||.
TEST(KernelGd, StopsAnIterationThatDivergesDespiteThePowerEstimate) {
  const auto [data, k] = CartPoleLike(150, 35);
  const double lambda = 0.05, gamma = 0.5;
  const HandSystem h = AssembleByHand(data, k, NextActionForm::kExpected, true);
  const Eigen::Index n = data.size();
  const Eigen::MatrixXd A = h.K + lambda * n * Eigen::MatrixXd::Identity(n, n) - gamma * h.C;
  const Eigen::VectorXcd mu = rkhs::testing::Eigenvalues(A);
  const double mu_max = mu.cwiseAbs().maxCoeff();
  Options o = BaseOptions(SolverType::kKernelGd, lambda, gamma);
  o.eta = 2.1 / mu_max;
  o.kgd_arnoldi_steps = 2;
  const FixedPointKrr kgd = FitExpecting(o, data, k, Termination::kRefusedDivergent);
  const SolveReport rep = kgd.report();
  EXPECT_NE(rep.message.find("diverged after"), std::string::npos) << rep.message;
  EXPECT_GT(rep.iterations, 0);
  EXPECT_LT(rep.spectral_radius, 1.0);  // the estimate that let it start
  EXPECT_TRUE(kgd.expansion().coefficients.allFinite());
  EXPECT_LE(rep.relative_residual, 1.0);  // the best iterate is returned, not the last
}

// K singular (duplicated states, delta kernel) and r outside its range (the duplicates have
// different rewards): no beta reaches a small residual, and the Krylov solvers say so.
TEST(Krylov, ReportsAnInconsistentSingularSystemAsNotConverged) {
  rkhs::base::Transitions data = DuplicatedStates(36);
  data.rewards.tail(20) = data.rewards.head(20).array() + 1.0;
  const StateActionKernel k = MakeKernel(KernelType::kDelta, 1.0);
  for (const SolverType s : {SolverType::kGmres, SolverType::kBicgstab}) {
    SCOPED_TRACE(base::EnumName(s));
    Options o = BaseOptions(s, 0.0, 0.0);
    o.max_iterations = 400;
    const FixedPointKrr krr = FitExpecting(o, data, k, Termination::kNumericalFailure);
    const SolveReport rep = krr.report();
    EXPECT_GT(rep.relative_residual, 0.1);
    EXPECT_TRUE(krr.expansion().coefficients.allFinite());
  }
}

// ---------------------------------------------------------------------------------------------
// Matrix-free products in single precision, refined against the double operator

namespace single_precision {

Options SingleOptions(SolverType solver, double tolerance) {
  Options o = BaseOptions(solver);
  o.matrix_free = true;
  o.matrix_free_precision = MatrixFreePrecision::kSingle;
  o.tolerance = tolerance;
  return o;
}

// GMRES and BiCGSTAB on float products reach the DenseLU solution: the reported residual is the
// double-precision one (<= the tolerance, 1e-10), the single-precision residual is reported too,
// and the coefficients agree with LU to cond * 1e-10 (cond < 1e4 asserted): 1e-6.
TEST(MatrixFreeSingle, RefinementReachesTheDenseLuSolution) {
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(700, 21);
  for (const KernelType type : {KernelType::kGaussian, KernelType::kMatern32, KernelType::kMatern52,
                                KernelType::kLaplace}) {
    const StateActionKernel k = MakeKernel(type, 1.5);
    FixedPointKrr lu(BaseOptions(SolverType::kDenseLu));
    ASSERT_TRUE(lu.Fit(data, k).converged);
    ASSERT_LT(lu.report().condition_estimate, 1e4) << base::EnumName(type);
    for (const SolverType s :
         SolversWhere([](const SolverCapabilities& c) { return c.single_precision; })) {
      const FixedPointKrr krr =
          FitExpecting(SingleOptions(s, 1e-10), data, k, Termination::kConverged);
      const SolveReport rep = krr.report();
      EXPECT_LE(rep.relative_residual, 1e-10) << rep.message;
      EXPECT_TRUE(std::isfinite(rep.single_precision_residual)) << rep.message;
      EXPECT_NE(rep.message.find("single precision"), std::string::npos) << rep.message;
      EXPECT_LT(RelativeDifference(krr.expansion().coefficients, lu.expansion().coefficients), 1e-6)
          << base::EnumName(type) << " " << base::EnumName(s) << ": " << rep.message;
    }
  }
}

// Every output row is computed by one task of fixed extent with the same float code wherever
// it sits: 1 and 3 threads give bit-identical coefficients.
TEST(MatrixFreeSingle, ResultDoesNotDependOnTheThreadCount) {
  const auto [data, k] = CartPoleLike(900, 22);
  const Options o = SingleOptions(SolverType::kGmres, 1e-9);
  const FixedPointKrr one = FitOnThreads(o, data, k, 1);
  const FixedPointKrr three = FitOnThreads(o, data, k, 3);
  ExpectTermination(one.report(), Termination::kConverged);
  EXPECT_EQ(one.report().iterations, three.report().iterations);
  EXPECT_TRUE(one.expansion().coefficients == three.expansion().coefficients);
  // the two residuals differ by the float operator's error, ~1e-7 .. 1e-6 relative
  EXPECT_LT(std::abs(one.report().single_precision_residual - one.report().relative_residual),
            1e-5);
}

// A tolerance the float operator cannot reach with few refinements still converges through
// refinement (each one gains ~cond * 1e-6): 1e-13 relative in double.
TEST(MatrixFreeSingle, RefinementGoesBelowTheSinglePrecisionResolution) {
  const auto [data, k] = CartPoleLike(400, 23);
  const FixedPointKrr krr =
      FitExpecting(SingleOptions(SolverType::kGmres, 1e-13), data, k, Termination::kConverged);
  const SolveReport rep = krr.report();
  EXPECT_LE(rep.relative_residual, 1e-13) << rep.message;
  EXPECT_GT(rep.single_precision_residual, rep.relative_residual) << rep.message;
}

TEST(MatrixFreeSingle, CapAndInvalidCombinationsAreReported) {
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(300, 24);
  Options o = SingleOptions(SolverType::kGmres, 1e-12);
  o.max_iterations = 4;
  FixedPointKrr capped(o);
  const SolveReport rep = capped.Fit(data, MakeKernel(KernelType::kGaussian, 1.0));
  ExpectTermination(rep, Termination::kMaxIterations);
  EXPECT_LE(rep.iterations, 5) << rep.message;  // 4 products and the final single check
  // single needs matrix_free and a Krylov solver; the NTK has no float path
  Options bad = SingleOptions(SolverType::kGmres, 1e-10);
  bad.matrix_free = false;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("matrix_free_precision = single"), std::string::npos) << why;
  bad = SingleOptions(SolverType::kKernelGd, 1e-10);
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("solver = kgd"), std::string::npos) << why;
  FixedPointKrr ntk(SingleOptions(SolverType::kGmres, 1e-10));
  EXPECT_NE(rkhs::testing::ErrorOf([&] {
              ntk.Fit(data, MakeKernel(KernelType::kNtk, 1.0));
            }).find("kernel = ntk has no single-precision product"),
            std::string::npos);
}

}  // namespace single_precision

// Every termination type on a case that triggers it, for every solver (and
// storage / path) where it can occur. Combinations that cannot occur, and why:
//  - lu, sparse-lu, nystrom (LU path): max-iterations and refused-divergent. They do not iterate;
//    a system with eigenvalues of negative real part is solved like any other, and its
//    condition is what decides.
//  - gmres, bicgstab: refused-ill-conditioned and refused-divergent. They estimate no condition
//    (an ill-conditioned system shows as max-iterations, or as stagnation / breakdown =
//    numerical-failure), and GMRES's residual never grows (BiCGSTAB's can, but it hands back its
//    best iterate and ends at the cap or in a breakdown).
//  - nystrom (GMRES path): refused-divergent (GMRES). It is refused as ill-conditioned, as the LU
//    path is, from a lower bound on the whitened system's condition.
//  - kgd: refused-ill-conditioned. It estimates a spectral radius, not a condition: a nearly
//    singular system has rho ~ 1 and is refused before iterating as max-iterations (predicted
//    steps above the cap) or as refused-divergent (min Re mu <= 0).
// numerical-failure is reached by lu, sparse-lu, gmres and bicgstab in the FixedPointKrrFailure
// and Krylov tests above.
TEST(SolveReport, EveryTerminationIsReachedByEverySolverWhereItCanOccur) {
  struct Variant {
    const char* name;
    SolverType solver;
    bool matrix_free;
    int krylov_above;  // nystrom: 0 takes the GMRES path
  };
  const std::vector<Variant> direct = {{"lu", SolverType::kDenseLu, false, 4000},
                                       {"sparse-lu", SolverType::kSparseLu, false, 4000},
                                       {"nystrom (LU)", SolverType::kNystrom, false, 4000},
                                       {"nystrom (GMRES)", SolverType::kNystrom, false, 0}};
  const std::vector<Variant> iterative = {{"nystrom (GMRES)", SolverType::kNystrom, false, 0},
                                          {"gmres", SolverType::kGmres, false, 0},
                                          {"gmres matrix-free", SolverType::kGmres, true, 0},
                                          {"bicgstab", SolverType::kBicgstab, false, 0},
                                          {"bicgstab matrix-free", SolverType::kBicgstab, true, 0},
                                          {"kgd", SolverType::kKernelGd, false, 0},
                                          {"kgd matrix-free", SolverType::kKernelGd, true, 0}};
  // The variants cover the table: a new solver needs its variants here.
  for (const SolverInfo& s : Solvers()) {
    bool listed = false;
    for (const Variant& v : direct) listed = listed || v.solver == s.type;
    for (const Variant& v : iterative) listed = listed || v.solver == s.type;
    EXPECT_TRUE(listed) << s.name << " has no variant in this test";
  }
  auto options = [](const Variant& v, double lambda, double gamma) {
    Options o = BaseOptions(v.solver, lambda, gamma);
    o.matrix_free = v.matrix_free;
    o.nystrom_krylov_above = v.krylov_above;
    return o;
  };
  auto fit = [](const Options& o, const rkhs::base::Transitions& data, const StateActionKernel& k,
                Termination expected, const std::string& what) {
    FixedPointKrr krr(o);
    const SolveReport rep = krr.Fit(data, k);
    SCOPED_TRACE(what);
    ExpectTermination(rep, expected);
    EXPECT_TRUE(krr.expansion().coefficients.allFinite()) << rep.BriefReport();
    if (rep.converged) {
      EXPECT_TRUE(krr.Predict(data.states, data.actions).allFinite());
    } else {
      EXPECT_THROW(krr.Predict(data.states, data.actions), Error);
    }
    return rep;
  };

  // converged and max-iterations: a well-posed system (Wendland, compact for sparse-lu; lambda n
  // = 2.4, gamma 0.9), solved, then with a cap of 2 products / steps.
  const rkhs::base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(120, 40);
  const StateActionKernel wendland = MakeKernel(KernelType::kWendland, 1.2);
  std::vector<Variant> all = direct;
  all.insert(all.end(), iterative.begin() + 1, iterative.end());
  for (const Variant& v : all) {
    Options o = options(v, 0.02, 0.9);
    o.landmarks = 60;
    fit(o, data, wendland, Termination::kConverged, std::string(v.name) + ": converged");
  }
  for (const Variant& v : iterative) {
    Options o = options(v, 0.02, 0.9);
    o.landmarks = 60;
    o.max_iterations = 2;
    const SolveReport rep =
        fit(o, data, wendland, Termination::kMaxIterations, std::string(v.name) + ": cap of 2");
    EXPECT_GT(rep.iterations, 0);
    EXPECT_LE(rep.iterations, 2);
  }

  // refused-ill-conditioned: the tabular system with lambda n = 2e-13 and gamma = 1 - 1e-13, so
  // I - gamma P_pi (P_pi stochastic: an eigenvalue 1 - gamma) is singular to ~1e-13: condition
  // ~1e13-1e15 > max_condition = 1e12, for the exact system and for its whitened projection
  // alike. A Wendland kernel of support 0.5 < the states' spacing makes it tabular.
  const rkhs::base::Transitions tabular = FourStateTabular();
  const StateActionKernel narrow = MakeKernel(KernelType::kWendland, 0.5);
  for (const Variant& v : direct) {
    Options o = options(v, 1e-15, 1.0 - 1e-13);
    o.landmarks = 8;
    const SolveReport rep = fit(o, tabular, narrow, Termination::kRefusedIllConditioned,
                                std::string(v.name) + ": nearly singular");
    EXPECT_GT(rep.condition_estimate, 1e12);
    EXPECT_NE(rep.message.find("increase lambda"), std::string::npos) << rep.message;
    // GMRES stops after the first restart cycle whose bound is past max_condition (here the
    // first: the 8-dimensional Krylov space closes within it), not after stagnating.
    if (v.krylov_above == 0) {
      EXPECT_LE(rep.iterations, o.gmres_restart + 1) << rep.message;
    }
  }

  // refused-divergent (kgd only): lambda = 0 on the tabular data. K has rank 8 for 200
  // transitions and C vanishes where K does, so A = K - gamma C has the eigenvalue 0 and
  // Arnoldi from r finds it (the Krylov space is invariant after <= 9 steps).
  for (const Variant& v : {iterative[5], iterative[6]}) {
    const SolveReport rep = fit(options(v, 0.0, 0.9), tabular, narrow,
                                Termination::kRefusedDivergent, std::string(v.name) + ": lambda 0");
    EXPECT_EQ(rep.iterations, 0);
    EXPECT_NE(rep.message.find("increase lambda"), std::string::npos) << rep.message;
  }
}

}  // namespace fixed_point_krr_test
}  // namespace rkhs::eval
