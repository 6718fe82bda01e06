// Kernels on R^d: parameters, pointwise evaluation and GEMM-based Gram assembly.
#include "rkhs/kernels.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "rkhs/error.hpp"

namespace rkhs::kernels {
namespace {

constexpr double kSqrt3 = 1.7320508075688772;
constexpr double kSqrt5 = 2.23606797749979;
// Gram tiles computed by one thread at a time: the GEMM result and the element-wise transform
// stay in cache together.
constexpr Eigen::Index kGramColumnBlock = 64;
// Rows per tile: a 1024 x 64 tile is 512 KiB, inside L2.
constexpr Eigen::Index kGramRowBlock = 1024;

// Wendland exponent l = floor(d/2) + k + 1 (positive definite on R^d).
int WendlandL(int dim, int k) { return dim / 2 + k + 1; }

double WendlandProfile(double r, int dim, int k) {
  if (r >= 1.0) return 0.0;
  const int l = WendlandL(dim, k);
  const double t = 1.0 - r;
  double power = 1.0;  // (1 - r)^(l + k), by multiplication: pow() is 10x slower here
  for (int q = 0; q < l + k; ++q) power *= t;
  switch (k) {
    case 0: return power;
    case 1: return power * ((l + 1) * r + 1.0);
    default: return power * ((l * l + 4.0 * l + 3.0) * r * r + (3.0 * l + 6.0) * r + 3.0) / 3.0;
  }
}

// Turns a block of inner products P(i, j) = x_i.y_j into kernel values in place, one column
// at a time (fused: one read and one write per entry while the column sits in L1):
// r^2 = max(|x_i|^2 + |y_j|^2 - 2 P(i, j), 0), then the radial profile.
void InnerProductsToDistanceKernel(const KernelParams& p, int dim, const Eigen::VectorXd& xn,
                                   const Eigen::Ref<const Eigen::VectorXd>& yn,
                                   Eigen::Ref<Eigen::MatrixXd> block) {
  for (Eigen::Index j = 0; j < block.cols(); ++j) {
    auto col = block.col(j).array();
    const double ynj = yn[j];
    switch (p.type) {
      case KernelType::kGaussian:
        col = (-0.5 * (xn.array() + ynj - 2.0 * col).max(0.0)).exp();
        break;
      case KernelType::kLaplace:
      case KernelType::kMatern12:
        col = (-(xn.array() + ynj - 2.0 * col).max(0.0).sqrt()).exp();
        break;
      case KernelType::kMatern32:
        col = kSqrt3 * (xn.array() + ynj - 2.0 * col).max(0.0).sqrt();
        col = (1.0 + col) * (-col).exp();
        break;
      case KernelType::kMatern52:
        col = kSqrt5 * (xn.array() + ynj - 2.0 * col).max(0.0).sqrt();  // sqrt5 r
        col = (1.0 + col + col.square() / 3.0) * (-col).exp();
        break;
      case KernelType::kWendland:
        col = (xn.array() + ynj - 2.0 * col).max(0.0).sqrt();
        for (Eigen::Index i = 0; i < col.size(); ++i)
          col[i] = WendlandProfile(col[i], dim, p.wendland_smoothness);
        break;
      case KernelType::kNtk:
      case KernelType::kDelta:
        RKHS_CHECK(false, "not a distance kernel");
    }
  }
}

// NTK of a ReLU network with `depth` hidden layers from the inner product and the two squared
// norms of the (scaled, bias-augmented) inputs; Arora et al. 2019 with c_sigma = 2, so that
// Sigma^h(x, x) = |x|^2 at every layer.
double NtkFromInnerProducts(double xy, double xx, double yy, int depth) {
  const double norm = std::sqrt(xx * yy);
  if (norm == 0.0) return xy;  // Theta = Sigma^0 = 0 when an input is zero
  double sigma = xy;           // Sigma^0
  double theta = xy;           // Theta^0
  for (int h = 0; h < depth; ++h) {
    const double u = std::clamp(sigma / norm, -1.0, 1.0);
    const double angle = std::acos(u);
    const double sigma_dot = (std::numbers::pi - angle) / std::numbers::pi;
    sigma = norm * (std::sin(angle) + (std::numbers::pi - angle) * u) / std::numbers::pi;
    theta = theta * sigma_dot + sigma;
  }
  return theta;
}

}  // namespace

KernelType ParseKernelType(std::string_view name, std::string_view field) {
  if (name == "gaussian") return KernelType::kGaussian;
  if (name == "laplace") return KernelType::kLaplace;
  if (name == "matern12") return KernelType::kMatern12;
  if (name == "matern32") return KernelType::kMatern32;
  if (name == "matern52") return KernelType::kMatern52;
  if (name == "wendland") return KernelType::kWendland;
  if (name == "ntk") return KernelType::kNtk;
  if (name == "delta") return KernelType::kDelta;
  throw Error(std::string(field) + " = '" + std::string(name) +
              "': unknown kernel (expected gaussian, laplace, matern12, matern32, matern52, "
              "wendland, ntk or delta)");
}

std::string_view KernelTypeName(KernelType type) {
  switch (type) {
    case KernelType::kGaussian: return "gaussian";
    case KernelType::kLaplace: return "laplace";
    case KernelType::kMatern12: return "matern12";
    case KernelType::kMatern32: return "matern32";
    case KernelType::kMatern52: return "matern52";
    case KernelType::kWendland: return "wendland";
    case KernelType::kNtk: return "ntk";
    case KernelType::kDelta: return "delta";
  }
  return "unknown";
}

bool KernelParams::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(bandwidth > 0.0) || !std::isfinite(bandwidth))
    return fail(FieldValue("bandwidth", bandwidth) + ": must be a finite number > 0");
  for (Eigen::Index k = 0; k < bandwidths.size(); ++k) {
    if (!(bandwidths[k] > 0.0) || !std::isfinite(bandwidths[k]))
      return fail(FieldValue("bandwidths[" + std::to_string(k) + "]", bandwidths[k]) +
                  ": must be a finite number > 0");
  }
  if (ntk_depth < 1) return fail(FieldValue("ntk_depth", ntk_depth) + ": must be >= 1");
  if (!std::isfinite(ntk_bias)) return fail(FieldValue("ntk_bias", ntk_bias) + ": must be finite");
  if (wendland_smoothness < 0 || wendland_smoothness > 2)
    return fail(FieldValue("wendland_smoothness", wendland_smoothness) + ": must be 0, 1 or 2");
  return true;
}

Kernel::Kernel(KernelParams params) : params_(std::move(params)) {
  std::string why;
  if (!params_.IsValid(&why)) throw Error("kernel: " + why);
}

bool Kernel::IsDistanceKernel() const {
  return params_.type != KernelType::kNtk && params_.type != KernelType::kDelta;
}

void Kernel::CheckDim(Eigen::Index dim, const char* what) const {
  if (params_.bandwidths.size() > 0 && params_.bandwidths.size() != dim)
    throw Error(std::string(what) + ": input dimension " + std::to_string(dim) +
                " does not match bandwidths of size " + std::to_string(params_.bandwidths.size()));
}

Eigen::MatrixXd Kernel::Scaled(const Eigen::Ref<const Eigen::MatrixXd>& X) const {
  CheckDim(X.cols(), "kernel");
  if (params_.bandwidths.size() > 0)
    return X * params_.bandwidths.cwiseInverse().asDiagonal();
  return X / params_.bandwidth;
}

double Kernel::Profile(double r, int dim) const {
  switch (params_.type) {
    case KernelType::kGaussian: return std::exp(-0.5 * r * r);
    case KernelType::kLaplace:
    case KernelType::kMatern12: return std::exp(-r);
    case KernelType::kMatern32: return (1.0 + kSqrt3 * r) * std::exp(-kSqrt3 * r);
    case KernelType::kMatern52:
      return (1.0 + kSqrt5 * r + 5.0 * r * r / 3.0) * std::exp(-kSqrt5 * r);
    case KernelType::kWendland: return WendlandProfile(r, dim, params_.wendland_smoothness);
    case KernelType::kNtk:
    case KernelType::kDelta: break;
  }
  throw Error("kernel = " + std::string(KernelTypeName(params_.type)) +
              ": not a distance kernel, it has no radial profile");
}

double Kernel::operator()(const Eigen::Ref<const Eigen::VectorXd>& x,
                          const Eigen::Ref<const Eigen::VectorXd>& y) const {
  if (x.size() != y.size())
    throw Error("kernel: points of dimensions " + std::to_string(x.size()) + " and " +
                std::to_string(y.size()));
  CheckDim(x.size(), "kernel");
  if (params_.type == KernelType::kDelta) return (x.array() == y.array()).all() ? 1.0 : 0.0;
  Eigen::VectorXd xs = x, ys = y;
  if (params_.bandwidths.size() > 0) {
    xs.array() /= params_.bandwidths.array();
    ys.array() /= params_.bandwidths.array();
  } else {
    xs /= params_.bandwidth;
    ys /= params_.bandwidth;
  }
  if (params_.type == KernelType::kNtk) {
    const double b2 = params_.ntk_bias * params_.ntk_bias;
    return NtkFromInnerProducts(xs.dot(ys) + b2, xs.squaredNorm() + b2, ys.squaredNorm() + b2,
                                params_.ntk_depth);
  }
  return Profile((xs - ys).norm(), static_cast<int>(x.size()));
}

void SquaredDistances(const Eigen::Ref<const Eigen::MatrixXd>& Xs,
                      const Eigen::Ref<const Eigen::MatrixXd>& Ys, Eigen::Ref<Eigen::MatrixXd> D) {
  RKHS_CHECK(D.rows() == Xs.rows() && D.cols() == Ys.rows(), "distance block shape");
  const Eigen::VectorXd xn = Xs.rowwise().squaredNorm();
  const Eigen::VectorXd yn = Ys.rowwise().squaredNorm();
  D.noalias() = -2.0 * Xs * Ys.transpose();
  D.colwise() += xn;
  D.rowwise() += yn.transpose();
  D = D.cwiseMax(0.0);
}

void Kernel::Gram(const Eigen::Ref<const Eigen::MatrixXd>& X,
                  const Eigen::Ref<const Eigen::MatrixXd>& Y, Eigen::Ref<Eigen::MatrixXd> G) const {
  if (X.cols() != Y.cols())
    throw Error("kernel Gram: point dimensions " + std::to_string(X.cols()) + " and " +
                std::to_string(Y.cols()) + " differ");
  if (G.rows() != X.rows() || G.cols() != Y.rows())
    throw Error("kernel Gram: output is " + std::to_string(G.rows()) + " x " +
                std::to_string(G.cols()) + ", expected " + std::to_string(X.rows()) + " x " +
                std::to_string(Y.rows()));
  CheckDim(X.cols(), "kernel Gram");
  const Eigen::Index n = X.rows(), m = Y.rows();
  if (n == 0 || m == 0) return;
  const int dim = static_cast<int>(X.cols());

  if (params_.type == KernelType::kDelta) {
#pragma omp parallel for schedule(static)
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < n; ++i)
        G(i, j) = (X.row(i).array() == Y.row(j).array()).all() ? 1.0 : 0.0;
    return;
  }

  const Eigen::MatrixXd Xs = Scaled(X);
  const Eigen::MatrixXd Ys = Scaled(Y);
  const Eigen::Index num_blocks = (m + kGramColumnBlock - 1) / kGramColumnBlock;

  if (params_.type == KernelType::kNtk) {
    const double b2 = params_.ntk_bias * params_.ntk_bias;
    const Eigen::VectorXd xn = Xs.rowwise().squaredNorm().array() + b2;
    const Eigen::VectorXd yn = Ys.rowwise().squaredNorm().array() + b2;
    const int depth = params_.ntk_depth;
#pragma omp parallel for schedule(static)
    for (Eigen::Index b = 0; b < num_blocks; ++b) {
      const Eigen::Index j0 = b * kGramColumnBlock;
      const Eigen::Index w = std::min(kGramColumnBlock, m - j0);
      auto block = G.middleCols(j0, w);
      block.noalias() = Xs * Ys.middleRows(j0, w).transpose();
      for (Eigen::Index j = 0; j < w; ++j)
        for (Eigen::Index i = 0; i < n; ++i)
          block(i, j) = NtkFromInnerProducts(block(i, j) + b2, xn[i], yn[j0 + j], depth);
    }
    return;
  }

  // Distance kernels: tiles of rows x kGramColumnBlock columns; per tile one GEMM of inner
  // products, then the fused transform while the tile is in cache.
  const Eigen::VectorXd xn = Xs.rowwise().squaredNorm();
  const Eigen::VectorXd yn = Ys.rowwise().squaredNorm();
  const Eigen::Index row_tiles = (n + kGramRowBlock - 1) / kGramRowBlock;
  const Eigen::Index num_tiles = row_tiles * num_blocks;
#pragma omp parallel for schedule(static)
  for (Eigen::Index t = 0; t < num_tiles; ++t) {
    const Eigen::Index i0 = (t % row_tiles) * kGramRowBlock;
    const Eigen::Index j0 = (t / row_tiles) * kGramColumnBlock;
    const Eigen::Index h = std::min(kGramRowBlock, n - i0);
    const Eigen::Index w = std::min(kGramColumnBlock, m - j0);
    auto tile = G.block(i0, j0, h, w);
    tile.noalias() = Xs.middleRows(i0, h) * Ys.middleRows(j0, w).transpose();
    const Eigen::VectorXd xs_norms = xn.segment(i0, h);
    InnerProductsToDistanceKernel(params_, dim, xs_norms, yn.segment(j0, w), tile);
  }
}

Eigen::MatrixXd Kernel::Gram(const Eigen::Ref<const Eigen::MatrixXd>& X,
                             const Eigen::Ref<const Eigen::MatrixXd>& Y) const {
  Eigen::MatrixXd G(X.rows(), Y.rows());
  Gram(X, Y, G);
  return G;
}

}  // namespace rkhs::kernels
