// Private: the Nystrom (kernel-LSTD) projection of fixed-point KRR onto m landmarks,
//   (Phi^T (Phi - gamma Phi') + lambda n K_zz) alpha = Phi^T r,   solved whitened (below),
//   Phi_il = k(w_i, z_l),  Phi'_il = (1 - done_i) sum_b w_ib k((s'_i, b), z_l).
// Phi and Phi' are never stored whole: row chunks of both are formed and multiplied at once
// (one GEMM per chunk), and K's action delta makes Phi's row i non-zero only on the landmarks
// of action a_i.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cstdint>
#include <vector>

#include "problem.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"

namespace rkhs::eval::internal {

/// m_b landmarks per action in proportion to the block sizes n_b (largest remainders, capped at
/// n_b, so that sum m_b = min(m, n) and m = n gives every pair).
std::vector<Eigen::Index> AllocateLandmarks(const KrrProblem& problem, Eigen::Index m);

/// Sorted positions of the landmarks, grouped by action (increasing within each action):
/// uniform without replacement, or k-means++ D^2 sampling (Arthur & Vassilvitskii 2007) in the
/// kernel's scaled coordinates; seeded std::mt19937_64, independent of the thread count.
std::vector<Eigen::Index> SelectLandmarks(const KrrProblem& problem,
                                          const kernels::Kernel& state_kernel, Eigen::Index m,
                                          LandmarkSelection selection, std::uint64_t seed);

/// The projected system in whitened coordinates (Falkon's preconditioning made exact): with
/// K_zz = L L^T per action block on the landmarks kept, Psi = Phi L^-T and alpha = L^-T w,
///   (Psi^T (Psi - gamma Psi') + lambda n I) w = Psi^T r,
/// whose condition is that of the fixed-point system, not its square.
struct NystromSystem {
  Eigen::Index selected = 0;            ///< landmarks selected (before dropping dependent ones)
  std::vector<Eigen::Index> landmarks;  ///< kept: sorted positions, grouped by action
  std::vector<Eigen::Index> offset;     ///< action b's landmarks: [offset[b], offset[b + 1])
  std::vector<Eigen::LLT<Eigen::MatrixXd>> whitening;  ///< per action: K_zz,b = L_b L_b^T
  Eigen::MatrixXd Z;                                   ///< m x d: the kept landmarks' states
  Eigen::MatrixXd M;                                   ///< m x m whitened system
  Eigen::VectorXd rhs;                                 ///< Psi^T r
  /// The most landmarks of one action.
  Eigen::Index Widest() const {
    Eigen::Index w = 0;
    for (std::size_t b = 0; b + 1 < offset.size(); ++b) w = std::max(w, offset[b + 1] - offset[b]);
    return w;
  }
};

/// Rows per feature chunk: a chunk x m block of features stays in the caches' reach (8 MiB at
/// m = 1000) while the GEMM has enough rows to run near peak.
inline constexpr Eigen::Index kNystromChunk = 1024;

/// A run of rows [begin, begin + length) of the feature passes.
struct FeatureChunk {
  Eigen::Index begin, length;
};
/// The chunks of the feature passes (at most kNystromChunk rows): none straddles an action
/// block, nor, in the sampled form, a run of equal next actions.
std::vector<FeatureChunk> FeatureChunks(const KrrProblem& problem);

/// Per-thread buffers of ChunkFeatures (widest: the most landmarks of one action; m: all).
struct FeatureScratch {
  FeatureScratch(Eigen::Index widest, Eigen::Index m, Eigen::Index d);
  Eigen::MatrixXd phi;        ///< kNystromChunk x widest: Phi of the chunk
  Eigen::MatrixXd D;          ///< kNystromChunk x m: Phi - gamma Phi' (columns of ChunkColumns)
  Eigen::MatrixXd G, next_rows;
  std::vector<Eigen::Index> live;
};
/// The landmark columns [first, first + count) ChunkFeatures filled.
struct ChunkColumns {
  Eigen::Index first, count;
};

/// The features of one chunk (action a = problem.actions[chunk.begin]) against the landmark
/// states Z (rows grouped by action: action b's are [offset[b], offset[b + 1])):
///   Phi = k(s_i, Z_a) into scratch.phi (len x m_a; the returned columns are a's without
///   with_next), and, with_next, D = [Phi on a's columns] - gamma sum_b (1 - done_i) w_ib
///   k(s'_i, Z_b) into scratch.D on the returned columns (the actions the chunk's rows touch).
/// With `whitening` both are multiplied by L_b^-T per block (Psi and Psi - gamma Psi');
/// without, raw. The expected form's rows are all formed (weights 0 included), the sampled
/// form's rows of other next actions gathered. Adds the kernel evaluations to `evaluations`.
ChunkColumns ChunkFeatures(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                           const Eigen::MatrixXd& Z, const std::vector<Eigen::Index>& offset,
                           double gamma, const FeatureChunk& chunk, bool with_next,
                           const std::vector<Eigen::LLT<Eigen::MatrixXd>>* whitening,
                           FeatureScratch& scratch, double& evaluations);

/// The landmark half of AssembleNystromSystem: from the selected landmarks (sorted positions
/// `selected`, their actions, non-decreasing, and their states, the rows of Zsel), per action the
/// whitening factor and the landmarks kept (dependent ones dropped): fills selected, landmarks,
/// offset, whitening and Z. Depends on nothing but its arguments: every rank of a distributed fit
/// computes the same. Adds the kernel evaluations to the counter.
void PrepareLandmarks(const kernels::Kernel& state_kernel, int num_actions,
                      const std::vector<Eigen::Index>& selected,
                      const std::vector<int>& selected_actions, const Eigen::MatrixXd& Zsel,
                      NystromSystem& system, double* evaluations);

/// The row half: system.M = Psi^T (Psi - gamma Psi') and system.rhs = Psi^T r over the rows of
/// `problem` (without the ridge term), on the landmarks PrepareLandmarks set. The rows are cut by
/// FeatureChunks and accumulated in a fixed number of partitions (each by one thread, in order)
/// summed in a fixed order. A distributed fit calls it on each rank's rows and sums the ranks'
/// results.
void AccumulateNystromRows(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                           double gamma, NystromSystem& system, double* evaluations);

/// Assembles NystromSystem from the selected landmarks (as from SelectLandmarks). Landmarks
/// numerically dependent on the others of their action (conditional variance below 1e-12 of
/// the largest, e.g. repeated states) are dropped. Rows are accumulated in a fixed number of
/// partitions (each by one thread, in order) summed in a fixed order: the result does not
/// depend on the thread count. Adds kernel evaluations to the counter.
void AssembleNystromSystem(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                           const std::vector<Eigen::Index>& selected, double lambda_n, double gamma,
                           NystromSystem& system, double* evaluations);

/// The nystrom solver of FixedPointKrr::Fit: for m <= options.nystrom_krylov_above a
/// partial-pivot LU of the whitened system, its condition estimate and JudgeDirectSolve
/// (kConverged, kRefusedIllConditioned or kNumericalFailure); above it GMRES on the stored
/// system (SolveKrylov's terminations; `basis` is its workspace), refused as
/// kRefusedIllConditioned when the lower bound on the condition from GMRES's Hessenberg
/// matrices exceeds max_condition; then alpha = L^-T w (coefficients on system.landmarks);
/// non-finite coefficients are replaced by 0. Fills the report's residual (of the whitened
/// system), termination, message and condition estimate (LU: 1-norm estimate; GMRES: the
/// 2-norm lower bound).
void SolveNystrom(const NystromSystem& system, const FixedPointKrr::Options& options,
                  Eigen::MatrixXd& basis, Eigen::VectorXd& alpha, SolveReport& rep);

}  // namespace rkhs::eval::internal
