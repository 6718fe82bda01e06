// rkhs/kernels/kernels.hpp — positive-definite kernels on R^d (docs/design.md §2).
//
// A Kernel is a small value type: hyper-parameters in KernelParams, k(x, y) by operator(),
// and Gram blocks G(i, j) = k(x_i, y_j) assembled through one GEMM for the distance kernels
// (|x|^2 + |y|^2 - 2 x.y), threaded over column blocks with OpenMP. Points are the rows of an
// n x d matrix. Results do not depend on the number of threads (each entry is computed by
// exactly one thread with the same operations).
//
// Kernels (r = scaled distance |x - y| / h, or sqrt(sum_k ((x_k - y_k)/h_k)^2) per dimension):
//   gaussian   exp(-r^2 / 2)
//   laplace    exp(-r)                                  (equals matern12)
//   matern12   exp(-r)                                  RKHS = Sobolev H^{1/2 + d/2}
//   matern32   (1 + sqrt3 r) exp(-sqrt3 r)              RKHS = Sobolev H^{3/2 + d/2}
//   matern52   (1 + sqrt5 r + 5 r^2/3) exp(-sqrt5 r)    RKHS = Sobolev H^{5/2 + d/2}
//   wendland   phi_{l,k}(r), compact support r <= 1, l = floor(d/2) + k + 1
//              (Wendland 1995, "Piecewise polynomial, positive definite and compactly
//              supported radial functions of minimal degree"; positive definite on R^d)
//   ntk        neural tangent kernel of a ReLU network with L hidden layers (Jacot et al.
//              2018; the recursion of Arora et al. 2019, "On exact computation with an
//              infinitely wide neural net"), on inputs (x / h, bias)
//   delta      [x == y] (all coordinates equal): the tabular regime
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::kernels {

/// The kernel families listed above.
enum class KernelType {
  kGaussian,
  kLaplace,
  kMatern12,
  kMatern32,
  kMatern52,
  kWendland,
  kNtk,
  kDelta
};

/// The names every parser and printer reads (base::ParseEnum, base::EnumName).
constexpr auto EnumNamesOf(KernelType) {
  return base::EnumTable<KernelType, 8>{"kernel",
                                        {{{KernelType::kGaussian, "gaussian"},
                                          {KernelType::kLaplace, "laplace"},
                                          {KernelType::kMatern12, "matern12"},
                                          {KernelType::kMatern32, "matern32"},
                                          {KernelType::kMatern52, "matern52"},
                                          {KernelType::kWendland, "wendland"},
                                          {KernelType::kNtk, "ntk"},
                                          {KernelType::kDelta, "delta"}}}};
}

/// Hyper-parameters of a Kernel. Every field is published once by Schema() under its own name
/// ([kernel] in configs).
struct KernelParams {
  /// The kernel family. Default gaussian: smooth, positive definite in every dimension.
  KernelType type = KernelType::kGaussian;
  /// Length scale h > 0 of the distance kernels (and the Wendland support radius); the NTK
  /// divides its inputs by h. Default 1: right for standardized inputs.
  double bandwidth = 1.0;
  /// Per-dimension length scales h_k > 0; when non-empty it replaces `bandwidth` and its size
  /// must equal the input dimension. Default empty: `bandwidth` in every dimension.
  Eigen::VectorXd bandwidths;
  /// NTK: number of hidden ReLU layers L >= 1. Default 1 (one hidden layer).
  int ntk_depth = 1;
  /// NTK: constant appended to every (scaled) input, so that the origin is not degenerate and
  /// the kernel is strictly positive definite on distinct points. Default 1.
  double ntk_bias = 1.0;
  /// Wendland: smoothness k in {0, 1, 2} (the function is C^{2k}). Default 1 (C^2).
  int wendland_smoothness = 1;

  /// Every field: key, member, one-line description, validity rule. Keys: type, bandwidth,
  /// bandwidths, ntk_depth, ntk_bias, wendland_smoothness (the field names). Command-line
  /// aliases: kernel (type), bandwidth, bandwidths (the `rkhs fit-q` flags of docs/interfaces.md).
  static const base::OptionSchema<KernelParams>& Schema();

  /// Schema().Validate: true if every field is in range; otherwise false with
  /// "key = value: must be ..." in *why.
  bool IsValid(std::string* why) const;
};

/// A positive semi-definite kernel on R^d.
class Kernel {
 public:
  /// Gaussian with unit length scale.
  Kernel() = default;
  /// Throws rkhs::Error if `params` is not valid.
  explicit Kernel(KernelParams params);

  const KernelParams& params() const { return params_; }
  KernelType type() const { return params_.type; }

  /// True for kernels that are a function of the scaled distance r only.
  bool IsDistanceKernel() const;
  /// True if k(x, y) = 0 whenever the scaled distance exceeds 1 (Wendland).
  bool HasCompactSupport() const { return params_.type == KernelType::kWendland; }

  /// k(x, y) for two points of the same dimension.
  double operator()(const Eigen::Ref<const Eigen::VectorXd>& x,
                    const Eigen::Ref<const Eigen::VectorXd>& y) const;

  /// G(i, j) = k(X.row(i), Y.row(j)). G must already be X.rows() x Y.rows(); it is fully
  /// overwritten (no allocation of an n x n temporary). Throws rkhs::Error on a dimension
  /// mismatch.
  void Gram(const Eigen::Ref<const Eigen::MatrixXd>& X, const Eigen::Ref<const Eigen::MatrixXd>& Y,
            Eigen::Ref<Eigen::MatrixXd> G) const;
  /// As above, returning a new matrix.
  Eigen::MatrixXd Gram(const Eigen::Ref<const Eigen::MatrixXd>& X,
                       const Eigen::Ref<const Eigen::MatrixXd>& Y) const;

  /// The radial profile phi(r) of a distance kernel for input dimension d: k(x, y) = phi(r).
  double Profile(double r, int dim) const;

  /// In place: r2[i] (a squared distance of Scaled() points) <- phi(sqrt(r2[i])), for n
  /// entries. The one implementation of the profile that every evaluator applies (Gram, the
  /// policy's per-state and block evaluations), with the toolkit's vectorizable exp: each value
  /// depends only on its input (not on its position, alignment or the SIMD width), so results
  /// do not depend on how an evaluator lays out its buffers. Distance kernels only (throws
  /// std::logic_error otherwise).
  void ProfileOfSquaredDistances(double* r2, Eigen::Index n, int dim) const;

  /// Rows of X divided by the length scales (copies X; n x d is small next to a Gram matrix).
  Eigen::MatrixXd Scaled(const Eigen::Ref<const Eigen::MatrixXd>& X) const;

  /// True for the kernels AccumulateProductSingle evaluates: the exp-based distance kernels
  /// (gaussian, laplace, matern12, matern32, matern52).
  bool SupportsSingleProduct() const;
  /// y_i += sum_j k(x_i, z_j) v_j without storing the kernel matrix, in single precision: Xs
  /// (h x d) and Zs (w x d) are Scaled() points converted to float, column-major. Distances,
  /// the profile (an exp of relative error ~1e-7) and the products k v_j are computed in float
  /// and summed in float over fixed chunks of 64 columns; the chunk sums are accumulated in
  /// double into y. Per entry the relative error is ~1e-6 (the float rounding of the inputs and
  /// of r^2), so a product carries a relative error of about 1e-6 and is meant for
  /// mixed-precision solvers that check their residual in double. Each y_i depends only on its
  /// own row (not on h, alignment or the SIMD width). Throws std::logic_error for a kernel without
  /// SupportsSingleProduct().
  void AccumulateProductSingle(const Eigen::Ref<const Eigen::MatrixXf>& Xs,
                               const Eigen::Ref<const Eigen::MatrixXf>& Zs,
                               const Eigen::Ref<const Eigen::VectorXf>& v,
                               Eigen::Ref<Eigen::VectorXd> y) const;

 private:
  void CheckDim(Eigen::Index dim, const char* what) const;
  KernelParams params_;
};

/// Squared scaled distances D(i, j) = |x_i - y_j|^2 of already scaled points, through one GEMM;
/// clamped at 0 against round-off. Exposed for the sparse (neighbour) assembly and benchmarks.
void SquaredDistances(const Eigen::Ref<const Eigen::MatrixXd>& Xs,
                      const Eigen::Ref<const Eigen::MatrixXd>& Ys, Eigen::Ref<Eigen::MatrixXd> D);

}  // namespace rkhs::kernels
