#include "rkhs/kernels/standardizer.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"

namespace rkhs::kernels {

// Constant dimensions keep scale 1 (they carry no information; dividing by ~0 would blow up).
static void KeepConstantDimensionsAtOne(Standardizer& t) {
  for (Eigen::Index k = 0; k < t.scale.size(); ++k)
    if (!(t.scale[k] > 1e-12 * (1.0 + std::abs(t.mean[k])))) t.scale[k] = 1.0;
}

Standardizer Standardizer::Fit(const Eigen::Ref<const Eigen::MatrixXd>& X) {
  if (X.rows() == 0) throw Error("standardize: no data (0 rows)");
  Standardizer t;
  t.mean = X.colwise().mean();
  t.scale = ((X.rowwise() - t.mean).array().square().colwise().mean()).sqrt();
  KeepConstantDimensionsAtOne(t);
  return t;
}

void RunningMoments::Add(const Eigen::Ref<const Eigen::MatrixXd>& X) {
  if (X.rows() == 0) return;
  if (count_ == 0) {
    mean_ = Eigen::RowVectorXd::Zero(X.cols());
    m2_ = Eigen::RowVectorXd::Zero(X.cols());
  } else if (X.cols() != mean_.size()) {
    throw Error("running standardization: batch dimension " + std::to_string(X.cols()) +
                " does not match " + std::to_string(mean_.size()));
  }
  const double nb = static_cast<double>(X.rows());
  const double na = static_cast<double>(count_);
  const Eigen::RowVectorXd mean_b = X.colwise().mean();
  const Eigen::RowVectorXd m2_b = (X.rowwise() - mean_b).array().square().colwise().sum();
  const Eigen::RowVectorXd delta = mean_b - mean_;
  const double n = na + nb;
  mean_ += delta * (nb / n);
  m2_ += m2_b + delta.array().square().matrix() * (na * nb / n);
  count_ += X.rows();
}

Standardizer RunningMoments::Current() const {
  if (count_ == 0) throw Error("running standardization: no rows added yet");
  Standardizer t;
  t.mean = mean_;
  t.scale = (m2_ / static_cast<double>(count_)).array().sqrt();
  KeepConstantDimensionsAtOne(t);
  return t;
}

Eigen::VectorXd MedianBandwidths(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                 Eigen::Index max_rows) {
  const Eigen::Index n = std::min(X.rows(), max_rows);
  if (n < 2) throw Error("median heuristic: needs >= 2 rows, got " + std::to_string(n));
  Eigen::VectorXd h(X.cols());
  std::vector<double> gaps;
  gaps.reserve(static_cast<std::size_t>(n * (n - 1) / 2));
  for (Eigen::Index k = 0; k < X.cols(); ++k) {
    gaps.clear();
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = i + 1; j < n; ++j) gaps.push_back(std::abs(X(i, k) - X(j, k)));
    // The lower median of the pair distances (nth_element: O(n^2) per dimension).
    const auto mid = gaps.begin() + static_cast<std::ptrdiff_t>((gaps.size() - 1) / 2);
    std::nth_element(gaps.begin(), mid, gaps.end());
    h[k] = *mid > 0.0 ? *mid : 1.0;
  }
  return h;
}

Standardizer Standardizer::Identity(Eigen::Index d) {
  Standardizer t;
  t.mean = Eigen::RowVectorXd::Zero(d);
  t.scale = Eigen::RowVectorXd::Ones(d);
  return t;
}

Eigen::MatrixXd Standardizer::Apply(const Eigen::Ref<const Eigen::MatrixXd>& X) const {
  if (X.cols() != mean.size())
    throw Error("standardize: input dimension " + std::to_string(X.cols()) +
                " does not match the fitted dimension " + std::to_string(mean.size()));
  Eigen::MatrixXd Z(X.rows(), X.cols());
  for (Eigen::Index i = 0; i < X.rows(); ++i) Z.row(i) = ApplyRow(X.row(i));
  return Z;
}

void RunningMoments::Transfer(base::StateArchive& ar) {
  ar.Field("moments.count", count_);
  ar.Field("moments.mean", mean_);
  ar.Field("moments.m2", m2_);
}

}  // namespace rkhs::kernels
