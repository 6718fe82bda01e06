// Fixed-point KRR (DESIGN.md section 3): the options schema, validation, assembly and dispatch to
// the solvers of src/eval/solvers/ (one file each).
#include "rkhs/eval/fixed_point_krr.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <new>
#include <vector>

#include "operator.hpp"
#include "problem.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/memory.hpp"
#include "solvers/dense_lu.hpp"
#include "solvers/kgd.hpp"
#include "solvers/krylov.hpp"
#include "solvers/nystrom.hpp"
#include "solvers/nystrom_preconditioner.hpp"
#include "solvers/solver_common.hpp"
#include "solvers/sparse_lu.hpp"

namespace rkhs::eval {

using internal::KrrProblem;

struct FixedPointKrr::Workspace {
  Eigen::MatrixXd system;  // n x n: K + lambda n I - gamma C (dense paths)
  // (factored in place by lu; kept so that a refit of the same n reuses mapped pages)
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

// The fused assembly's unit of work: a column tile of kAssemblyColumns columns inside one action
// block, filled kAssemblyRows rows at a time through a small tile that stays in L2.
constexpr Eigen::Index kAssemblyColumns = 64;
constexpr Eigen::Index kAssemblyRows = 256;

// Row ranges [first, second) outside which C's column block b is zero: every row in the expected
// form (w_ib = (1 - done_i) pi(b | s'_i)), the runs of a'_i = b in the sampled form (contiguous
// within each action block: BuildProblem sorts by (a_i, a'_i)).
std::vector<std::pair<Eigen::Index, Eigen::Index>> RowsOfC(const KrrProblem& p, int b,
                                                           NextActionForm form) {
  std::vector<std::pair<Eigen::Index, Eigen::Index>> runs;
  if (form == NextActionForm::kExpected) {
    runs.emplace_back(0, p.n);
    return runs;
  }
  for (Eigen::Index i = 0; i < p.n;) {
    if (p.next_actions[i] != b) {
      ++i;
      continue;
    }
    const Eigen::Index first = i;
    while (i < p.n && p.next_actions[i] == b) ++i;
    runs.emplace_back(first, i);
  }
  return runs;
}

// A = K + lambda n I - gamma C in the sorted order, every entry written once:
//   A(i, j) = [a_i = b] k(s_i, s_j) - gamma (w_ib k(s'_i, s_j)),   b = a_j,
// then lambda n added on the diagonal. The work is split into column tiles (kAssemblyColumns
// columns of one action block b), each computed by one thread from kernel tiles in L2 and
// written straight into its columns: no second n x n pass, and the first touch of a fresh
// matrix's pages is shared by the threads. Every entry is a function of its own data, so the
// result does not depend on the thread count.
void AssembleDense(const KrrProblem& p, const kernels::StateActionKernel& kernel, double lambda_n,
                   double gamma, NextActionForm form, Eigen::MatrixXd& system) {
  const Eigen::Index n = p.n;
  const bool fresh = system.rows() != n || system.cols() != n;
  EnsureSize(system, n, n);
  if (fresh)
    base::AdviseHugePages(
        system.data(), sizeof(double) * static_cast<std::size_t>(n) * static_cast<std::size_t>(n));
  const kernels::Kernel& k = kernel.state_kernel();
  const int A = p.num_actions;
  struct ColumnTile {
    int b;
    Eigen::Index c0, w;
  };
  std::vector<ColumnTile> tiles;
  std::vector<std::vector<std::pair<Eigen::Index, Eigen::Index>>> c_rows(A);
  for (int b = 0; b < A; ++b) {
    c_rows[b] = RowsOfC(p, b, form);
    for (Eigen::Index c = 0; c < p.BlockSize(b); c += kAssemblyColumns)
      tiles.push_back({b, p.BlockBegin(b) + c, std::min(kAssemblyColumns, p.BlockSize(b) - c)});
  }
  const Eigen::Index num_tiles = static_cast<Eigen::Index>(tiles.size());
#pragma omp parallel if (n >= 1024)
  {
    Eigen::MatrixXd ktile(kAssemblyRows, kAssemblyColumns);
    Eigen::MatrixXd ctile(kAssemblyRows, kAssemblyColumns);
#pragma omp for schedule(static)
    for (Eigen::Index t = 0; t < num_tiles; ++t) {
      const ColumnTile& tile = tiles[t];
      const int b = tile.b;
      const auto centres = p.states.middleRows(tile.c0, tile.w);
      auto out = system.middleCols(tile.c0, tile.w);
      const Eigen::Index k_begin = p.BlockBegin(b), k_end = k_begin + p.BlockSize(b);
      // Rows outside C's runs and outside block b are zero.
      Eigen::Index zero_from = 0;
      auto zero_until = [&](Eigen::Index row) {
        if (row > zero_from) out.middleRows(zero_from, row - zero_from).setZero();
      };
      auto fill = [&](Eigen::Index r0, Eigen::Index len, bool with_c) {
        // Rows [r0, r0 + len): C's part if with_c, plus K's part on the rows of block b.
        const Eigen::Index kr0 = std::max(r0, k_begin), kr1 = std::min(r0 + len, k_end);
        if (with_c) {
          auto g = ctile.topLeftCorner(len, tile.w);
          k.Gram(p.next_states.middleRows(r0, len), centres, g);
          const auto w = p.next_weights.col(b).segment(r0, len);
          auto o = out.middleRows(r0, len);
          for (Eigen::Index j = 0; j < tile.w; ++j) o.col(j) = -gamma * (g.col(j).cwiseProduct(w));
        } else {
          out.middleRows(r0, len).setZero();
        }
        if (kr1 > kr0) {
          auto g = ktile.topLeftCorner(kr1 - kr0, tile.w);
          k.Gram(p.states.middleRows(kr0, kr1 - kr0), centres, g);
          out.middleRows(kr0, kr1 - kr0) += g;
        }
      };
      // Walk the rows in order: C's runs, and block b's rows between them.
      for (const auto& [first, last] : c_rows[b]) {
        // K rows of block b before this run that no run covers.
        const Eigen::Index kr0 = std::max(zero_from, k_begin), kr1 = std::min(first, k_end);
        if (kr1 > kr0) {
          zero_until(kr0);
          for (Eigen::Index r = kr0; r < kr1; r += kAssemblyRows)
            fill(r, std::min(kAssemblyRows, kr1 - r), false);
          zero_from = kr1;
        }
        zero_until(first);
        for (Eigen::Index r = first; r < last; r += kAssemblyRows)
          fill(r, std::min(kAssemblyRows, last - r), true);
        zero_from = last;
      }
      const Eigen::Index kr0 = std::max(zero_from, k_begin);
      if (k_end > kr0) {
        zero_until(kr0);
        for (Eigen::Index r = kr0; r < k_end; r += kAssemblyRows)
          fill(r, std::min(kAssemblyRows, k_end - r), false);
        zero_from = k_end;
      }
      zero_until(n);
    }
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
               "kgd: use the eta minimizing the estimated spectral radius instead of refusing a "
               "diverging one")
          .Add("kgd_arnoldi_steps", &O::kgd_arnoldi_steps,
               "kgd: Arnoldi steps of the spectrum estimate (Ritz values of A from r)",
               base::InRange(2, limits::kArnoldiSteps))
          .Add("max_condition", &O::max_condition,
               "direct solvers and nystrom: refuse a system whose condition estimate exceeds this",
               base::AtLeast(1.0))
          .Add("matrix_free", &O::matrix_free,
               "kgd/gmres/bicgstab: compute kernel rows on the fly, no n x n matrix")
          .Add("matrix_free_precision", &O::matrix_free_precision,
               "gmres/bicgstab with matrix_free: kernel products in double, or in single with "
               "double accumulation and refinement against the double operator")
          .Add("preconditioner", &O::preconditioner,
               "gmres/bicgstab: right preconditioner; nystrom: Woodbury inverse of lambda n I + "
               "U V^T from `landmarks` Nystrom features (U = Psi - gamma Psi', V = Psi)")
          .Add("gmres_restart", &O::gmres_restart, "GMRES restart length",
               base::InRange(1, limits::kGmresRestart))
          .Add("sparse_neighbors", &O::sparse_neighbors,
               "sparse-lu with a non-compact kernel: k nearest neighbours per row (0: none)",
               base::InRange(0, limits::kNeighbors), {"neighbors"})
          .Add("landmarks", &O::landmarks,
               "nystrom and preconditioner = nystrom: landmarks m (capped at n)",
               base::InRange(1, limits::kLandmarks))
          .Add("landmark_selection", &O::landmark_selection,
               "nystrom and preconditioner = nystrom: landmark sampling")
          .Add("nystrom_krylov_above", &O::nystrom_krylov_above,
               "nystrom: solve the whitened m x m system by GMRES above this many landmarks "
               "(0: always), else by LU",
               base::InRange(0, limits::kLandmarks))
          .Add("seed", &O::seed, "seed of nystrom's landmark selection")
          .Check(KnownValue("next_action", &O::next_action))
          .Check(KnownValue("solver", &O::solver))
          .Check(KnownValue("landmark_selection", &O::landmark_selection))
          .Check(KnownValue("preconditioner", &O::preconditioner))
          .Check([](const O& o) -> std::string {
            if (o.preconditioner == Preconditioner::kNone ||
                o.solver == SolverType::kGmres || o.solver == SolverType::kBicgstab)
              return "";
            return "preconditioner = " + std::string(base::EnumName(o.preconditioner)) +
                   ": needs solver = gmres or bicgstab (solver = " +
                   std::string(base::EnumName(o.solver)) + " takes no preconditioner)";
          })
          .Check([](const O& o) -> std::string {
            if (o.matrix_free_precision != MatrixFreePrecision::kSingle) return "";
            if (!o.matrix_free ||
                (o.solver != SolverType::kGmres && o.solver != SolverType::kBicgstab))
              return "matrix_free_precision = single: needs solver = gmres or bicgstab with "
                     "matrix_free = true (solver = " +
                     std::string(base::EnumName(o.solver)) +
                     ", matrix_free = " + (o.matrix_free ? "true" : "false") + ")";
            return "";
          });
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
      AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system);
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
      if (o.solver != SolverType::kKernelGd)
        rep.preconditioner = std::string(base::EnumName(o.preconditioner));
      // preconditioner = nystrom: landmarks, the Nystrom system and its LU, before the operator.
      std::unique_ptr<internal::NystromPreconditioner> pre;
      if (o.preconditioner == Preconditioner::kNystrom) {
        const auto t_pre = Clock::now();
        pre = std::make_unique<internal::NystromPreconditioner>(p, state_kernel, o, lambda_n,
                                                                &rep.kernel_evaluations);
        rep.preconditioner_seconds = SecondsSince(t_pre);
        rep.landmarks = pre->landmarks();
      }
      if (o.matrix_free_precision == MatrixFreePrecision::kSingle) {
        if (!state_kernel.SupportsSingleProduct())
          throw Error("matrix_free_precision = single: kernel = " +
                      std::string(base::EnumName(state_kernel.type())) +
                      " has no single-precision product (gaussian, laplace, matern12, matern32 "
                      "and matern52 have)");
        const internal::MatrixFreeOperator single(p, state_kernel, lambda_n, o.gamma,
                                                  internal::MatrixFreeOperator::kSingle);
        const internal::MatrixFreeOperator exact(p, state_kernel, lambda_n, o.gamma);
        rep.assembly_seconds = SecondsSince(t_start);
        internal::SolveKrylovMixed(single, exact, p.rewards, o, ws.krylov_basis, beta, rep,
                                   pre.get());
      } else {
        std::unique_ptr<internal::LinearOperator> op;
        if (o.matrix_free) {
          op = std::make_unique<internal::MatrixFreeOperator>(p, state_kernel, lambda_n, o.gamma);
        } else {
          AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system);
          rep.kernel_evaluations += DenseAssemblyEvaluations(p, o.next_action);
          op = std::make_unique<internal::DenseOperator>(ws.system);
        }
        rep.assembly_seconds = SecondsSince(t_start);
        if (o.solver == SolverType::kKernelGd)
          internal::SolveKernelGd(*op, p.rewards, lambda_n, o, beta, rep);
        else
          internal::SolveKrylov(*op, p.rewards, o, ws.krylov_basis, beta, rep, false, pre.get());
      }
      if (pre) {
        char buf[400];
        std::snprintf(buf, sizeof buf,
                      "; right-preconditioned by nystrom: %lld landmarks (%s, seed %llu), setup "
                      "%.3g s, %d applications, cond(lambda n I + V^T U) ~ %.3g",
                      static_cast<long long>(pre->landmarks()),
                      std::string(base::EnumName(o.landmark_selection)).c_str(),
                      static_cast<unsigned long long>(o.seed), rep.preconditioner_seconds,
                      rep.preconditioner_applies, pre->condition_estimate());
        rep.message += buf;
        if (pre->landmarks() < pre->selected())
          rep.message += " (" + std::to_string(pre->selected() - pre->landmarks()) +
                         " dependent landmarks dropped)";
      }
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
      internal::SolveNystrom(sys, o, ws.krylov_basis, alpha, rep);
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
