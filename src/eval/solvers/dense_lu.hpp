// Private: lu — Eigen's partial-pivot LU of the dense system A = K + lambda n I - gamma C, the
// reference solver (docs/design.md §3).
#pragma once

#include <Eigen/Dense>

#include "operator.hpp"
#include "rkhs/eval/solve_report.hpp"

namespace rkhs::eval::internal {

/// Factorizes `system` in place (it holds the LU factors afterwards), estimates the condition
/// number (1 / rcond), solves for beta and judges the result (JudgeDirectSolve: kConverged,
/// kRefusedIllConditioned above max_condition, or kNumericalFailure for non-finite
/// coefficients). The residual is computed with `original`, the same system A applied another
/// way (the matrix-free operator).
void SolveDenseLu(Eigen::MatrixXd& system, const LinearOperator& original,
                  const Eigen::VectorXd& rewards, double max_condition, Eigen::VectorXd& beta,
                  SolveReport& rep);

}  // namespace rkhs::eval::internal
