#include "rkhs/kernels/kernel_expansion.hpp"

#include <algorithm>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::kernels {
namespace {
// Query rows evaluated per chunk: a chunk x m block of kernel values stays small (2 MiB at
// m = 1000) while the GEMM inside Kernel::Gram still has enough work.
constexpr Eigen::Index kChunk = 256;
}  // namespace

Eigen::MatrixXd KernelExpansion::EvaluateAllActions(
    const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  const int A = kernel.num_actions();
  const Eigen::Index n = states.rows();
  Eigen::MatrixXd F = Eigen::MatrixXd::Zero(n, A);
  if (size() == 0 || n == 0) return F;
  if (states.cols() != centers.cols())
    throw Error("kernel expansion: states have dimension " + std::to_string(states.cols()) +
                ", the expansion " + std::to_string(centers.cols()));
  const Eigen::MatrixXd Z = standardizer.dim() > 0 ? standardizer.Apply(states)
                                                   : Eigen::MatrixXd(states);
  // Coefficients split by action: F(:, a) = K_S(Z, centres) * (c .* [b_j == a]).
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(size(), A);
  for (Eigen::Index j = 0; j < size(); ++j) C(j, center_actions[j]) = coefficients[j];
  const Eigen::Index num_chunks = (n + kChunk - 1) / kChunk;
#pragma omp parallel num_threads(base::Threads())
  {
    Eigen::MatrixXd G;
#pragma omp for schedule(static)
    for (Eigen::Index c = 0; c < num_chunks; ++c) {
      const Eigen::Index i0 = c * kChunk;
      const Eigen::Index w = std::min(kChunk, n - i0);
      G.resize(w, size());
      kernel.state_kernel().Gram(Z.middleRows(i0, w), centers, G);
      F.middleRows(i0, w).noalias() = G * C;
    }
  }
  return F;
}

Eigen::VectorXd KernelExpansion::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                          const Eigen::Ref<const Eigen::VectorXi>& actions) const {
  if (actions.size() != states.rows())
    throw Error("kernel expansion: " + std::to_string(states.rows()) + " states but " +
                std::to_string(actions.size()) + " actions");
  const Eigen::MatrixXd F = EvaluateAllActions(states);
  Eigen::VectorXd f(states.rows());
  for (Eigen::Index i = 0; i < f.size(); ++i) {
    if (actions[i] < 0 || actions[i] >= kernel.num_actions())
      throw Error(FieldValue("actions[" + std::to_string(i) + "]", actions[i]) +
                  ": out of range");
    f[i] = F(i, actions[i]);
  }
  return f;
}

double KernelExpansion::RkhsNormSquared() const {
  if (size() == 0) return 0.0;
  Eigen::MatrixXd K(size(), size());
  kernel.Gram(centers, center_actions, centers, center_actions, K);
  return coefficients.dot(K * coefficients);
}

}  // namespace rkhs::kernels
