#include "rkhs/kernels/standardizer.hpp"

#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::kernels {

Standardizer Standardizer::Fit(const Eigen::Ref<const Eigen::MatrixXd>& X) {
  if (X.rows() == 0) throw Error("standardize: no data (0 rows)");
  Standardizer t;
  t.mean = X.colwise().mean();
  t.scale = ((X.rowwise() - t.mean).array().square().colwise().mean()).sqrt();
  // Constant dimensions keep scale 1 (they carry no information; dividing by ~0 would blow up).
  for (Eigen::Index k = 0; k < t.scale.size(); ++k)
    if (!(t.scale[k] > 1e-12 * (1.0 + std::abs(t.mean[k])))) t.scale[k] = 1.0;
  return t;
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

}  // namespace rkhs::kernels
