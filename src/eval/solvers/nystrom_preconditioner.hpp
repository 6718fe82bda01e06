// Private: the Nystrom preconditioner of gmres / bicgstab (preconditioner = nystrom).
// With the whitened landmark features of the nystrom solver (nystrom.hpp), Psi = Phi L^-T and
// Psi' (next-state features, expected or sampled), K ~ Psi Psi^T and C ~ Psi' Psi^T, so
//   A = K + lambda n I - gamma C  ~  P = lambda n I + U V^T,   U = Psi - gamma Psi',  V = Psi,
// and by Woodbury
//   P^-1 = (1 / lambda n) [I - U (lambda n I_m + V^T U)^-1 V^T],
// where lambda n I_m + V^T U = Psi^T (Psi - gamma Psi') + lambda n I is the Nystrom system's
// matrix M (AssembleNystromSystem), LU-factored once. Applied without storing U or V: the raw
// features Phi, Phi' of each row chunk are recomputed (ChunkFeatures) and the whitening acts on
// m-vectors only: V^T x = L^-1 (Phi^T x), U z = (Phi - gamma Phi') (L^-T z).
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "operator.hpp"
#include "problem.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "solvers/nystrom.hpp"

namespace rkhs::eval::internal {

class NystromPreconditioner final : public LinearOperator {
 public:
  /// Landmarks: options.landmarks (capped at n) by options.landmark_selection with
  /// options.seed, as for solver = nystrom; dependent ones dropped likewise. Adds the setup's
  /// kernel evaluations to *evaluations.
  NystromPreconditioner(const KrrProblem& problem, const kernels::Kernel& state_kernel,
                        const FixedPointKrr::Options& options, double lambda_n,
                        double* evaluations);
  Eigen::Index size() const override { return problem_.n; }
  /// y = P^-1 x. Deterministic irrespective of the thread count (fixed chunks and partitions).
  void Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
             Eigen::Ref<Eigen::VectorXd> y) const override;
  /// Kernel evaluations of one Apply (Phi twice, Phi' once; the same every time): 0 before the
  /// first.
  double KernelEvaluationsPerApply() const override { return evaluations_per_apply_; }
  /// The landmarks kept (m).
  Eigen::Index landmarks() const { return static_cast<Eigen::Index>(sys_.landmarks.size()); }
  Eigen::Index selected() const { return sys_.selected; }
  /// The landmarks kept, their states and whitening factors (M itself is released).
  const NystromSystem& system() const { return sys_; }
  /// 1 / rcond of M (LU's 1-norm estimate).
  double condition_estimate() const { return condition_; }

 private:
  const KrrProblem& problem_;
  const kernels::Kernel& kernel_;
  double lambda_n_;
  double gamma_;
  NystromSystem sys_;  // M released after factoring
  Eigen::PartialPivLU<Eigen::MatrixXd> lu_;
  double condition_ = 0.0;
  std::vector<FeatureChunk> chunks_;
  int partitions_ = 1;
  mutable double evaluations_per_apply_ = 0.0;
  mutable std::vector<Eigen::VectorXd> partial_;  // per partition: Phi^T x over its chunks
};

}  // namespace rkhs::eval::internal
