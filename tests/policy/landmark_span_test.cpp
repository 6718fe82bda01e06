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
namespace {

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

}  // namespace
}  // namespace rkhs::policy

namespace rkhs::policy {
namespace {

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

}  // namespace
}  // namespace rkhs::policy
