// Tests of rkhs/search: the MLP's backpropagation and PPO-clip's loss gradients against central
// differences, GAE against a hand-computed trajectory, Adam against its closed form, and the
// trainer's determinism and failure paths.
#include "rkhs/search/ppo_clip.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <functional>
#include <memory>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/search/adam.hpp"
#include "rkhs/search/gae.hpp"
#include "rkhs/search/mlp.hpp"

namespace rkhs::search {
namespace ppo_clip_test {

// Central differences of f at p along every coordinate, step h.
Eigen::VectorXd CentralDifferences(const std::function<double(const Eigen::VectorXd&)>& f,
                                   const Eigen::VectorXd& p, double h) {
  Eigen::VectorXd g(p.size());
  Eigen::VectorXd q = p;
  for (Eigen::Index i = 0; i < p.size(); ++i) {
    q[i] = p[i] + h;
    const double up = f(q);
    q[i] = p[i] - h;
    const double down = f(q);
    q[i] = p[i];
    g[i] = (up - down) / (2.0 * h);
  }
  return g;
}

double RelativeError(const Eigen::VectorXd& g, const Eigen::VectorXd& ref) {
  return (g - ref).norm() / ref.norm();
}

// The central difference's truncation error is h^2 f''' / 6 ~ 1e-12 relative at h = 1e-5 and its
// round-off ~ 1e-16 / h = 1e-11: a relative error of 1e-6 leaves five orders of margin, and
// a wrong term (a missing entropy or value-clip branch) shows as an error of order 1e-2 or more.
constexpr double kStep = 1e-5;
constexpr double kGradientTolerance = 1e-6;

TEST(Mlp, BackwardMatchesCentralDifferences) {
  std::mt19937_64 rng(3);
  Mlp net({5, 7, 6, 3});
  net.Initialize(1.3, 0.7, rng);
  // Non-zero biases so that they are exercised too.
  std::normal_distribution<double> normal;
  for (Eigen::Index i = 0; i < net.num_params(); ++i) net.mutable_params()[i] += 0.1 * normal(rng);
  const Eigen::MatrixXd X = Eigen::MatrixXd::Random(5, 9);
  const Eigen::MatrixXd W = Eigen::MatrixXd::Random(3, 9);  // f = sum W .* net(X)
  auto f = [&](const Eigen::VectorXd& p) {
    Mlp m = net;
    m.set_params(p);
    return (W.array() * m.Evaluate(X).array()).sum();
  };
  Mlp::Cache cache;
  Eigen::MatrixXd out;
  net.Forward(X, cache, out);
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_params());
  net.Backward(cache, W, grad);
  EXPECT_LT(RelativeError(grad, CentralDifferences(f, net.params(), kStep)), kGradientTolerance);
  // EvaluateOne agrees with the batch forward to round-off.
  Eigen::VectorXd one(3);
  net.EvaluateOne(X.col(4), one);
  EXPECT_LT((one - out.col(4)).norm(), 1e-14);
}

TEST(Mlp, OrthogonalInitializationHasOrthonormalRowsOrColumnsTimesTheGain) {
  std::mt19937_64 rng(1);
  Mlp net({4, 64, 2});
  net.Initialize(std::sqrt(2.0), 0.01, rng);
  const Eigen::Map<const Eigen::MatrixXd> W0(net.params().data(), 64, 4);  // tall: Q^T Q = I
  EXPECT_LT((W0.transpose() * W0 / 2.0 - Eigen::MatrixXd::Identity(4, 4)).norm(), 1e-12);
  const Eigen::Map<const Eigen::MatrixXd> W1(net.params().data() + 64 * 4 + 64, 2, 64);  // wide
  EXPECT_LT((W1 * W1.transpose() / 1e-4 - Eigen::MatrixXd::Identity(2, 2)).norm(), 1e-10);
  EXPECT_EQ(net.params().segment(64 * 4, 64).norm(), 0.0);  // biases start at 0
}

// A minibatch whose ratios are spread on both sides of the clip range: the "old" policy and
// values come from perturbed networks.
struct LossCase {
  Mlp actor, critic;
  PpoBatch batch;
};

LossCase MakeLossCase(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  LossCase c{Mlp({4, 8, 8, 3}), Mlp({4, 8, 8, 1}), {}};
  c.actor.Initialize(std::sqrt(2.0), 1.0, rng);
  c.critic.Initialize(std::sqrt(2.0), 1.0, rng);
  const int B = 40;
  c.batch.obs = Eigen::MatrixXd::Random(4, B);
  c.batch.actions.resize(B);
  c.batch.old_logp.resize(B);
  c.batch.advantages.resize(B);
  c.batch.returns.resize(B);
  c.batch.old_values.resize(B);
  const Eigen::MatrixXd logits = c.actor.Evaluate(c.batch.obs);
  const Eigen::MatrixXd values = c.critic.Evaluate(c.batch.obs);
  for (int i = 0; i < B; ++i) {
    c.batch.actions[i] = i % 3;
    const Eigen::VectorXd z = logits.col(i);
    const double lse = z.maxCoeff() + std::log((z.array() - z.maxCoeff()).exp().sum());
    // log pi_old = log pi_new + noise of sd 0.3: ratios exp(N(0, 0.09)), a third outside
    // [0.8, 1.2].
    c.batch.old_logp[i] = z[i % 3] - lse + 0.3 * normal(rng);
    c.batch.advantages[i] = normal(rng);
    c.batch.returns[i] = values(0, i) + normal(rng);
    c.batch.old_values[i] = values(0, i) + 0.4 * normal(rng);  // some beyond the 0.2 clip
  }
  return c;
}

TEST(PpoClipLoss, GradientsMatchCentralDifferencesWithEveryTerm) {
  for (const bool clip_v : {true, false})
    for (const bool norm : {true, false}) {
      LossCase c = MakeLossCase(11);
      PpoLossOptions o;
      o.clip_value_loss = clip_v;
      o.normalize_advantages = norm;
      o.ent_coef = 0.05;  // large enough that a wrong entropy gradient would show
      Eigen::VectorXd ga, gc;
      const PpoLoss loss = PpoClipLoss(c.actor, c.critic, c.batch, o, &ga, &gc);
      ASSERT_GT(loss.clip_fraction, 0.1) << "the case must exercise the clipped branch";
      ASSERT_LT(loss.clip_fraction, 0.9);
      auto f_actor = [&](const Eigen::VectorXd& p) {
        Mlp a = c.actor;
        a.set_params(p);
        return PpoClipLoss(a, c.critic, c.batch, o, nullptr, nullptr).total;
      };
      auto f_critic = [&](const Eigen::VectorXd& p) {
        Mlp v = c.critic;
        v.set_params(p);
        return PpoClipLoss(c.actor, v, c.batch, o, nullptr, nullptr).total;
      };
      EXPECT_LT(RelativeError(ga, CentralDifferences(f_actor, c.actor.params(), kStep)),
                kGradientTolerance)
          << "clip_v " << clip_v << " norm " << norm;
      EXPECT_LT(RelativeError(gc, CentralDifferences(f_critic, c.critic.params(), kStep)),
                kGradientTolerance)
          << "clip_v " << clip_v << " norm " << norm;
    }
}

TEST(PpoClipLoss, TermsEqualTheirDefinitionsAtRatioOne) {
  // old_logp = current log-probabilities: r = 1, so the surrogate is -mean(A_hat) = 0 after
  // normalization, KL 0, clip fraction 0, and the value loss 0.5 mean (V - R)^2 (the clipped
  // value equals V when old values are the current ones).
  LossCase c = MakeLossCase(5);
  const Eigen::MatrixXd logits = c.actor.Evaluate(c.batch.obs);
  const Eigen::MatrixXd values = c.critic.Evaluate(c.batch.obs);
  double entropy = 0.0, value = 0.0;
  const int B = static_cast<int>(c.batch.obs.cols());
  for (int i = 0; i < B; ++i) {
    const Eigen::VectorXd z = logits.col(i);
    const double lse = z.maxCoeff() + std::log((z.array() - z.maxCoeff()).exp().sum());
    const Eigen::ArrayXd logp = z.array() - lse;
    c.batch.old_logp[i] = logp[c.batch.actions[i]];
    c.batch.old_values[i] = values(0, i);
    entropy -= (logp.exp() * logp).sum() / B;
    value += 0.5 * std::pow(values(0, i) - c.batch.returns[i], 2) / B;
  }
  const PpoLoss loss = PpoClipLoss(c.actor, c.critic, c.batch, PpoLossOptions{}, nullptr, nullptr);
  EXPECT_NEAR(loss.policy, 0.0, 1e-14);
  EXPECT_NEAR(loss.approx_kl, 0.0, 1e-15);
  EXPECT_EQ(loss.clip_fraction, 0.0);
  EXPECT_NEAR(loss.entropy, entropy, 1e-14);
  EXPECT_NEAR(loss.value, value, 1e-13);
  EXPECT_NEAR(loss.total, -0.01 * entropy + 0.5 * value, 1e-13);
}

TEST(Gae, MatchesAHandComputedTrajectoryWithATruncationAndATermination) {
  // t:          0     1     2 (truncated)  3     4 (terminated)
  const Eigen::VectorXd r = (Eigen::VectorXd(5) << 1.0, 0.5, 2.0, -1.0, 3.0).finished();
  const Eigen::VectorXd v = (Eigen::VectorXd(5) << 0.2, 0.4, 0.1, 0.3, 0.5).finished();
  const Eigen::VectorXd nv = (Eigen::VectorXd(5) << 0.4, 0.1, 0.7, 0.5, 9.0).finished();
  const Eigen::VectorXd term = (Eigen::VectorXd(5) << 0, 0, 0, 0, 1).finished();
  const Eigen::VectorXi trunc = (Eigen::VectorXi(5) << 0, 0, 1, 0, 0).finished();
  const double g = 0.9, l = 0.8;
  // By hand: deltas, then the recursion cut after t = 2 (truncation) and at t = 4 (terminal:
  // no bootstrap, V(s'_4) = 9 is ignored).
  const double d0 = 1.0 + g * 0.4 - 0.2, d1 = 0.5 + g * 0.1 - 0.4, d2 = 2.0 + g * 0.7 - 0.1;
  const double d3 = -1.0 + g * 0.5 - 0.3, d4 = 3.0 - 0.5;
  const double a4 = d4, a3 = d3 + g * l * a4, a2 = d2, a1 = d1 + g * l * a2, a0 = d0 + g * l * a1;
  const Advantages out = GeneralizedAdvantages(r, v, nv, term, trunc, g, l);
  const Eigen::VectorXd expected = (Eigen::VectorXd(5) << a0, a1, a2, a3, a4).finished();
  EXPECT_LT((out.advantages - expected).norm(), 1e-15);
  EXPECT_LT((out.returns - (expected + v)).norm(), 1e-15);
  // The end of the segment bootstraps through delta only (A_{T-1} = delta_{T-1}).
  const Advantages cut = GeneralizedAdvantages(r.head(2), v.head(2), nv.head(2), term.head(2),
                                               trunc.head(2), g, l);
  EXPECT_DOUBLE_EQ(cut.advantages[1], d1);
  EXPECT_THROW(GeneralizedAdvantages(r, v.head(4), nv, term, trunc, g, l), Error);
  EXPECT_THROW(GeneralizedAdvantages(r, v, nv, term, trunc, 1.5, l), Error);
}

TEST(Adam, TwoStepsEqualTheClosedForm) {
  Adam::Options o;
  o.learning_rate = 0.1;
  o.beta1 = 0.9;
  o.beta2 = 0.99;
  o.eps = 1e-3;
  Adam adam(2, o);
  Eigen::VectorXd p = (Eigen::VectorXd(2) << 1.0, -2.0).finished();
  const Eigen::VectorXd g1 = (Eigen::VectorXd(2) << 0.5, -3.0).finished();
  const Eigen::VectorXd g2 = (Eigen::VectorXd(2) << -1.0, 2.0).finished();
  adam.Step(p, g1);
  adam.Step(p, g2);
  for (int i = 0; i < 2; ++i) {
    const double m1 = 0.1 * g1[i], v1 = 0.01 * g1[i] * g1[i];
    double q = (i == 0 ? 1.0 : -2.0) - 0.1 * (m1 / 0.1) / (std::sqrt(v1 / 0.01) + 1e-3);
    const double m2 = 0.9 * m1 + 0.1 * g2[i], v2 = 0.99 * v1 + 0.01 * g2[i] * g2[i];
    q -= 0.1 * (m2 / (1.0 - 0.81)) / (std::sqrt(v2 / (1.0 - 0.9801)) + 1e-3);
    EXPECT_NEAR(p[i], q, 1e-15) << i;
  }
  EXPECT_EQ(adam.steps(), 2);
  EXPECT_THROW(Adam(2, Adam::Options{0.0}), Error);
  EXPECT_THROW(adam.Step(p, Eigen::VectorXd::Zero(3)), Error);
}

PpoClip::Options SmallOptions() {
  PpoClip::Options o;
  o.total_timesteps = 4 * 64 * 3;  // 3 iterations
  o.num_steps = 64;
  o.seed = 7;
  return o;
}

TEST(PpoClip, OneSeedFixesTheRunWhateverTheThreadCount) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  PpoClip one(SmallOptions());
  const PpoClip::Summary a = one.Train(*env);
  omp_set_num_threads(2);
  PpoClip two(SmallOptions());
  const PpoClip::Summary b = two.Train(*env);
  omp_set_num_threads(saved);
  ASSERT_EQ(a.iterations.size(), 3u);
  ASSERT_EQ(b.iterations.size(), 3u);
  EXPECT_TRUE(one.actor().params() == two.actor().params());
  EXPECT_TRUE(one.critic().params() == two.critic().params());
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(a.iterations[k].env_steps, 256 * (k + 1));
    EXPECT_EQ(a.iterations[k].approx_kl, b.iterations[k].approx_kl);
    EXPECT_TRUE(std::isfinite(a.iterations[k].explained_variance));
  }
  // The learning rate anneals linearly from 2.5e-4.
  EXPECT_DOUBLE_EQ(a.iterations[0].learning_rate, 2.5e-4);
  EXPECT_DOUBLE_EQ(a.iterations[2].learning_rate, 2.5e-4 / 3.0);
  // Another seed, another run.
  PpoClip::Options o = SmallOptions();
  o.seed = 8;
  PpoClip other(o);
  other.Train(*env);
  EXPECT_FALSE(other.actor().params() == one.actor().params());
}

TEST(PpoClip, EvaluationsAreNotTrainingStepsAndReportTheGreedyPolicyBeside) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  PpoClip::Options o = SmallOptions();
  o.eval_every = 1;
  o.eval_episodes = 3;
  o.eval_report_greedy = true;
  PpoClip trainer(o);
  const PpoClip::Summary s = trainer.Train(*env);
  ASSERT_EQ(s.iterations.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const PpoClipIteration& r = s.iterations[k];
    EXPECT_EQ(r.env_steps, 256 * (k + 1)) << "evaluation steps counted as training steps";
    EXPECT_TRUE(std::isfinite(r.eval_return));
    EXPECT_TRUE(std::isfinite(r.eval_greedy_return));
    EXPECT_GT(r.eval_seconds, 0.0);
  }
  EXPECT_EQ(s.env_steps, 3 * 256);
  EXPECT_EQ(s.evaluations, 3);
  EXPECT_EQ(s.eval_episodes, 3);
  EXPECT_GT(s.eval_seconds, 0.0);
  EXPECT_LE(s.eval_seconds, s.wall_seconds);
  EXPECT_EQ(s.final_eval_greedy_return, s.iterations.back().eval_greedy_return);
  // 3 episodes per evaluation: Gymnasium's criterion (100) does not apply.
  EXPECT_FALSE(s.stays_solved.has_value());
  EXPECT_FALSE(s.steps_to_solved.has_value());
  // The evaluation uses clones: the training run is the same as without it.
  PpoClip plain(SmallOptions());
  const PpoClip::Summary p = plain.Train(*env);
  EXPECT_TRUE(plain.actor().params() == trainer.actor().params());
  EXPECT_TRUE(std::isnan(p.iterations[0].eval_greedy_return));
  EXPECT_EQ(p.evaluations, 0);
  EXPECT_EQ(p.eval_episodes, 0);
  // The greedy evaluation equals rl::MonteCarloEvaluate's on the same seeds.
  rl::EvaluationOptions eo;
  eo.episodes = 3;
  eo.seed = o.seed;
  eo.greedy = true;
  EXPECT_EQ(rl::MonteCarloEvaluate(MlpPolicy(trainer.actor()), *env, eo).mean_return,
            s.iterations.back().eval_greedy_return);
}

// CartPole whose copies throw rkhs::Error on their 100th step (an environment's error in a
// rollout, e.g. a Python environment's exception).
class FailingEnv final : public rl::Environment {
 public:
  explicit FailingEnv(std::unique_ptr<rl::Environment> env) : env_(std::move(env)) {}
  const rl::EnvSpec& spec() const override { return env_->spec(); }
  Eigen::VectorXd Reset(std::uint64_t seed) override { return env_->Reset(seed); }
  Eigen::VectorXd Reset() override { return env_->Reset(); }
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override {
    if (++steps_ == 100) throw Error("the environment failed at step 100");
    return env_->StepInto(action, obs);
  }
  Eigen::VectorXd state() const override { return env_->state(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& s) override { env_->SetState(s); }
  Eigen::VectorXd Observation() const override { return env_->Observation(); }
  std::unique_ptr<rl::Environment> Clone() const override {
    return std::make_unique<FailingEnv>(env_->Clone());
  }

 private:
  std::unique_ptr<rl::Environment> env_;
  int steps_ = 0;
};

TEST(PpoClip, AnEnvironmentErrorInTheParallelRolloutsLeavesTrainAsThatError) {
  const FailingEnv env(envs::MakeEnvironment("cartpole", envs::EnvOptions{}));
  const int saved = omp_get_max_threads();
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    PpoClip trainer(SmallOptions());
    try {
      trainer.Train(env);
      ADD_FAILURE() << "Train returned with " << threads << " threads";
    } catch (const Error& e) {
      EXPECT_STREQ(e.what(), "the environment failed at step 100");
    }
  }
  omp_set_num_threads(saved);
}

TEST(PpoClip, InvalidOptionsNameTheField) {
  PpoClip::Options o;
  o.num_minibatches = 3;  // 512 samples do not split into 3
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("num_minibatches = 3"), std::string::npos) << why;
  o = PpoClip::Options{};
  o.clip_coef = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("clip_coef"), std::string::npos) << why;
  o = PpoClip::Options{};
  o.total_timesteps = 100;
  EXPECT_THROW(PpoClip{o}, Error);
}

TEST(PpoClip, AWarmStartActsWithTheInitialActorAndAFreshCritic) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  PpoClip first(SmallOptions());
  first.Train(*env);
  const MlpPolicy initial(first.actor());
  // A step of 1e-300 leaves every output as it is: the actor is the initial one, the critic the
  // one a cold start initializes (the warm start does not touch the network seed's stream).
  PpoClip::Options tiny = SmallOptions();
  tiny.learning_rate = 1e-300;
  PpoClip warm(tiny), cold(tiny);
  warm.Train(*env, &initial);
  cold.Train(*env);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0.0, 0.5);
  const Eigen::MatrixXd states = Eigen::MatrixXd::NullaryExpr(4, 200, [&] { return normal(rng); });
  EXPECT_TRUE(warm.actor().Evaluate(states) == first.actor().Evaluate(states));
  EXPECT_FALSE(cold.actor().Evaluate(states) == first.actor().Evaluate(states));
  EXPECT_TRUE(warm.critic().Evaluate(states) == cold.critic().Evaluate(states));
  // What does not fit, a second initial policy and a resumed run are refused.
  PpoClip::Options wide = SmallOptions();
  wide.hidden_width = 32;
  try {
    PpoClip(wide).Train(*env, &initial);
    ADD_FAILURE() << "a 64-wide actor warm-started a 32-wide run";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "initial policy: layer sizes [4, 64, 64, 2]; environment 'cartpole' (4 "
                 "observations, 2 actions) with hidden_width = 32, hidden_layers = 2 gives [4, "
                 "32, 32, 2]");
  }
  PpoClip::Options from_file = SmallOptions();
  from_file.initial_policy = "clip.bin";
  EXPECT_THROW(PpoClip(from_file).Train(*env, &initial), Error);
  PpoClip resumed(SmallOptions());
  resumed.ResumeFrom("state", "a checkpoint");
  try {
    resumed.Train(*env, &initial);
    ADD_FAILURE() << "a resumed run warm-started";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not with a resumed run"), std::string::npos) << e.what();
  }
}

}  // namespace ppo_clip_test
}  // namespace rkhs::search
