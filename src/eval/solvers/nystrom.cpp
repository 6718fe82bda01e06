// nystrom: landmark selection, the projected (kernel-LSTD) system and its solve.
#include "solvers/nystrom.hpp"

#include "operator.hpp"
#include "solvers/krylov.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"
#include "solvers/solver_common.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval::internal {
namespace {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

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
#pragma omp parallel for num_threads(base::Threads()) schedule(static) if (n >= kParallelSeedMin)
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

// Landmarks whose conditional variance given the others is below this fraction of the largest
// diagonal entry of K_zz are numerically dependent: whitening by them would amplify rounding by
// more than 1 / sqrt(kPivotTolerance) = 1e6.
constexpr double kPivotTolerance = 1e-12;

// Greedy pivoted Cholesky of the PSD matrix K (largest remaining conditional variance first),
// stopped when it falls below kPivotTolerance * max diag K: the positions kept, sorted.
std::vector<Eigen::Index> IndependentSubset(const Eigen::MatrixXd& K) {
  const Eigen::Index m = K.rows();
  Eigen::VectorXd residual = K.diagonal();
  const double top = residual.maxCoeff();
  Eigen::MatrixXd L(m, m);
  std::vector<char> used(m, 0);
  std::vector<Eigen::Index> kept;
  for (Eigen::Index j = 0; j < m; ++j) {
    Eigen::Index pivot = -1;
    double best = 0.0;
    for (Eigen::Index i = 0; i < m; ++i)
      if (!used[i] && residual[i] > best) best = residual[i], pivot = i;
    if (pivot < 0 || !(best > kPivotTolerance * top)) break;
    used[pivot] = 1;
    kept.push_back(pivot);
    L.col(j) = K.col(pivot);
    if (j > 0) L.col(j).noalias() -= L.leftCols(j) * L.row(pivot).head(j).transpose();
    L.col(j) /= std::sqrt(best);
    for (Eigen::Index i = 0; i < m; ++i)
      if (!used[i]) residual[i] -= L(i, j) * L(i, j);
  }
  std::sort(kept.begin(), kept.end());
  return kept;
}

// The whitening factor of one action's landmarks: K_zz = L L^T on the landmarks kept. All are
// kept when the plain Cholesky factor has no pivot L_jj^2 below kPivotTolerance * max diag;
// otherwise the pivoted Cholesky above picks an independent subset. `local` (positions within
// the block) is reduced to the kept ones.
Eigen::LLT<Eigen::MatrixXd> Whitening(const kernels::Kernel& kernel, const Eigen::MatrixXd& Z,
                                      std::vector<Eigen::Index>& local, double* evaluations) {
  const Eigen::Index m = Z.rows();
  Eigen::MatrixXd K(m, m);
  kernel.Gram(Z, Z, K);
  *evaluations += static_cast<double>(m * m);
  const double top = K.diagonal().maxCoeff();
  Eigen::LLT<Eigen::MatrixXd> llt(K);
  if (llt.info() == Eigen::Success &&
      llt.matrixLLT().diagonal().array().square().minCoeff() > kPivotTolerance * top) {
    local.resize(static_cast<std::size_t>(m));
    for (Eigen::Index i = 0; i < m; ++i) local[static_cast<std::size_t>(i)] = i;
    return llt;
  }
  local = IndependentSubset(K);
  const Eigen::Index r = static_cast<Eigen::Index>(local.size());
  Eigen::MatrixXd Ks(r, r);
  for (Eigen::Index i = 0; i < r; ++i)
    for (Eigen::Index j = 0; j < r; ++j) Ks(i, j) = K(local[i], local[j]);
  return Eigen::LLT<Eigen::MatrixXd>(Ks);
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

std::vector<FeatureChunk> FeatureChunks(const KrrProblem& p) {
  std::vector<FeatureChunk> chunks;
  for (Eigen::Index i = 0; i < p.n;) {
    Eigen::Index end = std::min(p.n, i + kNystromChunk);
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
  return chunks;
}

FeatureScratch::FeatureScratch(Eigen::Index widest, Eigen::Index m, Eigen::Index d)
    : phi(kNystromChunk, widest), D(kNystromChunk, m), G(kNystromChunk, widest),
      next_rows(kNystromChunk, d) {}

ChunkColumns ChunkFeatures(const KrrProblem& p, const kernels::Kernel& kernel,
                           const Eigen::MatrixXd& Z, const std::vector<Eigen::Index>& offset,
                           double gamma, const FeatureChunk& chunk, bool with_next,
                           const std::vector<Eigen::LLT<Eigen::MatrixXd>>* whitening,
                           FeatureScratch& s, double& evaluations) {
  const int A = p.num_actions;
  const Eigen::Index r0 = chunk.begin, len = chunk.length;
  auto width = [&](int b) { return offset[b + 1] - offset[b]; };
  const int a = p.actions[r0];
  const Eigen::Index ma = width(a);
  auto Phi = s.phi.topLeftCorner(len, ma);
  if (ma > 0) {
    kernel.Gram(p.states.middleRows(r0, len), Z.middleRows(offset[a], ma), Phi);
    if (whitening) (*whitening)[a].matrixU().solveInPlace<Eigen::OnTheRight>(Phi);  // Phi L^-T
    evaluations += static_cast<double>(len * ma);
  }
  ChunkColumns cols{offset[a], ma};
  if (!with_next) return cols;
  // D = [Phi on block a] - gamma Phi' on the blocks this chunk touches.
  int lo = a, hi = a;
  for (int b = 0; b < A; ++b) {
    bool any = false;
    for (Eigen::Index i = r0; i < r0 + len && !any; ++i) any = p.next_weights(i, b) != 0.0;
    if (any && width(b) > 0) lo = std::min(lo, b), hi = std::max(hi, b);
  }
  cols = {offset[lo], offset[hi + 1] - offset[lo]};
  auto Dc = s.D.block(0, cols.first, len, cols.count);
  Dc.setZero();
  Dc.middleCols(offset[a] - offset[lo], ma) = Phi;
  for (int b = lo; b <= hi; ++b) {
    const Eigen::Index mb = width(b);
    if (mb == 0) continue;
    s.live.clear();
    for (Eigen::Index i = r0; i < r0 + len; ++i)
      if (p.next_weights(i, b) != 0.0) s.live.push_back(i - r0);
    if (s.live.empty()) continue;
    const Eigen::Index cnt = static_cast<Eigen::Index>(s.live.size());
    auto Gb = s.G.topLeftCorner(2 * cnt >= len ? len : cnt, mb);
    // Mostly live rows (the expected form): all rows, terminal ones weighted 0; few (the
    // sampled form's other next actions): gather them.
    if (2 * cnt >= len) {
      kernel.Gram(p.next_states.middleRows(r0, len), Z.middleRows(offset[b], mb), Gb);
      if (whitening) (*whitening)[b].matrixU().solveInPlace<Eigen::OnTheRight>(Gb);
      Gb.array().colwise() *= p.next_weights.col(b).segment(r0, len).array();
      Dc.middleCols(offset[b] - offset[lo], mb).noalias() -= gamma * Gb;
    } else {
      auto S = s.next_rows.topRows(cnt);
      for (Eigen::Index q = 0; q < cnt; ++q) S.row(q) = p.next_states.row(r0 + s.live[q]);
      kernel.Gram(S, Z.middleRows(offset[b], mb), Gb);
      if (whitening) (*whitening)[b].matrixU().solveInPlace<Eigen::OnTheRight>(Gb);
      for (Eigen::Index q = 0; q < cnt; ++q)
        Dc.row(s.live[q]).segment(offset[b] - offset[lo], mb) -=
            (gamma * p.next_weights(r0 + s.live[q], b)) * Gb.row(q);
    }
    evaluations += static_cast<double>(Gb.rows() * mb);
  }
  return cols;
}

void PrepareLandmarks(const kernels::Kernel& kernel, int num_actions,
                      const std::vector<Eigen::Index>& selected,
                      const std::vector<int>& selected_actions, const Eigen::MatrixXd& Zsel,
                      NystromSystem& sys, double* evaluations) {
  const int A = num_actions;
  const Eigen::Index d = Zsel.cols();
  double total_evaluations = 0.0;
  // Per action: its selected landmarks, whitened (K_zz,b = L_b L_b^T), dependent ones dropped.
  sys.landmarks.clear();
  sys.whitening.clear();
  sys.offset.assign(A + 1, 0);
  sys.selected = static_cast<Eigen::Index>(selected.size());
  std::vector<std::size_t> kept_rows;  // rows of Zsel kept
  std::size_t l = 0;
  for (int b = 0; b < A; ++b) {
    std::vector<std::size_t> block;  // rows of Zsel of action b
    while (l < selected.size() && selected_actions[l] == b) block.push_back(l++);
    RKHS_CHECK(l == selected.size() || selected_actions[l] > b, "landmarks grouped by action");
    Eigen::MatrixXd Zb(static_cast<Eigen::Index>(block.size()), d);
    for (std::size_t q = 0; q < block.size(); ++q)
      Zb.row(static_cast<Eigen::Index>(q)) = Zsel.row(static_cast<Eigen::Index>(block[q]));
    std::vector<Eigen::Index> local;
    if (block.empty()) {
      sys.whitening.emplace_back();
    } else {
      sys.whitening.push_back(Whitening(kernel, Zb, local, &total_evaluations));
    }
    for (const Eigen::Index q : local) {
      sys.landmarks.push_back(selected[block[static_cast<std::size_t>(q)]]);
      kept_rows.push_back(block[static_cast<std::size_t>(q)]);
    }
    sys.offset[b + 1] = static_cast<Eigen::Index>(sys.landmarks.size());
  }
  const Eigen::Index m = static_cast<Eigen::Index>(sys.landmarks.size());
  sys.Z.resize(m, d);
  for (Eigen::Index k = 0; k < m; ++k) {
    RKHS_CHECK(k == 0 || sys.landmarks[k - 1] < sys.landmarks[k], "landmarks increasing");
    sys.Z.row(k) = Zsel.row(static_cast<Eigen::Index>(kept_rows[static_cast<std::size_t>(k)]));
  }
  if (evaluations) *evaluations += total_evaluations;
}

void AccumulateNystromRows(const KrrProblem& p, const kernels::Kernel& kernel, double gamma,
                           NystromSystem& sys, double* evaluations) {
  const Eigen::Index d = p.d;
  const std::vector<Eigen::Index>& offset = sys.offset;
  const Eigen::Index m = static_cast<Eigen::Index>(sys.landmarks.size());
  const Eigen::MatrixXd& Z = sys.Z;
  auto width = [&](int b) { return offset[b + 1] - offset[b]; };
  const Eigen::Index widest = sys.Widest();
  Eigen::MatrixXd& M = sys.M;
  Eigen::VectorXd& rhs = sys.rhs;

  const std::vector<FeatureChunk> chunks = FeatureChunks(p);
  const Eigen::Index num_chunks = static_cast<Eigen::Index>(chunks.size());
  const int partitions = static_cast<int>(std::clamp<double>(
      std::min<double>({static_cast<double>(kMaxPartitions), static_cast<double>(num_chunks),
                        std::floor(kPartitionBytes /
                                   (8.0 * static_cast<double>(m) * static_cast<double>(m) + 1.0))}),
      1.0, kMaxPartitions));
  std::vector<Eigen::MatrixXd> partial_M(partitions);
  std::vector<Eigen::VectorXd> partial_rhs(partitions);
  double chunk_evaluations = 0.0;

#pragma omp parallel num_threads(base::Threads()) reduction(+ : chunk_evaluations)
  {
    FeatureScratch scratch(widest, m, d);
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
        // Psi (whitened Phi) and D = [Psi on block a] - gamma Psi'; M += Psi^T D.
        const ChunkColumns cols = ChunkFeatures(p, kernel, Z, offset, gamma, chunks[c], true,
                                                &sys.whitening, scratch, chunk_evaluations);
        const auto Phi = scratch.phi.topLeftCorner(len, ma);
        rp.segment(offset[a], ma).noalias() += Phi.transpose() * p.rewards.segment(r0, len);
        Mp.block(offset[a], cols.first, ma, cols.count).noalias() +=
            Phi.transpose() * scratch.D.block(0, cols.first, len, cols.count);
      }
    }
  }

  // Fixed-order reduction.
  M = partial_M[0];
  rhs = partial_rhs[0];
  for (int part = 1; part < partitions; ++part) {
    M += partial_M[part];
    rhs += partial_rhs[part];
  }
  if (evaluations) *evaluations += chunk_evaluations;
}

void AssembleNystromSystem(const KrrProblem& p, const kernels::Kernel& kernel,
                           const std::vector<Eigen::Index>& selected, double lambda_n, double gamma,
                           NystromSystem& sys, double* evaluations) {
  std::vector<int> actions(selected.size());
  Eigen::MatrixXd Zsel(static_cast<Eigen::Index>(selected.size()), p.d);
  for (std::size_t l = 0; l < selected.size(); ++l) {
    actions[l] = p.actions[selected[l]];
    Zsel.row(static_cast<Eigen::Index>(l)) = p.states.row(selected[l]);
  }
  double e = 0.0;
  PrepareLandmarks(kernel, p.num_actions, selected, actions, Zsel, sys, &e);
  AccumulateNystromRows(p, kernel, gamma, sys, &e);
  // The ridge term: lambda n L^-1 K_zz L^-T = lambda n I.
  sys.M.diagonal().array() += lambda_n;
  if (evaluations) *evaluations += e;
}

void SolveNystrom(const NystromSystem& sys, const FixedPointKrr::Options& o,
                  Eigen::MatrixXd& basis, Eigen::VectorXd& alpha, SolveReport& rep) {
  const Eigen::MatrixXd& M = sys.M;
  const Eigen::VectorXd& rhs = sys.rhs;
  const Eigen::Index m = M.rows();
  Eigen::VectorXd w;
  const bool krylov = m > o.nystrom_krylov_above;
  if (krylov) {
    // GMRES on the stored whitened system (its kernel evaluations were counted at assembly).
    // Refused, as the LU path is, when the system is ill-conditioned: here when a lower bound
    // on its 2-norm condition (the singular values of GMRES's Hessenberg matrices) exceeds
    // max_condition, whatever the residual reached.
    FixedPointKrr::Options g = o;
    g.solver = SolverType::kGmres;
    const IterativeOutcome out = SolveKrylov(DenseOperator(M), rhs, g, basis, w, rep, true);
    rep.condition_estimate = out.condition_lower_bound;
    if (!(out.condition_lower_bound <= o.max_condition)) {
      rep.SetTermination(Termination::kRefusedIllConditioned);
      rep.message = "ill-conditioned system: condition >= " + Sci(out.condition_lower_bound) +
                    " (singular values of GMRES's Hessenberg matrices) > max_condition " +
                    Sci(o.max_condition) + "; increase lambda; GMRES: " + rep.message;
    }
  } else {
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(M);
    const double rcond = lu.rcond();
    rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
    w = lu.solve(rhs);
    const double rnorm = rhs.norm();
    rep.relative_residual = rnorm > 0.0 ? (rhs - M * w).norm() / rnorm : w.norm();
    JudgeDirectSolve(w, o.max_condition, rep);
  }
  // Back from whitened coordinates: alpha_b = L_b^-T w_b.
  alpha = w;
  for (std::size_t b = 0; b + 1 < sys.offset.size(); ++b) {
    const Eigen::Index begin = sys.offset[b], width = sys.offset[b + 1] - begin;
    if (width > 0)
      alpha.segment(begin, width) = sys.whitening[b].matrixU().solve(w.segment(begin, width));
  }
  rep.message += " (projected " + std::to_string(m) + " x " + std::to_string(m) +
                 " system in whitened coordinates, solved by " +
                 (krylov ? std::string("GMRES: m > nystrom_krylov_above = ") +
                               std::to_string(o.nystrom_krylov_above)
                         : std::string("LU")) +
                 ", landmarks by " +
                 std::string(base::EnumName(o.landmark_selection)) + " sampling, seed " +
                 std::to_string(o.seed) + ")";
  // More landmarks than training pairs: every pair is a landmark (m = n), said explicitly.
  if (o.landmarks > sys.selected)
    rep.message += "; landmarks = " + std::to_string(o.landmarks) +
                   " > n = " + std::to_string(sys.selected) + ": clamped to n";
  if (m < sys.selected)
    rep.message += "; " + std::to_string(sys.selected - m) + " of " + std::to_string(sys.selected) +
                   " landmarks numerically dependent on the others (conditional variance below "
                   "1e-12 of the largest), dropped";
  if (!alpha.allFinite()) {
    alpha.setZero();
    rep.message += "; non-finite coefficients replaced by 0";
  }
}

SolveReport SolveNystromProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  const KrrProblem& p = problem.krr;
  const FixedPointKrr::Options& o = problem.options;
  const kernels::Kernel& state_kernel = problem.kernel.state_kernel();
  SolveReport rep;
  const Eigen::Index m = std::min<Eigen::Index>(o.landmarks, p.n);
  const std::vector<Eigen::Index> landmarks =
      SelectLandmarks(p, state_kernel, m, o.landmark_selection, o.seed);
  NystromSystem sys;
  AssembleNystromSystem(p, state_kernel, landmarks, problem.lambda_n, o.gamma, sys,
                        &rep.kernel_evaluations);
  rep.assembly_seconds = SecondsSince(problem.start);
  rep.landmarks = static_cast<Eigen::Index>(sys.landmarks.size());
  SolveNystrom(sys, o, ws.krylov_basis, solution->coefficients, rep);
  solution->landmarks = sys.landmarks;
  return rep;
}

}  // namespace rkhs::eval::internal
