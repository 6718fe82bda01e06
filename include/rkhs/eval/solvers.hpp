// rkhs/eval/solvers.hpp — the linear solvers of fixed-point KRR (rkhs/eval/fixed_point_krr.hpp),
// read-only: one row per solver, from the one table in src/eval/solvers/solver_table.cpp that
// FixedPointKrr::Fit dispatches through. Every list of solvers (the `solver` option's names,
// `rkhs demo-eval`, the tests) reads it.
//
// Every solver has one signature (src/eval/solvers/solver_table.hpp):
//   SolveReport Solve(const Problem&, Workspace&, Solution*)
// Problem: the sorted, standardized data (KrrProblem), the kernel, the options, lambda n and the
// start of the Fit (for assembly_seconds); Workspace: the buffers kept across refits (the n x n
// system, the Krylov basis, the sparse matrix and UMFPACK's symbolic analysis); Solution: the
// coefficients on the training pairs, or on the landmarks it names.
//
// Adding a solver touches: its file src/eval/solvers/<solver>.cpp (its Solve, declared in
// solver_table.hpp), a SolverType value below (and kSolverCount), its row in solver_table.cpp
// (name, description, options read, capabilities, Solve; static_asserts check the rows against
// SolverType), src/CMakeLists.txt, and its variants in the termination test (a test checks).
#pragma once

#include <cstddef>
#include <span>
#include <string_view>
#include <vector>

#include "rkhs/base/enum_names.hpp"

namespace rkhs::eval {

/// The linear solver of FixedPointKrr::Options::solver; the values are the table's rows, in
/// order (see Solvers()).
enum class SolverType { kDenseLu, kKernelGd, kGmres, kBicgstab, kSparseLu, kNystrom };
/// The number of SolverType values (rows of the solver table).
inline constexpr std::size_t kSolverCount = 6;

/// What a solver can do or needs, for its users (the option checks, `rkhs demo-eval`, tests).
struct SolverCapabilities {
  /// Direct (a factorization: iterations = 0) rather than iterative (tolerance, max_iterations).
  bool direct = false;
  /// Honours matrix_free = true (kernel rows computed on the fly, no n x n matrix).
  bool matrix_free = false;
  /// Takes preconditioner = nystrom.
  bool preconditioner = false;
  /// Takes matrix_free_precision = single (with matrix_free).
  bool single_precision = false;
  /// Needs a compactly supported state kernel (wendland) unless sparse_neighbors > 0.
  bool needs_compact_kernel = false;
  /// Solves the fixed-point system itself only in a limit (nystrom: landmarks >= n); otherwise a
  /// projection of it, with centres other than the training pairs.
  bool approximate = false;
};

/// One row of the solver table.
struct SolverInfo {
  SolverType type;
  std::string_view name;         ///< the `solver` option's value, e.g. "gmres"
  std::string_view description;  ///< one line
  /// The FixedPointKrr::Options keys it reads beyond lambda, gamma, next_action, standardize
  /// (which every solver reads), comma-separated.
  std::string_view options;
  SolverCapabilities capabilities;
};

/// Every solver, in SolverType order.
std::span<const SolverInfo> Solvers();
/// The row of `type` (an RKHS_CHECK failure for a value outside the enumeration: a bug).
const SolverInfo& SolverInfoOf(SolverType type);

/// The solvers whose capabilities satisfy `pred` (a callable on SolverCapabilities), in table
/// order: e.g. every direct solver, every solver that takes matrix_free.
template <typename Pred>
std::vector<SolverType> SolversWhere(Pred pred) {
  std::vector<SolverType> types;
  for (const SolverInfo& s : Solvers())
    if (pred(s.capabilities)) types.push_back(s.type);
  return types;
}

/// The `solver` option's names (base::ParseEnum / EnumName), taken from the table.
base::EnumTable<SolverType, kSolverCount> EnumNamesOf(SolverType);

}  // namespace rkhs::eval
