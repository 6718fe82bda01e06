// rkhs/state_action_kernel.hpp — the product kernel on (state, discrete action) pairs.
//
//   k((s, a), (s', a')) = k_S(s, s') * [a == a']                           (docs/design.md §2)
//
// Its Gram matrix is block-diagonal once samples are grouped by action, so assembly computes
// only the matching-action blocks (half the work for two actions, 1/A in general).
#pragma once

#include <Eigen/Dense>

#include "rkhs/kernels/kernels.hpp"

namespace rkhs::kernels {

class StateActionKernel {
 public:
  StateActionKernel() = default;
  /// Throws rkhs::Error if num_actions < 1.
  StateActionKernel(Kernel state_kernel, int num_actions);

  const Kernel& state_kernel() const { return state_kernel_; }
  int num_actions() const { return num_actions_; }

  double operator()(const Eigen::Ref<const Eigen::VectorXd>& s, int a,
                    const Eigen::Ref<const Eigen::VectorXd>& t, int b) const;

  /// G(i, j) = k_S(S_i, T_j) [a_i == b_j]. G must be S.rows() x T.rows(); fully overwritten.
  /// Only the matching-action blocks are evaluated. Actions must lie in [0, num_actions).
  void Gram(const Eigen::Ref<const Eigen::MatrixXd>& S, const Eigen::Ref<const Eigen::VectorXi>& a,
            const Eigen::Ref<const Eigen::MatrixXd>& T, const Eigen::Ref<const Eigen::VectorXi>& b,
            Eigen::Ref<Eigen::MatrixXd> G) const;

  /// G(i, j) = W(i, b_j) k_S(S_i, T_j): the expected-next-action Gram with W(i, a) = pi(a | S_i)
  /// (W is S.rows() x num_actions). One full GEMM-based state Gram, then a column scaling.
  void WeightedGram(const Eigen::Ref<const Eigen::MatrixXd>& S,
                    const Eigen::Ref<const Eigen::MatrixXd>& W,
                    const Eigen::Ref<const Eigen::MatrixXd>& T,
                    const Eigen::Ref<const Eigen::VectorXi>& b, Eigen::Ref<Eigen::MatrixXd> G) const;

 private:
  void CheckActions(const Eigen::Ref<const Eigen::VectorXi>& a, const char* field) const;
  Kernel state_kernel_;
  int num_actions_ = 1;
};

}  // namespace rkhs::kernels
