// rkhs/standardizer.hpp — per-dimension standardization of inputs (z = (x - mean) / scale).
#pragma once

#include <Eigen/Dense>

namespace rkhs::kernels {

/// Affine per-dimension map fitted on a data set: z_k = (x_k - mean_k) / scale_k, where scale_k is
/// the sample standard deviation (population form, 1/n), or 1 where a dimension is constant.
struct Standardizer {
  Eigen::RowVectorXd mean;   ///< per-dimension mean (1 x d)
  Eigen::RowVectorXd scale;  ///< per-dimension standard deviation, > 0 (1 x d)

  /// Fits mean and scale on the rows of X (n >= 1). Throws rkhs::Error on empty input.
  static Standardizer Fit(const Eigen::Ref<const Eigen::MatrixXd>& X);
  /// The identity map of dimension d.
  static Standardizer Identity(Eigen::Index d);
  /// Applies the map to the rows of X. Throws rkhs::Error on a dimension mismatch.
  Eigen::MatrixXd Apply(const Eigen::Ref<const Eigen::MatrixXd>& X) const;
  /// The map of one row (no dimension check): the same operations as Apply, so a point mapped
  /// either way is bit-identical (kernels that compare inputs exactly, delta, rely on it).
  template <typename Row>
  Eigen::RowVectorXd ApplyRow(const Row& x) const {
    return (x - mean).array() / scale.array();
  }
  Eigen::Index dim() const { return mean.size(); }
};

}  // namespace rkhs::kernels
