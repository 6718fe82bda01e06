// Private: the Nystrom (kernel-LSTD) projection of fixed-point KRR onto m landmarks.
//   (Phi^T (Phi - gamma Phi') + lambda n K_zz) alpha = Phi^T r,
//   Phi_il = k(w_i, z_l),  Phi'_il = (1 - done_i) sum_b w_ib k((s'_i, b), z_l).
// Phi and Phi' are never stored whole: row chunks of both are formed and multiplied at once
// (one GEMM per chunk), and K's action delta makes Phi's row i non-zero only on the landmarks
// of action a_i.
#pragma once

#include <Eigen/Dense>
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

/// The m x m matrix and right-hand side above; landmarks as from SelectLandmarks. Rows are
/// accumulated in a fixed number of partitions (each by one thread, in order) summed in a
/// fixed order: the result does not depend on the thread count. Adds kernel evaluations and
/// flops to the counters.
void AssembleNystromSystem(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                           const std::vector<Eigen::Index>& landmarks, double lambda_n,
                           double gamma, Eigen::MatrixXd& M, Eigen::VectorXd& rhs,
                           double* evaluations);

/// The nystrom solver of FixedPointKrr::Fit on the assembled m x m system M alpha = rhs: a
/// partial-pivot LU, its condition estimate and JudgeDirectSolve (kConverged,
/// kRefusedIllConditioned or kNumericalFailure); non-finite coefficients are replaced by 0.
/// Fills alpha and the report's residual (of the projected system), termination, message and
/// condition estimate.
void SolveNystrom(const Eigen::MatrixXd& M, const Eigen::VectorXd& rhs,
                  const FixedPointKrr::Options& options, Eigen::VectorXd& alpha, SolveReport& rep);

}  // namespace rkhs::eval::internal
