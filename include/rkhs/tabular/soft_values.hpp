// rkhs/tabular/soft_values.hpp — the soft (maximum-entropy, entropy weight 1) value functions and
// the soft-optimal policy of a reward on a tabular MDP (docs/design.md §6; seed 000):
//
//   Q(s, a) = r(s, a) + gamma sum_s' P(s' | s, a) V(s'),   V(s) = log sum_a exp Q(s, a),
//   pi(a | s) = exp(Q(s, a) - V(s)).
//
// Two solvers of the soft Bellman equation V = T V:
//   value-iteration   V <- T V from V = 0 (or a warm start). T is a gamma-contraction in the
//                     sup norm, so |V_{k+1} - V*| <= gamma / (1 - gamma) |V_{k+1} - V_k|: the
//                     iteration stops when |V_{k+1} - V_k|_inf <= tolerance (1 - gamma) / gamma,
//                     which guarantees |V - V*|_inf <= tolerance. ~log(tolerance) / log(gamma)
//                     sweeps of O(nnz(P)) each.
//   anderson          value iteration's sweeps with Anderson(m) mixing of the iterates
//                     (src/tabular/anderson.hpp): x_{k+1} = T x_k - dG c, c the least-squares
//                     fit of the last m residual differences. Same sweep, same stop rule on
//                     |T x_k - x_k| (it bounds |T x_k - V*| for any x_k), T x_k returned; on
//                     the gridworlds of `irl scale` several times fewer sweeps (docs/performance.md).
//   policy-iteration  soft policy iteration, Newton's method on V - T V = 0: evaluate the
//                     entropy-regularized policy exactly (V^pi = (I - gamma P_pi)^{-1}
//                     sum_a pi (r - log pi), a sparse LU solve), then pi <- softmax(r + gamma P
//                     V^pi). Quadratic convergence: 5-10 solves reach round-off, for tight
//                     tolerances and gamma near 1. Stops when gamma / (1 - gamma) |T V - V|_inf
//                     <= tolerance (then V = T V^pi has |V - V*| <= tolerance).
//                     With a tabular::OccupancySolver (large MDPs) every evaluation is a numeric
//                     UMFPACK factorization on the solver's one symbolic analysis plus a
//                     transposed solve (the occupancy solve that follows factorizes the output
//                     policy on the same analysis); without one, Eigen's SparseLU.
// Value iteration's sweep is fused (P V, the log-sum-exp and the change per state, no S A
// buffer) and threaded over fixed blocks of states with OpenMP (`threads`): every state's new
// value is computed by the same operations whatever the thread count, so the result is
// bit-identical for any `threads`. (Gauss-Seidel sweeps were tried: on the gridworlds they need
// as many sweeps as Jacobi, since the absorbing goal's error decays by exactly gamma per sweep
// in any order and flows to every state.)
// Round-off: a tolerance below what double precision can certify (|V| 1e-16, times the linear
// solve's condition number (1 + gamma) / (1 - gamma) for policy iteration) cannot be met; the
// solvers then stop where the step stops shrinking, report kConverged with the bound actually
// reached (above the tolerance) and say so in the message.
// The log-sum-exp subtracts the row maximum, so rewards of any scale neither overflow nor lose
// the policy (log pi = Q - V is kept exactly, even where pi underflows to 0).
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"
#include "rkhs/tabular/termination.hpp"

namespace rkhs::tabular {

enum class SoftValueMethod { kValueIteration, kPolicyIteration, kAnderson };

constexpr auto EnumNamesOf(SoftValueMethod) {
  return base::EnumTable<SoftValueMethod, 3>{
      "soft value method",
      {{{SoftValueMethod::kValueIteration, "value-iteration"},
        {SoftValueMethod::kPolicyIteration, "policy-iteration"},
        {SoftValueMethod::kAnderson, "anderson"}}}};
}

struct SoftValueOptions {
  /// The solver. Default value-iteration: cheap sweeps, no factorization; policy-iteration for
  /// tolerances near round-off or gamma near 1.
  SoftValueMethod method = SoftValueMethod::kValueIteration;
  /// The guaranteed sup-norm bound on |V - V*| at termination (absolute, in reward units).
  /// Default 1e-12: G(theta) then carries an error <= (1 - gamma) 1e-12, far below the 1e-8
  /// gaps the convergence studies resolve.
  double tolerance = 1e-12;
  /// Iteration cap (sweeps, or policy evaluations). Default 1000000 (value iteration at
  /// gamma = 0.999 needs ~3e4 sweeps for 1e-12).
  int max_iterations = 1000000;
  /// The sweep's blocks of states (one thread each). Fixed, not per thread: the work split, not
  /// the arithmetic, depends on the thread count.
  static constexpr int kSweepBlock = 65536;
  /// anderson: the residual differences the mixer keeps. Default 10 (at 10^6 gridworld states
  /// 20-25% fewer sweeps than 5, docs/performance.md; 2 x 10 S-vectors of memory).
  int anderson_depth = 10;
  /// value-iteration / anderson: OpenMP threads of the sweep (1: serial; results identical for
  /// any count).
  /// Default 1 (the shared machines here have 2 cores; callers opt in).
  int threads = 1;

  /// Keys method, tolerance, max_iterations, anderson_depth, threads.
  static const base::OptionSchema<SoftValueOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// What a soft value solve did.
struct SoftValueReport {
  SoftValueMethod method = SoftValueMethod::kValueIteration;
  Termination termination = Termination::kNumericalFailure;
  int iterations = 0;  ///< sweeps (value iteration) or policy evaluations (policy iteration)
  /// The guaranteed bound on |V - V*|_inf from the last step (see the file comment).
  double error_bound = 0.0;
  double seconds = 0.0;
  std::string message;
  bool converged() const { return termination == Termination::kConverged; }
  /// One line: method, termination, iterations, bound, time.
  std::string BriefReport() const;
};

/// Soft value functions and the soft-optimal policy.
struct SoftValues {
  Eigen::VectorXd v;           ///< S
  Eigen::MatrixXd q;           ///< S x A
  Eigen::MatrixXd policy;      ///< S x A, exp(Q - V); rows sum to 1
  Eigen::MatrixXd log_policy;  ///< S x A, Q - V (finite where the policy underflows)
  SoftValueReport report;
};

/// Solves the soft Bellman equation for S x A rewards. `warm_start` (S, optional) starts either
/// method there (value iteration's sweeps, policy iteration's first policy; the bound holds from
/// any start). `solver` (optional, for this mdp): policy iteration's evaluations by its UMFPACK
/// factorizations (see the file comment); value iteration ignores it. Throws rkhs::Error for
/// invalid options or rewards of the wrong shape / not finite; a cap reached is a termination
/// status.
SoftValues SolveSoftValues(const tabular::TabularMdp& mdp,
                           const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                           const SoftValueOptions& options = {},
                           const Eigen::VectorXd* warm_start = nullptr,
                           OccupancySolver* solver = nullptr);

/// |T V - V|_inf: the soft Bellman residual of V (S) for S x A rewards.
double SoftBellmanResidual(const tabular::TabularMdp& mdp,
                           const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                           const Eigen::Ref<const Eigen::VectorXd>& v);

}  // namespace rkhs::tabular
