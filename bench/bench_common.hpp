// Helpers the benchmark programs share (header only: each bench/bench_<topic>.cpp is its own
// program).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <random>

namespace rkhs::bench {

// A rows x cols matrix of independent N(0, 1) entries, filled in storage (column-major) order
// from std::mt19937_64(seed): the same matrix for the same seed on every run.
inline Eigen::MatrixXd NormalMatrix(Eigen::Index rows, Eigen::Index cols, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd X(rows, cols);
  for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = normal(rng);
  return X;
}

}  // namespace rkhs::bench
