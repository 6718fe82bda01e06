// Private: linear operators y = A x shared by the iterative solvers, so that the dense and the
// matrix-free paths run the same KGD / GMRES / BiCGSTAB code.
#pragma once

#include <Eigen/Dense>
#include <vector>

#include "problem.hpp"
#include "rkhs/kernels/kernels.hpp"

namespace rkhs::base {
class Comm;  // rkhs/base/comm.hpp
}  // namespace rkhs::base

namespace rkhs::eval::internal {

class LinearOperator {
 public:
  virtual ~LinearOperator() = default;
  virtual Eigen::Index size() const = 0;
  /// y = A x; x and y do not alias. Deterministic irrespective of the thread count.
  virtual void Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
                     Eigen::Ref<Eigen::VectorXd> y) const = 0;
  /// Kernel evaluations one Apply performs (0 for a stored matrix).
  virtual double KernelEvaluationsPerApply() const { return 0.0; }
};

/// A stored n x n matrix; the product runs over fixed 256-column chunks in parallel (partial
/// vectors summed in a fixed order).
class DenseOperator final : public LinearOperator {
 public:
  explicit DenseOperator(const Eigen::MatrixXd& matrix) : matrix_(matrix) {}
  Eigen::Index size() const override { return matrix_.rows(); }
  void Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
             Eigen::Ref<Eigen::VectorXd> y) const override;

 private:
  const Eigen::MatrixXd& matrix_;
  mutable Eigen::MatrixXd partial_;  // n x chunks: A(:, chunk c) x(chunk c)
};

/// A = K + shift I - gamma C of a sorted KrrProblem, without storing K or C: kernel tiles of
/// kRowChunk x kColumnTile are computed on the fly (Kernel::Gram) and multiplied at once.
/// Memory: O(n (d + A)) for the problem plus one tile per thread (1 MiB). Every output row is
/// owned by one task of fixed extent, so the result does not depend on the thread count.
/// With a communicator of R > 1 ranks (a distributed fit: every rank holds the whole problem
/// and the whole x), each rank computes a contiguous run of the tasks (about 1/R of the kernel
/// evaluations) and one allgather gives every rank every task's rows: y is bit for bit the
/// one-process product, on every rank.
class MatrixFreeOperator final : public LinearOperator {
 public:
  static constexpr Eigen::Index kRowChunk = 256;
  static constexpr Eigen::Index kColumnTile = 512;

  enum Precision { kDouble, kSingle };
  /// kSingle: kernel products by Kernel::AccumulateProductSingle on float copies of the scaled
  /// states (the kernel must SupportsSingleProduct()); the combination below stays in double.
  MatrixFreeOperator(const KrrProblem& problem, const kernels::Kernel& state_kernel, double shift,
                     double gamma, Precision precision = kDouble,
                     const base::Comm* comm = nullptr);
  Eigen::Index size() const override { return problem_.n; }
  void Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
             Eigen::Ref<Eigen::VectorXd> y) const override;
  double KernelEvaluationsPerApply() const override { return evaluations_; }

 private:
  struct Task {
    int term;  ///< -1: rows of K in action block `action`; b >= 0: rows of C's term b
    int action;
    Eigen::Index begin;  ///< first row (sorted position for K, index into the term for C)
    Eigen::Index length;
  };
  const KrrProblem& problem_;
  const kernels::Kernel& kernel_;
  double shift_;
  double gamma_;
  double evaluations_ = 0.0;
  std::vector<Task> tasks_;
  Precision precision_;
  Eigen::MatrixXf states_single_;                // kSingle: Scaled(states) in float
  std::vector<Eigen::MatrixXf> next_single_;     // kSingle: per term b, Scaled(next states)
  mutable Eigen::VectorXf x_single_;             // kSingle: the input in float
  mutable std::vector<Eigen::MatrixXd> tiles_;   // one per thread
  mutable Eigen::VectorXd k_part_;               // K x
  mutable std::vector<Eigen::VectorXd> c_part_;  // per term b: k_S(s'_rows, Z_b) x_b
  // A distributed product: this rank's tasks [first_task_, last_task_), every rank's first task.
  const base::Comm* comm_ = nullptr;
  Eigen::Index first_task_ = 0, last_task_ = 0;
  std::vector<Eigen::Index> rank_first_task_;
  mutable std::vector<double> send_;
  mutable std::vector<char> received_;
  // The output rows of task t.
  Eigen::Ref<Eigen::VectorXd> TaskOutput(const Task& task) const;
};

}  // namespace rkhs::eval::internal
