// f-MAX and GAN-GCL (seed 001), against closed forms: the f-divergence functions against their
// definitions (conjugates by Fenchel-Young, derivatives by central differences); on a tabular
// design whose density ratio is known exactly, f-MAX's discriminator output is v*(u) and its
// objective is -D_f / 2; Jensen-Shannon's fit is the logistic one; GAN-GCL's logistic gradient is
// half of GCL's importance-weighted MaxEnt gradient, and on trajectories with a known expert
// policy its per-step reward recovers log pi_E(a|s) up to one constant.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/irl/discriminator.hpp"
#include "testing/transitions.hpp"

namespace rkhs::irl {
namespace f_max_gan_gcl_test {

constexpr FDivergence kDivergences[] = {FDivergence::kForwardKl, FDivergence::kReverseKl,
                                        FDivergence::kJensenShannon, FDivergence::kSquaredHellinger,
                                        FDivergence::kPearson};

// f'(u) by a central difference of FGenerator (step 1e-5 u: truncation ~1e-10 |f'''| u^2,
// round-off ~1e-16 |f| / 1e-5 u; 1e-6 relative leaves room for both at u in [0.1, 10]).
double FPrime(FDivergence f, double u) {
  const double h = 1e-5 * u;
  return (FGenerator(f, u + h) - FGenerator(f, u - h)) / (2.0 * h);
}

TEST(FDivergenceFunctions, AgreeWithTheirDefinitions) {
  const std::vector<double> us = {0.1, 0.37, 1.0, 2.5, 10.0};
  for (FDivergence f : kDivergences) {
    SCOPED_TRACE(base::EnumName(f));
    EXPECT_NEAR(FGenerator(f, 1.0), 0.0, 1e-15);  // f(1) = 0: D_f(p || p) = 0
    for (double u : us) {
      const double v = FOptimalV(f, std::log(u));
      // g_f(v*) = f'(u): the tight point of the variational bound.
      EXPECT_NEAR(FActivation(f, v), FPrime(f, u), 1e-6 * (1.0 + std::abs(FPrime(f, u))));
      // f*(f'(u)) = u f'(u) - f(u) (Fenchel-Young with equality).
      EXPECT_NEAR(FConjugateOfActivation(f, v), u * FPrime(f, u) - FGenerator(f, u),
                  1e-6 * (1.0 + std::abs(u * FPrime(f, u))));
      // The closed form of f*(g_f(v)) is the composition of the two.
      EXPECT_NEAR(FConjugateOfActivation(f, v), FConjugate(f, FActivation(f, v)), 1e-12 * (1 + u));
      EXPECT_NEAR(FLogRatio(f, v), std::log(u), 1e-12);
      // Fenchel-Young: f*(t) >= t u - f(u) for every t of the domain.
      for (double w : {-2.0, -0.5, 0.0, 0.7, 2.0}) {
        const double t = FActivation(f, w);
        EXPECT_GE(FConjugate(f, t) + 1e-12, t * u - FGenerator(f, u)) << "u " << u << " w " << w;
      }
    }
  }
  // Control (the checks can fail): reverse KL's f* is not forward KL's.
  EXPECT_GT(std::abs(FConjugate(FDivergence::kReverseKl, -0.5) -
                     FConjugate(FDivergence::kForwardKl, -0.5)),
            0.1);
}

// Five cells with one-hot features (no bias column) and counts whose frequencies p (expert) and
// q (agent) are known. Per cell the class-weighted objective is (p_j ell_E(v_j) + q_j ell_A(v_j))
// / 2, minimized where g_f(v_j) = f'(p_j / q_j); its value there is -D_f(p || q) / 2 with D_f =
// sum_j q_j f(p_j / q_j). Newton's line search compares objective values of order 1, so it
// cannot resolve decreases below ~1e-16 and the gradient stalls at ~sqrt(1e-16 * curvature)
// (measured: 1.5e-10 for reverse-kl, 3e-12 for jensen-shannon); asked for 1e-9, and with
// per-cell curvatures >= 0.05 that bounds v's error by 2e-8 (1e-7 asserted); J's error is
// second order in it.
TEST(FMax, TabularFitIsTheDensityRatioAndTheObjectiveTheDivergence) {
  const std::vector<int> ne = {40, 25, 15, 12, 8}, na = {10, 20, 30, 25, 15};
  const int K = 5, NE = 100, NA = 100;
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(NE + NA, K);
  Eigen::VectorXd y(NE + NA);
  int row = 0;
  for (int j = 0; j < K; ++j)
    for (int c = 0; c < ne[j]; ++c, ++row) {
      X(row, j) = 1.0;
      y(row) = 1.0;
    }
  for (int j = 0; j < K; ++j)
    for (int c = 0; c < na[j]; ++c, ++row) {
      X(row, j) = 1.0;
      y(row) = 0.0;
    }
  const Eigen::VectorXd l2 = Eigen::VectorXd::Zero(K);
  for (FDivergence f : kDivergences) {
    SCOPED_TRACE(base::EnumName(f));
    int it = 0;
    bool ok = false;
    double gn = 0.0;
    const Eigen::VectorXd v =
        FitClassObjective({X, y, Eigen::VectorXd(), l2, f}, 1e-9, 100, &it, &ok, &gn);
    EXPECT_TRUE(ok) << "gradient " << gn << " after " << it;
    double divergence = 0.0;
    for (int j = 0; j < K; ++j) {
      const double p = ne[j] / double(NE), q = na[j] / double(NA), u = p / q;
      EXPECT_NEAR(v(j), FOptimalV(f, std::log(u)), 1e-7) << "cell " << j;
      divergence += q * FGenerator(f, u);
    }
    const double J = ClassObjective({X, y, Eigen::VectorXd(), l2, f}, v, nullptr, nullptr);
    EXPECT_NEAR(-2.0 * J, divergence, 1e-10);
  }
  // The logistic loss on the same design: its logit is log(p / q) (the classes weigh 1/2 each).
  const Eigen::VectorXd h =
      FitClassObjective({X, y, Eigen::VectorXd(), l2}, 1e-9, 100, nullptr, nullptr, nullptr);
  for (int j = 0; j < K; ++j)
    EXPECT_NEAR(h(j), std::log((ne[j] / double(NE)) / (na[j] / double(NA))), 1e-7);
}

// Jensen-Shannon's loss is the logistic loss minus log 2 per sample: the same theta, held-out
// objectives lower by exactly log 2 (the class weights sum to 1), the same report otherwise.
TEST(FMax, JensenShannonFitIsTheLogisticFit) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> z(0.0, 1.0);
  const int n = 300, p = 6;
  Eigen::MatrixXd X(n, p);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    y(i) = i % 3 == 0 ? 1.0 : 0.0;
    for (int k = 0; k < p - 1; ++k) X(i, k) = z(rng) + (y(i) > 0.5 ? 0.4 * (k % 2) : 0.0);
    X(i, p - 1) = 1.0;
  }
  DiscriminatorOptions o;
  o.l2_points = 4;
  DiscriminatorReport logistic, js;
  const Eigen::VectorXd a = FitDiscriminator(X, y, Eigen::VectorXd(), o, 7, &logistic);
  const Eigen::VectorXd b =
      FitDiscriminator(X, y, Eigen::VectorXd(), o, 7, &js, FDivergence::kJensenShannon);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(logistic.l2, js.l2);
  for (std::size_t k = 0; k < logistic.heldout_log_loss.size(); ++k)
    EXPECT_NEAR(js.heldout_log_loss[k], logistic.heldout_log_loss[k] - std::log(2.0), 1e-12);
  EXPECT_NEAR(js.log_loss, logistic.log_loss, 1e-12);
  EXPECT_NEAR(js.accuracy, logistic.accuracy, 1e-12);
  EXPECT_GT(logistic.accuracy, 0.55);  // the classes differ (the comparison is not vacuous)
}

// The reward of each divergence, written out (the continuous_irl.hpp table).
TEST(FMax, RewardOfEachDivergence) {
  for (double v : {-1.3, 0.0, 0.4, 2.0}) {
    const double d = 1.0 / (1.0 + std::exp(-v));
    EXPECT_NEAR(FmaxReward(FDivergence::kReverseKl, v), v - 1.0, 1e-14);
    EXPECT_NEAR(FmaxReward(FDivergence::kJensenShannon, v), -std::log(1.0 - d) - std::log(2.0),
                1e-12);
    EXPECT_NEAR(FmaxReward(FDivergence::kSquaredHellinger, v), std::exp(v) - 1.0, 1e-14);
    EXPECT_NEAR(FmaxReward(FDivergence::kPearson, v), v * v / 4 + v, 1e-14);
    // Forward KL: f*(g_f(v)) = exp(v - 1) = u has no signal; FAIRL's reward of h = v - 1.
    EXPECT_NEAR(FmaxReward(FDivergence::kForwardKl, v), FairlReward(v - 1.0), 1e-14);
    EXPECT_NEAR(FConjugateOfActivation(FDivergence::kForwardKl, v), std::exp(v - 1.0), 1e-14);
  }
  // Outputs beyond the cap (a density ratio above e^49) give the cap's finite reward.
  for (FDivergence f : kDivergences) {
    EXPECT_TRUE(std::isfinite(FmaxReward(f, 800.0))) << base::EnumName(f);
    EXPECT_EQ(FmaxReward(f, 800.0), FmaxReward(f, 50.0)) << base::EnumName(f);
  }
}

base::Transitions Synthetic(Eigen::Index n, std::uint64_t seed) {
  return testing::SyntheticIrlTransitions(n, seed);
}

ContinuousIrlOptions SmallOptions(ContinuousUpdate update) {
  ContinuousIrlOptions o;
  o.update = update;
  o.discriminator.landmarks = 100;
  o.discriminator.l2_points = 4;
  o.absorbing = false;
  return o;
}

kernels::KernelParams Gaussian() {
  kernels::KernelParams p;
  p.bandwidth = 1.0;
  return p;
}

// Identical samples (u = 1 everywhere): through the loop's update every divergence's output is
// v*(1) (forward-kl 1, the others 0), so the reward is f'(1) (reverse-kl -1, the others 0) and
// the reported log-loss log 2. The optimum is w = 0 and the bias alone; Newton stops at
// |grad J|_inf <= 1e-10, which leaves up to ~1e-8 in v (measured: 1.7e-8 for forward-kl, whose
// reward has slope -1 at h = 0), so 1e-6 is asserted.
TEST(FMax, IdenticalSamplesGiveTheRewardAtRatioOne) {
  const base::Transitions demos = Synthetic(400, 1);
  for (FDivergence f : kDivergences) {
    SCOPED_TRACE(base::EnumName(f));
    ContinuousIrlOptions o = SmallOptions(ContinuousUpdate::kFmax);
    o.f_divergence = f;
    ContinuousIrl irl(o, demos, Gaussian(), 0.99, 3);
    const DiscriminatorReport rep = irl.Update(demos, {}, demos, {}, 5, nullptr);
    EXPECT_NEAR(rep.log_loss, std::log(2.0), 1e-9);
    const Eigen::VectorXd r = irl.reward().Evaluate(demos);
    const double expect = f == FDivergence::kReverseKl ? -1.0 : 0.0;
    EXPECT_LT((r.array() - expect).abs().maxCoeff(), 1e-6);
  }
}

TEST(GanGcl, TrajectorySegmentsByHand) {
  base::Transitions t;
  t.Resize(7, 1, 2);
  t.actions.setZero();
  t.rewards.setZero();
  t.done.setZero();
  // Episode A: 0 -> 1 -> 2 (terminal); episode B: 5 -> 6 -> 7 -> 8 cut by the time limit (done 0),
  // then episode C: 20 (a new start: s'_6 = 9 differs from s_7... the last row ends anyway).
  const double s[7] = {0, 1, 2, 5, 6, 7, 20}, sn[7] = {1, 2, 3, 6, 7, 9, 21};
  for (int i = 0; i < 7; ++i) {
    t.states(i, 0) = s[i];
    t.next_states(i, 0) = sn[i];
  }
  t.done(2) = 1.0;
  using Seg = std::vector<std::pair<Eigen::Index, Eigen::Index>>;
  EXPECT_EQ(TrajectorySegments(t, 0), (Seg{{0, 3}, {3, 6}, {6, 7}}));
  EXPECT_EQ(TrajectorySegments(t, 2), (Seg{{0, 2}, {2, 3}, {3, 5}, {5, 6}, {6, 7}}));
  EXPECT_EQ(TrajectorySegments(t, 1).size(), 7u);
}

// The class-weighted logistic gradient in w of the trajectory logit z = w^T x - log Z - log q
// is half of GCL's importance-sampled MaxEnt gradient -E_D[x] + E_mu[(p~ / mu~) x] with p~ =
// exp(w^T x - log Z), mu~ = (p~ + q) / 2 and mu the even mixture of the two sample sets
// (seed 001's identity), at random w, log Z, features and sampler densities.
TEST(GanGcl, LogisticGradientIsHalfTheImportanceWeightedCostGradient) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> z(0.0, 1.0);
  const int ne = 30, na = 50, p = 4;
  Eigen::MatrixXd X(ne + na, p + 1);
  Eigen::VectorXd y(ne + na), offset(ne + na), theta(p + 1);
  for (int i = 0; i < ne + na; ++i) {
    for (int k = 0; k < p; ++k) X(i, k) = z(rng);
    X(i, p) = 1.0;
    y(i) = i < ne ? 1.0 : 0.0;
    offset(i) = -(-2.0 + 0.5 * z(rng));  // -log q(tau)
  }
  for (int k = 0; k <= p; ++k) theta(k) = 0.3 * z(rng);
  Eigen::VectorXd g;
  ClassObjective({X, y, offset, Eigen::VectorXd::Zero(p + 1)}, theta, &g, nullptr);
  Eigen::VectorXd gcl = Eigen::VectorXd::Zero(p);
  for (int i = 0; i < ne + na; ++i) {
    const Eigen::VectorXd x = X.row(i).head(p).transpose();
    const double pt = std::exp(X.row(i).dot(theta)), q = std::exp(-offset(i));
    const double weight = pt / (0.5 * pt + 0.5 * q);
    const double mix = 0.5 / (i < ne ? ne : na);  // mu = (D + A) / 2
    if (i < ne) gcl -= x / ne;
    gcl += mix * weight * x;
  }
  EXPECT_LT((g.head(p) - 0.5 * gcl).cwiseAbs().maxCoeff(), 1e-12);
  // Control: without the importance weights the two differ.
  EXPECT_GT((g.head(p) - 0.5 * (gcl - X.topRows(ne).leftCols(p).colwise().mean().transpose()))
                .cwiseAbs()
                .maxCoeff(),
            1e-3);
}

// Trajectories of two steps on three states (drawn independently, uniformly, in both sets) and
// two actions: the expert acts with pi_E(a|s), the agent with pi(a|s) = 1/2, and the counts of
// the 36 trajectory types are exactly proportional to their probabilities. The likelihood ratio
// is prod_t pi_E(a_t|s_t) / pi(a_t|s_t) (the state draws cancel, as the dynamics do), which the
// trajectory logit sum_t (r(s_t, a_t) - log pi(a_t|s_t)) - log Z represents exactly with
// r = log pi_E + k on a delta kernel: the fitted per-step reward is log pi_E(a|s) + one constant,
// to the 1e-10 ridge's bias (~1e-8 here; 1e-6 asserted).
TEST(GanGcl, PerStepRewardRecoversTheExpertsLogPolicy) {
  const double piE[3][2] = {{0.75, 0.25}, {0.5, 0.5}, {0.25, 0.75}};
  auto build = [&](bool expert) {
    std::vector<std::array<int, 4>> rows;  // s1, a1, s2, a2 per trajectory
    for (int s1 = 0; s1 < 3; ++s1)
      for (int a1 = 0; a1 < 2; ++a1)
        for (int s2 = 0; s2 < 3; ++s2)
          for (int a2 = 0; a2 < 2; ++a2) {
            const int count =
                expert ? static_cast<int>(std::lround(16 * piE[s1][a1] * piE[s2][a2])) : 4;
            for (int c = 0; c < count; ++c) rows.push_back({s1, a1, s2, a2});
          }
    base::Transitions t;
    t.Resize(static_cast<Eigen::Index>(2 * rows.size()), 1, 2);
    t.rewards.setZero();
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const auto i = static_cast<Eigen::Index>(2 * k);
      t.states(i, 0) = rows[k][0];
      t.actions(i) = rows[k][1];
      t.next_states(i, 0) = rows[k][2];
      t.done(i) = 0.0;
      t.states(i + 1, 0) = rows[k][2];
      t.actions(i + 1) = rows[k][3];
      t.next_states(i + 1, 0) = 3.0;  // a terminal state outside the three
      t.done(i + 1) = 1.0;
    }
    return t;
  };
  const base::Transitions demos = build(true), agent = build(false);
  ASSERT_EQ(demos.size(), 2 * 144);
  ASSERT_EQ(agent.size(), 2 * 144);
  ContinuousIrlOptions o = SmallOptions(ContinuousUpdate::kGanGcl);
  o.discriminator.l2_min = o.discriminator.l2_max = 1e-10;
  o.discriminator.l2_points = 1;
  o.discriminator.max_iterations = 200;
  kernels::KernelParams delta;
  delta.type = kernels::KernelType::kDelta;
  ContinuousIrl irl(o, demos, delta, 0.99, 3);
  const Eigen::VectorXd half_e = Eigen::VectorXd::Constant(demos.size(), std::log(0.5));
  const Eigen::VectorXd half_a = Eigen::VectorXd::Constant(agent.size(), std::log(0.5));
  const DiscriminatorReport rep = irl.Update(agent, half_a, demos, half_e, 5, nullptr);
  EXPECT_TRUE(rep.converged);
  // Every (s, a) once; the reward the policy sees is r - log pi, so add log pi = log(1/2) back.
  base::Transitions cells;
  cells.Resize(6, 1, 2);
  cells.rewards.setZero();
  cells.done.setZero();
  for (int s = 0; s < 3; ++s)
    for (int a = 0; a < 2; ++a) {
      cells.states(2 * s + a, 0) = s;
      cells.next_states(2 * s + a, 0) = s;
      cells.actions(2 * s + a) = a;
    }
  const Eigen::VectorXd lp = Eigen::VectorXd::Constant(6, std::log(0.5));
  const Eigen::VectorXd r = (irl.reward().Evaluate(cells, false, &lp) + lp).eval();
  const double k = r(0) - std::log(piE[0][0]);
  for (int s = 0; s < 3; ++s)
    for (int a = 0; a < 2; ++a)
      EXPECT_NEAR(r(2 * s + a) - std::log(piE[s][a]), k, 1e-6) << "s " << s << " a " << a;
  // Control: the agent's own policy (uniform) would give equal rewards within each state.
  EXPECT_GT(std::abs(r(0) - r(1)), 0.5);
  // Without log pi of the batch the reward cannot be evaluated.
  EXPECT_THROW(irl.reward().Evaluate(cells), Error);
}

TEST(GanGcl, OptionsAreInTheSchema) {
  EXPECT_TRUE(ContinuousIrlOptions::Schema().Has("irl.f_divergence"));
  EXPECT_TRUE(ContinuousIrlOptions::Schema().Has("irl.gcl_segment"));
  ContinuousIrlOptions o;
  o.gcl_segment = -1;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("irl.gcl_segment"), std::string::npos) << why;
}

}  // namespace f_max_gan_gcl_test
}  // namespace rkhs::irl

namespace rkhs::irl {
namespace f_max_gan_gcl_test {

// irl.warm_start needs irl.fixed_landmarks and the state-action discriminator; each refusal
// names the key.
TEST(WarmStart, NeedsFixedLandmarksAndTheStateActionDiscriminator) {
  ContinuousIrlOptions o = SmallOptions(ContinuousUpdate::kFunctional);
  o.warm_start = true;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("irl.warm_start = true: needs irl.fixed_landmarks"), std::string::npos) << why;
  o.fixed_landmarks = true;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.update = ContinuousUpdate::kAirl;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("irl.update = airl"), std::string::npos) << why;
}

// irl.fixed_landmarks: every fit reuses the first fit's landmarks, so the functional update's
// reward keeps the first fit's m centres, and r_2 = (1 - eps) r_1 + eps beta h_2 holds pointwise,
// h_2 being the second fit on the same features (read off a loop with eps = 1 whose first fit
// drew the same landmarks from the same data and seed). Without it the centres double.
TEST(FixedLandmarks, TheFunctionalRewardKeepsItsCentres) {
  const base::Transitions demos = Synthetic(400, 1);
  base::Transitions agent1 = Synthetic(400, 2), agent2 = Synthetic(400, 3);
  agent1.states.col(0).array() += 1.0;
  agent2.states.col(0).array() += 0.5;
  auto run = [&](bool fixed, double eps) {
    ContinuousIrlOptions o = SmallOptions(ContinuousUpdate::kFunctional);
    o.fixed_landmarks = fixed;
    o.step = eps;
    o.beta = 2.0;
    auto irl = std::make_unique<ContinuousIrl>(o, demos, Gaussian(), 0.99, 3);
    irl->Update(agent1, {}, demos, {}, 5, nullptr);
    return irl;
  };
  auto a = run(true, 0.5), b = run(true, 1.0), grow = run(false, 0.5);
  const Eigen::Index m = a->reward().num_centers();
  const Eigen::VectorXd r1 = a->reward().Evaluate(demos);
  a->Update(agent2, {}, demos, {}, 6, nullptr);
  b->Update(agent2, {}, demos, {}, 6, nullptr);
  grow->Update(agent2, {}, demos, {}, 6, nullptr);
  EXPECT_EQ(a->reward().num_centers(), m);
  EXPECT_GT(grow->reward().num_centers(), m + m / 2);
  const Eigen::VectorXd r2 = a->reward().Evaluate(demos), h2 = b->reward().Evaluate(demos);
  EXPECT_LT((r2 - (0.5 * r1 + 0.5 * h2)).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_GT((r2 - r1).cwiseAbs().maxCoeff(), 1e-3);  // the second fit did move the reward
}

}  // namespace f_max_gan_gcl_test
}  // namespace rkhs::irl
