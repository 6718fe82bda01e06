#include "testing/spectra.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

namespace rkhs::testing {

Eigen::VectorXd SymmetricEigenvalues(const Eigen::MatrixXd& m) {
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(m).eigenvalues();
}

Eigen::VectorXcd Eigenvalues(const Eigen::MatrixXd& m) {
  return Eigen::EigenSolver<Eigen::MatrixXd>(m).eigenvalues();
}

Eigen::VectorXd SingularValues(const Eigen::MatrixXd& m) {
  return Eigen::JacobiSVD<Eigen::MatrixXd>(m).singularValues();
}

}  // namespace rkhs::testing
