#include "operator.hpp"

#include <omp.h>

#include <algorithm>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::eval::internal {
namespace {
constexpr Eigen::Index kDenseRowChunk = 1024;
constexpr Eigen::Index kDenseColumnChunk = 256;
// Below this much work per product (multiply-adds or kernel evaluations) a parallel region
// costs more than it saves — far more on an oversubscribed machine, where a descheduled
// thread stalls the barrier. The fixed chunks make the result the same either way.
constexpr double kParallelWork = 1 << 20;
}  // namespace

void DenseOperator::Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
                          Eigen::Ref<Eigen::VectorXd> y) const {
  // y = sum_c A(:, chunk c) x(chunk c) over fixed column chunks: each task streams whole
  // contiguous columns (a row-chunk split reads 2 KiB from each of n columns, a TLB miss per
  // column, and measured 34 GB/s against the triad's 52). The partial vectors are summed in
  // chunk order, so the result does not depend on the thread count.
  const Eigen::Index n = matrix_.rows(), m = matrix_.cols();
  const Eigen::Index chunks = (m + kDenseColumnChunk - 1) / kDenseColumnChunk;
  const bool parallel = static_cast<double>(n) * static_cast<double>(m) >= kParallelWork;
  if (!parallel || chunks == 1) {
    y.noalias() = matrix_ * x;
    return;
  }
  if (partial_.rows() != n || partial_.cols() != chunks) partial_.resize(n, chunks);
#pragma omp parallel for num_threads(base::Threads()) schedule(static)
  for (Eigen::Index c = 0; c < chunks; ++c) {
    const Eigen::Index c0 = c * kDenseColumnChunk;
    const Eigen::Index w = std::min(kDenseColumnChunk, m - c0);
    partial_.col(c).noalias() = matrix_.middleCols(c0, w) * x.segment(c0, w);
  }
  // Fixed-order reduction, parallel over rows.
#pragma omp parallel for num_threads(base::Threads()) schedule(static)
  for (Eigen::Index r0 = 0; r0 < n; r0 += kDenseRowChunk) {
    const Eigen::Index len = std::min(kDenseRowChunk, n - r0);
    auto out = y.segment(r0, len);
    out = partial_.col(0).segment(r0, len);
    for (Eigen::Index c = 1; c < chunks; ++c) out += partial_.col(c).segment(r0, len);
  }
}

MatrixFreeOperator::MatrixFreeOperator(const KrrProblem& problem,
                                       const kernels::Kernel& state_kernel, double shift,
                                       double gamma, Precision precision,
                                       const base::Comm* comm)
    : problem_(problem),
      kernel_(state_kernel),
      shift_(shift),
      gamma_(gamma),
      precision_(precision),
      comm_(comm) {
  if (precision_ == kSingle) {
    RKHS_CHECK(kernel_.SupportsSingleProduct(),
               "single-precision operator of a kernel without one");
    states_single_ = kernel_.Scaled(problem_.states).cast<float>();
    next_single_.resize(problem_.num_actions);
    for (int b = 0; b < problem_.num_actions; ++b)
      next_single_[b] = kernel_.Scaled(problem_.terms[b].next_states).cast<float>();
  }
  const int A = problem_.num_actions;
  for (int a = 0; a < A; ++a)
    for (Eigen::Index r = 0; r < problem_.BlockSize(a); r += kRowChunk)
      tasks_.push_back(
          {-1, a, problem_.BlockBegin(a) + r, std::min(kRowChunk, problem_.BlockSize(a) - r)});
  c_part_.resize(A);
  for (int b = 0; b < A; ++b) {
    const Eigen::Index m = static_cast<Eigen::Index>(problem_.terms[b].rows.size());
    if (problem_.BlockSize(b) == 0) continue;  // no centres of action b: the term is zero
    for (Eigen::Index r = 0; r < m; r += kRowChunk)
      tasks_.push_back({b, b, r, std::min(kRowChunk, m - r)});
    c_part_[b].resize(m);
  }
  k_part_.resize(problem_.n);
  evaluations_ = KernelEvaluationsOfK(problem_) + KernelEvaluationsOfC(problem_);
  // The ranks' runs of tasks: rank r takes the tasks whose cumulative kernel evaluations start
  // in [W r / R, W (r + 1) / R), W the evaluations of one product.
  const Eigen::Index num_tasks = static_cast<Eigen::Index>(tasks_.size());
  last_task_ = num_tasks;
  if (comm_ && comm_->size() > 1) {
    const int R = comm_->size();
    rank_first_task_.assign(static_cast<std::size_t>(R) + 1, num_tasks);
    rank_first_task_[0] = 0;
    double done = 0.0;
    int r = 1;
    for (Eigen::Index t = 0; t < num_tasks; ++t) {
      while (r < R && done >= evaluations_ * r / R) rank_first_task_[static_cast<std::size_t>(r++)] = t;
      const Task& task = tasks_[static_cast<std::size_t>(t)];
      done += static_cast<double>(task.length) * static_cast<double>(problem_.BlockSize(task.action));
    }
    first_task_ = rank_first_task_[static_cast<std::size_t>(comm_->rank())];
    last_task_ = rank_first_task_[static_cast<std::size_t>(comm_->rank()) + 1];
  }
}

Eigen::Ref<Eigen::VectorXd> MatrixFreeOperator::TaskOutput(const Task& task) const {
  return task.term < 0 ? k_part_.segment(task.begin, task.length)
                       : c_part_[task.action].segment(task.begin, task.length);
}

void MatrixFreeOperator::Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
                               Eigen::Ref<Eigen::VectorXd> y) const {
  const KrrProblem& p = problem_;
  const int threads = base::Threads();
  const bool single = precision_ == kSingle;
  if (single) x_single_ = x.cast<float>();
  if (static_cast<int>(tiles_.size()) < threads) tiles_.resize(threads);
  const Eigen::Index first = first_task_, num_tasks = last_task_;

#pragma omp parallel num_threads(threads) if (evaluations_ >= kParallelWork)
  {
    Eigen::MatrixXd& tile = tiles_[omp_get_thread_num()];
    if (!single && (tile.rows() != kRowChunk || tile.cols() != kColumnTile))
      tile.resize(kRowChunk, kColumnTile);
#pragma omp for schedule(static)
    for (Eigen::Index t = first; t < num_tasks; ++t) {
      const Task& task = tasks_[t];
      const int b = task.action;
      const Eigen::Index col0 = p.BlockBegin(b);
      const Eigen::Index ncols = p.BlockSize(b);
      // Rows of K (own action block) or of C's term b, against the centres of action b.
      Eigen::Ref<const Eigen::MatrixXd> rows =
          task.term < 0
              ? Eigen::Ref<const Eigen::MatrixXd>(p.states.middleRows(task.begin, task.length))
              : Eigen::Ref<const Eigen::MatrixXd>(
                    p.terms[b].next_states.middleRows(task.begin, task.length));
      auto out = task.term < 0 ? k_part_.segment(task.begin, task.length)
                               : c_part_[b].segment(task.begin, task.length);
      out.setZero();
      if (single) {
        const Eigen::MatrixXf& rows_single = task.term < 0 ? states_single_ : next_single_[b];
        kernel_.AccumulateProductSingle(rows_single.middleRows(task.begin, task.length),
                                        states_single_.middleRows(col0, ncols),
                                        x_single_.segment(col0, ncols), out);
        continue;
      }
      for (Eigen::Index c0 = 0; c0 < ncols; c0 += kColumnTile) {
        const Eigen::Index w = std::min(kColumnTile, ncols - c0);
        auto g = tile.topLeftCorner(task.length, w);
        kernel_.Gram(rows, p.states.middleRows(col0 + c0, w), g);
        out.noalias() += g * x.segment(col0 + c0, w);
      }
    }
  }

  // A distributed product: every rank's task rows, in task order (each rank's run follows the
  // previous rank's), to every rank.
  if (comm_ && comm_->size() > 1) {
    send_.clear();
    for (Eigen::Index t = first; t < num_tasks; ++t) {
      const auto out = TaskOutput(tasks_[static_cast<std::size_t>(t)]);
      send_.insert(send_.end(), out.data(), out.data() + out.size());
    }
    std::vector<std::size_t> sizes;
    comm_->AllgatherBytes(send_.data(), send_.size() * sizeof(double), received_, sizes);
    const double* at = reinterpret_cast<const double*>(received_.data());
    for (std::size_t t = 0; t < tasks_.size(); ++t) {
      auto out = TaskOutput(tasks_[t]);
      std::copy(at, at + out.size(), out.data());
      at += out.size();
    }
  }

  // Combine in a fixed order: y = shift x + K x - gamma sum_b diag(w_b) C_b x.
  y = shift_ * x + k_part_;
  for (int b = 0; b < p.num_actions; ++b) {
    if (p.BlockSize(b) == 0) continue;
    const NextActionTerm& term = p.terms[b];
    for (Eigen::Index q = 0; q < static_cast<Eigen::Index>(term.rows.size()); ++q)
      y[term.rows[q]] -= gamma_ * term.weights[q] * c_part_[b][q];
  }
}

}  // namespace rkhs::eval::internal
