// Private: the fixed-point KRR data, validated, standardized and sorted by action so that the
// state-action Gram K is block-diagonal (one block per action) in the sorted order.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"
#include "rkhs/base/transitions.hpp"

namespace rkhs::eval::internal {

/// The rows of C that are non-zero against the centres of one action b:
///   C(rows[k], block b) = weights[k] * k_S(next_states.row(k), Z_b).
struct NextActionTerm {
  std::vector<Eigen::Index> rows;  ///< sorted positions i with (1 - done_i) w_ib != 0, increasing
  Eigen::VectorXd weights;         ///< (1 - done_i) w_ib for those rows
  Eigen::MatrixXd next_states;     ///< |rows| x d: the standardized s'_i of those rows
};

/// Every quantity is in the sorted order (position k holds original transition order[k]).
struct KrrProblem {
  Eigen::Index n = 0;
  Eigen::Index d = 0;
  int num_actions = 1;
  std::vector<Eigen::Index> order;        ///< order[k] = original index of sorted position k
  std::vector<Eigen::Index> block_start;  ///< size A + 1: action a owns [block_start[a], [a+1])
  kernels::Standardizer standardizer;     ///< T, fitted on the training states (or identity)
  Eigen::MatrixXd states;                 ///< n x d standardized s_i: the centres
  Eigen::VectorXi actions;                ///< n, a_i (non-decreasing)
  Eigen::VectorXd rewards;                ///< n, r_i
  Eigen::MatrixXd next_states;            ///< n x d standardized s'_i
  Eigen::VectorXi next_actions;           ///< n, a'_i (sampled form; empty otherwise)
  Eigen::MatrixXd next_weights;           ///< n x A: (1 - done_i) w_ib (one-hot or pi)
  std::vector<NextActionTerm> terms;      ///< one per action b

  Eigen::Index BlockBegin(int a) const { return block_start[a]; }
  Eigen::Index BlockSize(int a) const { return block_start[a + 1] - block_start[a]; }
  /// Standardized states of action block a.
  auto Block(int a) const { return states.middleRows(BlockBegin(a), BlockSize(a)); }
  /// Entries of a sorted-order vector back in the original order.
  Eigen::VectorXd ToOriginalOrder(const Eigen::VectorXd& sorted) const;
};

/// Validates `data` for `kernel` and `form` (throws rkhs::Error naming the field) and builds the
/// sorted problem. O(n (d + A)) time and memory. `fitted`: the standardizer to use instead of
/// fitting one on `data` (one rank's rows of a distributed fit, standardized as the whole data
/// set; such a shard may be empty: its n = 0 problem then checks the kernel only).
KrrProblem BuildProblem(const base::Transitions& data, const kernels::StateActionKernel& kernel,
                        NextActionForm form, bool standardize,
                        const kernels::Standardizer* fitted = nullptr);

/// The report a fit starts from: empty but for the solver's name and the message that stays
/// when the fit throws.
SolveReport FreshReport(SolverType solver);

/// Values that overflow inside the system are refused by name (rkhs::Error), where they would
/// otherwise surface as a "singular system" that no lambda cures. RequireFiniteShift: lambda n
/// (n = the whole data set's size) must be finite.
void RequireFiniteShift(double lambda, Eigen::Index n);
/// The largest |entry| of the problem's scaled states and next states (s / bandwidth); 0 for an
/// empty problem.
double ScaledReach(const kernels::Kernel& state_kernel, const KrrProblem& p);
/// The squared distances of points of dimension d whose scaled entries are at most `reach` must
/// be finite (else the error names the bandwidth).
void RequireFiniteDistances(const kernels::Kernel& state_kernel, double reach, Eigen::Index d);

/// Kernel evaluations of one product with K (sum_a n_a^2) and with C (sum_b |rows_b| n_b).
double KernelEvaluationsOfK(const KrrProblem& p);
double KernelEvaluationsOfC(const KrrProblem& p);

}  // namespace rkhs::eval::internal
