// MOTO (rkhs/search/moto.hpp) against independent references: the per-step update against its
// closed form in the original (unwhitened) coordinates, strong duality (the dual's minimum equals
// the expected Q of the update), optimality against feasible perturbations, the constraints, the
// contextual dual's gradient by central differences and its reduction to MORE's dual for one
// context, and the whole trainer on a linear-quadratic system whose optimum is the finite-horizon
// LQR of a Riccati recursion written here.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <numbers>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/pendulum.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/gaussian_search.hpp"
#include "rkhs/search/moto.hpp"
#include "testing/spectra.hpp"

namespace rkhs::search {
namespace moto_test {

constexpr double kLog2Pi = 1.8378770664093453;

// A random quadratic over (x, u) concave in u (A_uu negative definite), a random old policy and
// the second moment of random states.
struct StepCase {
  QuadraticModel q;
  LinearGaussianStep old;
  Eigen::MatrixXd moment;
  int dx, du;
};
StepCase RandomCase(int dx, int du, std::uint64_t seed, double curvature = 1.0) {
  auto rng = base::MakeGenerator(seed);
  StepCase c{{}, {}, {}, dx, du};
  const int d = dx + du;
  Eigen::MatrixXd g = StandardNormals(d, d, rng);
  c.q.a = 0.5 * (g + g.transpose());
  const Eigen::MatrixXd h = StandardNormals(du, du, rng);
  c.q.a.bottomRightCorner(du, du) =
      -curvature * (h * h.transpose() + 0.5 * Eigen::MatrixXd::Identity(du, du));
  c.q.b = StandardNormals(d, 1, rng).col(0) * 2.0;
  c.q.c = 0.7;
  c.old.gain = StandardNormals(du, dx, rng) * 0.5;
  c.old.bias = StandardNormals(du, 1, rng).col(0);
  const Eigen::MatrixXd s = StandardNormals(du, du, rng);
  c.old.covariance = s * s.transpose() * 0.3 + 0.5 * Eigen::MatrixXd::Identity(du, du);
  const int n = 50;
  Eigen::MatrixXd xbar(dx + 1, n);
  xbar << StandardNormals(dx, n, rng) * 1.5 + Eigen::MatrixXd::Constant(dx, n, 0.3),
      Eigen::RowVectorXd::Ones(n);
  c.moment = xbar * xbar.transpose() / n;
  return c;
}

double EntropyOf(const Eigen::MatrixXd& cov) {
  return 0.5 * (cov.rows() * (kLog2Pi + 1.0) + std::log(cov.determinant()));
}

TEST(MotoStep, MatchesTheClosedFormInTheOriginalCoordinates) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const StepCase c = RandomCase(3, 2, seed);
    const double eps = 0.2, beta = 0.1, scale = 2.5;
    const MotoStepResult r = MotoStepUpdate(c.q, c.old, c.moment, eps, beta, scale);
    // pi ∝ q^{eta/s} exp(Q / s) with Q = u^T R u + u^T (S x + r) + f(x): in the original units
    // eta = scale * eta_scaled, F = eta P - 2 R, K' = F^-1 (eta P K + S), k' = F^-1 (eta P k + r),
    // Sigma' = (eta + omega) F^-1.
    const double eta = scale * r.dual.eta, omega = scale * r.dual.omega;
    const Eigen::MatrixXd a = 0.5 * (c.q.a + c.q.a.transpose());
    const Eigen::MatrixXd rr = a.bottomRightCorner(c.du, c.du);
    const Eigen::MatrixXd s = 2.0 * a.topRightCorner(c.dx, c.du).transpose();
    const Eigen::VectorXd rl = c.q.b.tail(c.du);
    const Eigen::MatrixXd p = c.old.covariance.inverse();
    const Eigen::MatrixXd f = eta * p - 2.0 * rr;
    const Eigen::MatrixXd k_gain = f.inverse() * (eta * p * c.old.gain + s);
    const Eigen::VectorXd k_bias = f.inverse() * (eta * p * c.old.bias + rl);
    const Eigen::MatrixXd cov = (eta + omega) * f.inverse();
    // Two routes through different factorizations of the same small matrices: 1e-9.
    EXPECT_LT((r.next.gain - k_gain).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((r.next.bias - k_bias).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((r.next.covariance - cov).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(MotoStep, MeetsTheBoundsAndTheDualEqualsTheExpectedQ) {
  int active = 0;
  for (std::uint64_t seed : {4u, 5u, 6u, 7u}) {
    const StepCase c = RandomCase(2, 1, seed);
    for (double eps : {0.01, 0.1, 0.5}) {
      for (double beta : {0.02, std::numeric_limits<double>::infinity()}) {
        const double scale = 1.3;
        const MotoStepResult r = MotoStepUpdate(c.q, c.old, c.moment, eps, beta, scale);
        // NLopt stops at xtol_rel 1e-10 on (eta, omega); the constraints are met to ~1e-8
        // relative, so 1e-6 relative is a loose tolerance.
        EXPECT_LE(r.expected_kl, eps * (1.0 + 1e-6)) << seed << " " << eps;
        if (std::isfinite(beta)) {
          EXPECT_LE(r.entropy_loss, beta * (1.0 + 1e-6) + 1e-12);
        }
        // Complementary slackness: either the KL bound is active or eta sits at its lower
        // bound (the greedy, entropy-limited update is inside the trust region). The
        // independent closed-form KL equals the dual's.
        if (std::abs(r.expected_kl - eps) > 1e-6 * eps) {
          EXPECT_LT(r.dual.eta, 1e-6) << seed << " " << eps << " kl " << r.expected_kl;
        }
        EXPECT_NEAR(r.expected_kl, r.dual.kl, 1e-8);
        // Strong duality: at the minimizer, g = E[Q] + eta (eps - KL) + omega (H - h) = E[Q]
        // (complementary slackness), in the dual's units Q / scale.
        EXPECT_NEAR(r.dual.dual * scale, r.expected_q, 1e-6 * (1.0 + std::abs(r.expected_q)));
        active += std::abs(r.expected_kl - eps) <= 1e-6 * eps;
      }
    }
  }
  EXPECT_GE(active, 12);  // most of the 24 cases have the KL bound active (not a vacuous test)
}

TEST(MotoStep, NoFeasiblePerturbationHasAHigherExpectedQ) {
  const StepCase c = RandomCase(2, 1, 11);
  const double eps = 0.1, beta = 0.05;
  const MotoStepResult r = MotoStepUpdate(c.q, c.old, c.moment, eps, beta);
  const double floor = EntropyOf(c.old.covariance) - beta;
  auto rng = base::MakeGenerator(99);
  int feasible = 0;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::VectorXd d = StandardNormals(4, 1, rng).col(0) * 0.05;
    LinearGaussianStep p = r.next;
    p.gain += d.head(2).transpose();
    p.bias(0) += d(2);
    p.covariance(0, 0) *= std::exp(d(3));
    // Pull infeasible candidates back toward the old policy until they meet both bounds.
    for (int back = 0; back < 60; ++back) {
      if (ExpectedKl(p, c.old, c.moment) <= eps && EntropyOf(p.covariance) >= floor) break;
      p.gain = 0.5 * (p.gain + c.old.gain);
      p.bias = 0.5 * (p.bias + c.old.bias);
      p.covariance = 0.5 * (p.covariance + c.old.covariance);
    }
    if (ExpectedKl(p, c.old, c.moment) > eps || EntropyOf(p.covariance) < floor) continue;
    ++feasible;
    // The update maximizes E[Q] over the feasible set: no candidate beats it beyond the
    // constraints' tolerance (KL met to 1e-8 relative: an advantage of order eta * 1e-8).
    EXPECT_LE(ExpectedQ(c.q, p, c.moment), r.expected_q + 1e-7 * (1.0 + std::abs(r.expected_q)));
  }
  EXPECT_GT(feasible, 1000);
}

TEST(MotoStep, ContextualDualGradientMatchesCentralDifferences) {
  const StepCase c = RandomCase(3, 2, 21);
  const MotoStepDualProblem p = MakeMotoStepDualProblem(c.q, c.old, c.moment, 0.1);
  const double edge = 2.0 * rkhs::testing::SymmetricEigenvalues(p.a).maxCoeff();
  for (double eta : {std::max(0.0, edge) + 0.5, std::max(0.0, edge) + 3.0}) {
    for (double omega : {0.0, 0.7, 4.0}) {
      double ge = 0.0, go = 0.0;
      ContextualMoreDualValue(p.a, p.b_moment, p.c, 0.3, p.entropy_floor, eta, omega, &ge, &go);
      const double h = 1e-6;
      auto g = [&](double e, double o) {
        return ContextualMoreDualValue(p.a, p.b_moment, p.c, 0.3, p.entropy_floor, e, o);
      };
      // Central differences: O(h^2) truncation plus O(1e-16 / h) round-off, about 1e-10 here.
      EXPECT_NEAR(ge, (g(eta + h, omega) - g(eta - h, omega)) / (2 * h), 1e-6);
      if (omega > 0.0) {
        EXPECT_NEAR(go, (g(eta, omega + h) - g(eta, omega - h)) / (2 * h), 1e-6);
      }
    }
  }
}

TEST(MotoStep, OneContextIsMoresDual) {
  // With every state the same, E[b b^T] = b b^T and the contextual dual is MORE's dual.
  auto rng = base::MakeGenerator(5);
  const Eigen::MatrixXd g = StandardNormals(3, 3, rng);
  QuadraticModel m;
  m.a = -(g * g.transpose()) - Eigen::MatrixXd::Identity(3, 3);
  m.b = StandardNormals(3, 1, rng).col(0);
  m.c = 0.4;
  for (double eta : {0.5, 2.0})
    for (double omega : {0.0, 1.5}) {
      const double more = MoreDualValue(m, 0.2, 3.0, eta, omega);
      const double ctx =
          ContextualMoreDualValue(m.a, m.b * m.b.transpose(), m.c, 0.2, 3.0, eta, omega);
      EXPECT_NEAR(ctx, more, 1e-12 * (1.0 + std::abs(more)));
    }
  const MoreDual a = SolveMoreDual(m, 0.2, 3.0);
  const MoreDual b = SolveContextualMoreDual(m.a, m.b * m.b.transpose(), m.c, 0.2, 3.0);
  EXPECT_NEAR(a.eta, b.eta, 1e-9 * a.eta);
  EXPECT_NEAR(a.omega, b.omega, 1e-9 * (1.0 + a.omega));
}

TEST(MotoStep, ValueAndKlAgreeWithMonteCarlo) {
  const StepCase c = RandomCase(2, 1, 31);
  // E_x E_u Q and E_x KL by sampling u (x from the moment's own sample is replaced by exact
  // moments: sample x ~ N(mu, C) with the same first two moments).
  const int dx = 2;
  const Eigen::VectorXd mu = c.moment.topRightCorner(dx, 1);
  const Eigen::MatrixXd cov = c.moment.topLeftCorner(dx, dx) - mu * mu.transpose();
  const Eigen::MatrixXd lx = Eigen::LLT<Eigen::MatrixXd>(cov).matrixL();
  const double sd = std::sqrt(c.old.covariance(0, 0));
  auto rng = base::MakeGenerator(77);
  const int n = 400000;
  const Eigen::MatrixXd zx = StandardNormals(dx, n, rng), zu = StandardNormals(1, n, rng);
  double sum = 0.0, sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::VectorXd x = mu + lx * zx.col(i);
    Eigen::VectorXd z(3);
    z << x, c.old.Mean(x)(0) + sd * zu(0, i);
    const double v = c.q.Evaluate(z);
    sum += v;
    sum2 += v * v;
  }
  const double mean = sum / n, se = std::sqrt((sum2 / n - mean * mean) / n);
  EXPECT_NEAR(ExpectedQ(c.q, c.old, c.moment), mean, 5 * se);  // 5 standard errors
  LinearGaussianStep same = c.old;
  EXPECT_NEAR(ExpectedKl(same, c.old, c.moment), 0.0, 1e-12);
}

// ---- the trainer on a linear-quadratic system -----------------------------------------------

// x' = A x + B u, reward -(x^T Q x + u^T R u) (the state before the step), x0 ~ N(0, I); the
// observation is the state. No action box to speak of.
class LinearQuadratic final : public rl::ContinuousEnvironment {
 public:
  LinearQuadratic() {
    a_ << 1.0, 0.1, 0.0, 1.0;
    b_ << 0.0, 0.1;
    spec_.name = "lq";
    spec_.backend = "analytic";
    spec_.obs_dim = 2;
    spec_.obs_low = Eigen::Vector2d::Constant(-INFINITY);
    spec_.obs_high = Eigen::Vector2d::Constant(INFINITY);
    spec_.action_dim = 1;
    spec_.action_low = Eigen::VectorXd::Constant(1, -1e9);
    spec_.action_high = Eigen::VectorXd::Constant(1, 1e9);
    spec_.state_dim = 2;
  }
  const rl::ContinuousEnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override {
    rng_ = base::MakeGenerator(seed);
    return Reset();
  }
  Eigen::VectorXd Reset() override {
    x_ = StandardNormals(2, 1, rng_).col(0);
    return x_;
  }
  rl::StepOutcome StepInto(const Eigen::Ref<const Eigen::VectorXd>& action,
                           Eigen::Ref<Eigen::VectorXd> obs) override {
    const Eigen::VectorXd u = rl::ClipAction(action, spec_);
    rl::StepOutcome o;
    o.reward = -(x_.squaredNorm() + 0.1 * u.squaredNorm());
    x_ = a_ * x_ + b_ * u;
    obs = x_;
    return o;
  }
  Eigen::VectorXd state() const override { return x_; }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& s) override { x_ = s; }
  Eigen::VectorXd Observation() const override { return x_; }
  std::unique_ptr<rl::ContinuousEnvironment> Clone() const override {
    return std::make_unique<LinearQuadratic>(*this);
  }
  Eigen::Matrix2d a_;
  Eigen::Vector2d b_;

 private:
  rl::ContinuousEnvSpec spec_;
  std::mt19937_64 rng_ = base::MakeGenerator(0);
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
};

TEST(Moto, ConvergesToTheFiniteHorizonLqrOnALinearQuadraticSystem) {
  LinearQuadratic env;
  const int horizon = 10;
  // The finite-horizon LQR: P_T = 0, K_t = -(R + B^T P B)^-1 B^T P A,
  // P_t = Q + K^T R K + (A + B K)^T P (A + B K).
  std::vector<Eigen::RowVector2d> lqr(horizon);
  Eigen::Matrix2d p = Eigen::Matrix2d::Zero();
  for (int t = horizon - 1; t >= 0; --t) {
    const double s = 0.1 + env.b_.dot(p * env.b_);
    lqr[t] = -(env.b_.transpose() * p * env.a_) / s;
    const Eigen::Matrix2d acl = env.a_ + env.b_ * lqr[t];
    p = Eigen::Matrix2d::Identity() + 0.1 * lqr[t].transpose() * lqr[t] + acl.transpose() * p * acl;
  }
  double largest = 0.0;  // the initial gains (0) are far from the LQR's: the test is not vacuous
  for (const auto& k : lqr) largest = std::max(largest, k.cwiseAbs().maxCoeff());
  EXPECT_GT(largest, 0.5);
  MotoOptions o;
  o.horizon = horizon;
  o.episodes_per_iteration = 40;
  o.max_iterations = 60;
  o.epsilon = 1.0;
  o.entropy_loss = 0.05;
  o.ridge = 1e-10;
  o.reuse_iterations = 0;
  o.eval_episodes = 20;
  o.seed = 3;
  const MotoSummary s = RunMoto(env, o);
  ASSERT_EQ(s.status, rl::TrainingStatus::kCompleted) << s.message;
  // Q_t is exactly quadratic here (linear dynamics, quadratic reward, quadratic V_{t+1}), so the
  // regression is exact up to the ridge 1e-10 and every update is the exact trust-region step,
  // which contracts the gain toward the greedy (LQR) one by eta / (eta + 2 |R_uu| sigma^2) per
  // iteration; after 60 iterations the distance is below 1e-3 of the gains' size (~1).
  for (int t = 0; t < horizon; ++t) {
    EXPECT_LT((s.policy[t].gain - lqr[t]).cwiseAbs().maxCoeff(), 1e-3) << "t = " << t;
    EXPECT_LT(std::abs(s.policy[t].bias(0)), 1e-3) << "t = " << t;
  }
  for (const MotoIteration& r : s.iterations) EXPECT_LE(r.max_kl, o.epsilon * (1 + 1e-6));
  // The mean policy's return approaches the LQR's: E[-x0^T P_0 x0] = -trace(P_0) for x0 ~ N(0, I)
  // (20 evaluation episodes: the sample mean of -x0^T P0 x0 has sd sqrt(2 tr(P0^2) / 20)).
  const double sd = std::sqrt(2.0 * (p * p).trace() / 20.0);
  EXPECT_NEAR(s.final_eval_return, -p.trace(), 5 * sd);
}

TEST(Moto, PendulumRunsAreDeterministicAndKeepTheBounds) {
  envs::PendulumParameters pp;
  pp.initial = envs::PendulumInitial::kBottom;
  const rl::ContinuousTimeLimit env(std::make_unique<envs::Pendulum>(pp), 40);
  MotoOptions o;
  o.episodes_per_iteration = 15;
  o.max_iterations = 4;
  o.epsilon = 0.3;
  o.entropy_loss = 0.1;
  o.seed = 8;
  const MotoSummary a = RunMoto(env, o), b = RunMoto(env, o);
  ASSERT_EQ(a.status, rl::TrainingStatus::kCompleted) << a.message;
  ASSERT_EQ(a.iterations.size(), 4u);
  for (std::size_t i = 0; i < a.iterations.size(); ++i) {
    EXPECT_EQ(a.iterations[i].mean_return, b.iterations[i].mean_return);
    EXPECT_EQ(a.iterations[i].eval_return, b.iterations[i].eval_return);
    EXPECT_LE(a.iterations[i].max_kl, o.epsilon * (1 + 1e-6));
    EXPECT_LE(a.iterations[i].mean_entropy_loss, o.entropy_loss * (1 + 1e-6));
    EXPECT_EQ(a.iterations[i].episodes, 15 * static_cast<std::int64_t>(i + 1));
  }
  EXPECT_EQ(a.env_steps, 4 * 15 * 40);
  EXPECT_EQ(a.policy.size(), 40u);
  // A horizon beyond the time limit is refused, naming the key.
  o.horizon = 41;
  EXPECT_THROW(RunMoto(env, o), Error);
}

TEST(LinearFeedbackReturn, IsTheReturnOfTheClippedLinearFeedback) {
  envs::PendulumParameters pp;
  pp.float32_observations = false;
  const rl::ContinuousTimeLimit env(std::make_unique<envs::Pendulum>(pp), 30);
  LinearFeedbackReturn objective(env, 1, 1, 4);
  const Eigen::Vector4d theta(0.5, -1.0, 2.0, 0.3);
  // By hand: the same reset seed, u = theta . (obs, 1), clipped by the environment.
  auto e = env.Clone();
  Eigen::VectorXd obs = e->Reset(base::StreamSeed(4, base::Stream::kEpisodes, 7));
  double total = 0.0;
  for (int t = 0; t < 30; ++t) {
    const double u = theta.head(3).dot(obs) + theta(3);
    total += e->Step(Eigen::VectorXd::Constant(1, std::clamp(u, -2.0, 2.0))).reward;
    obs = e->Observation();
  }
  EXPECT_EQ(objective.Evaluate(theta, 7), total);
  EXPECT_EQ(objective.env_steps(), 30);
  EXPECT_EQ(objective.dim(), 4);
}

}  // namespace moto_test
}  // namespace rkhs::search
