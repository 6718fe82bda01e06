// rkhs/search/adam.hpp — the Adam optimizer (Kingma & Ba 2015) as torch.optim.Adam implements it
// (bias-corrected moments, eps added to the corrected second moment's square root):
//   m <- b1 m + (1 - b1) g,  v <- b2 v + (1 - b2) g^2,
//   theta <- theta - lr (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps).
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/state_archive.hpp"

namespace rkhs::search {

class Adam {
 public:
  struct Options {
    double learning_rate = 2.5e-4;
    double beta1 = 0.9;
    double beta2 = 0.999;
    double eps = 1e-5;  ///< CleanRL's PPO setting (torch's default is 1e-8)
  };
  /// Throws rkhs::Error naming the field unless lr > 0, 0 <= b1, b2 < 1, eps > 0, size >= 1.
  Adam(Eigen::Index size, Options options);
  /// One step: params -= the update for gradient `grad` (same size).
  void Step(Eigen::Ref<Eigen::VectorXd> params, const Eigen::Ref<const Eigen::VectorXd>& grad);
  /// The learning rate of the following steps (linear annealing sets it per iteration).
  void set_learning_rate(double lr);
  double learning_rate() const { return options_.learning_rate; }
  int steps() const { return t_; }
  /// The moments, step count and learning rate, bit for bit (a checkpoint's).
  void Transfer(base::StateArchive& ar, const std::string& prefix);

 private:
  Options options_;
  Eigen::VectorXd m_, v_;
  int t_ = 0;
};

}  // namespace rkhs::search
