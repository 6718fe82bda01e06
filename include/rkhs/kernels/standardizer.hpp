// rkhs/standardizer.hpp — per-dimension standardization of inputs (z = (x - mean) / scale).
#pragma once

#include "rkhs/base/state_archive.hpp"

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

/// Running per-dimension mean and (population) variance of every row added so far, merged batch
/// by batch with Chan et al.'s pairwise update (no catastrophic cancellation: each batch's
/// centred second moment is computed about its own mean). Current() is then the Standardizer
/// that Standardizer::Fit would give on all the rows at once (to rounding).
class RunningMoments {
 public:
  /// Adds the rows of X (any n >= 0; the first non-empty batch fixes the dimension). Throws
  /// rkhs::Error on a dimension mismatch.
  void Add(const Eigen::Ref<const Eigen::MatrixXd>& X);
  /// Rows added so far.
  Eigen::Index count() const { return count_; }
  /// The standardizer of the rows so far (constant dimensions keep scale 1, as Fit). Throws
  /// rkhs::Error before any row was added.
  Standardizer Current() const;
  /// Its state, bit for bit (a checkpoint's).
  void Transfer(base::StateArchive& ar);

 private:
  Eigen::Index count_ = 0;
  Eigen::RowVectorXd mean_;
  Eigen::RowVectorXd m2_;  ///< sum of squared deviations from the running mean
};

/// The median heuristic per dimension: h_k = median over pairs i < j of |x_ik - x_jk|, on at most
/// `max_rows` rows of X (the first ones; all pairs of them). A dimension whose median is 0 (e.g.
/// constant, or mostly tied) gets 1. Throws rkhs::Error on fewer than 2 rows.
Eigen::VectorXd MedianBandwidths(const Eigen::Ref<const Eigen::MatrixXd>& X, Eigen::Index max_rows);

}  // namespace rkhs::kernels
