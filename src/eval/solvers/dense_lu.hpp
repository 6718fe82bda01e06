// Private: lu — Eigen's partial-pivot LU of the dense system A = K + lambda n I - gamma C, the
// reference solver (DESIGN.md section 3).
#pragma once

#include <Eigen/Dense>

#include "rkhs/eval/solve_report.hpp"

namespace rkhs::eval::internal {

/// Factorizes `system` into `lu` (whose storage a previous Fit of the same n left allocated),
/// estimates the condition number (1 / rcond), solves for beta and judges the result
/// (JudgeDirectSolve: kConverged, kRefusedIllConditioned above max_condition, or
/// kNumericalFailure for non-finite coefficients). The residual is recomputed with the stored
/// matrix.
void SolveDenseLu(const Eigen::MatrixXd& system, const Eigen::VectorXd& rewards,
                  double max_condition, Eigen::PartialPivLU<Eigen::MatrixXd>& lu,
                  Eigen::VectorXd& beta, SolveReport& rep);

}  // namespace rkhs::eval::internal
