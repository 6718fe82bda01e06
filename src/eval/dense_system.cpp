// The dense fixed-point system A = K + lambda n I - gamma C (lu, and kgd / gmres / bicgstab
// without matrix_free), assembled in one fused pass, and the operator of the iterative solvers.
#include "dense_system.hpp"

#include <algorithm>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/memory.hpp"
#include "rkhs/base/threads.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double DenseAssemblyEvaluations(const KrrProblem& p, NextActionForm form) {
  double e = KernelEvaluationsOfK(p);
  if (form == NextActionForm::kExpected) return e + static_cast<double>(p.n) * p.n;
  for (Eigen::Index i = 0; i < p.n; ++i) e += static_cast<double>(p.BlockSize(p.next_actions[i]));
  return e;
}

namespace {

// Resizes only on a change of shape: the pages of a reused buffer are already mapped, and first
// writes to fresh memory are slow on these machines (docs/design.md §3).
void EnsureSize(Eigen::MatrixXd& m, Eigen::Index rows, Eigen::Index cols) {
  if (m.rows() == rows && m.cols() == cols) return;
  try {
    m.resize(rows, cols);
  } catch (const std::bad_alloc&) {
    throw Error("fixed-point KRR: cannot allocate a " + std::to_string(rows) + " x " +
                std::to_string(cols) + " dense matrix (" +
                Sci(8.0 * static_cast<double>(rows) * static_cast<double>(cols)) +
                " bytes); use matrix_free, sparse-lu or nystrom for this n");
  }
}

// The fused assembly's unit of work: a column tile of kAssemblyColumns columns inside one action
// block, filled kAssemblyRows rows at a time through a small tile that stays in L2.
constexpr Eigen::Index kAssemblyColumns = 64;
constexpr Eigen::Index kAssemblyRows = 256;

// Row ranges [first, second) outside which C's column block b is zero: every row in the expected
// form (w_ib = (1 - done_i) pi(b | s'_i)), the runs of a'_i = b in the sampled form (contiguous
// within each action block: BuildProblem sorts by (a_i, a'_i)).
std::vector<std::pair<Eigen::Index, Eigen::Index>> RowsOfC(const KrrProblem& p, int b,
                                                           NextActionForm form) {
  std::vector<std::pair<Eigen::Index, Eigen::Index>> runs;
  if (form == NextActionForm::kExpected) {
    runs.emplace_back(0, p.n);
    return runs;
  }
  for (Eigen::Index i = 0; i < p.n;) {
    if (p.next_actions[i] != b) {
      ++i;
      continue;
    }
    const Eigen::Index first = i;
    while (i < p.n && p.next_actions[i] == b) ++i;
    runs.emplace_back(first, i);
  }
  return runs;
}

}  // namespace

// A = K + lambda n I - gamma C in the sorted order, every entry written once:
//   A(i, j) = [a_i = b] k(s_i, s_j) - gamma (w_ib k(s'_i, s_j)),   b = a_j,
// then lambda n added on the diagonal. The work is split into column tiles (kAssemblyColumns
// columns of one action block b), each computed by one thread from kernel tiles in L2 and
// written straight into its columns: no second n x n pass, and the first touch of a fresh
// matrix's pages is shared by the threads. Every entry is a function of its own data, so the
// result does not depend on the thread count.
void AssembleDense(const KrrProblem& p, const kernels::StateActionKernel& kernel, double lambda_n,
                   double gamma, NextActionForm form, Eigen::MatrixXd& system) {
  const Eigen::Index n = p.n;
  const bool fresh = system.rows() != n || system.cols() != n;
  EnsureSize(system, n, n);
  if (fresh)
    base::AdviseHugePages(
        system.data(), sizeof(double) * static_cast<std::size_t>(n) * static_cast<std::size_t>(n));
  const kernels::Kernel& k = kernel.state_kernel();
  const int A = p.num_actions;
  struct ColumnTile {
    int b;
    Eigen::Index c0, w;
  };
  std::vector<ColumnTile> tiles;
  std::vector<std::vector<std::pair<Eigen::Index, Eigen::Index>>> c_rows(A);
  for (int b = 0; b < A; ++b) {
    c_rows[b] = RowsOfC(p, b, form);
    for (Eigen::Index c = 0; c < p.BlockSize(b); c += kAssemblyColumns)
      tiles.push_back({b, p.BlockBegin(b) + c, std::min(kAssemblyColumns, p.BlockSize(b) - c)});
  }
  const Eigen::Index num_tiles = static_cast<Eigen::Index>(tiles.size());
#pragma omp parallel num_threads(base::Threads()) if (n >= 1024)
  {
    Eigen::MatrixXd ktile(kAssemblyRows, kAssemblyColumns);
    Eigen::MatrixXd ctile(kAssemblyRows, kAssemblyColumns);
#pragma omp for schedule(static)
    for (Eigen::Index t = 0; t < num_tiles; ++t) {
      const ColumnTile& tile = tiles[t];
      const int b = tile.b;
      const auto centres = p.states.middleRows(tile.c0, tile.w);
      auto out = system.middleCols(tile.c0, tile.w);
      const Eigen::Index k_begin = p.BlockBegin(b), k_end = k_begin + p.BlockSize(b);
      // Rows outside C's runs and outside block b are zero.
      Eigen::Index zero_from = 0;
      auto zero_until = [&](Eigen::Index row) {
        if (row > zero_from) out.middleRows(zero_from, row - zero_from).setZero();
      };
      auto fill = [&](Eigen::Index r0, Eigen::Index len, bool with_c) {
        // Rows [r0, r0 + len): C's part if with_c, plus K's part on the rows of block b.
        const Eigen::Index kr0 = std::max(r0, k_begin), kr1 = std::min(r0 + len, k_end);
        if (with_c) {
          auto g = ctile.topLeftCorner(len, tile.w);
          k.Gram(p.next_states.middleRows(r0, len), centres, g);
          const auto w = p.next_weights.col(b).segment(r0, len);
          auto o = out.middleRows(r0, len);
          for (Eigen::Index j = 0; j < tile.w; ++j) o.col(j) = -gamma * (g.col(j).cwiseProduct(w));
        } else {
          out.middleRows(r0, len).setZero();
        }
        if (kr1 > kr0) {
          auto g = ktile.topLeftCorner(kr1 - kr0, tile.w);
          k.Gram(p.states.middleRows(kr0, kr1 - kr0), centres, g);
          out.middleRows(kr0, kr1 - kr0) += g;
        }
      };
      // Walk the rows in order: C's runs, and block b's rows between them.
      for (const auto& [first, last] : c_rows[b]) {
        // K rows of block b before this run that no run covers.
        const Eigen::Index kr0 = std::max(zero_from, k_begin), kr1 = std::min(first, k_end);
        if (kr1 > kr0) {
          zero_until(kr0);
          for (Eigen::Index r = kr0; r < kr1; r += kAssemblyRows)
            fill(r, std::min(kAssemblyRows, kr1 - r), false);
          zero_from = kr1;
        }
        zero_until(first);
        for (Eigen::Index r = first; r < last; r += kAssemblyRows)
          fill(r, std::min(kAssemblyRows, last - r), true);
        zero_from = last;
      }
      const Eigen::Index kr0 = std::max(zero_from, k_begin);
      if (k_end > kr0) {
        zero_until(kr0);
        for (Eigen::Index r = kr0; r < k_end; r += kAssemblyRows)
          fill(r, std::min(kAssemblyRows, k_end - r), false);
        zero_from = k_end;
      }
      zero_until(n);
    }
  }
  system.diagonal().array() += lambda_n;
}

std::unique_ptr<LinearOperator> IterativeOperator(const Problem& problem, Workspace& ws,
                                                  SolveReport& rep) {
  const KrrProblem& p = problem.krr;
  const FixedPointKrr::Options& o = problem.options;
  if (o.matrix_free)
    return std::make_unique<MatrixFreeOperator>(p, problem.kernel.state_kernel(), problem.lambda_n,
                                                o.gamma, MatrixFreeOperator::kDouble,
                                                problem.comm);
  AssembleDense(p, problem.kernel, problem.lambda_n, o.gamma, o.next_action, ws.system);
  rep.kernel_evaluations += DenseAssemblyEvaluations(p, o.next_action);
  return std::make_unique<DenseOperator>(ws.system);
}

}  // namespace rkhs::eval::internal
