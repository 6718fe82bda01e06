// lu: the dense partial-pivot LU solve, the reference of every other solver.
#include "solvers/dense_lu.hpp"

#include <limits>
#include <optional>

#include "rkhs/base/threads.hpp"

#include "dense_system.hpp"
#include "operator.hpp"
#include "solvers/solver_common.hpp"
#include "solvers/solver_table.hpp"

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
  // Factored in place: no second n x n matrix to allocate, fault in and copy into. Eigen's
  // blocked LU threads its products over the calling thread's OpenMP count (base/threads.hpp).
  // Break-even of the second thread for the whole fit (bench/thread_break_even.py, rkhs.fit_q
  // solver lu, median of 7 alternating calls, 2026-12-24 13:01 UTC, load 3.3 with another job
  // holding one of the 2 cores): n = 100 1.07x; from n = 200 two threads were 7-70x slower
  // than one (0.38 ms vs 27.6 ms at 200, 51.5 vs 378 ms at 1600): every barrier of a product
  // waits for a thread that shares its core with the other job. With a core taken, one thread.
  // So systems below kDenseLuSerialBelow unknowns (the Gram's one-tile rule, 256) factor on one
  // thread whatever the setting: the most a second thread gained there was 1.07x (n = 100),
  // and from n = 200 on a shared core it cost 7-70x. Larger ones use the caller's count.
  constexpr Eigen::Index kDenseLuSerialBelow = 256;
  std::optional<base::ThreadsOverride> serial;
  if (system.rows() < kDenseLuSerialBelow) serial.emplace(1);
  Eigen::PartialPivLU<Eigen::Ref<Eigen::MatrixXd>> lu(system);
  const double rcond = lu.rcond();
  rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
  beta = lu.solve(rewards);
  rep.relative_residual = RelativeResidual(original, rewards, beta);
  JudgeDirectSolve(beta, max_condition, rep);
}

SolveReport SolveLuProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  const KrrProblem& p = problem.krr;
  const FixedPointKrr::Options& o = problem.options;
  SolveReport rep;
  AssembleDense(p, problem.kernel, problem.lambda_n, o.gamma, o.next_action, ws.system);
  rep.kernel_evaluations = DenseAssemblyEvaluations(p, o.next_action);
  rep.assembly_seconds = SecondsSince(problem.start);
  // `system` is factored in place; the residual is checked against the system applied
  // matrix-free from the kernel (an independent path to the same A).
  const MatrixFreeOperator original(p, problem.kernel.state_kernel(), problem.lambda_n, o.gamma);
  SolveDenseLu(ws.system, original, p.rewards, o.max_condition, solution->coefficients, rep);
  return rep;
}

}  // namespace rkhs::eval::internal
