// Fixed-point KRR (DESIGN.md section 3): the options schema, validation, assembly and dispatch to
// the solvers of src/eval/solvers/ (one file each).
#include "rkhs/eval/fixed_point_krr.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <new>
#include <vector>

#include "operator.hpp"
#include "problem.hpp"
#include "rkhs/base/error.hpp"
#include "solvers/dense_lu.hpp"
#include "solvers/kgd.hpp"
#include "solvers/krylov.hpp"
#include "solvers/nystrom.hpp"
#include "solvers/solver_common.hpp"
#include "solvers/sparse_lu.hpp"

namespace rkhs::eval {

using internal::KrrProblem;

struct FixedPointKrr::Workspace {
  Eigen::MatrixXd system;  // n x n: K + lambda n I - gamma C (dense paths)
  // Its n x n LU factors, kept so that a refit of the same n reuses the storage (a copy of
  // `system`: Eigen's in-place LU on a Ref measured ~6x slower).
  Eigen::MatrixXd c_rows;                        // kDenseCRows x n: a row chunk of C
  Eigen::MatrixXd krylov_basis;                  // n x (restart + 1)
  Eigen::SparseMatrix<double> sparse;            // the last sparse system (UMFPACK refers to it)
  std::unique_ptr<internal::UmfPackLu> umfpack;  // keeps the symbolic analysis
};

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Kernel evaluations of AssembleDense: K's diagonal blocks plus C (StateActionKernel::Gram
// evaluates the matching-action blocks only, WeightedGram the full n x n state Gram).
double DenseAssemblyEvaluations(const KrrProblem& p, NextActionForm form) {
  double e = internal::KernelEvaluationsOfK(p);
  if (form == NextActionForm::kExpected) return e + static_cast<double>(p.n) * p.n;
  for (Eigen::Index i = 0; i < p.n; ++i) e += static_cast<double>(p.BlockSize(p.next_actions[i]));
  return e;
}

// Resizes only on a change of shape: the pages of a reused buffer are already mapped, and first
// writes to fresh memory are slow on these machines (DESIGN.md section 3).
void EnsureSize(Eigen::MatrixXd& m, Eigen::Index rows, Eigen::Index cols) {
  if (m.rows() == rows && m.cols() == cols) return;
  try {
    m.resize(rows, cols);
  } catch (const std::bad_alloc&) {
    throw Error("fixed-point KRR: cannot allocate a " + std::to_string(rows) + " x " +
                std::to_string(cols) + " dense matrix (" +
                internal::Sci(8.0 * static_cast<double>(rows) * static_cast<double>(cols)) +
                " bytes); use matrix_free, sparse-lu or nystrom for this n");
  }
}

// Rows of C formed per StateActionKernel::Gram / WeightedGram call: a 256 x n chunk instead of
// a second n x n matrix.
constexpr Eigen::Index kDenseCRows = 256;

// A = K + lambda n I - gamma C in the sorted order: K's diagonal action blocks by Kernel::Gram
// (the off-diagonal blocks are zero), C by StateActionKernel::Gram (sampled) or WeightedGram
// (expected) in row chunks, subtracted as they come.
void AssembleDense(const KrrProblem& p, const kernels::StateActionKernel& kernel, double lambda_n,
                   double gamma, NextActionForm form, Eigen::MatrixXd& system,
                   Eigen::MatrixXd& c_rows) {
  const Eigen::Index n = p.n;
  EnsureSize(system, n, n);
  EnsureSize(c_rows, std::min(kDenseCRows, n), n);
  const int A = p.num_actions;
  // The off-diagonal blocks are zero: written column by column on every thread, so that the
  // first touch of a fresh matrix's pages is shared too (a serial memset was 7% of a fit).
#pragma omp parallel for schedule(static) if (n >= 2048)
  for (Eigen::Index j = 0; j < n; ++j) {
    const int b = p.actions[j];  // sorted order: column j lies in action block b
    const Eigen::Index begin = p.BlockBegin(b), end = begin + p.BlockSize(b);
    system.col(j).head(begin).setZero();
    system.col(j).tail(n - end).setZero();
  }
  for (int a = 0; a < A; ++a)
    kernel.state_kernel().Gram(
        p.Block(a), p.Block(a),
        system.block(p.BlockBegin(a), p.BlockBegin(a), p.BlockSize(a), p.BlockSize(a)));
  // (1 - done_i) as a row mask (the expected form's weights carry it already).
  const Eigen::VectorXd live = (p.next_weights.rowwise().sum().array() != 0.0).cast<double>();
  for (Eigen::Index r0 = 0; r0 < n; r0 += kDenseCRows) {
    const Eigen::Index len = std::min(kDenseCRows, n - r0);
    auto G = c_rows.topRows(len);
    if (form == NextActionForm::kSampled)
      kernel.Gram(p.next_states.middleRows(r0, len), p.next_actions.segment(r0, len), p.states,
                  p.actions, G);
    else
      kernel.WeightedGram(p.next_states.middleRows(r0, len), p.next_weights.middleRows(r0, len),
                          p.states, p.actions, G);
    const auto mask = live.segment(r0, len);
#pragma omp parallel for schedule(static) if (n >= 2048)
    for (Eigen::Index j = 0; j < n; ++j)
      system.col(j).segment(r0, len) -= gamma * G.col(j).cwiseProduct(mask);
  }
  system.diagonal().array() += lambda_n;
}

}  // namespace

namespace {

// A rule for an enumeration field: its value must be one of the table's (a value outside it can
// only come from a cast; it has no name, so the message shows the number).
template <typename E>
std::function<std::string(const FixedPointKrr::Options&)> KnownValue(
    const char* key, E FixedPointKrr::Options::*member) {
  return [key, member](const FixedPointKrr::Options& o) {
    for (const auto& entry : EnumNamesOf(E{}).entries)
      if (entry.first == o.*member) return std::string();
    return FieldValue(key, static_cast<int>(o.*member)) + ": unknown " +
           std::string(EnumNamesOf(E{}).what);
  };
}

}  // namespace

const base::OptionSchema<FixedPointKrr::Options>& FixedPointKrr::Options::Schema() {
  using O = FixedPointKrr::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("lambda", &O::lambda, "ridge lambda: the system is K + lambda n I - gamma C",
               base::FiniteAtLeast(0.0))
          .Add("gamma", &O::gamma, "discount gamma", base::InHalfOpen(0.0, 1.0))
          .Add("next_action", &O::next_action,
               "next-action form of C: sampled a' or expected over pi(.|s')")
          .Add("solver", &O::solver, "linear solver")
          .Add("standardize", &O::standardize,
               "standardize states per dimension (fitted on the training states)")
          .Add("tolerance", &O::tolerance,
               "iterative solvers: stop at ||r - A beta|| <= tolerance ||r||",
               base::InOpen(0.0, 1.0), {"tol"})
          .Add("max_iterations", &O::max_iterations,
               "iteration cap (0: krylov 1000 products, kgd T = c log n)",
               base::InRange(0, limits::kIterations), {"max-iter"})
          .Add("eta", &O::eta, "kgd step size (0: 1/n)", base::FiniteAtLeast(0.0))
          .Add("kgd_auto_eta", &O::kgd_auto_eta,
               "kgd: pick a safe eta = 1/|mu|_max instead of refusing a diverging one")
          .Add("kgd_arnoldi_steps", &O::kgd_arnoldi_steps,
               "kgd: Arnoldi steps of the spectrum estimate (Ritz values of A from r)",
               base::InRange(2, limits::kArnoldiSteps))
          .Add("max_condition", &O::max_condition,
               "direct solvers: refuse a system whose condition estimate exceeds this",
               base::AtLeast(1.0))
          .Add("matrix_free", &O::matrix_free,
               "kgd/gmres/bicgstab: compute kernel rows on the fly, no n x n matrix")
          .Add("gmres_restart", &O::gmres_restart, "GMRES restart length",
               base::InRange(1, limits::kGmresRestart))
          .Add("sparse_neighbors", &O::sparse_neighbors,
               "sparse-lu with a non-compact kernel: k nearest neighbours per row (0: none)",
               base::InRange(0, limits::kNeighbors), {"neighbors"})
          .Add("landmarks", &O::landmarks, "nystrom: landmarks m (capped at n)",
               base::InRange(1, limits::kLandmarks))
          .Add("landmark_selection", &O::landmark_selection, "nystrom: landmark sampling")
          .Add("seed", &O::seed, "seed of the landmark selection and of kgd's power iteration")
          .Check(KnownValue("next_action", &O::next_action))
          .Check(KnownValue("solver", &O::solver))
          .Check(KnownValue("landmark_selection", &O::landmark_selection));
  return schema;
}

bool FixedPointKrr::Options::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

FixedPointKrr::FixedPointKrr() : workspace_(std::make_unique<Workspace>()) {}

FixedPointKrr::FixedPointKrr(Options options)
    : options_(std::move(options)), workspace_(std::make_unique<Workspace>()) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("fixed-point KRR options: " + why);
}

FixedPointKrr::~FixedPointKrr() = default;
FixedPointKrr::FixedPointKrr(FixedPointKrr&&) noexcept = default;
FixedPointKrr& FixedPointKrr::operator=(FixedPointKrr&&) noexcept = default;

SolveReport FixedPointKrr::Fit(const base::Transitions& data,
                               const kernels::StateActionKernel& kernel) {
  const auto t_start = Clock::now();
  const Options& o = options_;
  report_ = SolveReport{};
  report_.solver = std::string(base::EnumName(o.solver));
  report_.message = "no fit: the last Fit threw on invalid input";
  expansion_ = kernels::KernelExpansion{};
  if (!workspace_) workspace_ = std::make_unique<Workspace>();
  Workspace& ws = *workspace_;

  // Validation (BuildProblem throws rkhs::Error naming the field).
  const kernels::Kernel& state_kernel = kernel.state_kernel();
  if (o.solver == SolverType::kSparseLu && o.sparse_neighbors == 0 &&
      !state_kernel.HasCompactSupport())
    throw Error("solver = sparse-lu: kernel = " + std::string(base::EnumName(state_kernel.type())) +
                " has no compact support; use kernel = wendland or set sparse_neighbors > 0 "
                "(k-nearest-neighbour sparsification)");
  const KrrProblem p = internal::BuildProblem(data, kernel, o.next_action, o.standardize);
  const double n = static_cast<double>(p.n);
  const double lambda_n = o.lambda * n;
  SolveReport rep;
  rep.solver = report_.solver;
  Eigen::VectorXd beta;  // sorted order (all solvers but nystrom)

  // Assembly, then the solver's own file.
  switch (o.solver) {
    case SolverType::kDenseLu: {
      AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system, ws.c_rows);
      rep.kernel_evaluations = DenseAssemblyEvaluations(p, o.next_action);
      rep.assembly_seconds = SecondsSince(t_start);
      // `system` is factored in place; the residual is checked against the system applied
      // matrix-free from the kernel (an independent path to the same A).
      const internal::MatrixFreeOperator original(p, state_kernel, lambda_n, o.gamma);
      internal::SolveDenseLu(ws.system, original, p.rewards, o.max_condition, beta, rep);
      break;
    }
    case SolverType::kKernelGd:
    case SolverType::kGmres:
    case SolverType::kBicgstab: {
      std::unique_ptr<internal::LinearOperator> op;
      if (o.matrix_free) {
        op = std::make_unique<internal::MatrixFreeOperator>(p, state_kernel, lambda_n, o.gamma);
      } else {
        AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system, ws.c_rows);
        rep.kernel_evaluations = DenseAssemblyEvaluations(p, o.next_action);
        op = std::make_unique<internal::DenseOperator>(ws.system);
      }
      rep.assembly_seconds = SecondsSince(t_start);
      if (o.solver == SolverType::kKernelGd)
        internal::SolveKernelGd(*op, p.rewards, lambda_n, o, beta, rep);
      else
        internal::SolveKrylov(*op, p.rewards, o, ws.krylov_basis, beta, rep);
      break;
    }
    case SolverType::kSparseLu: {
      Eigen::SparseMatrix<double> A;
      internal::AssembleSparseSystem(p, state_kernel, lambda_n, o.gamma, o.sparse_neighbors, A,
                                     &rep.kernel_evaluations);
      rep.assembly_seconds = SecondsSince(t_start);
      internal::SolveSparseLu(A, p.rewards, o, ws.sparse, ws.umfpack, beta, rep);
      break;
    }
    case SolverType::kNystrom: {
      const Eigen::Index m = std::min<Eigen::Index>(o.landmarks, p.n);
      const std::vector<Eigen::Index> landmarks =
          internal::SelectLandmarks(p, state_kernel, m, o.landmark_selection, o.seed);
      internal::NystromSystem sys;
      internal::AssembleNystromSystem(p, state_kernel, landmarks, lambda_n, o.gamma, sys,
                                      &rep.kernel_evaluations);
      rep.assembly_seconds = SecondsSince(t_start);
      const Eigen::Index kept = static_cast<Eigen::Index>(sys.landmarks.size());
      rep.landmarks = kept;
      Eigen::VectorXd alpha;
      internal::SolveNystrom(sys, o, alpha, rep);
      expansion_.kernel = kernel;
      expansion_.standardizer = p.standardizer;
      expansion_.centers.resize(kept, p.d);
      expansion_.center_actions.resize(kept);
      for (Eigen::Index l = 0; l < kept; ++l) {
        expansion_.centers.row(l) = p.states.row(sys.landmarks[l]);
        expansion_.center_actions[l] = p.actions[sys.landmarks[l]];
      }
      expansion_.coefficients = alpha;
      break;
    }
  }

  // Q_hat as an expansion over the training pairs, in the input order; never non-finite.
  if (o.solver != SolverType::kNystrom) {
    if (!beta.allFinite()) {
      rep.SetTermination(Termination::kNumericalFailure);
      beta = Eigen::VectorXd::Zero(p.n);
      rep.message += "; non-finite coefficients replaced by 0";
    }
    expansion_.kernel = kernel;
    expansion_.standardizer = p.standardizer;
    expansion_.centers = p.standardizer.Apply(data.states);
    expansion_.center_actions = data.actions;
    expansion_.coefficients = p.ToOriginalOrder(beta);
  }
  rep.seconds = SecondsSince(t_start);
  report_ = rep;
  return report_;
}

Eigen::VectorXd FixedPointKrr::Predict(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                       const Eigen::Ref<const Eigen::VectorXi>& actions) const {
  if (!report_.converged)
    throw Error("fixed-point KRR Predict: no converged fit (" + report_.message + ")");
  return expansion_.Evaluate(states, actions);
}

Eigen::MatrixXd FixedPointKrr::PredictAllActions(
    const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (!report_.converged)
    throw Error("fixed-point KRR PredictAllActions: no converged fit (" + report_.message + ")");
  return expansion_.EvaluateAllActions(states);
}

}  // namespace rkhs::eval
