// Private: the dense fixed-point system and the operator the iterative solvers run on, shared by
// lu, kgd, gmres and bicgstab.
#pragma once

#include <Eigen/Dense>
#include <memory>

#include "operator.hpp"
#include "problem.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval::internal {

/// Kernel evaluations of AssembleDense: K's diagonal blocks plus C (StateActionKernel::Gram
/// evaluates the matching-action blocks only, WeightedGram the full n x n state Gram).
double DenseAssemblyEvaluations(const KrrProblem& p, NextActionForm form);

/// A = K + lambda n I - gamma C in the sorted order into `system` (resized only on a change of
/// shape; throws rkhs::Error when it cannot be allocated), every entry written once, in column
/// tiles shared by the threads; the result does not depend on the thread count.
void AssembleDense(const KrrProblem& p, const kernels::StateActionKernel& kernel, double lambda_n,
                   double gamma, NextActionForm form, Eigen::MatrixXd& system);

/// The operator of kgd / gmres / bicgstab: matrix-free (options.matrix_free), or the dense
/// system assembled into ws.system (its kernel evaluations added to rep).
std::unique_ptr<LinearOperator> IterativeOperator(const Problem& problem, Workspace& ws,
                                                  SolveReport& rep);

}  // namespace rkhs::eval::internal
