// rkhs/irl/features.hpp — linear rewards r(s, a) = theta . psi(s, a) on a tabular MDP: the
// feature matrix Psi ((S A) x d, row s * A + a), rewards of a parameter, feature expectations
// E_rho[psi], the least-squares projection of a function of (s, a) onto span psi, and the
// identifiable subspace of theta (docs/design.md §6).
//
// The dual G(theta) is invariant to adding a constant to r. A direction v of theta is a null
// direction when Psi v is constant over all (s, a) (for one-hot features: v = c 1, a constant
// shift of r); G, its gradient and every Fisher matrix are blind to it. Condition numbers and
// inverses in this module live on the orthogonal complement of those directions, spanned by the
// columns of IdentifiableSubspace().
#pragma once

#include <Eigen/Dense>

#include "rkhs/tabular/mdp.hpp"

namespace rkhs::irl {

/// The largest S * A for which the dense matrices of this module (Psi for one-hot features,
/// Fisher and Hessian matrices, d x d) are formed. 20000 pairs: a 20000 x 20000 matrix is 3.2 GB.
inline constexpr long long kMaxDensePairs = 20000;

/// An S x A matrix as the vector of length S A indexed s * A + a (TabularMdp::Row).
Eigen::VectorXd FlattenStateAction(const Eigen::Ref<const Eigen::MatrixXd>& m);
/// The inverse of FlattenStateAction.
Eigen::MatrixXd UnflattenStateAction(const Eigen::Ref<const Eigen::VectorXd>& v, int num_states,
                                     int num_actions);

/// Psi, (S A) x d (the identity for one-hot features). Throws rkhs::Error for one-hot features
/// with S A > kMaxDensePairs.
Eigen::MatrixXd FeatureMatrix(const tabular::TabularMdp& mdp);

/// S x A rewards r(s, a) = theta . psi(s, a). Throws rkhs::Error unless theta has d finite
/// entries.
Eigen::MatrixXd RewardsOf(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::VectorXd>& theta);

/// E_rho[psi] = sum_{s,a} rho(s, a) psi(s, a) (d) for an S x A weight matrix rho.
Eigen::VectorXd FeatureExpectation(const tabular::TabularMdp& mdp,
                                   const Eigen::Ref<const Eigen::MatrixXd>& rho);

/// The diagonal of Psi^T diag(w) Psi (d) for an S x A weight matrix w: sum_{s,a} w(s, a)
/// psi_k(s, a)^2 (for one-hot features w flattened). Jacobi preconditioners of the Fisher and
/// Hessian products.
Eigen::VectorXd FeatureDiagonal(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::MatrixXd>& w);

/// The projection of f (S x A) onto span psi up to a constant: w of the least-squares fit
/// f(s, a) ~ psi(s, a) . w + c over (w, c), the minimum-norm w (a complete orthogonal
/// decomposition of Psi). When the constant vector is in span Psi (one-hot features, features
/// with a constant column) c is taken 0 and w = argmin_w |Psi w - f|^2 (the constant then maps
/// to a null direction of G); for one-hot features w is exactly f flattened. Without the free
/// offset c, a log-ratio log(rho_E / rho_pi) = Psi (phi_E - phi_rho) + log(Z_rho / Z_E) under
/// the write-up's Assumption 3.1 would leak log(Z_rho / Z_E) Psi^+ 1 into w.
Eigen::VectorXd ProjectOntoFeatures(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::MatrixXd>& f);

/// An orthonormal basis U (d x k, k = rank of the centred Psi) of the directions of theta that
/// change G: the complement of {v : Psi v constant}. For one-hot features k = S A - 1.
Eigen::MatrixXd IdentifiableSubspace(const tabular::TabularMdp& mdp);

/// An orthonormal basis N (d x (d - k)) of the null directions {v : Psi v constant}: the
/// orthogonal complement of IdentifiableSubspace() without forming it. For one-hot features the
/// single column 1 / sqrt(d) (any S A; no dense matrix).
Eigen::MatrixXd NullDirections(const tabular::TabularMdp& mdp);

}  // namespace rkhs::irl
