// Kernels: positive semi-definiteness, closed forms, GEMM assembly against pointwise evaluation.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"
#include "testing/spectra.hpp"

namespace rkhs::kernels {
namespace kernels_test {

Eigen::MatrixXd RandomPoints(Eigen::Index n, Eigen::Index d, std::uint64_t seed,
                             double scale = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, scale);
  Eigen::MatrixXd X(n, d);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index k = 0; k < d; ++k) X(i, k) = normal(rng);
  return X;
}

Kernel Make(KernelType type, double h = 1.0) {
  KernelParams p;
  p.type = type;
  p.bandwidth = h;
  return Kernel(p);
}

// Every kernel of the enumeration's name table (a new kernel is covered without a line here).
std::vector<KernelType> AllTypes() {
  std::vector<KernelType> types;
  for (const auto& [type, name] : EnumNamesOf(KernelType{}).entries) types.push_back(type);
  return types;
}
const std::vector<KernelType> kAllTypes = AllTypes();

TEST(Kernels, EveryKernelGivesAPositiveSemiDefiniteGram) {
  for (const int d : {1, 3, 6}) {
    const Eigen::MatrixXd X = RandomPoints(120, d, 7 + d);
    for (const KernelType type : kAllTypes) {
      const Kernel k = Make(type, type == KernelType::kWendland ? 2.0 : 0.8);
      const Eigen::MatrixXd G = k.Gram(X, X);
      // Symmetric to round-off (the GEMM path computes G(i,j) and G(j,i) the same way up to
      // summation order: 1e-14 relative to the diagonal scale).
      EXPECT_LE((G - G.transpose()).cwiseAbs().maxCoeff(),
                1e-13 * G.diagonal().cwiseAbs().maxCoeff())
          << base::EnumName(type) << " d=" << d;
      const Eigen::VectorXd eig = rkhs::testing::SymmetricEigenvalues(0.5 * (G + G.transpose()));
      // Exact PSD; allow round-off n * eps * ||G|| (~120 * 2e-16 * 120 ~ 3e-12).
      EXPECT_GE(eig.minCoeff(), -1e-11 * eig.cwiseAbs().maxCoeff())
          << base::EnumName(type) << " d=" << d;
    }
  }
}

TEST(Kernels, GramMatchesPointwiseEvaluation) {
  const Eigen::MatrixXd X = RandomPoints(37, 4, 1), Y = RandomPoints(301, 4, 2);
  for (const KernelType type : kAllTypes) {
    const Kernel k = Make(type, 1.3);
    const Eigen::MatrixXd G = k.Gram(X, Y);
    double worst = 0.0;
    for (Eigen::Index i = 0; i < X.rows(); ++i)
      for (Eigen::Index j = 0; j < Y.rows(); ++j)
        worst = std::max(worst, std::abs(G(i, j) - k(X.row(i).transpose(), Y.row(j).transpose())));
    // |x|^2 + |y|^2 - 2 x.y loses ~eps * |x|^2 absolute accuracy in r^2 (|x|^2 ~ 10 here), and
    // the profiles have slope <= 1 in r^2: 1e-12 is ~100 eps * 10.
    EXPECT_LE(worst, 1e-12) << base::EnumName(type);
  }
}

TEST(Kernels, Matern12EqualsLaplace) {
  const Eigen::MatrixXd X = RandomPoints(50, 3, 3), Y = RandomPoints(40, 3, 4);
  EXPECT_EQ(Make(KernelType::kMatern12, 0.7).Gram(X, Y),
            Make(KernelType::kLaplace, 0.7).Gram(X, Y));
  const Eigen::Vector3d x(0.1, -0.2, 0.3), y(1.0, 0.5, -0.5);
  EXPECT_DOUBLE_EQ(Make(KernelType::kLaplace, 0.7)(x, y), std::exp(-(x - y).norm() / 0.7));
}

TEST(Kernels, ProfilesMatchTheirClosedForms) {
  const Eigen::Vector2d x(0.3, -1.1), y(-0.4, 0.2);
  const double h = 0.9, r = (x - y).norm() / h;
  EXPECT_NEAR(Make(KernelType::kGaussian, h)(x, y), std::exp(-r * r / 2), 1e-15);
  EXPECT_NEAR(Make(KernelType::kMatern32, h)(x, y),
              (1 + std::sqrt(3.0) * r) * std::exp(-std::sqrt(3.0) * r), 1e-15);
  EXPECT_NEAR(Make(KernelType::kMatern52, h)(x, y),
              (1 + std::sqrt(5.0) * r + 5 * r * r / 3) * std::exp(-std::sqrt(5.0) * r), 1e-15);
  // Wendland phi_{3,1} in d = 2 (l = floor(2/2) + 1 + 1 = 3): (1 - r)^4 (4 r + 1) with h = 2.
  const double rw = (x - y).norm() / 2.0;
  EXPECT_NEAR(Make(KernelType::kWendland, 2.0)(x, y), std::pow(1 - rw, 4) * (4 * rw + 1), 1e-15);
}

TEST(Kernels, WendlandHasCompactSupport) {
  const Kernel k = Make(KernelType::kWendland, 0.5);
  const Eigen::MatrixXd X = RandomPoints(200, 3, 9);
  const Eigen::MatrixXd G = k.Gram(X, X);
  for (Eigen::Index i = 0; i < X.rows(); ++i)
    for (Eigen::Index j = 0; j < X.rows(); ++j) {
      const double dist = (X.row(i) - X.row(j)).norm();
      if (dist >= 0.5) {
        EXPECT_EQ(G(i, j), 0.0);
      } else if (dist < 0.49) {
        EXPECT_GT(G(i, j), 0.0);
      }
    }
  EXPECT_TRUE(k.HasCompactSupport());
}

TEST(Kernels, NtkOfDepthOneMatchesItsClosedForm) {
  // One hidden ReLU layer (Jacot et al.; Arora et al. 2019 with c_sigma = 2) on inputs
  // x~ = (x / h, b): Theta(x, y) = x~.y~ (pi - t) / pi + |x~||y~| (sin t + (pi - t) cos t) / pi,
  // t = angle between x~ and y~.
  KernelParams p;
  p.type = KernelType::kNtk;
  p.bandwidth = 2.0;
  p.ntk_bias = 0.5;
  const Kernel k(p);
  const Eigen::MatrixXd X = RandomPoints(20, 3, 11), Y = RandomPoints(25, 3, 12);
  const Eigen::MatrixXd G = k.Gram(X, Y);
  for (Eigen::Index i = 0; i < X.rows(); ++i)
    for (Eigen::Index j = 0; j < Y.rows(); ++j) {
      Eigen::Vector4d xa, ya;
      xa << X.row(i).transpose() / 2.0, 0.5;
      ya << Y.row(j).transpose() / 2.0, 0.5;
      const double c = xa.dot(ya) / (xa.norm() * ya.norm());
      const double t = std::acos(c);
      const double pi = std::numbers::pi;
      const double expected =
          xa.dot(ya) * (pi - t) / pi + xa.norm() * ya.norm() * (std::sin(t) + (pi - t) * c) / pi;
      EXPECT_NEAR(G(i, j), expected, 1e-12 * (1 + std::abs(expected)));
    }
}

TEST(Kernels, NtkDiagonalGrowsLinearlyWithDepth) {
  // With c_sigma = 2, Sigma^h(x, x) = |x~|^2 and Sigma_dot = 1 on the diagonal, so
  // Theta^L(x, x) = (L + 1) |x~|^2: an independent check of the recursion for L > 1.
  for (int depth : {1, 2, 5}) {
    KernelParams p;
    p.type = KernelType::kNtk;
    p.ntk_depth = depth;
    const Kernel k(p);
    const Eigen::Vector3d x(0.3, -0.7, 1.2);
    EXPECT_NEAR(k(x, x), (depth + 1) * (x.squaredNorm() + 1.0), 1e-12);
  }
}

TEST(Kernels, PerDimensionBandwidthsEqualScaledInputs) {
  KernelParams p;
  p.type = KernelType::kMatern52;
  p.bandwidths = Eigen::Vector3d(0.5, 2.0, 1.5);
  const Kernel k(p);
  const Eigen::MatrixXd X = RandomPoints(30, 3, 5), Y = RandomPoints(20, 3, 6);
  const Eigen::MatrixXd Xs = X * p.bandwidths.cwiseInverse().asDiagonal();
  const Eigen::MatrixXd Ys = Y * p.bandwidths.cwiseInverse().asDiagonal();
  EXPECT_LE((k.Gram(X, Y) - Make(KernelType::kMatern52, 1.0).Gram(Xs, Ys)).cwiseAbs().maxCoeff(),
            1e-14);
}

TEST(Kernels, DeltaKernelIsTheIndicatorOfEqualPoints) {
  Eigen::MatrixXd X(4, 2);
  X << 0, 1, 1, 0, 0, 1, 2, 2;
  const Eigen::MatrixXd G = Make(KernelType::kDelta).Gram(X, X);
  Eigen::MatrixXd expected(4, 4);
  expected << 1, 0, 1, 0, 0, 1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_EQ(G, expected);
}

TEST(Kernels, GramDoesNotDependOnTheThreadCount) {
  const Eigen::MatrixXd X = RandomPoints(700, 5, 21);
  const Kernel k = Make(KernelType::kGaussian, 1.1);
  omp_set_num_threads(1);
  const Eigen::MatrixXd G1 = k.Gram(X, X);
  omp_set_num_threads(2);
  const Eigen::MatrixXd G2 = k.Gram(X, X);
  EXPECT_EQ(G1, G2);  // bit-identical: each entry is computed by one thread, same operations
}

TEST(Kernels, BadParametersNameTheField) {
  KernelParams p;
  p.bandwidth = -1.0;
  try {
    Kernel k(p);
    FAIL() << "expected rkhs::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bandwidth = -1"), std::string::npos) << e.what();
  }
  p.bandwidth = 1.0;
  p.bandwidths = Eigen::Vector2d(1.0, 0.0);
  EXPECT_THROW(Kernel{p}, Error);
  p.bandwidths.resize(0);
  p.wendland_smoothness = 3;
  EXPECT_THROW(Kernel{p}, Error);
  EXPECT_TRUE(KernelParams{}.IsValid(nullptr));
}

TEST(KernelParams, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(KernelParams{}.IsValid(&why)) << why;
  EXPECT_TRUE(KernelParams::Schema().Validate(KernelParams{}, &why)) << why;
  EXPECT_NO_THROW(Kernel{KernelParams{}});
}

TEST(KernelParams, KernelNamesParseBothWaysAndUnknownNamesListTheKnownOnes) {
  for (const KernelType type : kAllTypes)
    EXPECT_EQ(base::ParseEnum<KernelType>(base::EnumName(type), "kernel"), type);
  EXPECT_EQ(base::ParseEnum<KernelType>("matern32", "kernel"), KernelType::kMatern32);
  try {
    base::ParseEnum<KernelType>("rbf", "--kernel");
    FAIL() << "accepted kernel 'rbf'";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "--kernel = 'rbf': unknown kernel (expected gaussian, laplace, matern12, "
                 "matern32, matern52, wendland, ntk or delta)");
  }
}

// Every field differs from its default, so a field missing from the schema (or read into the
// wrong member) leaves a difference behind.
KernelParams EveryFieldChanged() {
  KernelParams p;
  p.type = KernelType::kWendland;
  p.bandwidth = 0.1 + 0.2;  // needs all 17 digits
  p.bandwidths = Eigen::Vector3d(1.0 / 3.0, 2.5, 1e-7);
  p.ntk_depth = 3;
  p.ntk_bias = -0.75;
  p.wendland_smoothness = 2;
  return p;
}

void ExpectSameParams(const KernelParams& a, const KernelParams& b) {
  EXPECT_EQ(a.type, b.type);
  EXPECT_EQ(a.bandwidth, b.bandwidth);
  EXPECT_EQ(a.bandwidths.size(), b.bandwidths.size());
  if (a.bandwidths.size() == b.bandwidths.size()) {
    EXPECT_TRUE(a.bandwidths == b.bandwidths);
  }
  EXPECT_EQ(a.ntk_depth, b.ntk_depth);
  EXPECT_EQ(a.ntk_bias, b.ntk_bias);
  EXPECT_EQ(a.wendland_smoothness, b.wendland_smoothness);
}

TEST(KernelParams, SchemaPublishesEveryFieldAndRoundTripsThroughText) {
  const auto& schema = KernelParams::Schema();
  EXPECT_EQ(schema.Keys(), (std::vector<std::string>{"type", "bandwidth", "bandwidths", "ntk_depth",
                                                     "ntk_bias", "wendland_smoothness"}));
  for (const auto& f : schema.Fields()) EXPECT_FALSE(f.description.empty()) << f.key;
  const KernelParams changed = EveryFieldChanged();
  std::string why;
  ASSERT_TRUE(changed.IsValid(&why)) << why;
  // Each field Set from its own Get, one at a time onto the defaults, then all together.
  KernelParams all;
  for (const auto& [key, text] : schema.Values(changed)) {
    KernelParams one;
    schema.Set(one, key, text);
    EXPECT_EQ(schema.Get(one, key), text) << key;
    schema.Set(all, key, text);
  }
  ExpectSameParams(all, changed);
  // And the defaults read back as the defaults (the empty list included).
  KernelParams back = changed;
  for (const auto& [key, text] : schema.Values(KernelParams{})) schema.Set(back, key, text);
  ExpectSameParams(back, KernelParams{});
  EXPECT_EQ(schema.Get(KernelParams{}, "bandwidths"), "[]");
}

TEST(KernelParams, ValidityRulesNameTheFieldAndValue) {
  struct Case {
    const char* message;
    void (*set)(KernelParams&);
  };
  const Case cases[] = {
      {"bandwidth = 0: must be > 0", [](KernelParams& p) { p.bandwidth = 0.0; }},
      {"bandwidth = nan: must be finite", [](KernelParams& p) { p.bandwidth = std::nan(""); }},
      {"bandwidths = [1, 0]: entry 1 = 0 must be a finite number > 0",
       [](KernelParams& p) { p.bandwidths = Eigen::Vector2d(1.0, 0.0); }},
      {"ntk_depth = 0: must be in [1, 100]", [](KernelParams& p) { p.ntk_depth = 0; }},
      {"ntk_bias = inf: must be finite",
       [](KernelParams& p) { p.ntk_bias = std::numeric_limits<double>::infinity(); }},
      {"wendland_smoothness = 3: must be in [0, 2]",
       [](KernelParams& p) { p.wendland_smoothness = 3; }},
      {"type = 99: unknown kernel", [](KernelParams& p) { p.type = static_cast<KernelType>(99); }},
  };
  for (const Case& c : cases) {
    KernelParams p;
    c.set(p);
    std::string why;
    EXPECT_FALSE(p.IsValid(&why)) << c.message;
    EXPECT_EQ(why, c.message);
    EXPECT_THROW(Kernel{p}, Error) << c.message;
  }
  KernelParams p;
  EXPECT_THROW(KernelParams::Schema().Set(p, "type", "rbf"), Error);
  EXPECT_THROW(KernelParams::Schema().Set(p, "bandwidths", "[1, x]"), Error);
}

TEST(Kernels, DimensionMismatchIsAnError) {
  const Kernel k;
  EXPECT_THROW(k.Gram(RandomPoints(3, 2, 1), RandomPoints(3, 3, 2)), Error);
  Eigen::MatrixXd wrong(2, 2);
  EXPECT_THROW(k.Gram(RandomPoints(3, 2, 1), RandomPoints(3, 2, 2), wrong), Error);
  KernelParams p;
  p.bandwidths = Eigen::Vector3d::Ones();
  EXPECT_THROW(Kernel(p).Gram(RandomPoints(3, 2, 1), RandomPoints(3, 2, 2)), Error);
}

TEST(StateActionKernel, GramIsTheStateGramTimesTheActionDelta) {
  const Kernel ks = Make(KernelType::kGaussian, 0.9);
  const StateActionKernel k(ks, 3);
  const Eigen::MatrixXd S = RandomPoints(40, 2, 31), T = RandomPoints(30, 2, 32);
  Eigen::VectorXi a(40), b(30);
  std::mt19937_64 rng(5);
  for (auto& v : a) v = static_cast<int>(rng() % 3);
  for (auto& v : b) v = static_cast<int>(rng() % 3);
  Eigen::MatrixXd G(40, 30);
  k.Gram(S, a, T, b, G);
  const Eigen::MatrixXd Gs = ks.Gram(S, T);
  for (Eigen::Index i = 0; i < 40; ++i)
    for (Eigen::Index j = 0; j < 30; ++j)
      EXPECT_NEAR(G(i, j), a[i] == b[j] ? Gs(i, j) : 0.0, 1e-15);

  // Sorted by action (contiguous blocks, assembled in place) gives the same entries.
  std::vector<int> order(40);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return a[x] < a[y]; });
  const Eigen::MatrixXd Ssorted = S(order, Eigen::all);
  const Eigen::VectorXi asorted = a(order);
  Eigen::MatrixXd Gsorted(40, 40), Gref(40, 40);
  k.Gram(Ssorted, asorted, Ssorted, asorted, Gsorted);
  k.Gram(S, a, S, a, Gref);
  EXPECT_LE((Gsorted - Gref(order, order)).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(StateActionKernel, WeightedGramIsTheExpectationOverNextActions) {
  const StateActionKernel k(Make(KernelType::kMatern32, 1.2), 2);
  const Eigen::MatrixXd S = RandomPoints(10, 3, 41), T = RandomPoints(12, 3, 42);
  Eigen::MatrixXd W(10, 2);
  W.col(0) = Eigen::VectorXd::LinSpaced(10, 0.1, 0.9);
  W.col(1) = 1.0 - W.col(0).array();
  Eigen::VectorXi b(12);
  for (int j = 0; j < 12; ++j) b[j] = j % 2;
  Eigen::MatrixXd G(10, 12);
  k.WeightedGram(S, W, T, b, G);
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 12; ++j) {
      double expected = 0.0;  // sum_a pi(a|s_i) k((s_i, a), (t_j, b_j))
      for (int act = 0; act < 2; ++act)
        expected += W(i, act) * k(S.row(i).transpose(), act, T.row(j).transpose(), b[j]);
      EXPECT_NEAR(G(i, j), expected, 1e-14);
    }
}

TEST(StateActionKernel, ActionsOutOfRangeAreErrors) {
  const StateActionKernel k(Kernel{}, 2);
  Eigen::MatrixXd G(2, 2);
  const Eigen::MatrixXd S = RandomPoints(2, 1, 1);
  const Eigen::Vector2i good(0, 1), bad(0, 2);
  EXPECT_THROW(k.Gram(S, bad, S, good, G), Error);
  EXPECT_THROW(StateActionKernel(Kernel{}, 0), Error);
}

TEST(KernelExpansion, EvaluatesTheSumAndItsRkhsNorm) {
  rkhs::kernels::KernelExpansion f;
  f.kernel = StateActionKernel(Make(KernelType::kGaussian, 0.8), 2);
  const Eigen::MatrixXd raw_centres = RandomPoints(600, 3, 51);
  f.standardizer = Standardizer::Fit(raw_centres);
  f.centers = f.standardizer.Apply(raw_centres);
  f.center_actions.resize(600);
  for (int j = 0; j < 600; ++j) f.center_actions[j] = (j * 7) % 2;
  f.coefficients = RandomPoints(600, 1, 52).col(0);
  const Eigen::MatrixXd Q = RandomPoints(333, 3, 53);  // > one evaluation chunk (256 rows)
  const Eigen::MatrixXd F = f.EvaluateAllActions(Q);
  const Eigen::MatrixXd Zq = f.standardizer.Apply(Q);
  for (Eigen::Index i = 0; i < Q.rows(); i += 17)
    for (int a = 0; a < 2; ++a) {
      double expected = 0.0;
      for (Eigen::Index j = 0; j < 600; ++j)
        expected += f.coefficients[j] * f.kernel(Zq.row(i).transpose(), a,
                                                 f.centers.row(j).transpose(), f.center_actions[j]);
      EXPECT_NEAR(F(i, a), expected, 1e-11);
    }
  // ||f||^2 = c^T K c, assembled entry by entry.
  double norm2 = 0.0;
  for (Eigen::Index i = 0; i < 600; ++i)
    for (Eigen::Index j = 0; j < 600; ++j)
      norm2 += f.coefficients[i] * f.coefficients[j] *
               f.kernel(f.centers.row(i).transpose(), f.center_actions[i],
                        f.centers.row(j).transpose(), f.center_actions[j]);
  EXPECT_NEAR(f.RkhsNormSquared(), norm2, 1e-9 * std::abs(norm2));
}

TEST(Standardizer, MapsTheDataToZeroMeanUnitVariance) {
  Eigen::MatrixXd X = RandomPoints(500, 3, 61, 3.0);
  X.col(2).setConstant(4.0);  // a constant dimension keeps scale 1
  const Standardizer t = Standardizer::Fit(X);
  const Eigen::MatrixXd Z = t.Apply(X);
  EXPECT_LE(Z.colwise().mean().cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_NEAR((Z.col(0).array().square().mean()), 1.0, 1e-12);
  EXPECT_EQ(t.scale[2], 1.0);
  EXPECT_THROW(t.Apply(RandomPoints(2, 2, 1)), Error);
  EXPECT_THROW(Standardizer::Fit(Eigen::MatrixXd(0, 3)), Error);
}

TEST(RunningMoments, MatchesAFitOnAllRowsAtOnce) {
  // Three batches (sizes 1, 40, 250) far from the origin (offset 1e4: a naive sum of squares
  // would lose ~8 digits), one constant dimension. Chan's merge agrees with the one-shot fit to
  // ~1e-12 relative (rounding of a few hundred additions at magnitude 1e4).
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  auto batch = [&](int n) {
    Eigen::MatrixXd X(n, 3);
    for (int i = 0; i < n; ++i) X.row(i) << 1e4 + 2.0 * g(rng), -3.0 + 0.01 * g(rng), 7.0;
    return X;
  };
  const Eigen::MatrixXd a = batch(1), b = batch(40), c = batch(250);
  Eigen::MatrixXd all(291, 3);
  all << a, b, c;
  RunningMoments m;
  EXPECT_THROW(m.Current(), Error);
  m.Add(Eigen::MatrixXd(0, 3));  // an empty batch changes nothing
  m.Add(a);
  m.Add(b);
  m.Add(c);
  EXPECT_EQ(m.count(), 291);
  const Standardizer run = m.Current(), fit = Standardizer::Fit(all);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(run.mean[k], fit.mean[k], 1e-12 * std::abs(fit.mean[k]));
    EXPECT_NEAR(run.scale[k], fit.scale[k], 1e-10 * fit.scale[k]);
  }
  EXPECT_EQ(run.scale[2], 1.0);  // the constant dimension keeps scale 1, as Fit
  EXPECT_THROW(m.Add(Eigen::MatrixXd::Ones(2, 4)), Error);
}

TEST(MedianBandwidths, AreTheMedianPairDistancesPerDimension) {
  // Rows 0, 1, 3, 6 in dimension 0: pair distances {1, 3, 6, 2, 5, 3}, lower median 3.
  // Dimension 1 is constant (median 0 -> 1). Dimension 2 is twice dimension 0.
  Eigen::MatrixXd X(4, 3);
  X << 0, 5, 0, 1, 5, 2, 3, 5, 6, 6, 5, 12;
  const Eigen::VectorXd h = MedianBandwidths(X, 1000);
  EXPECT_EQ(h[0], 3.0);
  EXPECT_EQ(h[1], 1.0);
  EXPECT_EQ(h[2], 6.0);
  // max_rows keeps the first rows: {0, 1, 3} -> distances {1, 3, 2}, median 2.
  EXPECT_EQ(MedianBandwidths(X, 3)[0], 2.0);
  EXPECT_THROW(MedianBandwidths(X, 1), Error);
}

// The single-precision kernel-vector product against the double Gram times v, for every kernel
// with a float path, dimensions with compile-time (1, 3, 4, 8) and runtime (11) code, row counts
// that are not multiples of 32 and column counts that are not multiples of the 64-column chunk.
// Bound: per row, |y_single - y_double| <= 2e-6 * sum_j |k(x_i, z_j) v_j|: the float inputs and
// r^2 carry relative rounding ~6e-8 times r^2 (up to ~40 here, so ~3e-6 in k's argument for the
// largest terms, which are exponentially small), exp ~1e-7, and the float sums of 64 terms
// ~64 * 6e-8 = 4e-6 in the worst case, ~1e-6 typically; 2e-6 * sum |k v| holds with margin on
// these draws (measured: at most 7.1e-8 * sum |k v|).
TEST(SingleProduct, MatchesTheDoubleGramTimesAVector) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const KernelType type : {KernelType::kGaussian, KernelType::kLaplace, KernelType::kMatern12,
                                KernelType::kMatern32, KernelType::kMatern52}) {
    for (const int d : {1, 3, 4, 8, 11}) {
      KernelParams params;
      params.type = type;
      params.bandwidth = 0.8 * std::sqrt(static_cast<double>(d));
      const Kernel k(params);
      ASSERT_TRUE(k.SupportsSingleProduct());
      const Eigen::Index h = 77, w = 150;
      Eigen::MatrixXd X(h, d), Z(w, d);
      Eigen::VectorXd v(w);
      for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = normal(rng);
      for (Eigen::Index i = 0; i < Z.size(); ++i) Z.data()[i] = normal(rng);
      for (Eigen::Index j = 0; j < w; ++j) v[j] = normal(rng);
      const Eigen::MatrixXd G = k.Gram(X, Z);
      const Eigen::VectorXd exact = G * v;
      const Eigen::VectorXd scale = G.cwiseAbs() * v.cwiseAbs();
      const Eigen::MatrixXf Xs = k.Scaled(X).cast<float>(), Zs = k.Scaled(Z).cast<float>();
      const Eigen::VectorXf vs = v.cast<float>();
      Eigen::VectorXd y = Eigen::VectorXd::Constant(h, 1.0);  // it accumulates
      k.AccumulateProductSingle(Xs, Zs, vs, y);
      for (Eigen::Index i = 0; i < h; ++i)
        ASSERT_LE(std::abs(y[i] - 1.0 - exact[i]), 2e-6 * scale[i])
            << base::EnumName(type) << " d = " << d << " row " << i;
      // A row's value does not depend on where it sits: rows 5..76 alone equal the same rows of
      // the full call bit for bit (here they straddle the 32-row blocks differently).
      Eigen::VectorXd part = Eigen::VectorXd::Constant(h - 5, 1.0);
      k.AccumulateProductSingle(Xs.bottomRows(h - 5), Zs, vs, part);
      EXPECT_TRUE(part == y.tail(h - 5)) << base::EnumName(type) << " d = " << d;
    }
  }
  KernelParams ntk;
  ntk.type = KernelType::kNtk;
  EXPECT_FALSE(Kernel(ntk).SupportsSingleProduct());
  Eigen::VectorXd y(2);
  EXPECT_THROW(
      Kernel(ntk).AccumulateProductSingle(Eigen::MatrixXf::Zero(2, 1), Eigen::MatrixXf::Zero(3, 1),
                                          Eigen::VectorXf::Zero(3), y),
      std::logic_error);
}

}  // namespace kernels_test
}  // namespace rkhs::kernels
