// rkhs/kernel_expansion.hpp — a function on (state, action) pairs as a finite kernel expansion
//
//   f(s, a) = sum_j c_j k((T(s), a), (z_j, b_j))
//
// where T is a fixed standardization of raw states and (z_j, b_j) are centres in standardized
// coordinates. Q_hat of a fixed-point KRR fit (rkhs::eval) and each term of a policy's logits
// (rkhs::policy) are kernel expansions.
#pragma once

#include <Eigen/Dense>

#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::kernels {

struct KernelExpansion {
  kernels::StateActionKernel kernel;
  kernels::Standardizer standardizer;  ///< T: applied to raw states before the kernel
  Eigen::MatrixXd centers;             ///< m x d, z_j (already standardized)
  Eigen::VectorXi center_actions;      ///< m, b_j
  Eigen::VectorXd coefficients;        ///< m, c_j

  Eigen::Index size() const { return centers.rows(); }

  /// F(i, a) = f(states_i, a) for every action: n x A. Raw (unstandardized) states. Evaluated
  /// in row chunks (no n x m temporary beyond one chunk), threaded over chunks.
  Eigen::MatrixXd EvaluateAllActions(const Eigen::Ref<const Eigen::MatrixXd>& states) const;
  /// f(states_i, actions_i): n.
  Eigen::VectorXd Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& states,
                           const Eigen::Ref<const Eigen::VectorXi>& actions) const;
  /// ||f||_H^2 = c^T K_zz c (the RKHS norm of the expansion, squared).
  double RkhsNormSquared() const;
};

}  // namespace rkhs::kernels
