// Tests of TRPO (rkhs/search/trpo.hpp): the MLP's forward-mode derivative against central
// differences; Fisher-vector products against two dense Fishers built independently (central
// differences of the mean KL's gradient, and the explicit sum of outer products of per-sample
// score vectors from finite-difference logit Jacobians); conjugate gradient on a small SPD
// system; the policy step's accepted mean KL <= delta; the line search's rejections; the
// trainer's determinism and options.
#include "rkhs/search/trpo.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/search/on_policy.hpp"
#include "testing/spectra.hpp"

namespace rkhs::search {
namespace trpo_test {

// A 3 -> 5 -> 4 -> 3 network with non-zero biases and a batch of 7 random states; old_logits
// are the network's own (theta = theta_old), advantages random.
struct SmallProblem {
  Mlp actor{{3, 5, 4, 3}};
  TrpoBatch batch;
  SmallProblem() {
    std::mt19937_64 rng(11);
    actor.Initialize(1.2, 0.8, rng);
    std::normal_distribution<double> normal;
    for (Eigen::Index i = 0; i < actor.num_params(); ++i)
      actor.mutable_params()[i] += 0.2 * normal(rng);
    const int N = 7;
    batch.obs.resize(3, N);
    for (Eigen::Index i = 0; i < batch.obs.size(); ++i) batch.obs.data()[i] = normal(rng);
    batch.actions.resize(N);
    for (int i = 0; i < N; ++i) batch.actions[i] = i % 3;
    batch.advantages.resize(N);
    for (int i = 0; i < N; ++i) batch.advantages[i] = normal(rng);
    batch.old_logits = actor.Evaluate(batch.obs);
  }
};

Eigen::MatrixXd SoftmaxColumns(const Eigen::MatrixXd& z) {
  Eigen::MatrixXd p(z.rows(), z.cols());
  for (Eigen::Index i = 0; i < z.cols(); ++i) {
    const Eigen::ArrayXd e = (z.col(i).array() - z.col(i).maxCoeff()).exp();
    p.col(i) = e / e.sum();
  }
  return p;
}

// The Fisher as a dense matrix from Apply on the unit vectors.
Eigen::MatrixXd DenseFromProducts(const FisherVectorProduct& fisher, Eigen::Index n) {
  Eigen::MatrixXd F(n, n);
  Eigen::VectorXd out;
  for (Eigen::Index j = 0; j < n; ++j) {
    fisher.Apply(Eigen::VectorXd::Unit(n, j), out);
    F.col(j) = out;
  }
  return F;
}

// Central differences: step h = 1e-5. Truncation h^2 f''' / 6 ~ 1e-11 and round-off
// ~ 1e-16 |f| / h ~ 1e-11 for the O(1) quantities here; 1e-6 relative leaves four to five
// orders of margin, while a wrong term (a missing p p^T block, a transposed J) is O(1).
constexpr double kStep = 1e-5;
constexpr double kTolerance = 1e-6;

TEST(Mlp, ForwardTangentMatchesCentralDifferencesOfTheOutputs) {
  SmallProblem pr;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  Eigen::VectorXd v(pr.actor.num_params());
  for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = normal(rng);
  Mlp::Cache cache;
  Eigen::MatrixXd out, tangent;
  pr.actor.Forward(pr.batch.obs, cache, out);
  pr.actor.ForwardTangent(cache, v, tangent);
  Mlp up = pr.actor, down = pr.actor;
  up.set_params(pr.actor.params() + kStep * v);
  down.set_params(pr.actor.params() - kStep * v);
  const Eigen::MatrixXd fd =
      (up.Evaluate(pr.batch.obs) - down.Evaluate(pr.batch.obs)) / (2 * kStep);
  EXPECT_LE((tangent - fd).norm() / fd.norm(), kTolerance);
}

TEST(Trpo, FisherVectorProductsEqualCentralDifferencesOfTheMeanKlGradient) {
  // At theta = theta_old the mean KL's gradient vanishes, so its Hessian is exactly the Fisher
  // (1/N) sum_i J_i^T (diag p_i - p_i p_i^T) J_i; built here column by column from
  // TrpoMeanKl's gradient at theta +- h e_j, independently of the forward-mode product.
  SmallProblem pr;
  const Eigen::Index n = pr.actor.num_params();
  Eigen::MatrixXd H(n, n);
  Eigen::VectorXd gu, gd;
  for (Eigen::Index j = 0; j < n; ++j) {
    Mlp m = pr.actor;
    m.mutable_params()[j] += kStep;
    TrpoMeanKl(m, pr.batch, &gu);
    m.mutable_params()[j] -= 2 * kStep;
    TrpoMeanKl(m, pr.batch, &gd);
    H.col(j) = (gu - gd) / (2 * kStep);
  }
  Eigen::VectorXd g0;
  EXPECT_NEAR(TrpoMeanKl(pr.actor, pr.batch, &g0), 0.0, 1e-15);
  EXPECT_LE(g0.norm(), 1e-15);
  const FisherVectorProduct fisher(pr.actor, pr.batch.obs);
  const Eigen::MatrixXd F = DenseFromProducts(fisher, n);
  EXPECT_LE((F - H).norm() / H.norm(), kTolerance);
  // Symmetric to round-off (J^T M J with M symmetric), and positive semi-definite.
  EXPECT_LE((F - F.transpose()).norm() / F.norm(), 1e-14);
  const Eigen::VectorXd eig = rkhs::testing::SymmetricEigenvalues(0.5 * (F + F.transpose()));
  EXPECT_GE(eig.minCoeff(), -1e-12 * eig.maxCoeff());
}

TEST(Trpo, FisherVectorProductsEqualTheSumOfScoreOuterProducts) {
  // F = (1/N) sum_i sum_a p_ia s_ia s_ia^T with the score s_ia = grad log pi(a|s_i) =
  // J_i^T (e_a - p_i), J_i the logits' Jacobian by central differences (one column per
  // parameter): the definition of the Fisher, with no forward-mode or backward pass.
  SmallProblem pr;
  const Eigen::Index n = pr.actor.num_params();
  const Eigen::Index N = pr.batch.obs.cols();
  const int A = pr.actor.output_dim();
  std::vector<Eigen::MatrixXd> J(N, Eigen::MatrixXd(A, n));
  for (Eigen::Index j = 0; j < n; ++j) {
    Mlp up = pr.actor, down = pr.actor;
    up.mutable_params()[j] += kStep;
    down.mutable_params()[j] -= kStep;
    const Eigen::MatrixXd d =
        (up.Evaluate(pr.batch.obs) - down.Evaluate(pr.batch.obs)) / (2 * kStep);
    for (Eigen::Index i = 0; i < N; ++i) J[i].col(j) = d.col(i);
  }
  const Eigen::MatrixXd P = SoftmaxColumns(pr.actor.Evaluate(pr.batch.obs));
  Eigen::MatrixXd ref = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < N; ++i)
    for (int a = 0; a < A; ++a) {
      const Eigen::VectorXd score = J[i].transpose() * (Eigen::VectorXd::Unit(A, a) - P.col(i));
      ref += P(a, i) * score * score.transpose() / static_cast<double>(N);
    }
  const FisherVectorProduct fisher(pr.actor, pr.batch.obs);
  EXPECT_LE((DenseFromProducts(fisher, n) - ref).norm() / ref.norm(), kTolerance);
}

TEST(ConjugateGradient, SolvesASmallSpdSystemToTolerance) {
  // A = Q diag(1 .. 1e3) Q^T (condition 1e3), 12 x 12: CG converges in at most 12 steps in exact
  // arithmetic; in floating point a few more. The recurrence's residual may drift from the
  // true one by ~ eps cond |b| ~ 1e-13 |b|, so the true residual is checked at 1e-10.
  std::mt19937_64 rng(2);
  std::normal_distribution<double> normal;
  const int n = 12;
  Eigen::MatrixXd M(n, n);
  for (Eigen::Index i = 0; i < M.size(); ++i) M.data()[i] = normal(rng);
  const Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(M).householderQ();
  const Eigen::VectorXd eigenvalues =
      (Eigen::VectorXd::LinSpaced(n, 0.0, 3.0).array() * std::log(10.0)).exp().matrix();
  const Eigen::MatrixXd A = Q * eigenvalues.asDiagonal() * Q.transpose();
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) b[i] = normal(rng);
  const auto apply = [&](const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::VectorXd& out) {
    out = A * v;
  };
  Eigen::VectorXd x;
  const CgReport r = ConjugateGradient(apply, b, 200, 1e-12, x);
  EXPECT_TRUE(r.converged);
  EXPECT_FALSE(r.breakdown);
  EXPECT_LE(r.iterations, 4 * n);
  EXPECT_LE((A * x - b).norm() / b.norm(), 1e-10);
  // Against a direct solve: error <= cond x residual = 1e3 x 1e-10.
  const Eigen::VectorXd ref = A.ldlt().solve(b);
  EXPECT_LE((x - ref).norm() / ref.norm(), 1e-7);
  // A cap on the iterations is honoured and reported as not converged.
  const CgReport capped = ConjugateGradient(apply, b, 2, 1e-12, x);
  EXPECT_EQ(capped.iterations, 2);
  EXPECT_FALSE(capped.converged);
  // An indefinite operator is a breakdown, not a NaN.
  const auto negative = [&](const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::VectorXd& out) {
    out = -v;
  };
  const CgReport broken = ConjugateGradient(negative, b, 10, 1e-12, x);
  EXPECT_TRUE(broken.breakdown);
  EXPECT_TRUE(x.allFinite());
  EXPECT_THROW(ConjugateGradient(apply, b, 0, 1e-12, x), Error);
}

// A CartPole batch of the on-policy collector with freshly initialized networks.
TrpoBatch CartPoleBatch(Mlp& actor) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  Trpo::Options o;
  o.num_envs = 2;
  o.num_steps = 256;
  o.seed = 3;
  ActorCritic nets = MakeActorCritic(env->spec(), o, "test");
  actor = nets.actor;
  OnPolicyCollector collector(*env, o);
  const OnPolicyBatch& data = collector.Collect(nets.actor, nets.critic);
  TrpoBatch b;
  b.obs = data.obs;
  b.actions = data.actions;
  b.old_logits = data.old_logits;
  b.advantages = NormalizedAdvantages(data.advantages);
  return b;
}

TEST(Trpo, TheAcceptedStepStaysInsideTheTrustRegionAndLowersTheSurrogate) {
  for (double delta : {0.01, 0.001}) {
    Mlp actor;
    const TrpoBatch batch = CartPoleBatch(actor);
    const Eigen::VectorXd theta_old = actor.params();
    TrpoStepOptions o;
    o.max_kl = delta;
    const TrpoStepReport r = TrpoPolicyStep(actor, batch, o);
    ASSERT_TRUE(r.finite);
    ASSERT_TRUE(r.line_search.accepted) << delta;
    EXPECT_FALSE(actor.params() == theta_old);
    // Recomputed independently of the line search's bookkeeping.
    Mlp old = actor;
    old.set_params(theta_old);
    const double kl = TrpoMeanKl(actor, batch, nullptr);
    EXPECT_LE(kl, delta);
    EXPECT_GT(kl, 0.0);
    EXPECT_DOUBLE_EQ(kl, r.line_search.kl);
    const double loss = TrpoSurrogateLoss(actor, batch, o.ent_coef, nullptr);
    EXPECT_LT(loss, TrpoSurrogateLoss(old, batch, o.ent_coef, nullptr));
    EXPECT_GT(r.expected_improvement, 0.0);
    // The full step's KL's quadratic model is delta: the accepted KL is of that order (the
    // step fraction c^j shrinks the model by c^2j).
    const double model = delta * r.line_search.step_fraction * r.line_search.step_fraction;
    EXPECT_GT(kl, 0.25 * model);
    EXPECT_LT(kl, 4.0 * model);
  }
}

TEST(Trpo, TheLineSearchRejectsAStepThatIncreasesTheSurrogateLoss) {
  Mlp actor;
  const TrpoBatch batch = CartPoleBatch(actor);
  const Eigen::VectorXd theta_old = actor.params();
  Eigen::VectorXd g;
  const double loss_old = TrpoSurrogateLoss(actor, batch, 0.0, &g);
  TrpoStepOptions o;
  // Along +g (uphill) with a tiny length: every trial is inside the trust region and raises
  // the loss.
  const Eigen::VectorXd uphill = 1e-3 * g / g.norm();
  const TrpoLineSearchResult up = TrpoLineSearch(actor, batch, uphill, loss_old, o);
  EXPECT_FALSE(up.accepted);
  EXPECT_EQ(up.trials, o.backtrack_iters);
  EXPECT_EQ(up.kl, 0.0);
  EXPECT_EQ(up.loss, loss_old);
  EXPECT_TRUE(actor.params() == theta_old);  // restored exactly
  Mlp probe = actor;
  probe.set_params(theta_old + uphill);
  EXPECT_GT(TrpoSurrogateLoss(probe, batch, 0.0, nullptr), loss_old);
  EXPECT_LE(TrpoMeanKl(probe, batch, nullptr), o.max_kl);
  // Downhill but far too long: the first trials break the KL constraint and are rejected; the
  // accepted one meets it.
  const Eigen::VectorXd downhill = -50.0 * g / g.norm();
  probe.set_params(theta_old + downhill);
  ASSERT_GT(TrpoMeanKl(probe, batch, nullptr), o.max_kl);
  o.backtrack_iters = 60;
  const TrpoLineSearchResult down = TrpoLineSearch(actor, batch, downhill, loss_old, o);
  ASSERT_TRUE(down.accepted);
  EXPECT_GT(down.trials, 1);
  EXPECT_LE(down.kl, o.max_kl);
  EXPECT_LT(down.loss, loss_old);
  EXPECT_DOUBLE_EQ(down.step_fraction, std::pow(o.backtrack_coef, down.trials - 1));
}

TEST(Trpo, SurrogateAndKlGradientsMatchCentralDifferences) {
  SmallProblem pr;
  Mlp moved = pr.actor;  // away from theta_old so that the KL's gradient is not zero
  std::mt19937_64 rng(8);
  std::normal_distribution<double> normal;
  for (Eigen::Index i = 0; i < moved.num_params(); ++i)
    moved.mutable_params()[i] += 0.1 * normal(rng);
  for (int which = 0; which < 2; ++which) {
    const auto f = [&](const Mlp& m, Eigen::VectorXd* g) {
      return which == 0 ? TrpoSurrogateLoss(m, pr.batch, 0.05, g) : TrpoMeanKl(m, pr.batch, g);
    };
    Eigen::VectorXd grad;
    f(moved, &grad);
    Eigen::VectorXd fd(grad.size());
    for (Eigen::Index j = 0; j < grad.size(); ++j) {
      Mlp m = moved;
      m.mutable_params()[j] += kStep;
      const double up = f(m, nullptr);
      m.mutable_params()[j] -= 2 * kStep;
      fd[j] = (up - f(m, nullptr)) / (2 * kStep);
    }
    EXPECT_LE((grad - fd).norm() / fd.norm(), kTolerance) << which;
  }
}

Trpo::Options SmallOptions() {
  Trpo::Options o;
  o.num_steps = 64;
  o.total_timesteps = 4 * 64 * 3;  // 3 iterations
  o.vf_minibatches = 4;
  o.seed = 7;
  return o;
}

TEST(Trpo, OneSeedFixesTheRunWhateverTheThreadCount) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  Trpo one(SmallOptions());
  const Trpo::Summary a = one.Train(*env);
  omp_set_num_threads(2);
  Trpo two(SmallOptions());
  const Trpo::Summary b = two.Train(*env);
  omp_set_num_threads(saved);
  ASSERT_EQ(a.iterations.size(), 3u);
  EXPECT_EQ(a.status, rl::TrainingStatus::kCompleted);
  EXPECT_TRUE(one.actor().params() == two.actor().params());
  EXPECT_TRUE(one.critic().params() == two.critic().params());
  for (int k = 0; k < 3; ++k) {
    const TrpoIteration& r = a.iterations[k];
    EXPECT_EQ(r.env_steps, 256 * (k + 1));
    EXPECT_EQ(r.kl, b.iterations[k].kl);
    EXPECT_LE(r.kl, 0.01);
    // 10 CG iterations, or fewer when the solve reached its tolerance (the damped Fisher of a
    // fresh actor, output gain 0.01, is close to 0.1 I plus a low-rank part).
    EXPECT_LE(r.cg_iterations, 10);
    EXPECT_TRUE(r.cg_iterations == 10 || r.cg_residual <= 1e-10) << r.cg_residual;
    EXPECT_TRUE(std::isfinite(r.value_loss));
  }
  Trpo::Options o = SmallOptions();
  o.seed = 8;
  Trpo other(o);
  other.Train(*env);
  EXPECT_FALSE(other.actor().params() == one.actor().params());
}

TEST(Trpo, DefaultOptionsAreValidAndBadOnesNameTheField) {
  const Trpo::Options o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  EXPECT_EQ(o.batch_size(), 2048);
  EXPECT_EQ(o.gae_lambda, 0.97);
  Trpo::Options bad;
  bad.vf_minibatches = 3;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("vf_minibatches"), std::string::npos) << why;
  bad = Trpo::Options{};
  bad.step.max_kl = 0.0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("max_kl"), std::string::npos) << why;
  bad = Trpo::Options{};
  bad.total_timesteps = 100;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("total_timesteps"), std::string::npos) << why;
  EXPECT_THROW(Trpo{bad}, Error);
}

}  // namespace trpo_test
}  // namespace rkhs::search
