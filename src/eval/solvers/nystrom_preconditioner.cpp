// The Nystrom preconditioner (nystrom_preconditioner.hpp).
#include "solvers/nystrom_preconditioner.hpp"

#include <algorithm>
#include <limits>

#include "rkhs/base/threads.hpp"

namespace rkhs::eval::internal {
namespace {

// Partial sums of Phi^T x: a fixed number (independent of the thread count).
constexpr int kPartitions = 16;
// Below this many rows one thread does it (a parallel region costs more than it saves).
constexpr Eigen::Index kParallelRows = 8192;

}  // namespace

NystromPreconditioner::NystromPreconditioner(const KrrProblem& problem,
                                             const kernels::Kernel& state_kernel,
                                             const FixedPointKrr::Options& options,
                                             double lambda_n, double* evaluations)
    : problem_(problem), kernel_(state_kernel), lambda_n_(lambda_n), gamma_(options.gamma) {
  const Eigen::Index m = std::min<Eigen::Index>(options.landmarks, problem.n);
  const std::vector<Eigen::Index> selected = SelectLandmarks(
      problem, state_kernel, m, options.landmark_selection, options.seed);
  // M = lambda n I + Psi^T (Psi - gamma Psi') = lambda n I_m + V^T U.
  AssembleNystromSystem(problem, state_kernel, selected, lambda_n, gamma_, sys_, evaluations);
  lu_.compute(sys_.M);
  const double rcond = lu_.rcond();
  condition_ = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
  sys_.M.resize(0, 0);
  sys_.rhs.resize(0);
  chunks_ = FeatureChunks(problem);
  partitions_ = static_cast<int>(
      std::clamp<std::size_t>(chunks_.size(), 1, static_cast<std::size_t>(kPartitions)));
  partial_.resize(static_cast<std::size_t>(partitions_));
}

void NystromPreconditioner::Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
                                  Eigen::Ref<Eigen::VectorXd> y) const {
  const KrrProblem& p = problem_;
  const std::vector<Eigen::Index>& offset = sys_.offset;
  const Eigen::Index m = landmarks(), widest = sys_.Widest();
  const Eigen::Index num_chunks = static_cast<Eigen::Index>(chunks_.size());
  double evaluations = 0.0;
  // t = Phi^T x in fixed partitions, summed in order.
#pragma omp parallel num_threads(base::Threads()) if (p.n >= kParallelRows) reduction(+ : evaluations)
  {
    FeatureScratch scratch(widest, 0, p.d);
#pragma omp for schedule(static)
    for (int part = 0; part < partitions_; ++part) {
      Eigen::VectorXd& t = partial_[static_cast<std::size_t>(part)];
      t.setZero(m);
      const Eigen::Index c0 = num_chunks * part / partitions_;
      const Eigen::Index c1 = num_chunks * (part + 1) / partitions_;
      for (Eigen::Index c = c0; c < c1; ++c) {
        const FeatureChunk& chunk = chunks_[static_cast<std::size_t>(c)];
        const ChunkColumns cols = ChunkFeatures(p, kernel_, sys_.Z, offset, gamma_, chunk, false,
                                                nullptr, scratch, evaluations);
        if (cols.count == 0) continue;
        t.segment(cols.first, cols.count).noalias() +=
            scratch.phi.topLeftCorner(chunk.length, cols.count).transpose() *
            x.segment(chunk.begin, chunk.length);
      }
    }
  }
  Eigen::VectorXd t = partial_[0];
  for (int part = 1; part < partitions_; ++part) t += partial_[static_cast<std::size_t>(part)];
  // z = L^-T M^-1 L^-1 t, per action block of the whitening.
  for (std::size_t b = 0; b + 1 < offset.size(); ++b) {
    const Eigen::Index w = offset[b + 1] - offset[b];
    if (w > 0) sys_.whitening[b].matrixL().solveInPlace(t.segment(offset[b], w));
  }
  Eigen::VectorXd z = lu_.solve(t);
  for (std::size_t b = 0; b + 1 < offset.size(); ++b) {
    const Eigen::Index w = offset[b + 1] - offset[b];
    if (w > 0) sys_.whitening[b].matrixU().solveInPlace(z.segment(offset[b], w));
  }
  // y = (x - (Phi - gamma Phi') z) / lambda n, row chunk by row chunk.
  const double inv = 1.0 / lambda_n_;
#pragma omp parallel num_threads(base::Threads()) if (p.n >= kParallelRows) reduction(+ : evaluations)
  {
    FeatureScratch scratch(widest, m, p.d);
#pragma omp for schedule(static)
    for (Eigen::Index c = 0; c < num_chunks; ++c) {
      const FeatureChunk& chunk = chunks_[static_cast<std::size_t>(c)];
      const ChunkColumns cols = ChunkFeatures(p, kernel_, sys_.Z, offset, gamma_, chunk, true,
                                              nullptr, scratch, evaluations);
      auto out = y.segment(chunk.begin, chunk.length);
      out = x.segment(chunk.begin, chunk.length);
      if (cols.count > 0)
        out.noalias() -= scratch.D.block(0, cols.first, chunk.length, cols.count) *
                         z.segment(cols.first, cols.count);
      out *= inv;
    }
  }
  evaluations_per_apply_ = evaluations;  // the same in every Apply
}

}  // namespace rkhs::eval::internal
