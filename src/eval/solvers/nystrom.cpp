// nystrom: landmark selection, the projected (kernel-LSTD) system and its solve.
#include "solvers/nystrom.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {
namespace {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Rows per GEMM chunk: a chunk x m block of features stays in the caches' reach (8 MiB at
// m = 1000) while the GEMM has enough rows to run near peak.
constexpr Eigen::Index kNystromChunk = 1024;
// At most this many partial sums (fixed: independent of the thread count).
constexpr int kMaxPartitions = 16;
// Memory allowed for the partial m x m sums.
constexpr double kPartitionBytes = 1024.0 * 1024.0 * 1024.0;
// Elements per partial sum in the k-means++ distance pass.
constexpr Eigen::Index kSeedChunk = 4096;
constexpr Eigen::Index kParallelSeedMin = 200000;

std::vector<Eigen::Index> KMeansPlusPlus(const RowMajorMatrix& X, Eigen::Index m,
                                         std::mt19937_64& rng) {
  const Eigen::Index n = X.rows(), d = X.cols();
  std::vector<Eigen::Index> chosen;
  chosen.reserve(m);
  std::vector<char> taken(n, 0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform_index = [&](Eigen::Index count) {
    return std::min<Eigen::Index>(
        count - 1, static_cast<Eigen::Index>(unit(rng) * static_cast<double>(count)));
  };
  Eigen::VectorXd dist = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
  const Eigen::Index num_chunks = (n + kSeedChunk - 1) / kSeedChunk;
  std::vector<double> chunk_sum(num_chunks, 0.0);
  Eigen::Index next = uniform_index(n);
  while (true) {
    chosen.push_back(next);
    taken[next] = 1;
    if (static_cast<Eigen::Index>(chosen.size()) == m) break;
    // D^2 update against the newest centre, with per-chunk sums (fixed chunks).
    const double* c = X.row(next).data();
    // Threads only for large blocks: one parallel region per landmark costs more than it saves
    // below that (and much more when the machine is oversubscribed).
#pragma omp parallel for schedule(static) if (n >= kParallelSeedMin)
    for (Eigen::Index q = 0; q < num_chunks; ++q) {
      const Eigen::Index i0 = q * kSeedChunk, i1 = std::min(n, i0 + kSeedChunk);
      double s = 0.0;
      for (Eigen::Index i = i0; i < i1; ++i) {
        const double* x = X.row(i).data();
        double d2 = 0.0;
        for (Eigen::Index k = 0; k < d; ++k) d2 += (x[k] - c[k]) * (x[k] - c[k]);
        dist[i] = taken[i] ? 0.0 : std::min(dist[i], d2);
        s += dist[i];
      }
      chunk_sum[q] = s;
    }
    double total = 0.0;
    for (const double s : chunk_sum) total += s;
    if (!(total > 0.0)) {
      // Every remaining point coincides with a centre: draw uniformly among the untaken.
      const Eigen::Index remaining = n - static_cast<Eigen::Index>(chosen.size());
      Eigen::Index pick = uniform_index(remaining);
      for (Eigen::Index i = 0; i < n; ++i)
        if (!taken[i] && pick-- == 0) {
          next = i;
          break;
        }
      continue;
    }
    double u = unit(rng) * total;
    Eigen::Index q = 0;
    while (q + 1 < num_chunks && u >= chunk_sum[q]) u -= chunk_sum[q++];
    const Eigen::Index i0 = q * kSeedChunk, i1 = std::min(n, i0 + kSeedChunk);
    next = -1;
    double acc = 0.0;
    for (Eigen::Index i = i0; i < i1; ++i) {
      if (dist[i] <= 0.0) continue;
      next = i;  // the last positive one, should rounding carry u past the end
      acc += dist[i];
      if (u < acc) break;
    }
    RKHS_CHECK(next >= 0, "k-means++ found a chunk with positive mass");
  }
  return chosen;
}

}  // namespace

std::vector<Eigen::Index> AllocateLandmarks(const KrrProblem& p, Eigen::Index m) {
  const int A = p.num_actions;
  const Eigen::Index n = p.n;
  m = std::min(m, n);
  std::vector<Eigen::Index> count(A, 0);
  std::vector<double> quota(A, 0.0);
  Eigen::Index assigned = 0;
  for (int a = 0; a < A; ++a) {
    quota[a] =
        static_cast<double>(m) * static_cast<double>(p.BlockSize(a)) / static_cast<double>(n);
    count[a] =
        std::min<Eigen::Index>(p.BlockSize(a), static_cast<Eigen::Index>(std::floor(quota[a])));
    assigned += count[a];
  }
  while (assigned < m) {
    int best = -1;
    for (int a = 0; a < A; ++a) {
      if (count[a] >= p.BlockSize(a)) continue;
      if (best < 0 ||
          quota[a] - static_cast<double>(count[a]) > quota[best] - static_cast<double>(count[best]))
        best = a;
    }
    RKHS_CHECK(best >= 0, "landmark allocation: room left");
    ++count[best];
    ++assigned;
  }
  return count;
}

std::vector<Eigen::Index> SelectLandmarks(const KrrProblem& p, const kernels::Kernel& kernel,
                                          Eigen::Index m, LandmarkSelection selection,
                                          std::uint64_t seed) {
  const std::vector<Eigen::Index> count = AllocateLandmarks(p, m);
  std::mt19937_64 rng(seed);
  std::vector<Eigen::Index> landmarks;
  for (int a = 0; a < p.num_actions; ++a) {
    const Eigen::Index begin = p.BlockBegin(a), size = p.BlockSize(a), want = count[a];
    std::vector<Eigen::Index> local;
    if (want == size) {
      local.resize(size);
      for (Eigen::Index i = 0; i < size; ++i) local[i] = i;
    } else if (want > 0 && selection == LandmarkSelection::kUniform) {
      // Partial Fisher-Yates: the first `want` entries of a random permutation.
      std::vector<Eigen::Index> perm(size);
      for (Eigen::Index i = 0; i < size; ++i) perm[i] = i;
      for (Eigen::Index i = 0; i < want; ++i) {
        std::uniform_int_distribution<Eigen::Index> pick(i, size - 1);
        std::swap(perm[i], perm[pick(rng)]);
      }
      local.assign(perm.begin(), perm.begin() + want);
    } else if (want > 0) {
      const RowMajorMatrix X = kernel.Scaled(p.states.middleRows(begin, size));
      local = KMeansPlusPlus(X, want, rng);
    }
    std::sort(local.begin(), local.end());
    for (const Eigen::Index i : local) landmarks.push_back(begin + i);
  }
  return landmarks;
}

void AssembleNystromSystem(const KrrProblem& p, const kernels::Kernel& kernel,
                           const std::vector<Eigen::Index>& landmarks, double lambda_n,
                           double gamma, Eigen::MatrixXd& M, Eigen::VectorXd& rhs,
                           double* evaluations) {
  const int A = p.num_actions;
  const Eigen::Index n = p.n, d = p.d;
  const Eigen::Index m = static_cast<Eigen::Index>(landmarks.size());
  // Landmarks of action b occupy columns [offset[b], offset[b + 1]).
  std::vector<Eigen::Index> offset(A + 1, 0);
  Eigen::MatrixXd Z(m, d);
  for (Eigen::Index l = 0; l < m; ++l) {
    const Eigen::Index i = landmarks[l];
    RKHS_CHECK(l == 0 || landmarks[l - 1] < i, "landmarks increasing");
    Z.row(l) = p.states.row(i);
    ++offset[p.actions[i] + 1];
  }
  for (int b = 0; b < A; ++b) offset[b + 1] += offset[b];
  auto width = [&](int b) { return offset[b + 1] - offset[b]; };
  Eigen::Index widest = 0;
  for (int b = 0; b < A; ++b) widest = std::max(widest, width(b));

  // Chunks never straddle an action block (nor, in the sampled form, a next-action run).
  struct Chunk {
    Eigen::Index begin, length;
  };
  std::vector<Chunk> chunks;
  for (Eigen::Index i = 0; i < n;) {
    Eigen::Index end = std::min(n, i + kNystromChunk);
    const int a = p.actions[i];
    end = std::min(end, p.BlockBegin(a) + p.BlockSize(a));
    if (p.next_actions.size() > 0)
      for (Eigen::Index j = i + 1; j < end; ++j)
        if (p.next_actions[j] != p.next_actions[i]) {
          end = j;
          break;
        }
    chunks.push_back({i, end - i});
    i = end;
  }
  const Eigen::Index num_chunks = static_cast<Eigen::Index>(chunks.size());
  const int partitions = static_cast<int>(std::clamp<double>(
      std::min<double>({static_cast<double>(kMaxPartitions), static_cast<double>(num_chunks),
                        std::floor(kPartitionBytes /
                                   (8.0 * static_cast<double>(m) * static_cast<double>(m) + 1.0))}),
      1.0, kMaxPartitions));
  std::vector<Eigen::MatrixXd> partial_M(partitions);
  std::vector<Eigen::VectorXd> partial_rhs(partitions);
  double total_evaluations = 0.0;

#pragma omp parallel reduction(+ : total_evaluations)
  {
    Eigen::MatrixXd phi(kNystromChunk, widest), D(kNystromChunk, m), G(kNystromChunk, widest);
    Eigen::MatrixXd next_rows(kNystromChunk, d);
    std::vector<Eigen::Index> live;
#pragma omp for schedule(static)
    for (int part = 0; part < partitions; ++part) {
      Eigen::MatrixXd& Mp = partial_M[part];
      Eigen::VectorXd& rp = partial_rhs[part];
      Mp.setZero(m, m);
      rp.setZero(m);
      const Eigen::Index c0 = num_chunks * part / partitions;
      const Eigen::Index c1 = num_chunks * (part + 1) / partitions;
      for (Eigen::Index c = c0; c < c1; ++c) {
        const Eigen::Index r0 = chunks[c].begin, len = chunks[c].length;
        const int a = p.actions[r0];
        const Eigen::Index ma = width(a);
        if (ma == 0) continue;  // no landmark of this action: its rows project to zero
        auto Phi = phi.topLeftCorner(len, ma);
        kernel.Gram(p.states.middleRows(r0, len), Z.middleRows(offset[a], ma), Phi);
        total_evaluations += static_cast<double>(len * ma);
        rp.segment(offset[a], ma).noalias() += Phi.transpose() * p.rewards.segment(r0, len);
        // D = [Phi on block a] - gamma Phi' on the blocks this chunk touches; M += Phi^T D.
        int lo = a, hi = a;
        for (int b = 0; b < A; ++b) {
          bool any = false;
          for (Eigen::Index i = r0; i < r0 + len && !any; ++i) any = p.next_weights(i, b) != 0.0;
          if (any && width(b) > 0) lo = std::min(lo, b), hi = std::max(hi, b);
        }
        auto Dc = D.block(0, offset[lo], len, offset[hi + 1] - offset[lo]);
        Dc.setZero();
        Dc.middleCols(offset[a] - offset[lo], ma) = Phi;
        for (int b = lo; b <= hi; ++b) {
          const Eigen::Index mb = width(b);
          if (mb == 0) continue;
          live.clear();
          for (Eigen::Index i = r0; i < r0 + len; ++i)
            if (p.next_weights(i, b) != 0.0) live.push_back(i - r0);
          if (live.empty()) continue;
          const Eigen::Index cnt = static_cast<Eigen::Index>(live.size());
          auto Gb = G.topLeftCorner(2 * cnt >= len ? len : cnt, mb);
          // Mostly live rows (the expected form): all rows, terminal ones weighted 0; few (the
          // sampled form's other next actions): gather them.
          if (2 * cnt >= len) {
            kernel.Gram(p.next_states.middleRows(r0, len), Z.middleRows(offset[b], mb), Gb);
            Gb.array().colwise() *= p.next_weights.col(b).segment(r0, len).array();
            Dc.middleCols(offset[b] - offset[lo], mb).noalias() -= gamma * Gb;
          } else {
            auto S = next_rows.topRows(cnt);
            for (Eigen::Index q = 0; q < cnt; ++q) S.row(q) = p.next_states.row(r0 + live[q]);
            kernel.Gram(S, Z.middleRows(offset[b], mb), Gb);
            for (Eigen::Index q = 0; q < cnt; ++q)
              Dc.row(live[q]).segment(offset[b] - offset[lo], mb) -=
                  (gamma * p.next_weights(r0 + live[q], b)) * Gb.row(q);
          }
          total_evaluations += static_cast<double>(Gb.rows() * mb);
        }
        Mp.block(offset[a], offset[lo], ma, Dc.cols()).noalias() += Phi.transpose() * Dc;
      }
    }
  }

  // Fixed-order reduction, then the ridge term lambda n K_zz (block-diagonal).
  M = partial_M[0];
  rhs = partial_rhs[0];
  for (int part = 1; part < partitions; ++part) {
    M += partial_M[part];
    rhs += partial_rhs[part];
  }
  for (int b = 0; b < A; ++b) {
    const Eigen::Index mb = width(b);
    if (mb == 0) continue;
    Eigen::MatrixXd Kzz(mb, mb);
    kernel.Gram(Z.middleRows(offset[b], mb), Z.middleRows(offset[b], mb), Kzz);
    M.block(offset[b], offset[b], mb, mb) += lambda_n * Kzz;
    total_evaluations += static_cast<double>(mb * mb);
  }
  if (evaluations) *evaluations += total_evaluations;
}

void SolveNystrom(const Eigen::MatrixXd& M, const Eigen::VectorXd& rhs,
                  const FixedPointKrr::Options& o, Eigen::VectorXd& alpha, SolveReport& rep) {
  const Eigen::Index m = M.rows();
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(M);
  const double rcond = lu.rcond();
  rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
  alpha = lu.solve(rhs);
  const double rnorm = rhs.norm();
  rep.relative_residual = rnorm > 0.0 ? (rhs - M * alpha).norm() / rnorm : alpha.norm();
  JudgeDirectSolve(alpha, o.max_condition, rep);
  rep.message += " (projected " + std::to_string(m) + " x " + std::to_string(m) +
                 " system, landmarks by " + std::string(base::EnumName(o.landmark_selection)) +
                 " sampling, seed " + std::to_string(o.seed) + ")";
  // More landmarks than training pairs: every pair is a landmark (m = n), said explicitly.
  if (o.landmarks > m)
    rep.message += "; landmarks = " + std::to_string(o.landmarks) + " > n = " + std::to_string(m) +
                   ": clamped to n";
  if (!alpha.allFinite()) {
    alpha.setZero();
    rep.message += "; non-finite coefficients replaced by 0";
  }
}

}  // namespace rkhs::eval::internal
