// Tests of rkhs::policy's softmax policy and step / sample-size schedules against independent
// references: closed-form mirror steps, direct quadratic forms, exact tabular policy values of
// Kakade's two-state MDP (solved here by hand, 2 x 2), and the KL definition.
#include <gtest/gtest.h>

#include "rkhs/base/random.hpp"

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/policy/step_schedule.hpp"

namespace rkhs::policy {
namespace softmax_policy_test {

using kernels::Kernel;
using kernels::KernelParams;
using kernels::KernelType;
using kernels::Standardizer;
using kernels::StateActionKernel;

StateActionKernel DeltaKernel(int A) {
  KernelParams p;
  p.type = KernelType::kDelta;
  return StateActionKernel(Kernel(p), A);
}

StateActionKernel GaussianKernel(int A, double bandwidth = 1.0) {
  KernelParams p;
  p.type = KernelType::kGaussian;
  p.bandwidth = bandwidth;
  return StateActionKernel(Kernel(p), A);
}

// A tabular Q as a delta-kernel expansion: one centre per (s, a), coefficient Q(s, a). With the
// delta kernel (and no ridge) the expansion evaluates to Q exactly.
rkhs::kernels::KernelExpansion TabularExpansion(const Eigen::MatrixXd& Q) {
  const Eigen::Index S = Q.rows(), A = Q.cols();
  rkhs::kernels::KernelExpansion e;
  e.kernel = DeltaKernel(static_cast<int>(A));
  e.centers.resize(S * A, 1);
  e.center_actions.resize(S * A);
  e.coefficients.resize(S * A);
  for (Eigen::Index s = 0; s < S; ++s)
    for (Eigen::Index a = 0; a < A; ++a) {
      e.centers(s * A + a, 0) = static_cast<double>(s);
      e.center_actions[s * A + a] = static_cast<int>(a);
      e.coefficients[s * A + a] = Q(s, a);
    }
  return e;
}

// A random Gaussian-kernel expansion with n centres in dimension d, optionally standardized.
rkhs::kernels::KernelExpansion RandomExpansion(int n, int d, int A, std::uint64_t seed,
                                               bool standardize) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  rkhs::kernels::KernelExpansion e;
  e.kernel = GaussianKernel(A);
  Eigen::MatrixXd raw(n, d);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < d; ++k) raw(i, k) = 1.5 * normal(rng) + 0.3 * k;
  e.standardizer = standardize ? Standardizer::Fit(raw) : Standardizer{};
  e.centers = standardize ? e.standardizer.Apply(raw) : raw;
  e.center_actions.resize(n);
  e.coefficients.resize(n);
  for (int i = 0; i < n; ++i) {
    e.center_actions[i] = static_cast<int>(rng() % static_cast<std::uint64_t>(A));
    e.coefficients[i] = normal(rng);
  }
  return e;
}

Eigen::MatrixXd RandomStates(int n, int d, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd X(n, d);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < d; ++k) X(i, k) = 1.5 * normal(rng) + 0.3 * k;
  return X;
}

// ||sum_t w_t e_t||_H^2 by stacking every centre (all expansions share kernel and coordinates).
double StackedNormSquared(const std::vector<rkhs::kernels::KernelExpansion>& terms,
                          const std::vector<double>& w) {
  Eigen::Index m = 0;
  for (const auto& t : terms) m += t.size();
  const Eigen::Index d = terms.front().centers.cols();
  Eigen::MatrixXd Z(m, d);
  Eigen::VectorXi b(m);
  Eigen::VectorXd c(m);
  Eigen::Index r = 0;
  for (size_t t = 0; t < terms.size(); ++t) {
    Z.middleRows(r, terms[t].size()) = terms[t].centers;
    b.segment(r, terms[t].size()) = terms[t].center_actions;
    c.segment(r, terms[t].size()) = w[t] * terms[t].coefficients;
    r += terms[t].size();
  }
  Eigen::MatrixXd K(m, m);
  terms.front().kernel.Gram(Z, b, Z, b, K);
  return c.dot(K * c);
}

// ---- the mirror step -----------------------------------------------------------------------

TEST(SoftmaxPolicy, StartsUniform) {
  SoftmaxPolicy pi(3, 2);
  const Eigen::MatrixXd P = pi.Probabilities(RandomStates(5, 2, 1));
  EXPECT_TRUE(P.isApprox(Eigen::MatrixXd::Constant(5, 3, 1.0 / 3.0), 1e-15));
  EXPECT_EQ(pi.RkhsNorm(), 0.0);
}

TEST(SoftmaxPolicy, MirrorStepEqualsClosedFormOnTabularCase) {
  // pi_1 ∝ exp(Delta_0 Q0); pi_2 must equal pi_1 exp(Delta Q) / Z, computed here from pi_1's
  // probabilities directly (not from logits).
  const int S = 3, A = 3;
  Eigen::MatrixXd Q0(S, A), Q(S, A);
  Q0 << 1.0, -2.0, 0.5, 3.0, 3.0, -1.0, 0.0, 10.0, -4.0;
  Q << -0.7, 2.5, 1.0, 0.2, -3.0, 4.0, 8.0, 0.0, -1.5;
  const double delta0 = 0.4, delta = 0.7;
  SoftmaxPolicy pi(A, 1);
  pi.AddStep(TabularExpansion(Q0), delta0);
  Eigen::MatrixXd states(S, 1);
  states << 0.0, 1.0, 2.0;
  const Eigen::MatrixXd P1 = pi.Probabilities(states);
  pi.AddStep(TabularExpansion(Q), delta);
  const Eigen::MatrixXd P2 = pi.Probabilities(states);
  for (int s = 0; s < S; ++s) {
    Eigen::ArrayXd closed =
        P1.row(s).transpose().array() * (delta * Q.row(s).transpose().array()).exp();
    closed /= closed.sum();
    // Tolerance 1e-14: a few ulps of round-off in exp / log-sum-exp of O(10) logits.
    for (int a = 0; a < A; ++a) EXPECT_NEAR(P2(s, a), closed[a], 1e-14) << "s=" << s << " a=" << a;
  }
  // The delta kernel merged the 2 x 9 centres onto 9 stored pairs in one block.
  EXPECT_EQ(pi.num_centers(), 9);
  EXPECT_EQ(pi.num_blocks(), 1);
  // Single-state evaluation equals the batch one.
  Eigen::VectorXd p(A);
  pi.ProbabilitiesAt(states.row(2).transpose(), p);
  EXPECT_TRUE(p.isApprox(P2.row(2).transpose(), 1e-15));
}

TEST(SoftmaxPolicy, LogitsEqualTheSumOfScaledExpansions) {
  // Two Gaussian terms with different (per-batch) standardizers: f = 0.3 q1 + 0.2 q2.
  const auto q1 = RandomExpansion(40, 3, 2, 11, true);
  const auto q2 = RandomExpansion(30, 3, 2, 12, true);
  SoftmaxPolicy pi(2, 3);
  pi.AddStep(q1, 0.3);
  pi.AddStep(q2, 0.2);
  EXPECT_EQ(pi.num_blocks(), 2);
  const Eigen::MatrixXd X = RandomStates(300, 3, 13);
  const Eigen::MatrixXd ref = 0.3 * q1.EvaluateAllActions(X) + 0.2 * q2.EvaluateAllActions(X);
  const Eigen::MatrixXd F = pi.Logits(X);
  // 1e-12: the same kernel sums in a different order (GEMV vs GEMM), |f| = O(10).
  EXPECT_LT((F - ref).cwiseAbs().maxCoeff(), 1e-12);
  Eigen::VectorXd l(2);
  for (int i = 0; i < X.rows(); i += 37) {
    pi.LogitsAt(X.row(i).transpose(), l);
    EXPECT_LT((l - ref.row(i).transpose()).cwiseAbs().maxCoeff(), 1e-12) << "row " << i;
  }
}

TEST(SoftmaxPolicy, SamplingFollowsTheProbabilities) {
  Eigen::MatrixXd Q(1, 3);
  Q << 0.0, 1.0, 2.0;
  SoftmaxPolicy pi(3, 1);
  pi.AddStep(TabularExpansion(Q), 1.0);
  std::mt19937_64 rng(5);
  Eigen::VectorXd s = Eigen::VectorXd::Zero(1), p(3);
  std::vector<int> counts(3, 0);
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    pi.ProbabilitiesAt(s, p);
    ++counts[static_cast<size_t>(base::SampleIndex(p, rng))];
  }
  for (int a = 0; a < 3; ++a) {
    // 5 binomial standard deviations: fails by chance with probability < 1e-6.
    const double sd = std::sqrt(p[a] * (1 - p[a]) / n);
    EXPECT_NEAR(counts[static_cast<size_t>(a)] / double(n), p[a], 5 * sd) << "action " << a;
  }
  EXPECT_EQ(pi.GreedyAction(s), 2);
}

// ---- RKHS norm ----------------------------------------------------------------------------

TEST(SoftmaxPolicy, RkhsNormEqualsQuadraticFormOverAllCentres) {
  // Shared kernel and coordinates: the incremental norm is exact.
  const auto q1 = RandomExpansion(50, 2, 3, 21, false);
  const auto q2 = RandomExpansion(40, 2, 3, 22, false);
  const auto q3 = RandomExpansion(30, 2, 3, 23, false);
  SoftmaxPolicy pi(3, 2);
  pi.AddStep(q1, 0.5);
  pi.AddStep(q2, -0.25);
  pi.AddStep(q3, 0.1);
  const double ref = StackedNormSquared({q1, q2, q3}, {0.5, -0.25, 0.1});
  EXPECT_TRUE(pi.rkhs_norm_exact());
  // Relative 1e-10: both are sums of ~10^4 products of O(1) numbers.
  EXPECT_NEAR(pi.RkhsNorm() * pi.RkhsNorm(), ref, 1e-10 * ref);
  const double bound = 0.5 * std::sqrt(q1.RkhsNormSquared()) +
                       0.25 * std::sqrt(q2.RkhsNormSquared()) +
                       0.1 * std::sqrt(q3.RkhsNormSquared());
  EXPECT_NEAR(pi.RkhsNormBound(), bound, 1e-10 * bound);
  EXPECT_LE(pi.RkhsNorm(), pi.RkhsNormBound() * (1 + 1e-12));
}

TEST(SoftmaxPolicy, RkhsNormIsFlaggedApproximateAcrossStandardizers) {
  SoftmaxPolicy pi(2, 3);
  pi.AddStep(RandomExpansion(20, 3, 2, 31, true), 0.3);
  EXPECT_TRUE(pi.rkhs_norm_exact());
  pi.AddStep(RandomExpansion(20, 3, 2, 32, true), 0.3);
  EXPECT_FALSE(pi.rkhs_norm_exact());
}

// ---- compression --------------------------------------------------------------------------

TEST(SoftmaxPolicy, DictionaryOfAllCentresEqualsExactPolicy) {
  // Two terms on the same 25 well-separated states (Gaussian, unit bandwidth, spacing 0.8:
  // cond(K_DD) ~ 1e4), no ridge: the projection onto the span of every centre is the identity.
  Eigen::MatrixXd raw(25, 2);
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) raw.row(5 * i + j) << 0.8 * i, 0.8 * j;
  auto make = [&](std::uint64_t seed) {
    rkhs::kernels::KernelExpansion e = RandomExpansion(25, 2, 2, seed, false);
    e.centers = raw;
    return e;
  };
  const auto q1 = make(41), q2 = make(42);
  SoftmaxPolicy exact(2, 2);
  exact.AddStep(q1, 0.3);
  exact.AddStep(q2, 0.2);
  SoftmaxPolicy::Options o;
  o.representation = Representation::kDictionary;
  o.dictionary_ridge = 0.0;
  SoftmaxPolicy dict(2, 2, o);
  dict.SetDictionary(GaussianKernel(2), Standardizer{}, raw);
  const PolicyStepReport r1 = dict.AddStep(q1, 0.3);
  const PolicyStepReport r2 = dict.AddStep(q2, 0.2);
  // 1e-9: LLT solve with cond ~1e4 on O(1) values (error ~ cond * eps * |c| ~ 1e-11).
  EXPECT_LT(r1.sup_error, 1e-9);
  // The residual norm is the square root of a difference of squares of size ||h||^2 = O(10):
  // its round-off floor is sqrt(eps * ||h||^2) ~ 5e-8, hence 1e-6.
  EXPECT_LT(r2.rkhs_error, 1e-6);
  const Eigen::MatrixXd X = RandomStates(200, 2, 43);
  EXPECT_LT((dict.Logits(X) - exact.Logits(X)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(dict.RkhsNorm(), exact.RkhsNorm(), 1e-9 * exact.RkhsNorm());
  EXPECT_EQ(dict.num_centers(), 50);
}

TEST(SoftmaxPolicy, DictionaryReportsItsProjectionError) {
  // A 60-centre term projected on 15 of its states: the reported errors must equal the
  // residual h - P h measured independently (exact policy minus dictionary policy).
  const auto q = RandomExpansion(60, 2, 2, 51, false);
  SoftmaxPolicy exact(2, 2);
  exact.AddStep(q, 0.5);
  SoftmaxPolicy::Options o;
  o.representation = Representation::kDictionary;
  SoftmaxPolicy dict(2, 2, o);
  dict.SetDictionary(GaussianKernel(2), Standardizer{}, q.centers.topRows(15));
  const PolicyStepReport r = dict.AddStep(q, 0.5);
  const Eigen::MatrixXd diff = exact.Logits(q.centers) - dict.Logits(q.centers);
  EXPECT_NEAR(r.sup_error, diff.cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_GT(r.sup_error, 1e-3);  // 15 of 60 centres cannot represent h
  // ||h - P h||^2 by stacking h's centres and the dictionary's (coefficients -alpha).
  std::vector<rkhs::kernels::KernelExpansion> parts = exact.Expansions();
  for (rkhs::kernels::KernelExpansion e : dict.Expansions()) {
    e.coefficients = -e.coefficients;
    parts.push_back(e);
  }
  const double ref = StackedNormSquared(parts, std::vector<double>(parts.size(), 1.0));
  EXPECT_NEAR(r.rkhs_error * r.rkhs_error, ref, 1e-9 * (1.0 + ref));
}

TEST(SoftmaxPolicy, PruningDropsAtMostTheToleratedMass) {
  rkhs::kernels::KernelExpansion q = RandomExpansion(100, 2, 2, 61, false);
  for (int i = 0; i < 100; i += 3) q.coefficients[i] *= 1e-4;  // a third are tiny
  SoftmaxPolicy exact(2, 2);
  exact.AddStep(q, 0.4);
  SoftmaxPolicy::Options o;
  o.representation = Representation::kPruned;
  o.prune_tolerance = 1e-2;
  SoftmaxPolicy pruned(2, 2, o);
  const PolicyStepReport r = pruned.AddStep(q, 0.4);
  const double l1 = 0.4 * q.coefficients.cwiseAbs().sum();
  EXPECT_GE(r.dropped, 34);  // at least the 34 tiny ones fit in 1% of the mass
  EXPECT_LE(r.dropped_l1, 1e-2 * l1 * (1 + 1e-12));
  EXPECT_EQ(pruned.num_centers(), 100 - r.dropped);
  // |f_exact - f_pruned| <= dropped l1 mass (Gaussian k <= 1) everywhere.
  const Eigen::MatrixXd X = RandomStates(300, 2, 62);
  EXPECT_LE((exact.Logits(X) - pruned.Logits(X)).cwiseAbs().maxCoeff(), r.dropped_l1 + 1e-14);
  const Eigen::MatrixXd at = exact.Logits(q.centers) - pruned.Logits(q.centers);
  EXPECT_NEAR(r.sup_error, at.cwiseAbs().maxCoeff(), 1e-12);
}

TEST(SoftmaxPolicy, InvalidUseThrowsNamingTheProblem) {
  SoftmaxPolicy::Options o;
  o.prune_tolerance = 1.5;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("prune_tolerance = 1.5: must be in [0, 1)"), std::string::npos) << why;
  EXPECT_THROW(SoftmaxPolicy(2, 2, o), Error);
  EXPECT_TRUE(SoftmaxPolicy::Options{}.IsValid(&why)) << why;
  SoftmaxPolicy pi(3, 2);
  EXPECT_THROW(pi.AddStep(RandomExpansion(5, 2, 2, 1, false), 0.1), Error);  // 2 vs 3 actions
  EXPECT_THROW(pi.AddStep(RandomExpansion(5, 3, 3, 1, false), 0.1), Error);  // dim 3 vs 2
  EXPECT_THROW(pi.AddStep(RandomExpansion(5, 2, 3, 1, false), NAN), Error);
  SoftmaxPolicy::Options od;
  od.representation = Representation::kDictionary;
  SoftmaxPolicy pd(3, 2, od);
  EXPECT_THROW(pd.AddStep(RandomExpansion(5, 2, 3, 1, false), 0.1), Error);  // no dictionary
}

// ---- schedules ----------------------------------------------------------------------------

TEST(StepSchedule, PowerAndConstantRulesFollowTheirFormulas) {
  StepSchedule::Options o;
  o.scale = 0.3;
  o.power = 0.5;
  const StepSchedule power(o);
  for (int k : {1, 2, 10, 1000}) EXPECT_DOUBLE_EQ(power.StepSize(k), 0.3 / std::sqrt(k));
  o.rule = StepRule::kConstant;
  EXPECT_DOUBLE_EQ(StepSchedule(o).StepSize(17), 0.3);
  EXPECT_THROW(power.StepSize(0), Error);
}

TEST(StepSchedule, MeanKlAfterStepMatchesTheDefinition) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd L(20, 4), Q(20, 4);
  for (int i = 0; i < 20; ++i)
    for (int a = 0; a < 4; ++a) {
      L(i, a) = 3 * normal(rng);
      Q(i, a) = 10 * normal(rng);
    }
  for (double step : {1e-3, 0.1, 2.0}) {
    const Eigen::MatrixXd P = rl::Softmax(L + step * Q), P0 = rl::Softmax(L);
    const double ref = (P.array() * (P.array().log() - P0.array().log())).sum() / 20.0;
    // Relative 1e-9 (the definition's log of small probabilities loses a few digits).
    EXPECT_NEAR(MeanKlAfterStep(L, Q, step), ref, 1e-9 * ref) << "step " << step;
    EXPECT_NEAR(MeanKl(L + step * Q, L), ref, 1e-9 * ref);
  }
}

TEST(StepSchedule, KlTargetedStepMeetsItsTarget) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd L(100, 3), Q(100, 3);
  for (int i = 0; i < 100; ++i)
    for (int a = 0; a < 3; ++a) {
      L(i, a) = normal(rng);
      Q(i, a) = 50 * normal(rng);  // CartPole-scale Q values
    }
  StepSchedule::Options o;
  o.rule = StepRule::kKlTarget;
  for (double eps : {1e-3, 1e-2, 0.1}) {
    o.kl_target = eps;
    const StepDecision d = StepSchedule(o).Decide(3, L, Q);
    ASSERT_TRUE(d.converged) << d.message;
    // The stated acceptance window: eps (1 - kl_rtol) <= KL <= eps, kl_rtol = 1e-6.
    const double kl = MeanKlAfterStep(L, Q, d.step);
    EXPECT_LE(kl, eps);
    EXPECT_GE(kl, eps * (1 - 1e-6));
    EXPECT_DOUBLE_EQ(d.kl, kl);
    // Largest: a 1e-4 relative increase of the step breaks the target (dKL/dDelta > 0 here).
    EXPECT_GT(MeanKlAfterStep(L, Q, d.step * (1 + 1e-4)), eps);
  }
  // A target that max_step cannot reach returns max_step.
  o.kl_target = 10.0;
  o.max_step = 1e-3;
  const StepDecision capped = StepSchedule(o).Decide(1, L, Q);
  EXPECT_EQ(capped.step, 1e-3);
  // Q constant per state: KL(Delta) = 0 for every step.
  const StepDecision flat = StepSchedule(o).Decide(1, L, Eigen::MatrixXd::Ones(100, 3));
  EXPECT_EQ(flat.step, 1e-3);
  EXPECT_NEAR(flat.kl, 0.0, 1e-15);
}

TEST(SampleSchedule, ConstantAndPowerRules) {
  SampleSchedule::Options o;
  EXPECT_EQ(SampleSchedule(o).Size(7), 1000);
  o.rule = SampleRule::kPower;
  o.initial = 100;
  o.power = 1.0;
  o.max_samples = 450;
  const SampleSchedule s(o);
  EXPECT_EQ(s.Size(1), 100);
  EXPECT_EQ(s.Size(3), 300);
  EXPECT_EQ(s.Size(5), 450);
  o.max_samples = 50;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("max_samples = 50: must be >= initial = 100"), std::string::npos) << why;
}

// The seed's rules (seed 004, "Sampling requirement") at N = ||pi_k||_H = 2, k = 3,
// g = 1 - c gamma = 0.1, d = 2, against the values computed by hand from the formulas
// (log(N k / g) = log 60 = 4.0943445622221):
//   tabular   N^2 k / g^2 log 60 + (sqrt(k) N)^{4/(1+nu)}, nu = 1:  1200 log 60 + 12 = 4925.2135
//   gaussian  N^{2/(1-eps)} k^{1/(1-eps)} / g^2 log 60, eps = 1/2:  14400 log 60 = 58958.562
//   ntk       N^{2d} k^d / g^{(3d+1)/(d+1)}:                        144 / 0.1^{7/3} = 31023.860
//   sobolev   N^{2e} k^e / g^{(2m+d/2)/m}, m = 2, e = 3:           1728 / 0.1^{2.5} = 546441.58
TEST(SampleSchedule, SeedRulesMatchHandComputedValues) {
  SampleSchedule::Options o;
  o.constant = 1.0;
  o.initial = 1;
  o.max_samples = limits::kSamples;
  o.c = 1.0;
  o.epsilon = 0.5;
  o.nu = 1.0;
  o.smoothness = 2.0;
  SampleContext c;
  c.policy_rkhs_norm = 2.0;
  c.gamma = 0.9;
  c.dim = 2;
  const std::pair<SampleRule, double> expected[] = {{SampleRule::kSeedTabular, 4925.21347466652},
                                                    {SampleRule::kSeedGaussian, 58958.56169599823},
                                                    {SampleRule::kSeedNtk, 31023.85953645913},
                                                    {SampleRule::kSeedSobolev, 546441.5796770959}};
  for (const auto& [rule, value] : expected) {
    o.rule = rule;
    const SampleSchedule s(o);
    // 1e-12 relative: a handful of pow/log evaluations in double precision.
    EXPECT_NEAR(s.SeedRuleValue(3, c), value, 1e-12 * value) << base::EnumName(rule);
    EXPECT_EQ(s.Size(3, c), static_cast<int>(std::ceil(value))) << base::EnumName(rule);
  }
  // The constant scales the rule; the floor n0 and the cap clamp it; N = 0 gives n0.
  o.rule = SampleRule::kSeedTabular;
  o.constant = 1e-3;
  o.initial = 3;
  o.max_samples = 4;
  EXPECT_EQ(SampleSchedule(o).Size(3, c), 4);  // ceil(4.925) = 5, capped at 4
  o.max_samples = 100;
  EXPECT_EQ(SampleSchedule(o).Size(3, c), 5);
  c.policy_rkhs_norm = 0.0;
  EXPECT_EQ(SampleSchedule(o).Size(3, c), 3);
  // dim = 0 takes the context's; a set dim overrides it.
  o.rule = SampleRule::kSeedNtk;
  o.constant = 1.0;
  o.max_samples = limits::kSamples;
  c.policy_rkhs_norm = 2.0;
  o.dim = 1;
  EXPECT_NEAR(SampleSchedule(o).SeedRuleValue(3, c), 4.0 * 3.0 / std::pow(0.1, 2.0), 1e-9);
  // g <= 0 and m <= d/2 are refused, naming the key.
  o.c = 1.2;
  EXPECT_THROW(
      {
        try {
          SampleSchedule(o).Size(2, c);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("samples.c = 1.2"), std::string::npos) << e.what();
          throw;
        }
      },
      Error);
  o.c = 1.0;
  o.rule = SampleRule::kSeedSobolev;
  o.dim = 0;
  o.smoothness = 1.0;
  EXPECT_THROW(SampleSchedule(o).Size(2, c), Error);
  // The power and constant rules ignore the context.
  o.rule = SampleRule::kConstant;
  EXPECT_EQ(SampleSchedule(o).Size(9, c), 3);
  EXPECT_TRUE(std::isnan(SampleSchedule(o).SeedRuleValue(9, c)));
}

// The decaying target eps_k = kl_target k^-q: at iteration k the step meets kl_target k^-q,
// i.e. the same step as a constant target of that size (bit for bit: the same bisection).
TEST(StepSchedule, DecayingKlTargetMeetsKlTargetTimesKToTheMinusQ) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd L(80, 2), Q(80, 2);
  for (int i = 0; i < 80; ++i)
    for (int a = 0; a < 2; ++a) {
      L(i, a) = normal(rng);
      Q(i, a) = 30 * normal(rng);
    }
  StepSchedule::Options decaying;
  decaying.rule = StepRule::kKlTarget;
  decaying.kl_target = 0.04;
  decaying.kl_power = 0.5;
  for (int k : {1, 4, 16, 100}) {
    const StepDecision d = StepSchedule(decaying).Decide(k, L, Q);
    ASSERT_TRUE(d.converged) << d.message;
    const double eps_k = 0.04 * std::pow(static_cast<double>(k), -0.5);
    EXPECT_LE(d.kl, eps_k) << k;
    EXPECT_GE(d.kl, eps_k * (1 - 1e-6)) << k;
    StepSchedule::Options constant = decaying;
    constant.kl_target = eps_k;
    constant.kl_power = 0.0;
    EXPECT_EQ(d.step, StepSchedule(constant).Decide(k, L, Q).step) << k;
  }
}

TEST(StepSchedule, InvalidOptionsNameTheField) {
  std::string why;
  EXPECT_TRUE(StepSchedule::Options{}.IsValid(&why)) << why;
  StepSchedule::Options o;
  o.scale = -0.3;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("c = -0.29"), std::string::npos) << why;
  o = {};
  o.kl_target = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("kl_target = 0: must be > 0"), std::string::npos) << why;
  EXPECT_THROW(base::ParseEnum<StepRule>("cosine", "step.rule"), Error);
}

// ---- Kakade's two-state MDP with exact Q ------------------------------------------------------
// Seed 000: states 0, 1; action 0 stays, action 1 moves; staying in 0 pays 1, staying in 1 pays
// 2, moving pays 0; deterministic. gamma = 0.9, rho = mu0 = (1/2, 1/2). Optimal: move from 0,
// stay in 1: V*(1) = 2 / (1 - gamma) = 20, V*(0) = gamma V*(1) = 18.

struct TwoState {
  double gamma = 0.9;
  // Exact V^pi, Q^pi for pi(a | s) (2 x 2) by solving (I - gamma P_pi) V = r_pi by hand.
  void Evaluate(const Eigen::MatrixXd& pi, Eigen::Vector2d* V, Eigen::Matrix2d* Q) const {
    const double r0 = pi(0, 0) * 1.0, r1 = pi(1, 0) * 2.0;
    // P_pi: from 0 stay w.p. pi(0,0), move to 1 w.p. pi(0,1); from 1 stay w.p. pi(1,0).
    const double a = 1 - gamma * pi(0, 0), b = -gamma * pi(0, 1);
    const double c = -gamma * pi(1, 1), dd = 1 - gamma * pi(1, 0);
    const double det = a * dd - b * c;
    (*V)[0] = (r0 * dd - b * r1) / det;
    (*V)[1] = (a * r1 - c * r0) / det;
    (*Q)(0, 0) = 1.0 + gamma * (*V)[0];
    (*Q)(0, 1) = gamma * (*V)[1];
    (*Q)(1, 0) = 2.0 + gamma * (*V)[1];
    (*Q)(1, 1) = gamma * (*V)[0];
  }
};

struct MirrorRun {
  std::vector<double> subopt;  // V*(rho) - V^{pi_k}(rho), k = 1..K
  std::vector<double> steps;   // Delta_k
  double max_q_range = 0.0;    // max_k max_s (max_a Q - min_a Q)
  double max_abs_q = 0.0;
  Eigen::MatrixXd final_logits;
  Eigen::MatrixXd final_pi;
};

MirrorRun RunMirrorDescent(double power, int K) {
  const TwoState mdp;
  const double v_star = 0.5 * 18.0 + 0.5 * 20.0;
  StepSchedule::Options so;
  so.scale = 1.0;
  so.power = power;
  const StepSchedule schedule(so);
  SoftmaxPolicy pi(2, 1);
  Eigen::MatrixXd states(2, 1);
  states << 0.0, 1.0;
  MirrorRun run;
  for (int k = 1; k <= K; ++k) {
    const Eigen::MatrixXd P = pi.Probabilities(states);
    Eigen::Vector2d V;
    Eigen::Matrix2d Q;
    mdp.Evaluate(P, &V, &Q);
    run.subopt.push_back(v_star - 0.5 * (V[0] + V[1]));
    for (int s = 0; s < 2; ++s)
      run.max_q_range = std::max(run.max_q_range, std::abs(Q(s, 0) - Q(s, 1)));
    run.max_abs_q = std::max(run.max_abs_q, Q.cwiseAbs().maxCoeff());
    const double delta = schedule.StepSize(k);
    run.steps.push_back(delta);
    pi.AddStep(TabularExpansion(Q), delta);  // exact Q^{pi_k}: all pairs, delta kernel
  }
  run.final_logits = pi.Logits(states);
  run.final_pi = pi.Probabilities(states);
  return run;
}

TEST(KakadeTwoState, SqrtScheduleDrivesThePolicyToTheOptimum) {
  const MirrorRun run = RunMirrorDescent(0.5, 2000);
  EXPECT_GT(run.final_pi(0, 1), 0.999);  // move from state 0
  EXPECT_GT(run.final_pi(1, 0), 0.999);  // stay in state 1
  EXPECT_LT(run.subopt.back(), 1e-2);
  EXPECT_GE(run.subopt.back(), -1e-12);  // no policy beats V*
}

TEST(KakadeTwoState, AveragedSuboptimalityObeysTheMirrorDescentBound) {
  // With exact Q the estimation term of the seed's bound vanishes and
  //   min_{k<=K} (V* - V^{pi_k})(rho) <= C_K / sum_{k<=K} Delta_k,
  //   C_K = (E_{d*} KL(pi* || pi_1) + (R^2 / 8) sum_k Delta_k^2) / (1 - gamma),
  // derived from the performance-difference lemma and the per-state exponentiated-gradient
  // (Hedge) inequality Delta <g, p* - p_k> <= KL(p*||p_k) - KL(p*||p_{k+1}) + Delta^2 R^2 / 8
  // (Hoeffding's lemma; R bounds max_a Q - min_a Q). pi_1 is uniform and pi* deterministic, so
  // KL(pi* || pi_1) = log 2 in every state.
  const MirrorRun run = RunMirrorDescent(0.5, 2000);
  const double gamma = 0.9;
  const double R = run.max_q_range;
  ASSERT_LE(R, 2.0 / (1 - gamma));  // rewards in [0, 2]: Q in [0, 20]
  double sum_d = 0.0, sum_d2 = 0.0, best = 1e300;
  for (size_t k = 0; k < run.subopt.size(); ++k) {
    sum_d += run.steps[k];
    sum_d2 += run.steps[k] * run.steps[k];
    best = std::min(best, run.subopt[k]);
    const double bound = (std::log(2.0) + R * R / 8.0 * sum_d2) / ((1 - gamma) * sum_d);
    ASSERT_LE(best, bound) << "K = " << k + 1;
  }
  // The O(1/sum Delta) behaviour: beyond the transient the suboptimality times sum Delta_k stays
  // bounded (here it decays, since the gap closes exponentially once the policy is greedy).
  double s = 0.0;
  std::vector<double> scaled;
  for (size_t k = 0; k < run.subopt.size(); ++k) {
    s += run.steps[k];
    scaled.push_back(run.subopt[k] * s);
  }
  EXPECT_LT(scaled[1999], scaled[99]);
  EXPECT_LT(scaled[1999], std::log(2.0) / (1 - gamma));
}

TEST(KakadeTwoState, SuperlinearScheduleStalls) {
  // p = 1.5: sum_k Delta_k converges (zeta(1.5) ~ 2.612), so the logits move by at most
  // sum_k Delta_k max|Q| in total and the policy stays away from the optimum.
  const int K = 5000;
  const MirrorRun stall = RunMirrorDescent(1.5, K);
  double sum_d = 0.0;
  for (double d : stall.steps) sum_d += d;
  EXPECT_LT(sum_d, 2.613);
  const double total_change = stall.final_logits.cwiseAbs().maxCoeff();  // f_1 = 0
  EXPECT_LE(total_change, sum_d * stall.max_abs_q);
  // The logit gap in state 0 can grow at most sum_k Delta_k R, so pi(move | 0) <=
  // sigmoid(sum Delta R) and the suboptimality stays bounded below.
  const double gap0 = stall.final_logits(0, 1) - stall.final_logits(0, 0);
  EXPECT_LE(gap0, sum_d * stall.max_q_range);
  EXPECT_GT(stall.subopt.back(), 1e-3);
  const MirrorRun good = RunMirrorDescent(0.5, K);
  EXPECT_LT(good.subopt.back(), 1e-3 * stall.subopt.back());
}

}  // namespace softmax_policy_test
}  // namespace rkhs::policy
