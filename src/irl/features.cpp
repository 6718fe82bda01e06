// Linear rewards on tabular MDPs: the feature matrix, rewards, expectations, projections.
#include "rkhs/irl/features.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::irl {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The constant vector counts as in span Psi when its residual off span Psi has RMS entry below
// this (round-off of a least-squares solve of a well-scaled Psi is ~1e-15; 1e-9 leaves room for
// condition numbers up to ~1e6).
constexpr double kConstantInSpanTolerance = 1e-9;

Eigen::VectorXd FlattenStateAction(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  const RowMajorMatrix r = m;
  return Eigen::Map<const Eigen::VectorXd>(r.data(), r.size());
}

Eigen::MatrixXd UnflattenStateAction(const Eigen::Ref<const Eigen::VectorXd>& v, int num_states,
                                     int num_actions) {
  RKHS_CHECK(v.size() == static_cast<Eigen::Index>(num_states) * num_actions, "size mismatch");
  return Eigen::Map<const RowMajorMatrix>(v.data(), num_states, num_actions);
}

Eigen::MatrixXd FeatureMatrix(const tabular::TabularMdp& mdp) {
  if (!mdp.one_hot_features()) return mdp.features;
  const long long n = static_cast<long long>(mdp.num_states) * mdp.num_actions;
  if (n > kMaxDensePairs) {
    throw Error("one-hot features of S * A = " + std::to_string(n) +
                " pairs: dense feature matrices are limited to " + std::to_string(kMaxDensePairs));
  }
  return Eigen::MatrixXd::Identity(n, n);
}

Eigen::MatrixXd RewardsOf(const tabular::TabularMdp& mdp,
                          const Eigen::Ref<const Eigen::VectorXd>& theta) {
  if (theta.size() != mdp.feature_dim()) {
    throw Error("theta has " + std::to_string(theta.size()) +
                " entries: must have the feature dimension d = " + std::to_string(mdp.feature_dim()));
  }
  for (Eigen::Index k = 0; k < theta.size(); ++k)
    if (!std::isfinite(theta(k))) throw Error(FieldValue("theta[" + std::to_string(k) + "]", theta(k)) + ": must be finite");
  if (mdp.one_hot_features()) return UnflattenStateAction(theta, mdp.num_states, mdp.num_actions);
  return UnflattenStateAction(mdp.features * theta, mdp.num_states, mdp.num_actions);
}

Eigen::VectorXd FeatureExpectation(const tabular::TabularMdp& mdp,
                                   const Eigen::Ref<const Eigen::MatrixXd>& rho) {
  RKHS_CHECK(rho.rows() == mdp.num_states && rho.cols() == mdp.num_actions, "rho shape");
  const Eigen::VectorXd flat = FlattenStateAction(rho);
  if (mdp.one_hot_features()) return flat;
  return mdp.features.transpose() * flat;
}

Eigen::VectorXd FeatureDiagonal(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::MatrixXd>& w) {
  RKHS_CHECK(w.rows() == mdp.num_states && w.cols() == mdp.num_actions, "w shape");
  const Eigen::VectorXd flat = FlattenStateAction(w);
  if (mdp.one_hot_features()) return flat;
  return (mdp.features.array().square().colwise() * flat.array()).colwise().sum().transpose();
}

Eigen::VectorXd ProjectOntoFeatures(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::MatrixXd>& f) {
  const Eigen::VectorXd flat = FlattenStateAction(f);
  if (mdp.one_hot_features()) return flat;
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(mdp.features);
  // f = Psi w + c 1 by least squares in (w, c). When 1 is in span Psi the split is not unique
  // and c = 0 (the constant is then a null direction of G); otherwise c is the coefficient of
  // the part of 1 orthogonal to span Psi (Frisch-Waugh): c = u.f / u.u, u = 1 - Psi Psi^+ 1.
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(flat.size());
  const Eigen::VectorXd u = ones - mdp.features * cod.solve(ones);
  const double n = static_cast<double>(flat.size());
  if (u.squaredNorm() <= kConstantInSpanTolerance * kConstantInSpanTolerance * n)
    return cod.solve(flat);
  const double c = u.dot(flat) / u.squaredNorm();
  return cod.solve(flat - c * ones);
}

namespace {

// General features: the right singular vectors of the column-centred Psi (Psi v is constant iff
// the centred Psi maps v to 0) and its numerical rank.
Eigen::MatrixXd CentredRightSingularVectors(const tabular::TabularMdp& mdp, Eigen::Index* rank) {
  const Eigen::MatrixXd& psi = mdp.features;
  const Eigen::MatrixXd centred = psi.rowwise() - psi.colwise().mean();
  Eigen::BDCSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeFullV);
  const Eigen::VectorXd& sv = svd.singularValues();
  const double cut = sv.size() > 0 ? sv(0) * 1e-10 * static_cast<double>(std::max(psi.rows(), psi.cols())) : 0.0;
  *rank = 0;
  while (*rank < sv.size() && sv(*rank) > cut) ++*rank;
  return svd.matrixV();
}

}  // namespace

Eigen::MatrixXd IdentifiableSubspace(const tabular::TabularMdp& mdp) {
  const Eigen::MatrixXd psi = FeatureMatrix(mdp);
  if (mdp.one_hot_features()) {
    // The complement of u = 1 / sqrt(n): columns 2..n of the Householder reflection that maps
    // e_1 to u.
    const Eigen::Index n = psi.rows();
    if (n == 1) return Eigen::MatrixXd(1, 0);
    Eigen::VectorXd v = -Eigen::VectorXd::Constant(n, 1.0 / std::sqrt(static_cast<double>(n)));
    v(0) += 1.0;
    v.normalize();
    const Eigen::MatrixXd h = Eigen::MatrixXd::Identity(n, n) - 2.0 * v * v.transpose();
    return h.rightCols(n - 1);
  }
  // U spans the row space of the centred Psi (its right singular vectors with non-negligible
  // singular values).
  Eigen::Index rank = 0;
  const Eigen::MatrixXd v = CentredRightSingularVectors(mdp, &rank);
  return v.leftCols(rank);
}

Eigen::MatrixXd NullDirections(const tabular::TabularMdp& mdp) {
  if (mdp.one_hot_features()) {
    const Eigen::Index n = mdp.feature_dim();
    return Eigen::MatrixXd::Constant(n, 1, 1.0 / std::sqrt(static_cast<double>(n)));
  }
  Eigen::Index rank = 0;
  const Eigen::MatrixXd v = CentredRightSingularVectors(mdp, &rank);
  return v.rightCols(v.cols() - rank);
}

}  // namespace rkhs::irl
