// Kernels on R^d: parameters, pointwise evaluation and GEMM-based Gram assembly.
#include "rkhs/kernels/kernels.hpp"

#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/memory.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::kernels {
namespace {

constexpr double kSqrt3 = 1.7320508075688772;
constexpr double kSqrt5 = 2.23606797749979;
// NTK Gram tiles: one GEMM of inner products per column block, transformed while in cache.
constexpr Eigen::Index kGramColumnBlock = 64;
// Distance-kernel Gram tiles: kTile x kTile entries (512 KiB, inside L2) computed by one
// thread; the kTile x d slice of X it reads stays in L1.
constexpr Eigen::Index kTile = 256;
// Symmetric Gram results of at least this many bytes get their mirrored half written with
// non-temporal stores (32 MiB: about the last-level cache).
constexpr double kStreamBytes = 32.0 * 1024.0 * 1024.0;

// Wendland exponent l = floor(d/2) + k + 1 (positive definite on R^d).
int WendlandL(int dim, int k) { return dim / 2 + k + 1; }

double WendlandProfile(double r, int dim, int k) {
  if (r >= 1.0) return 0.0;
  const int l = WendlandL(dim, k);
  const double t = 1.0 - r;
  double power = 1.0;  // (1 - r)^(l + k), by multiplication: pow() is 10x slower here
  for (int q = 0; q < l + k; ++q) power *= t;
  switch (k) {
    case 0:
      return power;
    case 1:
      return power * ((l + 1) * r + 1.0);
    default:
      return power * ((l * l + 4.0 * l + 3.0) * r * r + (3.0 * l + 6.0) * r + 3.0) / 3.0;
  }
}

// exp(x) for x <= 0 (NaN propagates), written so that the compiler vectorizes loops over it
// (no calls, no branches): x = k ln2 + r with |r| <= ln2 / 2 (Cody-Waite, two-part ln2), exp(r)
// by its Taylor polynomial of degree 12 (truncation r^13 / 13! < 2e-16 relative), times 2^k
// built in the exponent bits. Relative error ~2 ulp against std::exp; 0 below -708 (where
// 2^k would leave the normal range; exp(-708) = 3e-308). Eigen's pexp needs a division per
// packet and measured slower in the Gram assembly (docs/performance.md).
// Always inlined: called out of line, the loops over it are not vectorized (measured 4x slower).
[[gnu::always_inline]] inline double ExpNonPositive(double x) {
  constexpr double kLog2e = 1.4426950408889634;
  constexpr double kLn2Hi = 0.693145751953125;          // 15 bits: k * kLn2Hi is exact
  constexpr double kLn2Lo = 1.42860682030941723212e-6;  // ln 2 - kLn2Hi
  constexpr double kRound = 6755399441055744.0;         // 1.5 * 2^52: adding it rounds to int
  const double shifted = std::fma(x, kLog2e, kRound);
  const double k = shifted - kRound;
  double r = std::fma(-k, kLn2Hi, x);
  r = std::fma(-k, kLn2Lo, r);
  double p = 1.0 / 479001600.0;  // 1/12!
  p = std::fma(p, r, 1.0 / 39916800.0);
  p = std::fma(p, r, 1.0 / 3628800.0);
  p = std::fma(p, r, 1.0 / 362880.0);
  p = std::fma(p, r, 1.0 / 40320.0);
  p = std::fma(p, r, 1.0 / 5040.0);
  p = std::fma(p, r, 1.0 / 720.0);
  p = std::fma(p, r, 1.0 / 120.0);
  p = std::fma(p, r, 1.0 / 24.0);
  p = std::fma(p, r, 1.0 / 6.0);
  p = std::fma(p, r, 0.5);
  p = std::fma(p, r, 1.0);
  p = std::fma(p, r, 1.0);
  // k as an integer: the low mantissa bits of `shifted` (same exponent as kRound).
  const std::int64_t ki =
      std::bit_cast<std::int64_t>(shifted) - std::bit_cast<std::int64_t>(kRound);
  const double scale = std::bit_cast<double>((ki + 1023) << 52);
  return x < -708.0 ? 0.0 : p * scale;
}

// Squared scaled distances of rows [0, h) of X (column pointers xc[k], k < d) to one point y:
// r2[i] = sum_k (X(i, k) - y_k)^2, directly (no |x|^2 + |y|^2 - 2 x.y cancellation, no GEMM
// packing for the small inner dimension d). D is the compile-time dimension (0: runtime d).
template <int D>
inline void SquaredDistancesToPoint(const double* const* xc, const double* y, int d, Eigen::Index h,
                                    double* r2) {
  if constexpr (D > 0) {
#pragma omp simd
    for (Eigen::Index i = 0; i < h; ++i) {
      double acc = 0.0;
      for (int k = 0; k < D; ++k) {
        const double t = xc[k][i] - y[k];
        acc = std::fma(t, t, acc);
      }
      r2[i] = acc;
    }
  } else {
    const double y0 = y[0];
#pragma omp simd
    for (Eigen::Index i = 0; i < h; ++i) r2[i] = (xc[0][i] - y0) * (xc[0][i] - y0);
    for (int k = 1; k < d; ++k) {
      const double* x = xc[k];
      const double yk = y[k];
#pragma omp simd
      for (Eigen::Index i = 0; i < h; ++i) r2[i] = std::fma(x[i] - yk, x[i] - yk, r2[i]);
    }
  }
}

// Wendland phi_{l,k}(r) with the exponent e = l + k fixed at compile time: branch-free, so the
// loop over a column vectorizes. c1, c2: the polynomial factor's coefficients (see
// WendlandProfile).
template <int E>
inline void WendlandColumn(double* g, Eigen::Index h, int k, double c1, double c2) {
  Eigen::Map<Eigen::ArrayXd> col(g, h);
  col = col.sqrt();  // Eigen's vectorized sqrt (std::sqrt's errno path blocks vectorization)
#pragma omp simd
  for (Eigen::Index i = 0; i < h; ++i) {
    const double r = g[i];
    const double t = std::max(1.0 - r, 0.0);
    double power = 1.0;
    for (int q = 0; q < E; ++q) power *= t;
    const double poly = k == 0 ? 1.0 : (k == 1 ? c1 * r + 1.0 : ((c2 * r + c1) * r + 3.0) / 3.0);
    g[i] = power * poly;
  }
}

// Turns squared distances g[0, h) into kernel values in place (the radial profile).
void SquaredDistancesToKernel(const KernelParams& p, int dim, Eigen::Index h, double* g) {
  switch (p.type) {
    case KernelType::kGaussian:
#pragma omp simd
      for (Eigen::Index i = 0; i < h; ++i) g[i] = ExpNonPositive(-0.5 * g[i]);
      break;
    case KernelType::kLaplace:
    case KernelType::kMatern12: {
      Eigen::Map<Eigen::ArrayXd> col(g, h);
      col = col.sqrt();
#pragma omp simd
      for (Eigen::Index i = 0; i < h; ++i) g[i] = ExpNonPositive(-g[i]);
      break;
    }
    case KernelType::kMatern32: {
      Eigen::Map<Eigen::ArrayXd> col(g, h);
      col = kSqrt3 * col.sqrt();  // sqrt3 r
#pragma omp simd
      for (Eigen::Index i = 0; i < h; ++i) g[i] = (1.0 + g[i]) * ExpNonPositive(-g[i]);
      break;
    }
    case KernelType::kMatern52: {
      Eigen::Map<Eigen::ArrayXd> col(g, h);
      col = kSqrt5 * col.sqrt();  // sqrt5 r
#pragma omp simd
      for (Eigen::Index i = 0; i < h; ++i)
        g[i] = (1.0 + g[i] + g[i] * g[i] / 3.0) * ExpNonPositive(-g[i]);
      break;
    }
    case KernelType::kWendland: {
      const int k = p.wendland_smoothness;
      const int l = WendlandL(dim, k);
      // Coefficients of the polynomial factor: k = 1: (l + 1) r + 1; k = 2: ((l^2 + 4l + 3) r^2
      // + (3l + 6) r + 3) / 3.
      const double c1 = k == 1 ? l + 1.0 : 3.0 * l + 6.0;
      const double c2 = l * l + 4.0 * l + 3.0;
      switch (l + k) {
        case 1:
          WendlandColumn<1>(g, h, k, c1, c2);
          break;
        case 2:
          WendlandColumn<2>(g, h, k, c1, c2);
          break;
        case 3:
          WendlandColumn<3>(g, h, k, c1, c2);
          break;
        case 4:
          WendlandColumn<4>(g, h, k, c1, c2);
          break;
        case 5:
          WendlandColumn<5>(g, h, k, c1, c2);
          break;
        case 6:
          WendlandColumn<6>(g, h, k, c1, c2);
          break;
        case 7:
          WendlandColumn<7>(g, h, k, c1, c2);
          break;
        case 8:
          WendlandColumn<8>(g, h, k, c1, c2);
          break;
        default:
          for (Eigen::Index i = 0; i < h; ++i) g[i] = WendlandProfile(std::sqrt(g[i]), dim, k);
      }
      break;
    }
    case KernelType::kNtk:
    case KernelType::kDelta:
      RKHS_CHECK(false, "not a distance kernel");
  }
}

// dst(c, r) = src(r, c) for r < h, c < w (column-major, leading dimensions lds and ldd): the
// mirror copy of a symmetric Gram tile. In 8 x 8 blocks, transposed in registers with AVX-512
// (24 shuffles per block; Eigen's element-wise strided copy cost more than the tile's exps);
// scalar for the edges and on other CPUs.
void TransposeInto(const double* src, Eigen::Index lds, Eigen::Index h, Eigen::Index w, double* dst,
                   Eigen::Index ldd, bool allow_stream) {
  Eigen::Index r0 = 0, c0 = 0;
#if defined(__AVX512F__)
  const __m512i lo_pairs = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i hi_pairs = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  const __m512i lo_halves = _mm512_setr_epi64(0, 1, 2, 3, 8, 9, 10, 11);
  const __m512i hi_halves = _mm512_setr_epi64(4, 5, 6, 7, 12, 13, 14, 15);
  const Eigen::Index h8 = h - h % 8, w8 = w - w % 8;
  // Non-temporal stores when allowed and every 8-double store is 64-byte aligned (they skip the
  // read-for-ownership of each destination line).
  const bool streaming =
      allow_stream && reinterpret_cast<std::uintptr_t>(dst) % 64 == 0 && ldd % 8 == 0;
  for (c0 = 0; c0 < w8; c0 += 8) {
    for (r0 = 0; r0 < h8; r0 += 8) {
      // v[j] = src(r0 : r0 + 8, c0 + j); after the three stages u[e] = src(r0 + e, c0 : c0 + 8).
      __m512d v[8], t[8], s[8];
      for (int j = 0; j < 8; ++j) v[j] = _mm512_loadu_pd(src + r0 + (c0 + j) * lds);
      for (int q = 0; q < 4; ++q) {
        t[2 * q] = _mm512_unpacklo_pd(v[2 * q], v[2 * q + 1]);
        t[2 * q + 1] = _mm512_unpackhi_pd(v[2 * q], v[2 * q + 1]);
      }
      for (int q = 0; q < 2; ++q) {
        s[4 * q + 0] = _mm512_permutex2var_pd(t[4 * q + 0], lo_pairs, t[4 * q + 2]);
        s[4 * q + 2] = _mm512_permutex2var_pd(t[4 * q + 0], hi_pairs, t[4 * q + 2]);
        s[4 * q + 1] = _mm512_permutex2var_pd(t[4 * q + 1], lo_pairs, t[4 * q + 3]);
        s[4 * q + 3] = _mm512_permutex2var_pd(t[4 * q + 1], hi_pairs, t[4 * q + 3]);
      }
      if (streaming) {
        for (int e = 0; e < 4; ++e) {
          _mm512_stream_pd(dst + c0 + (r0 + e) * ldd,
                           _mm512_permutex2var_pd(s[e], lo_halves, s[e + 4]));
          _mm512_stream_pd(dst + c0 + (r0 + e + 4) * ldd,
                           _mm512_permutex2var_pd(s[e], hi_halves, s[e + 4]));
        }
      } else {
        for (int e = 0; e < 4; ++e) {
          _mm512_storeu_pd(dst + c0 + (r0 + e) * ldd,
                           _mm512_permutex2var_pd(s[e], lo_halves, s[e + 4]));
          _mm512_storeu_pd(dst + c0 + (r0 + e + 4) * ldd,
                           _mm512_permutex2var_pd(s[e], hi_halves, s[e + 4]));
        }
      }
    }
    for (Eigen::Index r = h8; r < h; ++r)
      for (Eigen::Index c = c0; c < c0 + 8; ++c) dst[c + r * ldd] = src[r + c * lds];
  }
  c0 = w8;
#endif
  for (Eigen::Index cb = c0; cb < w; cb += 8) {
    const Eigen::Index ce = std::min(w, cb + 8);
    for (Eigen::Index rb = 0; rb < h; rb += 8) {
      const Eigen::Index re = std::min(h, rb + 8);
      for (Eigen::Index r = rb; r < re; ++r)
        for (Eigen::Index c = cb; c < ce; ++c) dst[c + r * ldd] = src[r + c * lds];
    }
  }
  (void)r0;
  (void)allow_stream;  // only the AVX-512 path streams
}

// One tile of a distance-kernel Gram: out[i + j ld] = k(x_{i0 + i}, y_{j0 + j}) for i < h,
// j < w, and, when `mirror` is set, also mirror[j + i ld] (the transposed tile of a symmetric
// Gram). Per column, the squared distances of the h rows of Xs to point j0 + j of Ys, then the
// profile, straight into G (the stores interleave with the arithmetic); every 8 columns, while
// they are in L1, their transpose goes to the mirror (streaming stores when `stream`). Xs and Ys
// are column-major with contiguous columns (Scaled() copies).
template <int D>
void DistanceKernelTile(const KernelParams& p, int dim, const Eigen::MatrixXd& Xs,
                        const Eigen::MatrixXd& Ys, Eigen::Index i0, Eigen::Index h, Eigen::Index j0,
                        Eigen::Index w, double* out, Eigen::Index ld, double* mirror, bool stream) {
  constexpr int kStackDims = 64;
  constexpr Eigen::Index kGroup = 8;
  const double* xc_stack[kStackDims];
  double y_stack[kStackDims];
  std::vector<const double*> xc_heap(dim > kStackDims ? dim : 0);
  std::vector<double> y_heap(dim > kStackDims ? dim : 0);
  const double** xc = dim <= kStackDims ? xc_stack : xc_heap.data();
  double* y = dim <= kStackDims ? y_stack : y_heap.data();
  for (int k = 0; k < dim; ++k) xc[k] = Xs.col(k).data() + i0;
  for (Eigen::Index jb = 0; jb < w; jb += kGroup) {
    const Eigen::Index wb = std::min(kGroup, w - jb);
    for (Eigen::Index jj = jb; jj < jb + wb; ++jj) {
      for (int k = 0; k < dim; ++k) y[k] = Ys(j0 + jj, k);
      double* g = out + jj * ld;
      SquaredDistancesToPoint<D>(xc, y, dim, h, g);
      SquaredDistancesToKernel(p, dim, h, g);
    }
    if (mirror) TransposeInto(out + jb * ld, ld, h, wb, mirror + jb, ld, stream);
  }
#if defined(__AVX512F__)
  if (stream) _mm_sfence();  // the streaming stores are visible before the team's barrier
#endif
}

using TileFunction = void (*)(const KernelParams&, int, const Eigen::MatrixXd&,
                              const Eigen::MatrixXd&, Eigen::Index, Eigen::Index, Eigen::Index,
                              Eigen::Index, double*, Eigen::Index, double*, bool);

TileFunction TileFor(int dim) {
  switch (dim) {
    case 1:
      return DistanceKernelTile<1>;
    case 2:
      return DistanceKernelTile<2>;
    case 3:
      return DistanceKernelTile<3>;
    case 4:
      return DistanceKernelTile<4>;
    case 5:
      return DistanceKernelTile<5>;
    case 6:
      return DistanceKernelTile<6>;
    case 7:
      return DistanceKernelTile<7>;
    case 8:
      return DistanceKernelTile<8>;
    default:
      return DistanceKernelTile<0>;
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

const base::OptionSchema<KernelParams>& KernelParams::Schema() {
  using P = KernelParams;
  static const auto schema =
      base::OptionSchema<P>()
          .Add("type", &P::type, "state kernel k_S (actions enter through [a == a'])", {},
               {"kernel"})
          .Add("bandwidth", &P::bandwidth, "length scale h of the (scaled) inputs",
               base::FiniteAbove(0.0), {"bandwidth"})
          .Add("bandwidths", &P::bandwidths,
               "per-dimension length scales h_k, replacing bandwidth (empty: not used)",
               base::Rule<Eigen::VectorXd>(
                   [](const Eigen::VectorXd& h) {
                     for (Eigen::Index k = 0; k < h.size(); ++k)
                       if (!(h[k] > 0.0) || !std::isfinite(h[k]))
                         return FieldValue("entry " + std::to_string(k), h[k]) +
                                " must be a finite number > 0";
                     return std::string();
                   },
                   "entries finite, > 0"),
               {"bandwidths"})
          .Add("ntk_depth", &P::ntk_depth, "ntk: hidden ReLU layers L", base::InRange(1, 100))
          .Add("ntk_bias", &P::ntk_bias, "ntk: constant appended to every scaled input",
               base::Finite())
          .Add("wendland_smoothness", &P::wendland_smoothness,
               "wendland: smoothness k (the kernel is C^{2k})", base::InRange(0, 2))
          .Check([](const P& p) {
            for (const auto& entry : EnumNamesOf(KernelType{}).entries)
              if (entry.first == p.type) return std::string();
            return FieldValue("type", static_cast<int>(p.type)) + ": unknown kernel";
          });
  return schema;
}

bool KernelParams::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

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
  if (params_.bandwidths.size() > 0) return X * params_.bandwidths.cwiseInverse().asDiagonal();
  return X / params_.bandwidth;
}

void Kernel::ProfileOfSquaredDistances(double* r2, Eigen::Index n, int dim) const {
  RKHS_CHECK(IsDistanceKernel(), "ProfileOfSquaredDistances of a kernel that is not radial");
  SquaredDistancesToKernel(params_, dim, n, r2);
}

bool Kernel::SupportsSingleProduct() const {
  switch (params_.type) {
    case KernelType::kGaussian:
    case KernelType::kLaplace:
    case KernelType::kMatern12:
    case KernelType::kMatern32:
    case KernelType::kMatern52:
      return true;
    default:
      return false;
  }
}

namespace {

constexpr Eigen::Index kSingleChunk = 64;  // columns summed in float before the double sum

#if !defined(__AVX512F__)
// The radial profile of an exp-based kernel at squared distance r2, in float (scalar path).
inline float SingleProfile(KernelType type, float r2) {
  switch (type) {
    case KernelType::kGaussian:
      return std::exp(-0.5f * r2);
    case KernelType::kLaplace:
    case KernelType::kMatern12:
      return std::exp(-std::sqrt(r2));
    case KernelType::kMatern32: {
      const float t = static_cast<float>(kSqrt3) * std::sqrt(r2);
      return (1.0f + t) * std::exp(-t);
    }
    default: {  // matern52
      const float t = static_cast<float>(kSqrt5) * std::sqrt(r2);
      return (1.0f + t + t * t * (1.0f / 3.0f)) * std::exp(-t);
    }
  }
}

// Rows [i0, i1) one at a time, on CPUs without AVX-512: the same chunked float sums, with
// std::exp.
void SingleProductRows(KernelType type, const Eigen::Ref<const Eigen::MatrixXf>& Xs,
                       const Eigen::Ref<const Eigen::MatrixXf>& Zs,
                       const Eigen::Ref<const Eigen::VectorXf>& v, Eigen::Ref<Eigen::VectorXd> y,
                       Eigen::Index i0, Eigen::Index i1) {
  const Eigen::Index w = Zs.rows(), d = Xs.cols();
  for (Eigen::Index i = i0; i < i1; ++i) {
    double sum = 0.0;
    for (Eigen::Index j0 = 0; j0 < w; j0 += kSingleChunk) {
      float acc = 0.0f;
      for (Eigen::Index j = j0; j < std::min(w, j0 + kSingleChunk); ++j) {
        float r2 = 0.0f;
        for (Eigen::Index k = 0; k < d; ++k) {
          const float t = Xs(i, k) - Zs(j, k);
          r2 = std::fma(t, t, r2);
        }
        acc = std::fma(SingleProfile(type, r2), v[j], acc);
      }
      sum += static_cast<double>(acc);
    }
    y[i] += sum;
  }
}
#endif

#if defined(__AVX512F__)
// 2^y for y <= 0 in float, 16 lanes: y = k + f with k = round(y) and f = y - k in [-1/2, 1/2]
// (exact in float), 2^f = exp(f ln 2) by its Taylor polynomial of degree 6 (truncation
// (ln2 / 2)^7 / 7! = 1.2e-7 relative, about one float ulp; degree 5 measured 10x the product
// error), times 2^k by vscalefps (which also
// gives 0 where 2^k underflows). Callers fold log2(e) into the argument's scaling.
[[gnu::always_inline]] inline __m512 Exp2NonPositive16(__m512 y) {
  const __m512 k = _mm512_roundscale_ps(y, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 f = _mm512_sub_ps(y, k);
  __m512 p = _mm512_set1_ps(1.5403530e-4f);                  // ln2^6 / 6!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.3333558e-3f));  // ln2^5 / 5!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(9.6181291e-3f));  // ln2^4 / 4!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(5.5504109e-2f));  // ln2^3 / 3!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(2.4022651e-1f));  // ln2^2 / 2!
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(6.9314718e-1f));  // ln2
  p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
  return _mm512_scalef_ps(p, k);
}

constexpr float kLog2eF = 1.44269504f;

template <KernelType T>
[[gnu::always_inline]] inline __m512 SingleProfile16(__m512 r2) {
  if constexpr (T == KernelType::kGaussian) {  // exp(-r^2 / 2) = 2^(-r^2 log2(e) / 2)
    return Exp2NonPositive16(_mm512_mul_ps(r2, _mm512_set1_ps(-0.5f * kLog2eF)));
  } else if constexpr (T == KernelType::kMatern12) {  // exp(-r)
    return Exp2NonPositive16(_mm512_mul_ps(_mm512_sqrt_ps(r2), _mm512_set1_ps(-kLog2eF)));
  } else if constexpr (T == KernelType::kMatern32) {  // (1 + t) exp(-t), t = sqrt3 r
    const __m512 t = _mm512_mul_ps(_mm512_sqrt_ps(r2), _mm512_set1_ps(static_cast<float>(kSqrt3)));
    return _mm512_mul_ps(_mm512_add_ps(t, _mm512_set1_ps(1.0f)),
                         Exp2NonPositive16(_mm512_mul_ps(t, _mm512_set1_ps(-kLog2eF))));
  } else {  // matern52: (1 + t + t^2 / 3) exp(-t), t = sqrt5 r
    const __m512 t = _mm512_mul_ps(_mm512_sqrt_ps(r2), _mm512_set1_ps(static_cast<float>(kSqrt5)));
    const __m512 poly = _mm512_fmadd_ps(_mm512_mul_ps(t, t), _mm512_set1_ps(1.0f / 3.0f),
                                        _mm512_add_ps(t, _mm512_set1_ps(1.0f)));
    return _mm512_mul_ps(poly, Exp2NonPositive16(_mm512_mul_ps(t, _mm512_set1_ps(-kLog2eF))));
  }
}

// Rows [i0, i0 + 32) (two vectors of 16) against every column: the distances with the row
// coordinates in registers (D <= 8 compile-time dimensions, else loaded per column), the
// profile, and two float accumulators per chunk of 64 columns, added into four double vectors.
template <KernelType T, int D>
void SingleProduct32(const Eigen::Ref<const Eigen::MatrixXf>& Xs,
                     const Eigen::Ref<const Eigen::MatrixXf>& Zs, const float* v, double* y,
                     Eigen::Index i0) {
  const Eigen::Index w = Zs.rows();
  const int d = D > 0 ? D : static_cast<int>(Xs.cols());
  constexpr int kRegs = D > 0 ? D : 1;
  __m512 xa[kRegs], xb[kRegs];
  if constexpr (D > 0)
    for (int k = 0; k < D; ++k) {
      xa[k] = _mm512_loadu_ps(Xs.col(k).data() + i0);
      xb[k] = _mm512_loadu_ps(Xs.col(k).data() + i0 + 16);
    }
  const float* zc[8];
  if constexpr (D > 0)
    for (int k = 0; k < D; ++k) zc[k] = Zs.col(k).data();
  __m512d ya0 = _mm512_setzero_pd(), ya1 = _mm512_setzero_pd();
  __m512d yb0 = _mm512_setzero_pd(), yb1 = _mm512_setzero_pd();
  for (Eigen::Index j0 = 0; j0 < w; j0 += kSingleChunk) {
    const Eigen::Index j1 = std::min(w, j0 + kSingleChunk);
    __m512 acc_a = _mm512_setzero_ps(), acc_b = _mm512_setzero_ps();
    for (Eigen::Index j = j0; j < j1; ++j) {
      __m512 ra = _mm512_setzero_ps(), rb = _mm512_setzero_ps();
      if constexpr (D > 0) {
        for (int k = 0; k < D; ++k) {
          const __m512 z = _mm512_set1_ps(zc[k][j]);
          const __m512 ta = _mm512_sub_ps(xa[k], z), tb = _mm512_sub_ps(xb[k], z);
          ra = _mm512_fmadd_ps(ta, ta, ra);
          rb = _mm512_fmadd_ps(tb, tb, rb);
        }
      } else {
        for (int k = 0; k < d; ++k) {
          const __m512 z = _mm512_set1_ps(Zs(j, k));
          const __m512 ta = _mm512_sub_ps(_mm512_loadu_ps(Xs.col(k).data() + i0), z);
          const __m512 tb = _mm512_sub_ps(_mm512_loadu_ps(Xs.col(k).data() + i0 + 16), z);
          ra = _mm512_fmadd_ps(ta, ta, ra);
          rb = _mm512_fmadd_ps(tb, tb, rb);
        }
      }
      const __m512 vj = _mm512_set1_ps(v[j]);
      acc_a = _mm512_fmadd_ps(SingleProfile16<T>(ra), vj, acc_a);
      acc_b = _mm512_fmadd_ps(SingleProfile16<T>(rb), vj, acc_b);
    }
    ya0 = _mm512_add_pd(ya0, _mm512_cvtps_pd(_mm512_castps512_ps256(acc_a)));
    ya1 = _mm512_add_pd(
        ya1, _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(acc_a), 1))));
    yb0 = _mm512_add_pd(yb0, _mm512_cvtps_pd(_mm512_castps512_ps256(acc_b)));
    yb1 = _mm512_add_pd(
        yb1, _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(acc_b), 1))));
  }
  _mm512_storeu_pd(y + i0, _mm512_add_pd(_mm512_loadu_pd(y + i0), ya0));
  _mm512_storeu_pd(y + i0 + 8, _mm512_add_pd(_mm512_loadu_pd(y + i0 + 8), ya1));
  _mm512_storeu_pd(y + i0 + 16, _mm512_add_pd(_mm512_loadu_pd(y + i0 + 16), yb0));
  _mm512_storeu_pd(y + i0 + 24, _mm512_add_pd(_mm512_loadu_pd(y + i0 + 24), yb1));
}

template <KernelType T>
void SingleProductBlocks(const Eigen::Ref<const Eigen::MatrixXf>& Xs,
                         const Eigen::Ref<const Eigen::MatrixXf>& Zs, const float* v, double* y,
                         Eigen::Index blocks) {
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const Eigen::Index i0 = 32 * b;
    switch (Xs.cols()) {
      case 1:
        SingleProduct32<T, 1>(Xs, Zs, v, y, i0);
        break;
      case 2:
        SingleProduct32<T, 2>(Xs, Zs, v, y, i0);
        break;
      case 3:
        SingleProduct32<T, 3>(Xs, Zs, v, y, i0);
        break;
      case 4:
        SingleProduct32<T, 4>(Xs, Zs, v, y, i0);
        break;
      case 5:
        SingleProduct32<T, 5>(Xs, Zs, v, y, i0);
        break;
      case 6:
        SingleProduct32<T, 6>(Xs, Zs, v, y, i0);
        break;
      case 7:
        SingleProduct32<T, 7>(Xs, Zs, v, y, i0);
        break;
      case 8:
        SingleProduct32<T, 8>(Xs, Zs, v, y, i0);
        break;
      default:
        SingleProduct32<T, 0>(Xs, Zs, v, y, i0);
    }
  }
}
#endif

}  // namespace

void Kernel::AccumulateProductSingle(const Eigen::Ref<const Eigen::MatrixXf>& Xs,
                                     const Eigen::Ref<const Eigen::MatrixXf>& Zs,
                                     const Eigen::Ref<const Eigen::VectorXf>& v,
                                     Eigen::Ref<Eigen::VectorXd> y) const {
  RKHS_CHECK(SupportsSingleProduct(), "AccumulateProductSingle of a kernel without a float path");
  RKHS_CHECK(Xs.cols() == Zs.cols() && Zs.rows() == v.size() && Xs.rows() == y.size(),
             "AccumulateProductSingle: sizes do not match");
  const Eigen::Index h = Xs.rows();
  Eigen::Index done = 0;
#if defined(__AVX512F__)
  const Eigen::Index blocks = h / 32;
  switch (params_.type) {
    case KernelType::kGaussian:
      SingleProductBlocks<KernelType::kGaussian>(Xs, Zs, v.data(), y.data(), blocks);
      break;
    case KernelType::kLaplace:
    case KernelType::kMatern12:
      SingleProductBlocks<KernelType::kMatern12>(Xs, Zs, v.data(), y.data(), blocks);
      break;
    case KernelType::kMatern32:
      SingleProductBlocks<KernelType::kMatern32>(Xs, Zs, v.data(), y.data(), blocks);
      break;
    default:
      SingleProductBlocks<KernelType::kMatern52>(Xs, Zs, v.data(), y.data(), blocks);
  }
  done = 32 * blocks;
  if (done < h) {
    // The last h mod 32 rows padded to a block of 32, so every row goes through the same
    // vector code wherever it sits.
    Eigen::MatrixXf pad = Eigen::MatrixXf::Zero(32, Xs.cols());
    pad.topRows(h - done) = Xs.bottomRows(h - done);
    Eigen::VectorXd ypad = Eigen::VectorXd::Zero(32);
    AccumulateProductSingle(pad, Zs, v, ypad);
    y.tail(h - done) += ypad.head(h - done);
  }
#else
  SingleProductRows(params_.type, Xs, Zs, v, y, done, h);
#endif
}

double Kernel::Profile(double r, int dim) const {
  switch (params_.type) {
    case KernelType::kGaussian:
      return std::exp(-0.5 * r * r);
    case KernelType::kLaplace:
    case KernelType::kMatern12:
      return std::exp(-r);
    case KernelType::kMatern32:
      return (1.0 + kSqrt3 * r) * std::exp(-kSqrt3 * r);
    case KernelType::kMatern52:
      return (1.0 + kSqrt5 * r + 5.0 * r * r / 3.0) * std::exp(-kSqrt5 * r);
    case KernelType::kWendland:
      return WendlandProfile(r, dim, params_.wendland_smoothness);
    case KernelType::kNtk:
    case KernelType::kDelta:
      break;
  }
  throw Error("kernel = " + std::string(base::EnumName(params_.type)) +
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
#pragma omp parallel for num_threads(base::Threads()) schedule(static)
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
#pragma omp parallel for num_threads(base::Threads()) schedule(static)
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

  // Distance kernels: kTile x kTile tiles, each computed by one thread from direct distances
  // (DistanceKernelTile). When X and Y are the same matrix, G is symmetric: only the tiles on
  // and above the diagonal are computed, each off-diagonal one written to its place and,
  // transposed, to its mirror (exactly symmetric, half the kernel evaluations, the same n^2
  // writes).
  const TileFunction tile = TileFor(dim);
  const Eigen::Index row_tiles = (n + kTile - 1) / kTile;
  const Eigen::Index col_tiles = (m + kTile - 1) / kTile;
  const bool symmetric = X.data() == Y.data() && n == m && X.outerStride() == Y.outerStride();
  std::vector<std::pair<Eigen::Index, Eigen::Index>> tiles;
  tiles.reserve(symmetric ? row_tiles * (row_tiles + 1) / 2 : row_tiles * col_tiles);
  for (Eigen::Index tj = 0; tj < col_tiles; ++tj)
    for (Eigen::Index ti = 0; ti < (symmetric ? tj + 1 : row_tiles); ++ti)
      tiles.emplace_back(ti, tj);
  const Eigen::Index num_tiles = static_cast<Eigen::Index>(tiles.size());
  const Eigen::Index ld = G.outerStride();
  // A team only for more than one tile: a parallel region per small block costs more than the
  // block on a busy machine. Tiles are dealt round-robin (static, 1) for balance.
  // Break-even of the second thread (bench/thread_break_even.py, Gaussian, d = 4, X against
  // itself, median of 28 / 7 alternating calls, 2026-12-24 13:01 UTC, load 3.3 with another
  // job holding one of the 2 cores): below n = 257 (one tile) the region is serial; from n = 320
  // to 2048 two threads were 0.86-0.98x of one (0.066 vs 0.057 ms at 320, 4.71 vs 4.61 ms at
  // 2048): with a core taken, a second thread never paid. With both cores free it pays at large
  // n (n = 8000: 28.5 ms on 2 threads against 50.0 ms on 1, docs/performance.md).
  // Streaming (non-temporal) stores for the mirror only when the result is far larger than the
  // caches: a smaller block is usually read right away (a GEMM with coefficients, a
  // matrix-free product).
  const bool stream = 8.0 * static_cast<double>(n) * static_cast<double>(m) >= kStreamBytes;
#pragma omp parallel for num_threads(base::Threads()) schedule(static, 1) if (num_tiles > 1)
  for (Eigen::Index t = 0; t < num_tiles; ++t) {
    const Eigen::Index i0 = tiles[t].first * kTile;
    const Eigen::Index j0 = tiles[t].second * kTile;
    const Eigen::Index h = std::min(kTile, n - i0);
    const Eigen::Index w = std::min(kTile, m - j0);
    double* mirror = symmetric && i0 != j0 ? &G(j0, i0) : nullptr;
    tile(params_, dim, Xs, Ys, i0, h, j0, w, &G(i0, j0), ld, mirror, stream);
  }
}

Eigen::MatrixXd Kernel::Gram(const Eigen::Ref<const Eigen::MatrixXd>& X,
                             const Eigen::Ref<const Eigen::MatrixXd>& Y) const {
  Eigen::MatrixXd G(X.rows(), Y.rows());
  // Fresh memory: its first writes fault in 4 KiB pages at ~9 us each on these VMs (1.1 s for
  // n = 8000) unless the buffer is backed by huge pages (bench_suite's FreshGram rows).
  base::AdviseHugePages(G.data(), sizeof(double) * static_cast<std::size_t>(G.size()));
  Gram(X, Y, G);
  return G;
}

}  // namespace rkhs::kernels
