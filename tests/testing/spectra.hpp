// testing/spectra.hpp — spectra of dense matrices for tests, compiled once (spectra.cpp) instead
// of in every test file that needs one: each Eigen decomposition type instantiated in a test file
// cost 10-17 s of its compile time (docs/developer_guide.md, "Build time").
#pragma once

#include <Eigen/Dense>

namespace rkhs::testing {

/// The eigenvalues of the symmetric matrix whose lower triangle is m's, ascending
/// (Eigen::SelfAdjointEigenSolver).
Eigen::VectorXd SymmetricEigenvalues(const Eigen::MatrixXd& m);

/// The eigenvalues of a square matrix, in Eigen::EigenSolver's order (none in particular).
Eigen::VectorXcd Eigenvalues(const Eigen::MatrixXd& m);

/// The singular values, descending (Eigen::JacobiSVD).
Eigen::VectorXd SingularValues(const Eigen::MatrixXd& m);

}  // namespace rkhs::testing
