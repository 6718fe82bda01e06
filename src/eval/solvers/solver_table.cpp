// The table of fixed-point KRR solvers: one row per solver, in SolverType order. The `solver`
// option's names, FixedPointKrr::Fit's dispatch, the option checks and every list of solvers
// (`rkhs demo-eval`, the tests) read it. Adding a solver: its Solve (solver_table.hpp), a
// SolverType value, one row here.
#include "solvers/solver_table.hpp"

#include <array>

#include "rkhs/base/error.hpp"
#include "solvers/sparse_lu.hpp"

namespace rkhs::eval {
namespace internal {
namespace {

using Caps = SolverCapabilities;

// {type, name, description, options read, capabilities, Solve}. Capabilities:
// {direct, matrix_free, preconditioner, single_precision, needs_compact_kernel, approximate}.
constexpr SolverEntry kSolverTable[] = {
    {{SolverType::kDenseLu, "lu",
      "Eigen partial-pivot LU of the dense n x n system (the reference)", "max_condition",
      Caps{true, false, false, false, false, false}},
     &SolveLuProblem},
    {{SolverType::kKernelGd, "kgd",
      "kernel gradient descent (batch kernel TD), after an Arnoldi spectral-radius check",
      "tolerance, max_iterations, eta, kgd_auto_eta, kgd_arnoldi_steps, matrix_free",
      Caps{false, true, false, false, false, false}},
     &SolveKgdProblem},
    {{SolverType::kGmres, "gmres", "restarted GMRES on the dense or matrix-free system",
      "tolerance, max_iterations, gmres_restart, matrix_free, matrix_free_precision, "
      "preconditioner, landmarks, landmark_selection, seed",
      Caps{false, true, true, true, false, false}},
     &SolveGmresProblem},
    {{SolverType::kBicgstab, "bicgstab", "BiCGSTAB on the dense or matrix-free system",
      "tolerance, max_iterations, matrix_free, matrix_free_precision, "
      "preconditioner, landmarks, landmark_selection, seed",
      Caps{false, true, true, true, false, false}},
     &SolveBicgstabProblem},
    {{SolverType::kSparseLu, "sparse-lu",
      "UMFPACK LU of the sparse system (compact kernel, or k-nearest-neighbour sparsified)",
      "sparse_neighbors, max_condition", Caps{true, false, false, false, true, false}},
     &SolveSparseLuProblem},
    {{SolverType::kNystrom, "nystrom",
      "the system projected onto m landmarks (kernel LSTD), by LU or GMRES",
      "landmarks, landmark_selection, seed, nystrom_krylov_above, max_condition, tolerance, "
      "max_iterations, gmres_restart",
      Caps{true, false, false, false, false, true}},
     &SolveNystromProblem},
};

static_assert(std::size(kSolverTable) == kSolverCount, "one row per SolverType value");
constexpr bool RowsInEnumOrder() {
  for (std::size_t i = 0; i < std::size(kSolverTable); ++i)
    if (static_cast<std::size_t>(kSolverTable[i].info.type) != i) return false;
  return true;
}
static_assert(RowsInEnumOrder(), "row i must be SolverType value i");

// The public rows, copied once.
const std::array<SolverInfo, kSolverCount>& PublicRows() {
  static const std::array<SolverInfo, kSolverCount> rows = [] {
    std::array<SolverInfo, kSolverCount> r{};
    for (std::size_t i = 0; i < kSolverCount; ++i) r[i] = kSolverTable[i].info;
    return r;
  }();
  return rows;
}

}  // namespace

const SolverEntry& SolverEntryOf(SolverType type) {
  const auto i = static_cast<std::size_t>(type);
  RKHS_CHECK(i < kSolverCount, "SolverType value outside the solver table");
  return kSolverTable[i];
}

Workspace::Workspace() = default;
Workspace::~Workspace() = default;

}  // namespace internal

std::span<const SolverInfo> Solvers() { return internal::PublicRows(); }

const SolverInfo& SolverInfoOf(SolverType type) {
  internal::SolverEntryOf(type);  // checks the range
  return internal::PublicRows()[static_cast<std::size_t>(type)];  // the row Solvers() holds
}

base::EnumTable<SolverType, kSolverCount> EnumNamesOf(SolverType) {
  base::EnumTable<SolverType, kSolverCount> table{"solver", {}};
  for (std::size_t i = 0; i < kSolverCount; ++i)
    table.entries[i] = {internal::kSolverTable[i].info.type, internal::kSolverTable[i].info.name};
  return table;
}

}  // namespace rkhs::eval
