// src/tabular/anderson.hpp — Anderson acceleration (type II; Walker & Ni 2011, "Anderson
// acceleration for fixed-point iterations") of a fixed-point iteration x <- T(x), the mixer that
// soft value iteration (`anderson`, rkhs/tabular/soft_values.hpp) and the iterative occupancy
// solve (`anderson`, rkhs/tabular/mdp.hpp) share (docs/design.md §6).
//
// With f_k = T(x_k) - x_k and the last m differences dF = [f_{j+1} - f_j], dG = [T(x_{j+1}) -
// T(x_j)], the next iterate is
//   x_{k+1} = T(x_k) - dG c,   c = argmin |f_k - dF c|_2
// (for an affine T this is GMRES on (I - T) x = b, restarted every m steps). The least squares
// is solved by its normal equations, the m x m Gram matrix dF^T dF kept up to date column by
// column and regularized by 1e-12 of its trace. Safeguard: when the caller's residual norm |f_k|
// exceeds twice the smallest one since the last restart, the history is dropped and the plain
// step x_{k+1} = T(x_k) is taken. The mixer never decides convergence: the callers' stop rules
// bound |T(x_k) - x*| from |f_k| for any x_k (T a gamma-contraction), so a mixed iterate changes
// only how fast they are met, never what they guarantee.
// Serial, fixed order of operations: the iterates do not depend on the thread count.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <limits>

namespace rkhs::tabular::internal {

class AndersonMixer {
 public:
  AndersonMixer(Eigen::Index n, int depth)
      : depth_(depth), df_(n, depth), dg_(n, depth), f_prev_(n), g_prev_(n),
        gram_(Eigen::MatrixXd::Zero(depth, depth)) {}

  /// x: the current iterate (overwritten with the next), g = T(x), residual = the caller's norm
  /// of g - x (the safeguard's measure).
  void Next(Eigen::VectorXd& x, const Eigen::VectorXd& g, double residual) {
    const Eigen::Index n = x.size();
    if (have_prev_ && residual > 2.0 * best_) Restart();  // drop the history, plain step
    if (!have_prev_) best_ = std::numeric_limits<double>::infinity();
    best_ = std::min(best_, residual);
    f_new_.resize(n);
    f_new_ = g - x;
    if (have_prev_) {
      const int slot = next_slot_;
      df_.col(slot) = f_new_ - f_prev_;
      dg_.col(slot) = g - g_prev_;
      next_slot_ = (next_slot_ + 1) % depth_;
      count_ = std::min(count_ + 1, depth_);
      for (int j = 0; j < count_; ++j) {
        const double v = df_.col(j).dot(df_.col(slot));
        gram_(j, slot) = v;
        gram_(slot, j) = v;
      }
    }
    f_prev_ = f_new_;
    g_prev_ = g;
    have_prev_ = true;
    if (count_ == 0) {
      x = g;
      return;
    }
    const Eigen::MatrixXd h = gram_.topLeftCorner(count_, count_);
    Eigen::VectorXd rhs(count_);
    for (int j = 0; j < count_; ++j) rhs(j) = df_.col(j).dot(f_new_);
    Eigen::MatrixXd reg = h;
    reg.diagonal().array() += 1e-12 * std::max(h.trace(), std::numeric_limits<double>::min());
    const Eigen::VectorXd c = reg.ldlt().solve(rhs);
    if (!c.allFinite()) {
      x = g;
      Restart();
      return;
    }
    x = g;
    for (int j = 0; j < count_; ++j) x.noalias() -= c(j) * dg_.col(j);
  }

  /// Restarts since construction (safeguard or a singular least squares).
  int restarts() const { return restarts_; }

 private:
  void Restart() {
    have_prev_ = false;
    count_ = 0;
    next_slot_ = 0;
    ++restarts_;
  }

  int depth_;
  Eigen::MatrixXd df_, dg_;  // n x depth ring buffers of residual and map differences
  Eigen::VectorXd f_prev_, g_prev_, f_new_;
  Eigen::MatrixXd gram_;  // df^T df over the filled slots
  int count_ = 0, next_slot_ = 0, restarts_ = 0;
  bool have_prev_ = false;
  double best_ = std::numeric_limits<double>::infinity();
};

}  // namespace rkhs::tabular::internal
