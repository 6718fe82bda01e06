// The landmark-span learner (rkhs/policy/landmark_span.hpp): the ALD test against hand-computed
// residuals, the replay fit against a dense off-policy fit written out here, equality with the
// exact policy when every fitted pair is an atom, and thread-count independence.
#include "rkhs/policy/landmark_span.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"

namespace rkhs::policy {
namespace landmark_span_test {

kernels::Kernel Gaussian(double h) {
  kernels::KernelParams p;
  p.type = kernels::KernelType::kGaussian;
  p.bandwidth = h;
  return kernels::Kernel(p);
}

double Gauss(double x, double y, double h) { return std::exp(-0.5 * (x - y) * (x - y) / (h * h)); }

// ---- ALD, by hand -------------------------------------------------------------------------------

TEST(LandmarkDictionary, AldResidualsMatchTheClosedForms) {
  // 1-D states, unit length scale, threshold 0.1. First atom 0 (residual k(0,0) = 1).
  LandmarkDictionary dict(Gaussian(1.0), 2, 1, 0.1, 10);
  Eigen::VectorXd s(1);
  s << 0.0;
  EXPECT_DOUBLE_EQ(dict.Residual(s, 0), 1.0);
  EXPECT_TRUE(dict.Offer(s, 0));
  // One atom z: delta(s) = 1 - k(z, s)^2.
  s << 0.3;
  const double k03 = Gauss(0.0, 0.3, 1.0);
  EXPECT_NEAR(dict.Residual(s, 0), 1.0 - k03 * k03, 1e-15);  // 0.0861: below 0.1
  EXPECT_FALSE(dict.Offer(s, 0));
  // Action 1 has no atoms: the same state is new there.
  EXPECT_DOUBLE_EQ(dict.Residual(s, 1), 1.0);
  EXPECT_TRUE(dict.Offer(s, 1));
  s << 1.0;
  const double k1 = Gauss(0.0, 1.0, 1.0);
  EXPECT_NEAR(dict.Residual(s, 0), 1.0 - k1 * k1, 1e-15);  // 0.632
  EXPECT_TRUE(dict.Offer(s, 0));
  // Two atoms {0, 1}: delta = 1 - k^T K^-1 k with the 2 x 2 inverse written out.
  s << 0.5;
  const double a = Gauss(0.0, 0.5, 1.0), b = Gauss(1.0, 0.5, 1.0), c = k1;
  const double det = 1.0 - c * c;
  const double quad = (a * a - 2.0 * c * a * b + b * b) / det;
  EXPECT_NEAR(dict.Residual(s, 0), 1.0 - quad, 1e-14);  // 0.0208: between two atoms, dependent
  EXPECT_FALSE(dict.Offer(s, 0));
  ASSERT_EQ(dict.size(), 3);
  EXPECT_EQ(dict.actions(), (std::vector<int>{0, 1, 0}));
  EXPECT_EQ(dict.block(0), (std::vector<Eigen::Index>{0, 2}));
  // The kept factor is K_a's Cholesky factor.
  const Eigen::MatrixXd L = dict.Cholesky(0);
  Eigen::MatrixXd K(2, 2);
  K << 1.0, c, c, 1.0;
  EXPECT_LT((L * L.transpose() - K).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(LandmarkDictionary, FreezesAtCapacityAndRejectsBadArguments) {
  LandmarkDictionary dict(Gaussian(0.1), 1, 1, 1e-3, 2);
  Eigen::VectorXd s(1);
  for (double x : {0.0, 1.0, 2.0, 3.0}) {
    s << x;
    dict.Offer(s, 0);
  }
  EXPECT_EQ(dict.size(), 2);
  EXPECT_TRUE(dict.full());
  EXPECT_THROW(dict.Offer(s, 1), Error);
  EXPECT_THROW(LandmarkDictionary(Gaussian(1.0), 1, 1, 0.0, 5), Error);
  EXPECT_THROW(LandmarkDictionary(Gaussian(1.0), 1, 1, 0.1, 0), Error);
}

// ---- the full dictionary's replacement step -----------------------------------------------------

TEST(LandmarkDictionary, RemoveKeepsTheOrderAndRefactorsTheChangedBlocks) {
  LandmarkDictionary dict(Gaussian(1.0), 2, 1, 0.05, 10);
  Eigen::VectorXd s(1);
  for (int i = 0; i < 6; ++i) {
    s << 1.5 * i;
    ASSERT_TRUE(dict.Offer(s, i % 2));  // atoms 0, 1.5, ..., 7.5; actions 0, 1, 0, 1, 0, 1
  }
  const Eigen::MatrixXd L1 = dict.Cholesky(1);
  dict.Remove({2, 0});  // action 0's atoms at 0 and 3
  ASSERT_EQ(dict.size(), 4);
  EXPECT_FALSE(dict.full());
  EXPECT_EQ(dict.actions(), (std::vector<int>{1, 1, 0, 1}));
  EXPECT_EQ(dict.block(0), (std::vector<Eigen::Index>{2}));
  EXPECT_EQ(dict.block(1), (std::vector<Eigen::Index>{0, 1, 3}));
  const Eigen::MatrixXd Z = dict.states();
  EXPECT_EQ(Z(0, 0), 1.5);
  EXPECT_EQ(Z(1, 0), 4.5);
  EXPECT_EQ(Z(2, 0), 6.0);
  EXPECT_EQ(Z(3, 0), 7.5);
  EXPECT_TRUE((dict.Cholesky(1).array() == L1.array()).all());  // untouched block: kept as is
  EXPECT_NEAR(dict.Cholesky(0)(0, 0), 1.0, 1e-15);
  // The freed slots take new atoms, with the residuals of the smaller block.
  s << 0.0;
  EXPECT_NEAR(dict.Residual(s, 0), 1.0 - std::pow(Gauss(0.0, 6.0, 1.0), 2), 1e-15);
  EXPECT_TRUE(dict.Offer(s, 0));
  EXPECT_THROW(dict.Remove({1, 1}), Error);
  EXPECT_THROW(dict.Remove({5}), Error);
  EXPECT_EQ(dict.size(), 5);
}

// f_a = sum over block a of theta_l k(., z_l), at state x (1-D), written out.
double F(const LandmarkDictionary& d, const Eigen::VectorXd& theta, int a, double x, double h) {
  double f = 0.0;
  for (Eigen::Index l : d.block(a)) f += theta[l] * Gauss(d.states()(l, 0), x, h);
  return f;
}

TEST(ReplaceAtoms, TradesTheLightestAtomsForTheHeaviestMissesAndProjectsF) {
  const double h = 1.0;
  LandmarkDictionary dict(Gaussian(h), 2, 1, 0.05, 8);
  Eigen::VectorXd s(1);
  for (int i = 0; i < 8; ++i) {
    s << 0.8 * i;
    ASSERT_TRUE(dict.Offer(s, i < 5 ? 0 : 1));  // action 0: 0 ... 3.2; action 1: 4, 4.8, 5.6
  }
  ASSERT_TRUE(dict.full());
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::VectorXd theta(8);
  for (Eigen::Index l = 0; l < 8; ++l) theta[l] = g(rng);
  const LandmarkDictionary old = dict;
  const Eigen::VectorXd old_theta = theta;
  // Masses: atoms 0 and 1 (x = 0, 0.8) are the lightest, atom 0 the lightest of all.
  Eigen::VectorXd mass = Eigen::VectorXd::Constant(8, 50.0);
  mass[0] = 1.0, mass[1] = 3.0;
  // Candidates: -3 (mass 40), -3.05 (45: the heaviest, so -3 is then ALD-dependent on it) and
  // 10 (7: heavy enough for atom 1 at ratio 2, not at ratio 3).
  Eigen::MatrixXd cand(3, 1);
  cand << -3.0, -3.05, 10.0;
  const std::vector<int> cand_actions = {0, 0, 0};
  Eigen::VectorXd cmass(3);
  cmass << 40.0, 45.0, 7.0;
  auto replace = [&](double ratio, int budget, Eigen::VectorXd m = Eigen::VectorXd()) {
    LandmarkDictionary d = dict;
    Eigen::VectorXd t = theta;
    if (m.size() == 0) m = cmass;
    return ReplaceAtoms(d, mass, cand, cand_actions, m, ratio, budget, Eigen::MatrixXd(0, 1), 1.0, t);
  };
  // -3.05 replaces atom 0 (45 >= 2 x 1); -3 is thinned out by ALD; 10 replaces atom 1 (7 >= 2 x 3).
  EXPECT_EQ(replace(2.0, 5).kept, (std::vector<Eigen::Index>{2, 3, 4, 5, 6, 7}));
  // Budget 1: only the heaviest candidate, for the lightest atom.
  EXPECT_EQ(replace(2.0, 1).kept, (std::vector<Eigen::Index>{1, 2, 3, 4, 5, 6, 7}));
  // Ratio 3: 10's mass 7 < 3 x 3, so only the first trade.
  EXPECT_EQ(replace(3.0, 5).removed, 1);
  // Candidates no heavier than the atoms: nothing changes; nor without candidates.
  EXPECT_EQ(replace(2.0, 5, Eigen::Vector3d(1.5, 1.5, 1.5)).removed, 0);
  {
    LandmarkDictionary d = dict;
    Eigen::VectorXd t = theta;
    EXPECT_EQ(ReplaceAtoms(d, mass, Eigen::MatrixXd(0, 1), {}, Eigen::VectorXd(0), 2.0, 5,
                           Eigen::MatrixXd(0, 1), 1.0, t).removed, 0);
    EXPECT_EQ(d.size(), 8);
    EXPECT_TRUE((t.array() == theta.array()).all());
  }
  EXPECT_THROW(replace(0.5, 5), Error);

  // The KL guard: at states near the removed atoms the policy moves; a bound below that move
  // halves the trades (2 -> 1 -> 0), a bound above it keeps both.
  Eigen::MatrixXd check(3, 1);
  check << 0.0, 0.4, 0.8;
  {
    LandmarkDictionary d = dict;
    Eigen::VectorXd t = theta;
    const Replacement both = ReplaceAtoms(d, mass, cand, cand_actions, cmass, 2.0, 5, check, 1e3, t);
    ASSERT_EQ(both.removed, 2);
    ASSERT_GT(both.kl, 0.0);
    // The KL reported is the one written out with the softmax at the check states.
    double kl = 0.0;
    for (Eigen::Index i = 0; i < 3; ++i) {
      const double x = check(i, 0);
      const Eigen::Vector2d p(F(d, t, 0, x, h), F(d, t, 1, x, h)), q(F(old, old_theta, 0, x, h), F(old, old_theta, 1, x, h));
      const Eigen::Vector2d lp = p.array() - std::log(p.array().exp().sum());
      const Eigen::Vector2d lq = q.array() - std::log(q.array().exp().sum());
      kl += (lp.array().exp() * (lp - lq).array()).sum() / 3.0;
    }
    EXPECT_NEAR(both.kl, kl, 1e-12 * (1.0 + kl));
    LandmarkDictionary d2 = dict;
    Eigen::VectorXd t2 = theta;
    const Replacement fewer =
        ReplaceAtoms(d2, mass, cand, cand_actions, cmass, 2.0, 5, check, 0.999 * both.kl, t2);
    EXPECT_GE(fewer.attempts, 2);
    EXPECT_LT(fewer.removed, 2);
    EXPECT_LE(fewer.kl, 0.999 * both.kl);
    if (fewer.removed == 0) {
      EXPECT_EQ(d2.size(), 8);
      EXPECT_TRUE((t2.array() == theta.array()).all());
    }
  }
  const Replacement r = ReplaceAtoms(dict, mass, cand, cand_actions, cmass, 2.0, 5,
                                     Eigen::MatrixXd(0, 1), 1.0, theta);
  ASSERT_EQ(r.removed, 2);
  ASSERT_EQ(dict.size(), 8);
  EXPECT_EQ(dict.states()(6, 0), -3.05);  // appended in the order traded
  EXPECT_EQ(dict.states()(7, 0), 10.0);
  ASSERT_EQ(theta.size(), 8);
  // Action 1 lost nothing: its coefficients are the old ones, bit for bit.
  for (size_t j = 0; j < 3; ++j) EXPECT_EQ(theta[dict.block(1)[j]], old_theta[old.block(1)[j]]);
  // f'_0 interpolates f_0 at every atom of the new block 0 (the RKHS projection's normal
  // equations K' theta' = k(Z', Z) theta), to what a solve at condition ~1e2 leaves.
  for (Eigen::Index l : dict.block(0)) {
    const double x = dict.states()(l, 0);
    EXPECT_NEAR(F(dict, theta, 0, x, h), F(old, old_theta, 0, x, h), 1e-12) << x;
  }
  // ||f'||_H <= ||f||_H and the pointwise bound |f' - f|(s) <= ||f' - f||_H sqrt(delta'(s)),
  // ||f' - f||_H^2 written out with the Gram sums.
  auto inner = [&](const LandmarkDictionary& d1, const Eigen::VectorXd& t1,
                   const LandmarkDictionary& d2, const Eigen::VectorXd& t2) {
    double sum = 0.0;
    for (Eigen::Index i : d1.block(0))
      for (Eigen::Index j : d2.block(0))
        sum += t1[i] * t2[j] * Gauss(d1.states()(i, 0), d2.states()(j, 0), h);
    return sum;
  };
  const double nn = inner(dict, theta, dict, theta), oo = inner(old, old_theta, old, old_theta);
  EXPECT_LE(nn, oo * (1.0 + 1e-12));
  const double dist = std::sqrt(std::max(0.0, oo - 2.0 * inner(old, old_theta, dict, theta) + nn));
  EXPECT_GT(dist, 1e-3);  // the removed atoms carried something
  for (double x : {-1.0, 0.0, 0.4, 1.0, 2.0, 5.0}) {
    s << x;
    const double bound = dist * std::sqrt(std::max(0.0, dict.Residual(s, 0)));
    EXPECT_LE(std::abs(F(dict, theta, 0, x, h) - F(old, old_theta, 0, x, h)), bound + 1e-12) << x;
  }
}

// ---- the replay fit against a dense off-policy fit ---------------------------------------------

base::Transitions RandomBatch(std::mt19937_64& rng, Eigen::Index n, int A) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_int_distribution<int> act(0, A - 1);
  std::bernoulli_distribution term(0.1);
  base::Transitions t;
  t.Resize(n, 2, A);
  for (Eigen::Index i = 0; i < n; ++i) {
    t.states(i, 0) = g(rng), t.states(i, 1) = g(rng);
    t.next_states(i, 0) = g(rng), t.next_states(i, 1) = g(rng);
    t.actions[i] = act(rng);
    t.rewards[i] = g(rng);
    t.done[i] = term(rng) ? 1.0 : 0.0;
  }
  return t;
}

// The set-up of the fit tests on A actions of 2-D states (identity standardizer): the stream of
// random batches (seeded), a dictionary of Gaussian(bandwidth) atoms with ALD threshold nu and at
// most `capacity` atoms, and the replay fit with lambda and gamma. Bound as
// `auto& [rng, k, dict, fit] = learner;`.
struct Learner {
  Learner(std::uint64_t seed, int A, double bandwidth, double nu, int capacity, double lambda,
          double gamma)
      : rng(seed),
        k(Gaussian(bandwidth)),
        dict(k, A, 2, nu, capacity),
        fit(A, kernels::Standardizer::Identity(2), lambda, gamma) {}
  // The next n random transitions of the stream.
  base::Transitions Batch(Eigen::Index n) { return RandomBatch(rng, n, dict.num_actions()); }
  // One batch as RkhsPpo takes it: every pair offered to the dictionary, then the fit synced to
  // the grown dictionary and the batch added.
  void Add(const base::Transitions& b) {
    for (Eigen::Index i = 0; i < b.size(); ++i)
      dict.Offer(b.states.row(i).transpose(), b.actions[i]);
    fit.Sync(dict);
    fit.AddBatch(dict, b);
  }
  std::mt19937_64 rng;
  kernels::Kernel k;
  LandmarkDictionary dict;
  LandmarkSpanFit fit;
};

// Solves (Phi^T (Phi - gamma G) + lambda n K_ZZ) alpha = Phi^T r' densely, every matrix written
// out entry by entry: Phi_il = k(s_i, z_l) [b_l = a_i], G_il = (1 - d_i) pi(b_l | s'_i)
// k(s'_i, z_l), pi from theta, r' = r - V(s) + gamma (1 - d) V(s') when v is given.
Eigen::VectorXd DenseFit(const std::vector<base::Transitions>& batches, const Eigen::MatrixXd& Z,
                         const std::vector<int>& act, const kernels::Kernel& k,
                         const Eigen::VectorXd& theta, double lambda, double gamma, int A) {
  const Eigen::Index m = Z.rows();
  Eigen::Index n = 0;
  for (const auto& b : batches) n += b.size();
  Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(n, m), G = Eigen::MatrixXd::Zero(n, m);
  Eigen::VectorXd r(n);
  Eigen::Index row = 0;
  for (const auto& b : batches)
    for (Eigen::Index i = 0; i < b.size(); ++i, ++row) {
      Eigen::VectorXd f = Eigen::VectorXd::Zero(A);
      for (Eigen::Index l = 0; l < m; ++l)
        f[act[l]] += theta[l] * k(b.next_states.row(i).transpose(), Z.row(l).transpose());
      const Eigen::VectorXd p = (f.array() - f.maxCoeff()).exp();
      const Eigen::VectorXd pi = p / p.sum();
      for (Eigen::Index l = 0; l < m; ++l) {
        if (act[l] == b.actions[i]) Phi(row, l) = k(b.states.row(i).transpose(), Z.row(l).transpose());
        G(row, l) = (1.0 - b.done[i]) * pi[act[l]] *
                    k(b.next_states.row(i).transpose(), Z.row(l).transpose());
      }
      r[row] = b.rewards[i];
    }
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(m, m);
  for (Eigen::Index l = 0; l < m; ++l)
    for (Eigen::Index j = 0; j < m; ++j)
      if (act[l] == act[j]) K(l, j) = k(Z.row(l).transpose(), Z.row(j).transpose());
  const Eigen::MatrixXd M = Phi.transpose() * (Phi - gamma * G) + lambda * n * K;
  return M.fullPivLu().solve(Phi.transpose() * r);
}

TEST(LandmarkSpanFit, ReplayFitEqualsADenseOffPolicyFit) {
  const int A = 3;
  const double lambda = 1e-3, gamma = 0.9;
  Learner learner(5, A, 0.8, 0.05, 200, lambda, gamma);
  auto& [rng, k, dict, fit] = learner;
  std::vector<base::Transitions> kept;
  // Four batches; the dictionary grows with each (old batches get the new atoms' features),
  // and the window keeps the last 3 (the first batch's sums are downdated).
  for (int round = 0; round < 4; ++round) {
    base::Transitions b = learner.Batch(60);
    learner.Add(b);
    fit.Evict(dict, 3, 0);
    kept.push_back(b);
  }
  kept.erase(kept.begin());
  ASSERT_EQ(fit.num_batches(), 3);
  ASSERT_EQ(fit.size(), 180);
  ASSERT_GT(dict.size(), 20);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::VectorXd theta(dict.size());
  for (Eigen::Index l = 0; l < theta.size(); ++l) theta[l] = 2.0 * g(rng);
  Eigen::VectorXd alpha;
  const LandmarkSpanFit::Report rep = fit.FitQ(dict, theta, Eigen::VectorXd(), alpha);
  ASSERT_TRUE(rep.converged) << rep.message;
  const Eigen::VectorXd ref =
      DenseFit(kept, dict.states(), dict.actions(), k, theta, lambda, gamma, A);
  // Tolerance: both solve a system whose whitened condition is ~1e3 here; the dense one is
  // assembled without whitening (cond(K_ZZ) ~ 1/nu^m), so agreement to 1e-8 relative is what
  // double precision leaves, not a fit of the test.
  EXPECT_LT((alpha - ref).norm(), 1e-8 * ref.norm()) << (alpha - ref).norm() << " vs " << ref.norm();
  // The fitted function at the newest batch's states, from the cached features.
  const Eigen::MatrixXd q = fit.Evaluate(dict, alpha);
  const base::Transitions& newest = fit.batch();
  for (Eigen::Index i = 0; i < 5; ++i) {
    Eigen::VectorXd direct = Eigen::VectorXd::Zero(A);
    for (Eigen::Index l = 0; l < dict.size(); ++l)
      direct[dict.actions()[l]] +=
          alpha[l] * k(newest.states.row(i).transpose(), dict.states().row(l).transpose());
    EXPECT_LT((q.row(i).transpose() - direct).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(LandmarkSpanFit, AfterAReplacementTheFitsEqualAFreshFitAndTheDenseOne) {
  std::mt19937_64 rng(21);
  const int A = 2;
  const double lambda = 1e-3, gamma = 0.9;
  const kernels::Kernel k = Gaussian(0.7);
  LandmarkDictionary dict(k, A, 2, 0.05, 60);
  LandmarkSpanFit fit(A, kernels::Standardizer::Identity(2), lambda, gamma);
  fit.EnableStateValue(0.05);
  std::vector<base::Transitions> kept;
  for (int round = 0; round < 3; ++round) {
    base::Transitions b = RandomBatch(rng, 80, A);
    for (Eigen::Index i = 0; i < b.size(); ++i) dict.Offer(b.states.row(i).transpose(), b.actions[i]);
    fit.Sync(dict);
    fit.AddBatch(dict, b);
    kept.push_back(b);
  }
  ASSERT_TRUE(dict.full());
  // PairMass: sum over the replayed transitions with the pair's action of k(s_i, s)^2 (k(s, s)
  // = 1), written out, at the atoms and at four candidates at the edge of the data.
  Eigen::MatrixXd cand(4, 2);
  cand << 2.0, 2.0, -2.0, 2.0, 2.0, -2.0, -2.0, -2.0;
  const std::vector<int> cand_actions = {0, 1, 0, 1};
  const Eigen::VectorXd mass = fit.PairMass(dict, dict.states(), dict.actions());
  auto by_hand = [&](const Eigen::VectorXd& x, int a) {
    double sum = 0.0;
    for (const auto& b : kept)
      for (Eigen::Index i = 0; i < b.size(); ++i)
        if (b.actions[i] == a) sum += std::pow(k(b.states.row(i).transpose(), x), 2);
    return sum;
  };
  for (Eigen::Index l = 0; l < dict.size(); ++l)
    EXPECT_NEAR(mass[l], by_hand(dict.states().row(l).transpose(), dict.actions()[l]), 1e-12) << l;
  const Eigen::VectorXd cmass = fit.PairMass(dict, cand, cand_actions);
  for (Eigen::Index j = 0; j < 4; ++j)
    EXPECT_NEAR(cmass[j], by_hand(cand.row(j).transpose(), cand_actions[j]), 1e-12) << j;
  Eigen::VectorXd theta(dict.size());
  std::normal_distribution<double> g(0.0, 1.0);
  for (Eigen::Index l = 0; l < theta.size(); ++l) theta[l] = g(rng);
  // Ratio 1 and masses made heavy: every candidate trades for one of the four lightest atoms.
  const Replacement r = ReplaceAtoms(dict, mass, cand, cand_actions, Eigen::VectorXd::Constant(4, 1e9),
                                     1.0, 4, Eigen::MatrixXd(0, 2), 1.0, theta);
  ASSERT_EQ(r.removed, 4);
  ASSERT_EQ(r.kept.size(), 56u);
  EXPECT_THROW(fit.FitQ(dict, theta, Eigen::VectorXd(), theta), Error);  // Retain first
  fit.Retain(dict, r.kept);
  EXPECT_THROW(fit.FitStateValue(theta), Error);  // then Sync
  fit.Sync(dict);
  Eigen::VectorXd v, alpha;
  ASSERT_TRUE(fit.FitStateValue(v).converged);
  ASSERT_TRUE(fit.FitQ(dict, theta, v, alpha).converged);
  // The plain fit equals a fresh fit on the same dictionary and batches (whose sums are summed
  // from scratch: the extended sums agree to rounding) and the dense off-policy fit.
  Eigen::VectorXd plain;
  ASSERT_TRUE(fit.FitQ(dict, theta, Eigen::VectorXd(), plain).converged);
  LandmarkSpanFit fresh(A, kernels::Standardizer::Identity(2), lambda, gamma);
  fresh.Sync(dict);
  for (const auto& b : kept) fresh.AddBatch(dict, b);
  Eigen::VectorXd plain2;
  ASSERT_TRUE(fresh.FitQ(dict, theta, Eigen::VectorXd(), plain2).converged);
  EXPECT_LT((plain - plain2).norm(), 1e-12 * plain2.norm());
  const Eigen::VectorXd ref = DenseFit(kept, dict.states(), dict.actions(), k, theta, lambda, gamma, A);
  EXPECT_LT((plain - ref).norm(), 1e-8 * ref.norm());
  // V_hat: the removed atoms left its dictionary, the added ones were offered; its fit is the
  // dense fixed point on those state atoms, and the Q fit with it the fit on shifted rewards.
  const std::vector<Eigen::Index>& va = fit.state_value_atoms();
  const Eigen::Index mv = static_cast<Eigen::Index>(va.size());
  ASSERT_GT(mv, 5);
  for (Eigen::Index j = 0; j < mv; ++j) ASSERT_LT(va[j], dict.size());
  Eigen::Index n = 0;
  for (const auto& b : kept) n += b.size();
  Eigen::MatrixXd X(n, mv), Xn(n, mv), K(mv, mv);
  Eigen::VectorXd rew(n);
  Eigen::Index row = 0;
  for (const auto& b : kept)
    for (Eigen::Index i = 0; i < b.size(); ++i, ++row) {
      rew[row] = b.rewards[i];
      for (Eigen::Index j = 0; j < mv; ++j) {
        X(row, j) = k(b.states.row(i).transpose(), dict.states().row(va[j]).transpose());
        Xn(row, j) = (1.0 - b.done[i]) * k(b.next_states.row(i).transpose(), dict.states().row(va[j]).transpose());
      }
    }
  for (Eigen::Index i = 0; i < mv; ++i)
    for (Eigen::Index j = 0; j < mv; ++j)
      K(i, j) = k(dict.states().row(va[i]).transpose(), dict.states().row(va[j]).transpose());
  const Eigen::VectorXd vref =
      (X.transpose() * (X - gamma * Xn) + lambda * n * K).fullPivLu().solve(X.transpose() * rew);
  EXPECT_LT((v - vref).norm(), 1e-8 * vref.norm());
  std::vector<base::Transitions> shifted = kept;
  row = 0;
  for (auto& b : shifted) {
    b.rewards = b.rewards - X.middleRows(row, b.size()) * v + gamma * Xn.middleRows(row, b.size()) * v;
    row += b.size();
  }
  const Eigen::VectorXd sref = DenseFit(shifted, dict.states(), dict.actions(), k, theta, lambda, gamma, A);
  EXPECT_LT((alpha - sref).norm(), 1e-8 * sref.norm());
}

TEST(LandmarkSpanFit, StateValueBaselineEqualsTheDenseFixedPointAndShiftsTheRewards) {
  const int A = 2;
  const double lambda = 1e-3, gamma = 0.95;
  Learner learner(9, A, 1.0, 0.05, 300, lambda, gamma);
  auto& [rng, k, dict, fit] = learner;
  fit.EnableStateValue(0.05);
  const base::Transitions b = learner.Batch(150);
  learner.Add(b);
  Eigen::VectorXd v;
  ASSERT_TRUE(fit.FitStateValue(v).converged);
  // Dense: (X^T (X - gamma (1 - d) X') + lambda n K_VV) v = X^T r on the state atoms.
  const std::vector<Eigen::Index>& va = fit.state_value_atoms();
  const Eigen::Index mv = static_cast<Eigen::Index>(va.size()), n = b.size();
  ASSERT_GT(mv, 5);
  const Eigen::MatrixXd Z = dict.states();
  Eigen::MatrixXd X(n, mv), Xn(n, mv), K(mv, mv);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < mv; ++j) {
      X(i, j) = k(b.states.row(i).transpose(), Z.row(va[j]).transpose());
      Xn(i, j) = (1.0 - b.done[i]) * k(b.next_states.row(i).transpose(), Z.row(va[j]).transpose());
    }
  for (Eigen::Index i = 0; i < mv; ++i)
    for (Eigen::Index j = 0; j < mv; ++j) K(i, j) = k(Z.row(va[i]).transpose(), Z.row(va[j]).transpose());
  const Eigen::VectorXd vref = (X.transpose() * (X - gamma * Xn) + lambda * n * K)
                                   .fullPivLu()
                                   .solve(X.transpose() * b.rewards);
  EXPECT_LT((v - vref).norm(), 1e-8 * vref.norm());
  // The Q fit with the baseline equals the plain fit on the shifted rewards.
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(dict.size()), with, plain;
  ASSERT_TRUE(fit.FitQ(dict, theta, v, with).converged);
  base::Transitions shifted = b;
  shifted.rewards = b.rewards - X * v + gamma * Xn * v;
  const Eigen::VectorXd ref = DenseFit({shifted}, Z, dict.actions(), k, theta, lambda, gamma, A);
  EXPECT_LT((with - ref).norm(), 1e-8 * ref.norm());
  ASSERT_TRUE(fit.FitQ(dict, theta, Eigen::VectorXd(), plain).converged);
  EXPECT_GT((with - plain).norm(), 1e-3 * plain.norm());  // the baseline did something
}

TEST(LandmarkSpanFit, FitsAreBitIdenticalWithOneAndTwoThreads) {
  // 4000 transitions, ~180 atoms: large enough that Eigen would thread its products (whose
  // split by the thread count changed alpha by 3e-7 before the fit threaded them itself).
  auto run = [&](int threads) {
    omp_set_num_threads(threads);
    Learner learner(5, 2, 0.8, 0.01, 2000, 1e-4, 0.99);
    auto& [rng, k, dict, fit] = learner;
    fit.EnableStateValue(0.01);
    for (int round = 0; round < 4; ++round) learner.Add(learner.Batch(1000));
    Eigen::VectorXd theta = Eigen::VectorXd::Constant(dict.size(), 0.3), alpha, v;
    EXPECT_TRUE(fit.FitStateValue(v).converged);
    EXPECT_TRUE(fit.FitQ(dict, theta, v, alpha).converged);
    return std::make_pair(v, alpha);
  };
  const int saved = omp_get_max_threads();
  const auto [v1, a1] = run(1);
  const auto [v2, a2] = run(2);
  omp_set_num_threads(saved);
  ASSERT_EQ(a1.size(), a2.size());
  EXPECT_GT(a1.size(), 100);
  EXPECT_TRUE((v1.array() == v2.array()).all());
  EXPECT_TRUE((a1.array() == a2.array()).all());
}

// ---- RKHS-PPO with the landmark span -----------------------------------------------------------

RkhsPpo::Options CartPoleOptions(Representation rep) {
  RkhsPpo::Options o;
  o.max_iterations = 3;
  o.samples.initial = 60;
  o.step.rule = StepRule::kPower;
  o.step.scale = 0.5;
  o.step.power = 0.5;
  o.kernel.type = kernels::KernelType::kGaussian;
  o.kernel.bandwidth = 0.5;
  o.standardize = Standardization::kFirstBatch;
  o.eval_every = 0;
  o.policy.representation = rep;
  o.seed = 11;
  o.landmarks.ald_threshold = 1e-9;  // every pair an atom (continuous states never repeat)
  o.landmarks.max_size = 100000;
  return o;
}

// A short landmark run on CartPole: `iterations` of `initial` transitions, length scale 1, ALD
// threshold nu, at most max_size atoms.
RkhsPpo::Options SmallLandmarkRun(int iterations, int initial, double nu, int max_size = 100000) {
  RkhsPpo::Options o = CartPoleOptions(Representation::kLandmark);
  o.max_iterations = iterations;
  o.samples.initial = initial;
  o.kernel.bandwidth = 1.0;
  o.landmarks.ald_threshold = nu;
  o.landmarks.max_size = max_size;
  return o;
}

TEST(RkhsPpoLandmark, EveryFittedPairAnAtomGivesTheExactPolicy) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo exact(CartPoleOptions(Representation::kExact));
  RkhsPpo landmark(CartPoleOptions(Representation::kLandmark));
  const Summary se = exact.Train(*env), sl = landmark.Train(*env);
  ASSERT_EQ(se.iterations.size(), 3u);
  ASSERT_EQ(sl.iterations.size(), 3u);
  EXPECT_EQ(sl.iterations.back().num_centers, 180);  // 3 x 60 pairs, all atoms
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(se.iterations[i].env_steps, sl.iterations[i].env_steps);
  // The same rollouts (the policies agree, so the sampled actions do): the same training returns.
  EXPECT_EQ(se.iterations.back().mean_return, sl.iterations.back().mean_return);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 0.1);
  Eigen::MatrixXd states(50, 4);
  for (Eigen::Index i = 0; i < states.size(); ++i) states.data()[i] = g(rng);
  const Eigen::MatrixXd fe = exact.policy().Logits(states), fl = landmark.policy().Logits(states);
  // 1e-8 absolute on logits of size ~1: the whitened m x m solve against the n x n LU, both at
  // condition ~1e4 (lambda n = 6e-3 against Gram eigenvalues ~ 1), leave ~1e-12.
  EXPECT_LT((fe - fl).cwiseAbs().maxCoeff(), 1e-8) << (fe - fl).cwiseAbs().maxCoeff();
  EXPECT_GT(fe.cwiseAbs().maxCoeff(), 1e-2);  // the policies moved
  EXPECT_NEAR(exact.policy().RkhsNorm(), landmark.policy().RkhsNorm(),
              1e-8 * exact.policy().RkhsNorm());
}

TEST(RkhsPpoLandmark, CoefficientsAreBitIdenticalWithOneAndTwoThreads) {
  const auto env = envs::MakeEnvironment("cartpole");
  auto run = [&](int threads) {
    omp_set_num_threads(threads);
    RkhsPpo::Options o = SmallLandmarkRun(6, 400, 0.05);
    o.replay_batches = 0;
    o.replay_max_transitions = 1500;
    o.mirror_steps = 2;
    o.q_baseline = QBaseline::kStateValue;
    RkhsPpo ppo(o);
    ppo.Train(*env);
    return ppo.policy().Expansions().front().coefficients;
  };
  const int saved = omp_get_max_threads();
  const Eigen::VectorXd one = run(1), two = run(2);
  omp_set_num_threads(saved);
  ASSERT_EQ(one.size(), two.size());
  EXPECT_TRUE((one.array() == two.array()).all()) << (one - two).cwiseAbs().maxCoeff();
}

TEST(RkhsPpoLandmark, ReplayAndMirrorStepsRecordTheirSizes) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallLandmarkRun(5, 200, 0.1, 150);
  o.replay_batches = 0;
  o.replay_max_transitions = 500;
  o.mirror_steps = 3;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 5u);
  // The window after each batch: above 500 transitions the oldest batch leaves (600 -> 400).
  const std::vector<std::int64_t> fit = {200, 400, 400, 400, 400};
  for (size_t i = 0; i < 5; ++i) {
    const IterationSummary& r = s.iterations[i];
    EXPECT_EQ(r.q_solver_iterations, 3);  // three fits per batch
    EXPECT_TRUE(r.q_solver_converged);
    EXPECT_LE(r.num_centers, 150);
    EXPECT_GT(r.kl, 0.0);
    EXPECT_EQ(r.fit_samples, fit[i]);
  }
  EXPECT_EQ(s.iterations.back().num_centers, 150);  // frozen at max_size
  EXPECT_EQ(ppo.policy().num_steps(), 5);
  // The span's misses: none while the dictionary can still grow (every pair above nu became an
  // atom, so every residual is <= nu = 0.1); once full, the pairs above nu are the misses, each
  // with a residual in (nu, k(s,s) = 1].
  const IterationSummary& first = s.iterations.front();
  ASSERT_LT(first.num_centers, 150);
  EXPECT_EQ(first.span_miss_fraction, 0.0);
  EXPECT_GE(first.span_residual_mean, 0.0);
  EXPECT_LE(first.span_residual_mean, 0.1);
  const IterationSummary& last = s.iterations.back();
  EXPECT_GT(last.span_miss_fraction, 0.0);
  EXPECT_LE(last.span_miss_fraction, 1.0);
  EXPECT_GE(last.span_residual_mean, 0.1 * last.span_miss_fraction);
  EXPECT_LE(last.span_residual_mean, 1.0);
}

TEST(RkhsPpoLandmark, ReplacementKeepsTheBudgetAndRecordsWhatItCost) {
  // 60 atoms at nu = 0.1 on CartPole fill in the first iterations; with when_full = replace the
  // atoms with the least data in the replay (the last 600 transitions) make room for the misses.
  const auto env = envs::MakeEnvironment("cartpole");
  auto run = [&](WhenFull mode, int threads) {
    omp_set_num_threads(threads);
    RkhsPpo::Options o = SmallLandmarkRun(10, 200, 0.1, 60);
    o.replay_batches = 0;
    o.replay_max_transitions = 600;
    o.q_baseline = QBaseline::kStateValue;
    o.landmarks.when_full = mode;
    o.landmarks.replace_per_iteration = 5;
    o.landmarks.replace_mass_ratio = 1.5;
    o.landmarks.replace_max_kl = 0.01;
    RkhsPpo ppo(o);
    Summary s = ppo.Train(*env);
    return std::make_pair(s, ppo.policy().Expansions().front().coefficients);
  };
  const int saved = omp_get_max_threads();
  const auto [frozen, theta_frozen] = run(WhenFull::kFreeze, 1);
  const auto [one, theta1] = run(WhenFull::kReplace, 1);
  const auto [two, theta2] = run(WhenFull::kReplace, 2);
  omp_set_num_threads(saved);
  ASSERT_EQ(one.iterations.size(), 10u);
  int replaced = 0;
  for (const IterationSummary& r : frozen.iterations) {
    EXPECT_EQ(r.atoms_replaced, 0);
    EXPECT_EQ(r.replacement_kl, 0.0);
  }
  for (const IterationSummary& r : one.iterations) {
    EXPECT_LE(r.num_centers, 60);
    EXPECT_GE(r.atoms_replaced, 0);
    EXPECT_LE(r.atoms_replaced, 5);
    EXPECT_GE(r.replacement_kl, 0.0);
    EXPECT_LE(r.replacement_kl, 0.01);
    EXPECT_TRUE(r.q_solver_converged);
    if (r.atoms_replaced == 0) {
      EXPECT_EQ(r.replacement_kl, 0.0);
    }
    replaced += r.atoms_replaced;
  }
  EXPECT_GT(replaced, 0);
  // Until the first replacement the two runs are the same run.
  EXPECT_EQ(frozen.iterations.front().mean_return, one.iterations.front().mean_return);
  // The replacement step is as thread-count independent as the fits.
  ASSERT_EQ(theta1.size(), theta2.size());
  EXPECT_TRUE((theta1.array() == theta2.array()).all()) << (theta1 - theta2).cwiseAbs().maxCoeff();
}

TEST(RkhsPpoLandmark, SpanMissesMatchTheResidualsByHand) {
  // max_size = 1: the first pair is the only atom z (action b). A pair (s, a) then has the
  // residual 1 - k(z, T s)^2 / k(z, z) when a = b (Gaussian: k(s, s) = 1) and k(s, s) = 1 when
  // a != b (an empty block); recomputed here from the recorded rollouts and the policy's atom.
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallLandmarkRun(2, 100, 0.2, 1);
  struct Keep : IterationCallback {
    std::vector<base::Transitions> batches;
    CallbackAction OnIteration(const IterationSummary&) override { return CallbackAction::kContinue; }
    void OnRollout(int, const base::Transitions& t) override { batches.push_back(t); }
  } keep;
  RkhsPpo ppo(o);
  ppo.AddCallback(&keep);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 2u);
  ASSERT_EQ(keep.batches.size(), 2u);
  const std::vector<kernels::KernelExpansion> ex = ppo.policy().Expansions();
  ASSERT_EQ(ex.size(), 1u);
  ASSERT_EQ(ex.front().size(), 1);
  const kernels::Kernel k = ex.front().kernel.state_kernel();
  const Eigen::VectorXd z = ex.front().centers.row(0).transpose();
  const int b = ex.front().center_actions[0];
  for (size_t it = 0; it < 2; ++it) {
    const base::Transitions& t = keep.batches[it];
    const Eigen::MatrixXd S = ex.front().standardizer.Apply(t.states);
    int misses = 0;
    double sum = 0.0;
    for (Eigen::Index i = 0; i < S.rows(); ++i) {
      const Eigen::VectorXd x = S.row(i).transpose();
      const double kzx = k(z, x);
      const double r = t.actions[i] == b ? 1.0 - kzx * kzx / k(z, z) : 1.0;
      misses += r > 0.2;
      sum += r;
    }
    const IterationSummary& rec = s.iterations[it];
    // The trainer's residual is k(s,s) - ||L^-1 k||^2 with L = sqrt(k(z,z)): a few ulps apart.
    EXPECT_EQ(rec.span_miss_fraction, misses / 100.0) << it;
    EXPECT_NEAR(rec.span_residual_mean, sum / 100.0, 1e-12) << it;
    EXPECT_GT(misses, 10) << it;  // most pairs are far from one atom
  }
}

TEST(RkhsPpoLandmark, OptionsThatCannotWorkAreRefusedNamingTheKey) {
  auto why = [](RkhsPpo::Options o) {
    std::string w;
    EXPECT_FALSE(o.IsValid(&w));
    return w;
  };
  RkhsPpo::Options o = CartPoleOptions(Representation::kLandmark);
  o.standardize = Standardization::kPerBatch;
  EXPECT_NE(why(o).find("training.standardize = per-batch"), std::string::npos);
  o = CartPoleOptions(Representation::kExact);
  o.mirror_steps = 2;
  EXPECT_NE(why(o).find("training.mirror_steps = 2"), std::string::npos);
  o = CartPoleOptions(Representation::kLandmark);
  o.replay_max_transitions = 10'000'000;
  o.landmarks.max_size = 10'000;
  EXPECT_NE(why(o).find("samples.replay_max_transitions = 10000000"), std::string::npos);
  o = CartPoleOptions(Representation::kExact);
  o.behavior_epsilon = 0.1;
  EXPECT_NE(why(o).find("training.behavior_epsilon = 0.1"), std::string::npos);
  o = CartPoleOptions(Representation::kLandmark);
  o.behavior_epsilon = 1.0;
  EXPECT_NE(why(o).find("training.behavior_epsilon"), std::string::npos);
  o = CartPoleOptions(Representation::kLandmark);
  o.landmarks.ald_threshold = 0.0;
  EXPECT_NE(why(o).find("landmarks.ald_threshold"), std::string::npos);
}

}  // namespace landmark_span_test
}  // namespace rkhs::policy

namespace rkhs::policy {
namespace landmark_span_test {

TEST(RkhsPpoLandmark, EntropyRegularizedStepAtOneOverTauIsSoftPolicyIteration) {
  // Delta = 10 is capped at 1 / tau = 0.5: f_{k+1} = f_k + (Q_hat - tau f_k) / tau = Q_hat / tau,
  // so ||f_{k+1}||_H = ||Q_hat_k||_H / tau at every iteration, whatever came before.
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallLandmarkRun(4, 200, 0.05);
  o.replay_batches = 0;
  o.step.rule = StepRule::kConstant;
  o.step.scale = 10.0;
  o.entropy_tau = 2.0;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 4u);
  for (const IterationSummary& r : s.iterations) {
    EXPECT_DOUBLE_EQ(r.step_size, 0.5);
    EXPECT_NEAR(r.policy_rkhs_norm, r.q_rkhs_norm / 2.0, 1e-9 * r.q_rkhs_norm);
  }
  std::string why;
  RkhsPpo::Options exact = CartPoleOptions(Representation::kExact);
  exact.entropy_tau = 0.1;
  EXPECT_FALSE(exact.IsValid(&why));
  EXPECT_NE(why.find("schedule.entropy_tau"), std::string::npos) << why;
}

}  // namespace landmark_span_test
}  // namespace rkhs::policy
