// Private: the sparse fixed-point system for sparse-lu — neighbour search on a uniform grid
// (radius queries for a compactly supported kernel, k nearest neighbours otherwise), assembly of
// A = K + shift I - gamma C without ever forming an n x n dense matrix, and UMFPACK with the
// symbolic analysis kept for reuse.
#pragma once

#include <Eigen/SparseCore>
#include <Eigen/UmfPackSupport>
#include <memory>
#include <utility>
#include <vector>

#include "problem.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"

namespace rkhs::eval::internal {

/// Points (rows of an already scaled m x d matrix) bucketed in a uniform grid over up to four of
/// their coordinates (those of largest extent). Radius queries visit the 3^D cells around the
/// query, so the cell size must be >= the radius; k-nearest-neighbour queries visit growing
/// rings of cells until the k-th distance is certified. Distances are full d-dimensional.
class NeighborGrid {
 public:
  static constexpr int kMaxGridDims = 4;

  NeighborGrid(const Eigen::Ref<const Eigen::MatrixXd>& points, double cell);

  Eigen::Index size() const { return static_cast<Eigen::Index>(index_.size()); }
  double cell() const { return cell_; }

  /// Appends (j, |q - p_j|^2) for every point with |q - p_j|^2 < radius^2 (radius <= cell) to
  /// `out`, in increasing j.
  void Within(const double* q, double radius,
              std::vector<std::pair<Eigen::Index, double>>& out) const;
  /// The k nearest points (k <= size()) as (j, |q - p_j|^2), by increasing distance, ties by j.
  void Nearest(const double* q, int k, std::vector<std::pair<Eigen::Index, double>>& out) const;

 private:
  long long KeyOf(const long long* cell) const;
  void CellOf(const double* q, long long* cell) const;
  // Calls visit(point_begin, point_end) for the cell, if occupied.
  template <typename Visit>
  void VisitCell(const long long* cell, Visit&& visit) const;

  Eigen::Index dim_ = 0;
  int grid_dims_ = 0;
  double cell_ = 1.0;
  int axis_[kMaxGridDims] = {0, 0, 0, 0};
  double origin_[kMaxGridDims] = {0, 0, 0, 0};
  long long extent_[kMaxGridDims] = {1, 1, 1, 1};  // cells per grid axis
  std::vector<double> coords_;            // points sorted by cell, row-major (size() x dim_)
  std::vector<Eigen::Index> index_;       // original index of each sorted point
  std::vector<long long> cell_keys_;      // unique occupied keys, increasing
  std::vector<Eigen::Index> cell_begin_;  // size cell_keys_ + 1
};

/// Assembles A = K + shift I - gamma C of a sorted problem as a compressed column-major sparse
/// matrix. neighbors = 0: the kernel must have compact support (scaled distance <= 1) and every
/// non-zero is kept exactly. neighbors > 0: each row keeps the `neighbors` nearest centres of
/// K's own action block (the diagonal always) and, for C, of each next-action block with a
/// non-zero weight — an approximation of a non-compact kernel. Deterministic for any thread
/// count. Adds the kernel evaluations to *evaluations.
void AssembleSparseSystem(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                          double shift, double gamma, int neighbors,
                          Eigen::SparseMatrix<double>& out, double* evaluations);

/// Eigen's UmfPackLU with UMFPACK's own reciprocal-condition number (min |u_ii| / max |u_ii|)
/// and solves with the transpose (for the 1-norm condition estimate).
class UmfPackLu : public Eigen::UmfPackLU<Eigen::SparseMatrix<double>> {
 public:
  double PivotRatio() const;
  /// x = A^{-T} b; false on UMFPACK failure.
  bool SolveTransposed(const Eigen::VectorXd& b, Eigen::VectorXd& x) const;
};

/// Hager-Higham estimate (LAPACK dlacon) of the 1-norm condition number ||A||_1 ||A^{-1}||_1
/// from a factorization: at most 5 pairs of solves plus one.
double EstimateConditionNumber1(const Eigen::SparseMatrix<double>& A, const UmfPackLu& lu);

/// The sparse-lu solver of FixedPointKrr::Fit on the assembled system A (moved into `stored`,
/// which UMFPACK's factors refer to): the symbolic analysis in `umfpack` is reused when A has
/// the pattern of the previous `stored`, else recomputed; then the numeric factorization
/// (kNumericalFailure if it fails: a singular system), the solve, the 1-norm condition estimate
/// and JudgeDirectSolve. Fills beta (sorted order) and the report's residual, termination,
/// message, condition estimate, non-zeros and symbolic_reused.
void SolveSparseLu(Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& rewards,
                   const FixedPointKrr::Options& options, Eigen::SparseMatrix<double>& stored,
                   std::unique_ptr<UmfPackLu>& umfpack, Eigen::VectorXd& beta, SolveReport& rep);

}  // namespace rkhs::eval::internal
