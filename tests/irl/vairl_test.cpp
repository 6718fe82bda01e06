// VAIRL (AIRL with a variational discriminator bottleneck; seed 001): the Gaussian-smoothed
// log-loss against an independent quadrature, the bottleneck's limit (beta = 0, the noise
// vanishing) against AIRL's fit, and the dual step.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "testing/transitions.hpp"

namespace rkhs::irl {
namespace vairl_test {

double Softplus(double z) { return z > 0 ? z + std::log1p(std::exp(-z)) : std::log1p(std::exp(z)); }

// E[softplus(-y (m + s e))], e ~ N(0, 1), by the trapezoid rule on [-12, 12] with 24,001 points
// (the Gaussian tail beyond 12 is below 1e-30; the rule's error on this smooth integrand is far
// below 1e-12).
double Trapezoid(double m, double s, bool expert) {
  const double y = expert ? 1.0 : -1.0, h = 1e-3;
  double sum = 0.0;
  for (int k = -12000; k <= 12000; ++k) {
    const double e = k * h, w = (k == -12000 || k == 12000) ? 0.5 : 1.0;
    sum += w * std::exp(-0.5 * e * e) * Softplus(-y * (m + s * e));
  }
  return sum * h / std::sqrt(2.0 * M_PI);
}

// 16 Gauss-Hermite nodes integrate polynomials of degree 31 exactly; softplus(m + s e) is
// analytic in a strip |Im e| < pi / s, so the error falls with s: measured below 2e-7 at s <= 1
// and 4e-5 at s = 2 (the largest noise the golden section reaches, sigma = 3, gives s up to
// 3 sqrt(2.98) ~ 5: a smoothing that wide is a rejected corner, not the operating point).
TEST(Vairl, ExpectedLogLossMatchesAnIndependentQuadrature) {
  for (bool expert : {true, false})
    for (double m : {-3.0, -0.4, 0.0, 1.5})
      for (double s : {0.0, 0.3, 1.0, 2.0}) {
        const double tol = s <= 1.0 ? 2e-7 : 5e-5;
        double d1 = 0.0, d2 = 0.0;
        const double v = ExpectedLogLoss(m, s, expert, &d1, &d2);
        EXPECT_NEAR(v, Trapezoid(m, s, expert), tol) << m << " " << s << " " << expert;
        // Derivatives in m against central differences of the quadrature itself (step 1e-4:
        // error ~1e-8 relative).
        const double hm = 1e-4;
        const double fd1 =
            (ExpectedLogLoss(m + hm, s, expert) - ExpectedLogLoss(m - hm, s, expert)) / (2 * hm);
        const double fd2 =
            (ExpectedLogLoss(m + hm, s, expert) - 2 * v + ExpectedLogLoss(m - hm, s, expert)) /
            (hm * hm);
        EXPECT_NEAR(d1, fd1, 1e-7);
        EXPECT_NEAR(d2, fd2, 1e-5);
      }
  EXPECT_NEAR(ExpectedLogLoss(0.0, 0.0, true), std::log(2.0), 1e-15);
  EXPECT_NEAR(GaussianKlToPrior(0.0, 1.0), 0.0, 1e-15);
  EXPECT_NEAR(GaussianKlToPrior(2.0, 0.5), 0.5 * (4.0 + 0.25 - 1.0 - std::log(0.25)), 1e-15);
}

base::Transitions Synthetic(Eigen::Index n, std::uint64_t seed, double shift = 0.0) {
  return testing::SyntheticIrlTransitions(n, seed, shift);
}

ContinuousIrlOptions Options(ContinuousUpdate update) {
  ContinuousIrlOptions o;
  o.update = update;
  o.absorbing = false;
  o.discriminator.landmarks = 60;
  o.discriminator.l2_min = o.discriminator.l2_max = 1e-3;
  o.discriminator.l2_points = 1;
  return o;
}

kernels::KernelParams Gaussian() {
  kernels::KernelParams p;
  p.bandwidth = 1.5;
  return p;
}

Eigen::VectorXd LogPi(Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.2, 0.8);
  Eigen::VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) v(i) = std::log(u(rng));
  return v;
}

// With beta = 0 the bottleneck is off and the loss prefers no noise, so the golden section ends
// at its lower limit sigma = 1e-3 (to the search's resolution) and the fit is AIRL's at the same l2
// (the l2_min VAIRL uses): the logit variance s^2 <= 3e-6 moves the expected loss by ~curvature s^2
// / 2, and the rewards by about as much (1e-4 asserted; measured in the output).
TEST(Vairl, WithoutTheBottleneckItIsAirl) {
  const base::Transitions expert = Synthetic(300, 1), agent = Synthetic(300, 2, 0.8);
  const Eigen::VectorXd le = LogPi(300, 3), la = LogPi(300, 4);
  ContinuousIrlOptions ov = Options(ContinuousUpdate::kVairl);
  ov.vairl_beta = 0.0;
  ov.vairl_beta_step = 0.0;
  ContinuousIrl vairl(ov, expert, Gaussian(), 0.9, 3);
  ContinuousIrl airl(Options(ContinuousUpdate::kAirl), expert, Gaussian(), 0.9, 3);
  const DiscriminatorReport rv = vairl.Update(agent, la, expert, le, 5, nullptr);
  airl.Update(agent, la, expert, le, 5, nullptr);
  // The golden section's last bracket is 0.065 wide in log sigma: its midpoint within 7% of 1e-3.
  EXPECT_LT(rv.encoder_sigma, 1.07e-3);
  EXPECT_EQ(rv.bottleneck_beta, 0.0);
  const Eigen::VectorXd a = airl.reward().Evaluate(agent, false, &la);
  const Eigen::VectorXd v = vairl.reward().Evaluate(agent, false, &la);
  const double diff = (a - v).cwiseAbs().maxCoeff();
  std::printf("vairl at beta 0 against airl: max reward difference %.3g (rewards up to %.3g)\n",
              diff, a.cwiseAbs().maxCoeff());
  EXPECT_LT(diff, 1e-4);
  EXPECT_GT(a.cwiseAbs().maxCoeff(), 0.5);  // a non-trivial reward (the comparison can fail)
}

// The bottleneck: a large fixed beta squeezes the encoders' KL and costs log-loss, and the dual
// step moves beta by step (KL - I_c), clipped at 0, carrying it to the next fit.
TEST(Vairl, TheBottleneckAndItsDualStep) {
  const base::Transitions expert = Synthetic(300, 1), agent = Synthetic(300, 2, 0.8);
  const Eigen::VectorXd le = LogPi(300, 3), la = LogPi(300, 4);
  auto fit = [&](double beta, double step, double ic) {
    ContinuousIrlOptions o = Options(ContinuousUpdate::kVairl);
    o.vairl_beta = beta;
    o.vairl_beta_step = step;
    o.vairl_ic = ic;
    ContinuousIrl irl(o, expert, Gaussian(), 0.9, 3);
    DiscriminatorReport first = irl.Update(agent, la, expert, le, 5, nullptr);
    DiscriminatorReport second = irl.Update(agent, la, expert, le, 6, nullptr);
    return std::make_pair(first, second);
  };
  const auto [free0, free1] = fit(0.0, 0.0, 0.5);
  const auto [tight0, tight1] = fit(5.0, 0.0, 0.5);
  std::printf(
      "beta 0: KL %.4f, log-loss %.4f, sigma %.4g; beta 5: KL %.4f, log-loss %.4f, "
      "sigma %.4g\n",
      free0.bottleneck_kl, free0.log_loss, free0.encoder_sigma, tight0.bottleneck_kl,
      tight0.log_loss, tight0.encoder_sigma);
  EXPECT_LT(tight0.bottleneck_kl, free0.bottleneck_kl);
  EXPECT_GT(tight0.log_loss, free0.log_loss);
  EXPECT_GT(tight0.encoder_sigma, 10 * free0.encoder_sigma);  // noise is chosen once beta > 0
  EXPECT_EQ(tight1.bottleneck_beta, 5.0);                     // step 0: beta fixed
  // The dual step, from beta = 1 with step 0.3 and I_c = 0.1.
  const auto [d0, d1] = fit(1.0, 0.3, 0.1);
  EXPECT_EQ(d0.bottleneck_beta, 1.0);
  EXPECT_NEAR(d0.bottleneck_beta_next, std::max(0.0, 1.0 + 0.3 * (d0.bottleneck_kl - 0.1)), 1e-15);
  EXPECT_EQ(d1.bottleneck_beta, d0.bottleneck_beta_next);  // carried to the next IRL iteration
  // A bound the KL already meets lowers beta, down to 0.
  const auto [e0, e1] = fit(0.01, 1.0, 1e6);
  EXPECT_EQ(e0.bottleneck_beta_next, 0.0);
  EXPECT_EQ(e1.bottleneck_beta, 0.0);
  // Other updates leave the bottleneck fields NaN.
  ContinuousIrl airl(Options(ContinuousUpdate::kAirl), expert, Gaussian(), 0.9, 3);
  EXPECT_TRUE(std::isnan(airl.Update(agent, la, expert, le, 5, nullptr).bottleneck_kl));
}

TEST(Vairl, OptionsAreCheckedByName) {
  ContinuousIrlOptions o;
  std::string why;
  o.vairl_ic = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("irl.vairl_ic"), std::string::npos) << why;
  o = ContinuousIrlOptions{};
  o.vairl_beta_step = -1.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("irl.vairl_beta_step"), std::string::npos) << why;
}

}  // namespace vairl_test
}  // namespace rkhs::irl
