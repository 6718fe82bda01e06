// lu: the dense partial-pivot LU solve, the reference of every other solver.
#include "solvers/dense_lu.hpp"

#include <limits>

#include "operator.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {
namespace {

double RelativeResidual(const LinearOperator& A, const Eigen::VectorXd& b,
                        const Eigen::VectorXd& x) {
  const double bnorm = b.norm();
  if (bnorm == 0.0) return x.norm() == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
  Eigen::VectorXd ax(b.size());
  A.Apply(x, ax);
  return (b - ax).norm() / bnorm;
}

}  // namespace

void SolveDenseLu(Eigen::MatrixXd& system, const LinearOperator& original,
                  const Eigen::VectorXd& rewards, double max_condition, Eigen::VectorXd& beta,
                  SolveReport& rep) {
  // Factored in place: no second n x n matrix to allocate, fault in and copy into.
  Eigen::PartialPivLU<Eigen::Ref<Eigen::MatrixXd>> lu(system);
  const double rcond = lu.rcond();
  rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
  beta = lu.solve(rewards);
  rep.relative_residual = RelativeResidual(original, rewards, beta);
  JudgeDirectSolve(beta, max_condition, rep);
}

}  // namespace rkhs::eval::internal
