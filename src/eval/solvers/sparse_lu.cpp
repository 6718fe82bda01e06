// sparse-lu: neighbour search, sparse assembly of the fixed-point system, UMFPACK solve.
#include "solvers/sparse_lu.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"
#include "solvers/solver_common.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval::internal {
namespace {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Entry = std::pair<Eigen::Index, double>;

// Rows assembled per parallel task (fixed, so the result does not depend on the thread count).
constexpr Eigen::Index kSparseRowChunk = 512;
// Largest number of cells along one grid axis (keys of 4 axes fit in 64 bits).
constexpr double kMaxCellsPerAxis = 32768.0;

double SquaredDistance(const double* a, const double* b, Eigen::Index d) {
  double s = 0.0;
  for (Eigen::Index k = 0; k < d; ++k) {
    const double t = a[k] - b[k];
    s += t * t;
  }
  return s;
}

bool EntryLess(const Entry& a, const Entry& b) {
  return a.second < b.second || (a.second == b.second && a.first < b.first);
}

// Cell size for k-nearest-neighbour queries: about k points per occupied cell on average
// over the bounding box of the (up to 4) widest axes.
double CellForNeighbors(const RowMajorMatrix& pts, int k) {
  const Eigen::Index m = pts.rows();
  if (m == 0) return 1.0;
  Eigen::VectorXd ext = (pts.colwise().maxCoeff() - pts.colwise().minCoeff()).transpose();
  std::sort(ext.data(), ext.data() + ext.size(), std::greater<double>());
  double volume = 1.0;
  int dims = 0;
  for (Eigen::Index j = 0; j < ext.size() && dims < NeighborGrid::kMaxGridDims; ++j) {
    if (!(ext[j] > 0.0)) break;
    volume *= ext[j];
    ++dims;
  }
  if (dims == 0) return 1.0;
  const double cells = std::max(1.0, static_cast<double>(m) / std::max(1, k));
  return std::pow(volume / cells, 1.0 / dims);
}

}  // namespace

NeighborGrid::NeighborGrid(const Eigen::Ref<const Eigen::MatrixXd>& points, double cell)
    : dim_(points.cols()), cell_(cell) {
  RKHS_CHECK(cell > 0.0 && std::isfinite(cell), "grid cell size must be positive");
  const Eigen::Index m = points.rows();
  if (m == 0) {
    cell_begin_.push_back(0);
    return;
  }
  // Grid axes: the (up to 4) coordinates of largest extent.
  const Eigen::RowVectorXd lo = points.colwise().minCoeff();
  const Eigen::RowVectorXd hi = points.colwise().maxCoeff();
  std::vector<int> axes(dim_);
  std::iota(axes.begin(), axes.end(), 0);
  std::stable_sort(axes.begin(), axes.end(),
                   [&](int a, int b) { return hi[a] - lo[a] > hi[b] - lo[b]; });
  double widest = 0.0;
  for (int k = 0; k < static_cast<int>(dim_) && grid_dims_ < kMaxGridDims; ++k) {
    const double e = hi[axes[k]] - lo[axes[k]];
    if (!(e > 0.0)) break;
    axis_[grid_dims_++] = axes[k];
    widest = std::max(widest, e);
  }
  cell_ = std::max(cell_, widest / (kMaxCellsPerAxis - 1.0));
  for (int g = 0; g < grid_dims_; ++g) {
    origin_[g] = lo[axis_[g]];
    extent_[g] = static_cast<long long>(std::floor((hi[axis_[g]] - origin_[g]) / cell_)) + 1;
  }
  // Sort the points by cell key (ties by index) and record the occupied cells.
  std::vector<long long> keys(m);
  std::vector<double> row(dim_);
  long long c[kMaxGridDims];
  for (Eigen::Index i = 0; i < m; ++i) {
    for (Eigen::Index k = 0; k < dim_; ++k) row[k] = points(i, k);
    CellOf(row.data(), c);
    keys[i] = KeyOf(c);
  }
  index_.resize(m);
  std::iota(index_.begin(), index_.end(), Eigen::Index{0});
  std::stable_sort(index_.begin(), index_.end(),
                   [&](Eigen::Index a, Eigen::Index b) { return keys[a] < keys[b]; });
  coords_.resize(m * dim_);
  for (Eigen::Index s = 0; s < m; ++s) {
    for (Eigen::Index k = 0; k < dim_; ++k) coords_[s * dim_ + k] = points(index_[s], k);
    const long long key = keys[index_[s]];
    if (cell_keys_.empty() || cell_keys_.back() != key) {
      cell_keys_.push_back(key);
      cell_begin_.push_back(s);
    }
  }
  cell_begin_.push_back(m);
}

void NeighborGrid::CellOf(const double* q, long long* cell) const {
  for (int g = 0; g < grid_dims_; ++g) {
    double t = std::floor((q[axis_[g]] - origin_[g]) / cell_);
    t = std::clamp(t, -1e12, 1e12);  // far-away queries: no overflow in the cast
    cell[g] = static_cast<long long>(t);
  }
}

long long NeighborGrid::KeyOf(const long long* cell) const {
  long long key = 0;
  for (int g = 0; g < grid_dims_; ++g) key = key * extent_[g] + cell[g];
  return key;
}

template <typename Visit>
void NeighborGrid::VisitCell(const long long* cell, Visit&& visit) const {
  for (int g = 0; g < grid_dims_; ++g)
    if (cell[g] < 0 || cell[g] >= extent_[g]) return;
  const long long key = KeyOf(cell);
  const auto it = std::lower_bound(cell_keys_.begin(), cell_keys_.end(), key);
  if (it == cell_keys_.end() || *it != key) return;
  const std::size_t c = static_cast<std::size_t>(it - cell_keys_.begin());
  visit(cell_begin_[c], cell_begin_[c + 1]);
}

void NeighborGrid::Within(const double* q, double radius, std::vector<Entry>& out) const {
  if (size() == 0) return;
  RKHS_CHECK(radius <= cell_ * (1.0 + 1e-12), "radius query larger than the grid cell");
  const double r2 = radius * radius;
  const std::size_t first = out.size();
  long long centre[kMaxGridDims], c[kMaxGridDims];
  CellOf(q, centre);
  int offset[kMaxGridDims] = {-1, -1, -1, -1};
  while (true) {
    for (int g = 0; g < grid_dims_; ++g) c[g] = centre[g] + offset[g];
    VisitCell(c, [&](Eigen::Index b, Eigen::Index e) {
      for (Eigen::Index s = b; s < e; ++s) {
        const double d2 = SquaredDistance(q, &coords_[s * dim_], dim_);
        if (d2 < r2) out.emplace_back(index_[s], d2);
      }
    });
    int g = 0;
    while (g < grid_dims_ && offset[g] == 1) offset[g++] = -1;
    if (g == grid_dims_) break;
    ++offset[g];
  }
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(first), out.end(),
            [](const Entry& a, const Entry& b) { return a.first < b.first; });
}

void NeighborGrid::Nearest(const double* q, int k, std::vector<Entry>& out) const {
  out.clear();
  k = static_cast<int>(std::min<Eigen::Index>(k, size()));
  if (k <= 0) return;
  long long centre[kMaxGridDims], c[kMaxGridDims];
  CellOf(q, centre);
  long long rho_max = 0;
  for (int g = 0; g < grid_dims_; ++g)
    rho_max = std::max({rho_max, std::llabs(centre[g]), std::llabs(centre[g] - (extent_[g] - 1))});
  // out is a max-heap on (distance, index) of the k best so far.
  auto consider = [&](Eigen::Index b, Eigen::Index e) {
    for (Eigen::Index s = b; s < e; ++s) {
      const Entry cand(index_[s], SquaredDistance(q, &coords_[s * dim_], dim_));
      if (static_cast<int>(out.size()) < k) {
        out.push_back(cand);
        std::push_heap(out.begin(), out.end(), EntryLess);
      } else if (EntryLess(cand, out.front())) {
        std::pop_heap(out.begin(), out.end(), EntryLess);
        out.back() = cand;
        std::push_heap(out.begin(), out.end(), EntryLess);
      }
    }
  };
  for (long long rho = 0; rho <= rho_max; ++rho) {
    // Cells at Chebyshev distance exactly rho from the query's cell.
    long long offset[kMaxGridDims];
    for (int g = 0; g < grid_dims_; ++g) offset[g] = -rho;
    while (true) {
      bool on_ring = grid_dims_ == 0;
      for (int g = 0; g < grid_dims_; ++g) on_ring = on_ring || std::llabs(offset[g]) == rho;
      if (on_ring) {
        for (int g = 0; g < grid_dims_; ++g) c[g] = centre[g] + offset[g];
        VisitCell(c, consider);
      }
      int g = 0;
      while (g < grid_dims_ && offset[g] == rho) offset[g++] = -rho;
      if (g >= grid_dims_) break;
      ++offset[g];
    }
    // Points in rings beyond rho are at least rho cells away along some grid axis.
    const double bound = static_cast<double>(rho) * cell_;
    if (static_cast<int>(out.size()) == k && out.front().second <= bound * bound) break;
  }
  std::sort_heap(out.begin(), out.end(), EntryLess);
}

void AssembleSparseSystem(const KrrProblem& p, const kernels::Kernel& kernel, double shift,
                          double gamma, int neighbors, Eigen::SparseMatrix<double>& out,
                          double* evaluations) {
  const int A = p.num_actions;
  const Eigen::Index n = p.n, d = p.d;
  const bool compact = neighbors == 0;
  RKHS_CHECK(!compact || kernel.HasCompactSupport(), "radius search needs compact support");
  const bool radial = kernel.IsDistanceKernel();
  const int dim = static_cast<int>(d);

  // Scaled centres of every action block (row-major for the distance loops) and their grids.
  const RowMajorMatrix scaled_states = kernel.Scaled(p.states);
  const RowMajorMatrix scaled_next = kernel.Scaled(p.next_states);
  std::vector<NeighborGrid> grids;
  grids.reserve(A);
  for (int a = 0; a < A; ++a) {
    const RowMajorMatrix block = scaled_states.middleRows(p.BlockBegin(a), p.BlockSize(a));
    const double cell = compact ? 1.0 : CellForNeighbors(block, neighbors);
    grids.emplace_back(block, cell);
  }
  auto value = [&](const Eigen::Index i, bool next, Eigen::Index j, double d2) {
    if (radial) return kernel.Profile(std::sqrt(d2), dim);
    const auto x = next ? p.next_states.row(i) : p.states.row(i);
    return kernel(x.transpose(), p.states.row(j).transpose());
  };

  const Eigen::Index num_chunks = (n + kSparseRowChunk - 1) / kSparseRowChunk;
  std::vector<std::vector<int>> chunk_counts(num_chunks);
  std::vector<std::vector<Entry>> chunk_entries(num_chunks);
  double total_evaluations = 0.0;
#pragma omp parallel num_threads(base::Threads()) reduction(+ : total_evaluations)
  {
    std::vector<Entry> found, row;
#pragma omp for schedule(static)
    for (Eigen::Index c = 0; c < num_chunks; ++c) {
      const Eigen::Index r0 = c * kSparseRowChunk;
      const Eigen::Index r1 = std::min(n, r0 + kSparseRowChunk);
      auto& counts = chunk_counts[c];
      auto& entries = chunk_entries[c];
      for (Eigen::Index i = r0; i < r1; ++i) {
        row.clear();
        // K: centres of the own action block.
        const int a = p.actions[i];
        const Eigen::Index begin_a = p.BlockBegin(a);
        found.clear();
        if (compact) {
          grids[a].Within(&scaled_states(i, 0), 1.0, found);
        } else {
          grids[a].Nearest(&scaled_states(i, 0), neighbors, found);
          const Eigen::Index local = i - begin_a;
          const bool has_diagonal = std::any_of(found.begin(), found.end(),
                                                [&](const Entry& e) { return e.first == local; });
          if (!has_diagonal) found.back() = Entry(local, 0.0);
        }
        for (const Entry& e : found) {
          const Eigen::Index j = begin_a + e.first;
          row.emplace_back(j, value(i, false, j, e.second) + (j == i ? shift : 0.0));
        }
        total_evaluations += static_cast<double>(found.size());
        // C: centres of every next action with a non-zero weight.
        for (int b = 0; b < A; ++b) {
          const double w = p.next_weights(i, b);
          if (w == 0.0 || p.BlockSize(b) == 0) continue;
          found.clear();
          if (compact)
            grids[b].Within(&scaled_next(i, 0), 1.0, found);
          else
            grids[b].Nearest(&scaled_next(i, 0), neighbors, found);
          for (const Entry& e : found) {
            const Eigen::Index j = p.BlockBegin(b) + e.first;
            row.emplace_back(j, -gamma * w * value(i, true, j, e.second));
          }
          total_evaluations += static_cast<double>(found.size());
        }
        // Sort by column and merge duplicates (K and C entries of the same column).
        std::stable_sort(row.begin(), row.end(),
                         [](const Entry& x, const Entry& y) { return x.first < y.first; });
        int count = 0;
        for (std::size_t q = 0; q < row.size(); ++q) {
          if (count > 0 && entries.back().first == row[q].first) {
            entries.back().second += row[q].second;
          } else {
            entries.push_back(row[q]);
            ++count;
          }
        }
        counts.push_back(count);
      }
    }
  }
  if (evaluations) *evaluations += total_evaluations;

  // Row-major CSR in chunk order, then Eigen's storage-order conversion to column-major.
  std::size_t nnz = 0;
  for (const auto& e : chunk_entries) nnz += e.size();
  if (nnz > static_cast<std::size_t>(INT_MAX))
    throw Error("sparse-lu: the system has " + std::to_string(nnz) +
                " non-zeros, more than UMFPACK's 32-bit index allows; use a smaller bandwidth or "
                "sparse_neighbors");
  Eigen::SparseMatrix<double, Eigen::RowMajor, int> rows(n, n);
  rows.resizeNonZeros(static_cast<Eigen::Index>(nnz));
  int* outer = rows.outerIndexPtr();
  int* inner = rows.innerIndexPtr();
  double* values = rows.valuePtr();
  Eigen::Index i = 0;
  int pos = 0;
  outer[0] = 0;
  for (Eigen::Index c = 0; c < num_chunks; ++c) {
    std::size_t q = 0;
    for (const int count : chunk_counts[c]) {
      for (int t = 0; t < count; ++t, ++q, ++pos) {
        inner[pos] = static_cast<int>(chunk_entries[c][q].first);
        values[pos] = chunk_entries[c][q].second;
      }
      outer[++i] = pos;
    }
  }
  RKHS_CHECK(i == n, "every row assembled");
  out = rows;
  out.makeCompressed();
}

double UmfPackLu::PivotRatio() const { return m_umfpackInfo(UMFPACK_RCOND); }

bool UmfPackLu::SolveTransposed(const Eigen::VectorXd& b, Eigen::VectorXd& x) const {
  x.resize(b.size());
  double info[UMFPACK_INFO];
  const int status =
      umfpack_di_solve(UMFPACK_At, mp_matrix.outerIndexPtr(), mp_matrix.innerIndexPtr(),
                       mp_matrix.valuePtr(), x.data(), b.data(), m_numeric, m_control.data(), info);
  return status == UMFPACK_OK;
}

double EstimateConditionNumber1(const Eigen::SparseMatrix<double>& A, const UmfPackLu& lu) {
  const Eigen::Index n = A.rows();
  if (n == 0) return 0.0;
  double norm_a = 0.0;
  for (Eigen::Index j = 0; j < A.outerSize(); ++j) {
    double s = 0.0;
    for (Eigen::SparseMatrix<double>::InnerIterator it(A, j); it; ++it) s += std::abs(it.value());
    norm_a = std::max(norm_a, s);
  }
  // Hager's method on A^{-1}: maximize ||A^{-1} x||_1 over the unit 1-ball's vertices.
  Eigen::VectorXd x = Eigen::VectorXd::Constant(n, 1.0 / static_cast<double>(n)), y, z, xi(n);
  double estimate = 0.0;
  for (int iter = 0; iter < 5; ++iter) {
    y = lu.solve(x);
    const double e = y.lpNorm<1>();
    if (!std::isfinite(e)) return std::numeric_limits<double>::infinity();
    if (iter > 0 && e <= estimate) break;
    estimate = e;
    for (Eigen::Index i = 0; i < n; ++i) xi[i] = y[i] >= 0.0 ? 1.0 : -1.0;
    if (!lu.SolveTransposed(xi, z)) break;
    Eigen::Index j = 0;
    const double zmax = z.cwiseAbs().maxCoeff(&j);
    if (iter > 0 && zmax <= z.dot(x)) break;
    x.setZero();
    x[j] = 1.0;
  }
  // Higham's safeguard vector with alternating signs.
  for (Eigen::Index i = 0; i < n; ++i)
    x[i] = (i % 2 == 0 ? 1.0 : -1.0) *
           (1.0 + (n > 1 ? static_cast<double>(i) / static_cast<double>(n - 1) : 0.0));
  y = lu.solve(x);
  estimate = std::max(estimate, 2.0 * y.lpNorm<1>() / (3.0 * static_cast<double>(n)));
  return norm_a * estimate;
}

void SolveSparseLu(Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& rewards,
                   const FixedPointKrr::Options& o, Eigen::SparseMatrix<double>& stored,
                   std::unique_ptr<UmfPackLu>& umfpack, Eigen::VectorXd& beta, SolveReport& rep) {
  const Eigen::Index n = A.rows();
  rep.nonzeros = A.nonZeros();
  // The symbolic analysis is reused when the pattern equals the previous system's.
  const bool same_pattern =
      umfpack && stored.rows() == A.rows() && stored.nonZeros() == A.nonZeros() &&
      std::equal(A.outerIndexPtr(), A.outerIndexPtr() + A.outerSize() + 1,
                 stored.outerIndexPtr()) &&
      std::equal(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros(), stored.innerIndexPtr());
  stored.swap(A);
  if (!same_pattern) {
    umfpack = std::make_unique<UmfPackLu>();
    umfpack->analyzePattern(stored);
    if (umfpack->info() != Eigen::Success) {
      umfpack.reset();
      beta = Eigen::VectorXd::Zero(n);
      rep.SetTermination(Termination::kNumericalFailure);
      rep.message = "UMFPACK symbolic analysis failed";
      return;
    }
  }
  rep.symbolic_reused = same_pattern;
  umfpack->factorize(stored);
  const std::string symbolic =
      same_pattern ? "symbolic analysis reused" : "symbolic analysis computed";
  if (umfpack->info() != Eigen::Success) {
    beta = Eigen::VectorXd::Zero(n);
    rep.SetTermination(Termination::kNumericalFailure);
    rep.condition_estimate = std::numeric_limits<double>::infinity();
    rep.message = "singular system: UMFPACK's numeric factorization failed (status " +
                  std::to_string(umfpack->umfpackFactorizeReturncode()) + "); increase lambda (" +
                  symbolic + ")";
    return;
  }
  beta = umfpack->solve(rewards);
  rep.condition_estimate = EstimateConditionNumber1(stored, *umfpack);
  const double bnorm = rewards.norm();
  rep.relative_residual = bnorm > 0.0 ? (rewards - stored * beta).norm() / bnorm : beta.norm();
  JudgeDirectSolve(beta, o.max_condition, rep);
  rep.message +=
      ", " + std::to_string(rep.nonzeros) + " non-zeros (" +
      Sci(static_cast<double>(rep.nonzeros) / static_cast<double>(n)) + " per row), " + symbolic +
      (o.sparse_neighbors > 0
           ? ", k-nearest-neighbour sparsified (k = " + std::to_string(o.sparse_neighbors) + ")"
           : "");
}

SolveReport SolveSparseLuProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  const FixedPointKrr::Options& o = problem.options;
  SolveReport rep;
  Eigen::SparseMatrix<double> A;
  AssembleSparseSystem(problem.krr, problem.kernel.state_kernel(), problem.lambda_n, o.gamma,
                       o.sparse_neighbors, A, &rep.kernel_evaluations);
  rep.assembly_seconds = SecondsSince(problem.start);
  SolveSparseLu(A, problem.krr.rewards, o, ws.sparse, ws.umfpack, solution->coefficients, rep);
  return rep;
}

}  // namespace rkhs::eval::internal
