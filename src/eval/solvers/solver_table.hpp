// Private: the one signature of the fixed-point KRR solvers and their table (the public, read-only
// view is rkhs/eval/solvers.hpp). FixedPointKrr::Fit validates the data, builds the sorted
// problem, looks up the solver's row and calls its Solve; the row's Solve assembles what it needs
// (dense system, operator, sparse matrix, landmark system) and solves.
#pragma once

#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <chrono>
#include <memory>
#include <vector>

#include "problem.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/eval/solve_report.hpp"
#include "rkhs/eval/solvers.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::base {
class Comm;  // rkhs/base/comm.hpp
}  // namespace rkhs::base

namespace rkhs::eval::internal {

class UmfPackLu;

using Clock = std::chrono::steady_clock;

/// Seconds from t0 to now.
double SecondsSince(Clock::time_point t0);

/// What a solver solves: A beta = r with A = K + lambda n I - gamma C of `krr` (sorted order).
struct Problem {
  const KrrProblem& krr;
  const kernels::StateActionKernel& kernel;
  const FixedPointKrr::Options& options;
  double lambda_n;          ///< lambda n, the ridge shift of the diagonal
  Clock::time_point start;  ///< the start of the Fit: assembly_seconds counts from here
  /// A distributed fit (FixedPointKrr::FitDistributed, matrix-free): the ranks that share the
  /// matrix-free products, every rank holding the whole problem; nullptr: one process.
  const base::Comm* comm = nullptr;
};

/// Buffers kept across refits of one FixedPointKrr (their pages stay mapped, UMFPACK's symbolic
/// analysis is reused).
struct Workspace {
  Eigen::MatrixXd system;        ///< n x n: K + lambda n I - gamma C (dense paths; lu factors it)
  Eigen::MatrixXd krylov_basis;  ///< n x (restart + 1)
  Eigen::SparseMatrix<double> sparse;  ///< the last sparse system (UMFPACK refers to it)
  std::unique_ptr<UmfPackLu> umfpack;  ///< keeps the symbolic analysis
  Workspace();
  ~Workspace();
};

/// The coefficients of Q_hat = sum_j coefficients_j k(., w_j): over every training pair in the
/// sorted order (landmarks empty), or over the sorted positions `landmarks`.
struct Solution {
  Eigen::VectorXd coefficients;
  std::vector<Eigen::Index> landmarks;
};

/// The one solver signature: fills *solution and returns the report (solver name, seconds and
/// the non-finite check are Fit's).
using SolveFunction = SolveReport (*)(const Problem&, Workspace&, Solution*);

/// One row: the public description and the Solve function.
struct SolverEntry {
  SolverInfo info;
  SolveFunction solve;
};

/// The row of `type`.
const SolverEntry& SolverEntryOf(SolverType type);

// The solvers (one file each under src/eval/solvers/).
SolveReport SolveLuProblem(const Problem&, Workspace&, Solution*);        // dense_lu.cpp
SolveReport SolveKgdProblem(const Problem&, Workspace&, Solution*);       // kgd.cpp
SolveReport SolveGmresProblem(const Problem&, Workspace&, Solution*);     // krylov.cpp
SolveReport SolveBicgstabProblem(const Problem&, Workspace&, Solution*);  // krylov.cpp
SolveReport SolveSparseLuProblem(const Problem&, Workspace&, Solution*);  // sparse_lu.cpp
SolveReport SolveNystromProblem(const Problem&, Workspace&, Solution*);   // nystrom.cpp

}  // namespace rkhs::eval::internal
