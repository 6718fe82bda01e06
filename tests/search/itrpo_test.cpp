// iTRPO's deep update (rkhs/search/itrpo.hpp) against independent references: the shaped
// critic target written out by hand on a two-state case; the actor's loss against its closed
// form alpha KL(pi || pi*) - alpha log Z and its minimizer pi* ∝ pi_beta e^{Q/alpha}; the
// gradients against central differences; and the equivalence: with one-hot features (the
// networks are tables) and exact expectations (every (s, a, s') of a Garnet weighted by its
// transition probability) the deep update's iteration, its losses minimized, is the tabular
// modified BRAC-VI iteration of rkhs/search/implicit_trust_vi.hpp step for step, and its limit
// Corollary 2's soft-optimal policy. Plus the trainer: one seed fixes a run whatever the
// thread count, options name their field.
#include "rkhs/search/itrpo.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <limits>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/implicit_trust_vi.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::search {
namespace itrpo_test {

constexpr double kNoClip = -std::numeric_limits<double>::infinity();

TEST(ItrpoTargets, TheShapedTargetByHandOnTwoStates) {
  // Transition s0 --a=1--> s1 with r = 1. pi(.|s0) = (1/4, 3/4), pi_beta(.|s0) = (1/2, 1/2);
  // pi(.|s1) = (1/2, 1/2), pi_beta(.|s1) = (4/5, 1/5); Qbar(s1, .) = (2, 1).
  ItrpoBatch b;
  b.actions = Eigen::VectorXi::Constant(1, 1);
  b.rewards = Eigen::VectorXd::Constant(1, 1.0);
  b.terminated = Eigen::VectorXd::Zero(1);
  const Eigen::MatrixXd actor = (Eigen::MatrixXd(2, 1) << 0.0, std::log(3.0)).finished();
  const Eigen::MatrixXd beta = (Eigen::MatrixXd(2, 1) << 0.3, 0.3).finished();  // any shift
  const Eigen::MatrixXd next_actor = (Eigen::MatrixXd(2, 1) << -1.0, -1.0).finished();
  const Eigen::MatrixXd next_beta = (Eigen::MatrixXd(2, 1) << std::log(4.0), 0.0).finished();
  const Eigen::MatrixXd next_q = (Eigen::MatrixXd(2, 1) << 2.0, 1.0).finished();
  ItrpoCoefficients c;
  c.alpha = 0.5;
  c.tau = 0.4;
  c.gamma = 0.9;
  c.log_ratio_clip = -10.0;
  // y = r + tau alpha log(pi(a|s) / pi_beta(a|s))
  //       + gamma sum_a' pi(a'|s') (Qbar(s', a') - alpha log(pi(a'|s') / pi_beta(a'|s'))).
  const double shaping = 0.4 * 0.5 * std::log(0.75 / 0.5);
  const double v_next =
      0.5 * (2.0 - 0.5 * std::log(0.5 / 0.8)) + 0.5 * (1.0 - 0.5 * std::log(0.5 / 0.2));
  const double by_hand = 1.0 + shaping + 0.9 * v_next;
  // The same in Corollary 2's terms: the next-state value is <pi, Qbar> - alpha KL(pi || pi_beta)
  // = <pi, Qbar + alpha log pi_beta> + alpha H(pi), the h-value form with lambda = alpha at tau =
  // 0.
  const double kl = 0.5 * std::log(0.5 / 0.8) + 0.5 * std::log(0.5 / 0.2);
  EXPECT_NEAR(v_next, 1.5 - 0.5 * kl, 1e-15);
  Eigen::VectorXd y = ItrpoCriticTargets(b, actor, beta, next_actor, next_beta, next_q, c);
  // Sums of a few terms of size <= 2: round-off of a few ulps.
  EXPECT_NEAR(y[0], by_hand, 1e-14);
  // A terminal s' keeps r and the shaping only.
  b.terminated[0] = 1.0;
  y = ItrpoCriticTargets(b, actor, beta, next_actor, next_beta, next_q, c);
  EXPECT_NEAR(y[0], 1.0 + shaping, 1e-15);
  // tau = 0 (BRAC): no shaping; tau = 1: the whole alpha log-ratio.
  b.terminated[0] = 0.0;
  c.tau = 0.0;
  y = ItrpoCriticTargets(b, actor, beta, next_actor, next_beta, next_q, c);
  EXPECT_NEAR(y[0], 1.0 + 0.9 * v_next, 1e-14);
  // The clip: pi(a|s) = e^-20 / (1 + e^-20) against pi_beta = 1/2: the log-ratio, about -19.3,
  // is raised to l_clip = -10, so the shaping is tau alpha (-10).
  c.tau = 0.4;
  const Eigen::MatrixXd tiny = (Eigen::MatrixXd(2, 1) << 0.0, -20.0).finished();
  y = ItrpoCriticTargets(b, tiny, beta, next_actor, next_beta, next_q, c);
  EXPECT_NEAR(y[0], 1.0 + 0.4 * 0.5 * -10.0 + 0.9 * v_next, 1e-14);
  c.log_ratio_clip = kNoClip;
  y = ItrpoCriticTargets(b, tiny, beta, next_actor, next_beta, next_q, c);
  const double log_ratio = -20.0 - std::log1p(std::exp(-20.0)) - std::log(0.5);
  EXPECT_NEAR(y[0], 1.0 + 0.4 * 0.5 * log_ratio + 0.9 * v_next, 1e-13);
  // Sizes are checked.
  EXPECT_THROW(
      ItrpoCriticTargets(b, actor, beta, next_actor, next_beta, Eigen::MatrixXd::Zero(3, 1), c),
      Error);
  b.actions[0] = 2;
  EXPECT_THROW(ItrpoCriticTargets(b, actor, beta, next_actor, next_beta, next_q, c), Error);
}

// A table: an Mlp without hidden layers on one-hot inputs, logits(s) = W(:, s) + b.
Mlp Table(const Eigen::MatrixXd& values /* A x S */) {
  Mlp net({static_cast<int>(values.cols()), static_cast<int>(values.rows())});
  Eigen::VectorXd p = Eigen::VectorXd::Zero(net.num_params());
  p.head(values.size()) = Eigen::Map<const Eigen::VectorXd>(values.data(), values.size());
  net.set_params(p);
  return net;
}

TEST(ItrpoActor, TheLossIsAlphaKlToTheClosedFormAndItsMinimizerIsTheClosedForm) {
  auto rng = base::MakeGenerator(11);
  const int A = 4, N = 5;
  const Eigen::MatrixXd q = 3.0 * StandardNormals(A, N, rng);
  const Eigen::MatrixXd beta_logits = StandardNormals(A, N, rng);
  const Eigen::MatrixXd logits = StandardNormals(A, N, rng);
  const double alpha = 0.7;
  const Eigen::MatrixXd star = ItrpoActorOptimum(q, beta_logits, alpha);
  // pi* ∝ pi_beta e^{Q/alpha} written out.
  for (int i = 0; i < N; ++i) {
    Eigen::ArrayXd u = beta_logits.col(i).array().exp() * (q.col(i).array() / alpha).exp();
    u /= u.sum();
    EXPECT_LE((u - star.col(i).array()).abs().maxCoeff(), 1e-14);
  }
  // L_pi = sum_i w_i [alpha KL(pi || pi*) - alpha log sum_a pi_beta e^{Q/alpha}] for any pi.
  const Mlp actor = Table(logits);
  const Eigen::MatrixXd obs = Eigen::MatrixXd::Identity(N, N);
  const Eigen::VectorXd w = Eigen::VectorXd::Constant(N, 1.0 / N);
  const double loss = ItrpoActorLoss(actor, obs, q, beta_logits, w, alpha, nullptr);
  double expect = 0.0, minimum = 0.0;
  for (int i = 0; i < N; ++i) {
    Eigen::ArrayXd p = logits.col(i).array().exp();
    p /= p.sum();
    Eigen::ArrayXd b = beta_logits.col(i).array().exp();
    b /= b.sum();
    const double kl = (p * (p.log() - star.col(i).array().log())).sum();
    const double log_z = std::log((b * (q.col(i).array() / alpha).exp()).sum());
    expect += w[i] * (alpha * kl - alpha * log_z);
    minimum -= w[i] * alpha * log_z;
  }
  // Terms of size ~10 (|Q| ~ 3, Q / alpha ~ 4 in the log): round-off ~1e-14.
  EXPECT_NEAR(loss, expect, 1e-12);
  // At the closed form the loss is the minimum -alpha sum_i w_i log Z_i (KL = 0), below every
  // other table tried.
  const Mlp at_star = Table(star.array().log().matrix());
  const double min_loss = ItrpoActorLoss(at_star, obs, q, beta_logits, w, alpha, nullptr);
  EXPECT_NEAR(min_loss, minimum, 1e-12);
  for (int t = 0; t < 20; ++t) {
    const Mlp other = Table(star.array().log().matrix() + 0.3 * StandardNormals(A, N, rng));
    EXPECT_GT(ItrpoActorLoss(other, obs, q, beta_logits, w, alpha, nullptr), min_loss);
  }
  // The gradient vanishes there (to round-off of the log of the closed form).
  Eigen::VectorXd g;
  ItrpoActorLoss(at_star, obs, q, beta_logits, w, alpha, &g);
  EXPECT_LE(g.cwiseAbs().maxCoeff(), 1e-14);
}

TEST(ItrpoActor, LossGradientsMatchCentralDifferencesOnAnMlp) {
  auto rng = base::MakeGenerator(4);
  Mlp actor({3, 5, 4});
  Mlp critic({3, 5, 4});
  std::mt19937_64 init(7);
  actor.Initialize(std::sqrt(2.0), 1.0, init);
  critic.Initialize(std::sqrt(2.0), 1.0, init);
  const int N = 6;
  const Eigen::MatrixXd obs = StandardNormals(3, N, rng);
  const Eigen::MatrixXd q = StandardNormals(4, N, rng);
  const Eigen::MatrixXd beta = StandardNormals(4, N, rng);
  Eigen::VectorXd w = StandardNormals(N, 1, rng).cwiseAbs();
  w /= w.sum();
  Eigen::VectorXi actions(N);
  for (int i = 0; i < N; ++i) actions[i] = i % 4;
  const Eigen::VectorXd y = StandardNormals(N, 1, rng);
  Eigen::VectorXd ga, gc;
  ItrpoActorLoss(actor, obs, q, beta, w, 0.3, &ga);
  ItrpoCriticLoss(critic, obs, actions, y, w, &gc);
  // Central differences with h = 1e-5 on smooth losses of size ~1: truncation h^2 ~ 1e-10 and
  // cancellation 1e-16 / h ~ 1e-11, so 1e-8 absolute leaves a margin of ~100.
  const double h = 1e-5;
  for (Eigen::Index j = 0; j < actor.num_params(); ++j) {
    Mlp p = actor, m = actor;
    p.mutable_params()[j] += h;
    m.mutable_params()[j] -= h;
    const double fd = (ItrpoActorLoss(p, obs, q, beta, w, 0.3, nullptr) -
                       ItrpoActorLoss(m, obs, q, beta, w, 0.3, nullptr)) /
                      (2 * h);
    EXPECT_NEAR(ga[j], fd, 1e-8) << "actor parameter " << j;
  }
  for (Eigen::Index j = 0; j < critic.num_params(); ++j) {
    Mlp p = critic, m = critic;
    p.mutable_params()[j] += h;
    m.mutable_params()[j] -= h;
    const double fd = (ItrpoCriticLoss(p, obs, actions, y, w, nullptr) -
                       ItrpoCriticLoss(m, obs, actions, y, w, nullptr)) /
                      (2 * h);
    EXPECT_NEAR(gc[j], fd, 1e-8) << "critic parameter " << j;
  }
}

// ---- the equivalence with the tabular iteration ------------------------------------------

// The deep update's exact iteration on tables: the actor's loss on every state (weights 1/S)
// and the critic's on every (s, a, s') with P(s'|s, a) > 0 (weights P(s'|s, a) / (S A)),
// minimized by gradient descent on W (the biases, redundant for a table, stay 0).
struct TabularDeep {
  tabular::TabularMdp mdp;
  Mlp actor, critic, target, behaviour;
  Eigen::MatrixXd states;  // S x S one-hot
  ItrpoBatch all;          // every (s, a, s')
  ItrpoCoefficients c;
  double actor_gradient_norm = 0.0;  // the last actor fit's final |grad|_inf

  TabularDeep(const tabular::TabularMdp& m, const Eigen::MatrixXd& beta /* S x A */,
              const Eigen::MatrixXd& q0 /* S x A */, double alpha, double tau)
      : mdp(m),
        actor(Table(Eigen::MatrixXd::Zero(m.num_actions, m.num_states))),
        critic(Table(q0.transpose())),
        target(critic),
        behaviour(Table(beta.array().log().matrix().transpose())),
        states(Eigen::MatrixXd::Identity(m.num_states, m.num_states)) {
    c.alpha = alpha;
    c.tau = tau;
    c.gamma = m.gamma;
    c.log_ratio_clip = kNoClip;
    const int S = m.num_states, A = m.num_actions;
    const Eigen::MatrixXd r = m.Rewards();
    std::vector<int> s_of, a_of, next_of;
    std::vector<double> p_of;
    for (int s = 0; s < S; ++s)
      for (int a = 0; a < A; ++a)
        for (tabular::TabularMdp::SparseMatrix::InnerIterator it(m.transitions, m.Row(s, a)); it;
             ++it) {
          s_of.push_back(s);
          a_of.push_back(a);
          next_of.push_back(static_cast<int>(it.col()));
          p_of.push_back(it.value());
        }
    const Eigen::Index n = static_cast<Eigen::Index>(s_of.size());
    all.obs = Eigen::MatrixXd::Zero(S, n);
    all.next_obs = Eigen::MatrixXd::Zero(S, n);
    all.actions.resize(n);
    all.rewards.resize(n);
    all.terminated = Eigen::VectorXd::Zero(n);
    all.weights.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      all.obs(s_of[i], i) = 1.0;
      all.next_obs(next_of[i], i) = 1.0;
      all.actions[i] = a_of[i];
      all.rewards[i] = r(s_of[i], a_of[i]);
      all.weights[i] = p_of[i] / (static_cast<double>(S) * A);
    }
  }

  static void StepW(Mlp& net, const Eigen::VectorXd& grad, double lr) {
    const Eigen::Index nw = static_cast<Eigen::Index>(net.input_dim()) * net.output_dim();
    net.mutable_params().head(nw) -= lr * grad.head(nw);
  }

  // pi_{k+1}: the actor's loss against Q = the critic, to |grad|_inf <= 1e-15. Per state the
  // loss is alpha w KL(pi || pi*), its gradient in the logits w pi (g - <pi, g>), so the step
  // preconditioned by 1 / (alpha w pi) (the inverse of the softmax Fisher's diagonal part) moves
  // the logits to log pi* + const in one step; a few more check it stays (round-off).
  void FitActor() {
    const Eigen::MatrixXd q = critic.Evaluate(states);
    const Eigen::MatrixXd beta_logits = behaviour.Evaluate(states);
    const double w = 1.0 / mdp.num_states;
    const Eigen::VectorXd weights = Eigen::VectorXd::Constant(mdp.num_states, w);
    const Eigen::Index nw = static_cast<Eigen::Index>(mdp.num_states) * mdp.num_actions;
    Eigen::VectorXd g;
    for (int t = 0; t < 5; ++t) {
      ItrpoActorLoss(actor, states, q, beta_logits, weights, c.alpha, &g);
      actor_gradient_norm = g.head(nw).cwiseAbs().maxCoeff();
      // W's entry (a, s) sits at a + A s (column-major A x S), as pi's (a, s) in logits.
      const Eigen::MatrixXd pi = RowSoftmax(actor.Evaluate(states).transpose()).transpose();
      const Eigen::Map<const Eigen::VectorXd> p(pi.data(), nw);
      actor.mutable_params().head(nw).array() -= g.head(nw).array() / (c.alpha * w * p.array());
    }
  }

  // Q_{k+1}: the critic's loss against the targets of pi_{k+1}, pi_beta and Qbar = Q_k. Its
  // Hessian in W is diagonal, w(s, a) = sum_s' weights = 1 / (S A), so the step S A is Newton's
  // and lands on the minimizer; a second step checks it stays (round-off).
  void FitCritic() {
    const Eigen::VectorXd y = Targets();
    const double lr = static_cast<double>(mdp.num_states) * mdp.num_actions;
    Eigen::VectorXd g;
    for (int t = 0; t < 2; ++t) {
      ItrpoCriticLoss(critic, all.obs, all.actions, y, all.weights, &g);
      StepW(critic, g, lr);
    }
  }

  Eigen::VectorXd Targets() const {
    return ItrpoCriticTargets(all, actor.Evaluate(all.obs), behaviour.Evaluate(all.obs),
                              actor.Evaluate(all.next_obs), behaviour.Evaluate(all.next_obs),
                              target.Evaluate(all.next_obs), c);
  }

  void Iterate() {
    FitActor();
    FitCritic();
    target = critic;  // the target network is Q_k during the next iteration (kappa = 1)
  }

  Eigen::MatrixXd Policy() const {  // S x A
    Eigen::MatrixXd logits = actor.Evaluate(states).transpose();
    return RowSoftmax(logits);
  }
  Eigen::MatrixXd Q() const { return critic.Evaluate(states).transpose(); }
};

struct Instance {
  tabular::TabularMdp mdp;
  Eigen::MatrixXd beta, q0, pi0;
};

Instance MakeInstance(std::uint64_t seed, double gamma) {
  Instance in{tabular::Garnet(6, 3, 3, seed, gamma), {}, {}, {}};
  auto rng = base::MakeGenerator(seed + 100);
  in.beta = RowSoftmax(StandardNormals(6, 3, rng));
  in.q0 = 2.0 * StandardNormals(6, 3, rng);
  in.pi0 = RowSoftmax(StandardNormals(6, 3, rng));
  return in;
}

TEST(ItrpoEquivalence, TheDeepIterationOnTablesIsTheTabularBracViIteration) {
  for (std::uint64_t seed : {0, 1}) {
    for (double tau : {0.0, 0.3, 0.9}) {
      const Instance in = MakeInstance(seed, 0.9);
      const double alpha = 0.7;
      const int K = 6;
      const ViSequence brac =
          BracVi(in.mdp, in.mdp.Rewards(), in.beta, alpha, tau, in.q0, in.pi0, K);
      TabularDeep deep(in.mdp, in.beta, in.q0, alpha, tau);
      for (int k = 1; k <= K; ++k) {
        deep.Iterate();
        // After the actor's fit |grad|_inf <= 1e-15, i.e. logits within ~1e-15 / (alpha w
        // pi_min) ~ 1e-12 of the closed form (pi_min >= ~1e-3 here); the critic's Newton step
        // is exact up to round-off of |Q| <= ~30. Errors propagate through Q_{k+1}'s
        // dependence on pi_{k+1} (Lipschitz ~|Q| + alpha |log pi| ~ 30) over K = 6 steps:
        // 1e-12 bounds that; the worst gap seen is 7e-15.
        EXPECT_LE(deep.actor_gradient_norm, 1e-15) << "seed " << seed << " tau " << tau;
        EXPECT_LE((deep.Policy() - brac.policies[k]).cwiseAbs().maxCoeff(), 1e-12)
            << "seed " << seed << " tau " << tau << " k " << k;
        EXPECT_LE((deep.Q() - brac.q[k]).cwiseAbs().maxCoeff(), 1e-12)
            << "seed " << seed << " tau " << tau << " k " << k;
      }
    }
  }
}

TEST(ItrpoEquivalence, TheDeepIterationTendsToCorollary2sSoftOptimalPolicy) {
  // gamma = 0.5 and tau = 0.3: the iteration contracts at max(gamma, tau) = 0.5 (Lemma 3), so 60
  // iterations leave ~0.5^60 ~ 1e-18 of the initial error; what remains is the fits' round-off
  // (~1e-14 per iteration, contracted likewise) and the soft solver's tolerance 1e-12.
  const Instance in = MakeInstance(3, 0.5);
  const double alpha = 0.6, tau = 0.3;
  const SoftOptimum limit = ImplicitTrustViLimit(in.mdp, in.mdp.Rewards(), in.beta, alpha, tau);
  TabularDeep deep(in.mdp, in.beta, in.q0, alpha, tau);
  for (int k = 0; k < 60; ++k) deep.Iterate();
  EXPECT_LE((deep.Policy() - limit.policy).cwiseAbs().maxCoeff(), 1e-9);
}

// ---- the trainer --------------------------------------------------------------------------

Itrpo::Options SmallOptions() {
  Itrpo::Options o;
  o.num_envs = 2;
  o.num_steps = 64;
  o.total_timesteps = 3 * 128;
  o.learning_starts = 128;
  o.minibatch_size = 32;
  o.updates_per_iteration = 8;
  o.buffer_capacity = 256;
  o.seed = 5;
  return o;
}

TEST(Itrpo, OneSeedFixesTheRunWhateverTheThreadCount) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  Itrpo one(SmallOptions());
  const Itrpo::Summary a = one.Train(*env);
  omp_set_num_threads(2);
  Itrpo two(SmallOptions());
  const Itrpo::Summary b = two.Train(*env);
  omp_set_num_threads(saved);
  ASSERT_EQ(a.iterations.size(), 3u);
  EXPECT_EQ(a.status, rl::TrainingStatus::kCompleted);
  EXPECT_EQ(a.updates, 24);
  EXPECT_TRUE(one.actor().params() == two.actor().params());
  EXPECT_TRUE(one.critic().params() == two.critic().params());
  for (int k = 0; k < 3; ++k) {
    const ItrpoIteration& r = a.iterations[k];
    EXPECT_EQ(r.env_steps, 128 * (k + 1));
    EXPECT_EQ(r.buffer_size, std::min<std::int64_t>(256, 128 * (k + 1)));
    EXPECT_EQ(r.updates, 8);
    EXPECT_EQ(r.critic_loss, b.iterations[k].critic_loss);
    EXPECT_TRUE(std::isfinite(r.actor_loss) && std::isfinite(r.q_mean));
    // pi_beta = pi_k (behaviour_lag 1): the KL of the updated actor to it is small and >= 0.
    EXPECT_GE(r.kl_behaviour, 0.0);
    EXPECT_LE(r.entropy, std::log(2.0) + 1e-12);
  }
  Itrpo::Options o = SmallOptions();
  o.seed = 8;
  Itrpo other(o);
  other.Train(*env);
  EXPECT_FALSE(other.actor().params() == one.actor().params());
}

TEST(Itrpo, DefaultOptionsAreValidAndBadOnesNameTheField) {
  const Itrpo::Options o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  EXPECT_EQ(o.batch_size(), 128);
  Itrpo::Options bad;
  bad.tau = 1.5;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("tau"), std::string::npos) << why;
  bad = Itrpo::Options{};
  bad.alpha = 0.0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("alpha"), std::string::npos) << why;
  bad = Itrpo::Options{};
  bad.buffer_capacity = 16;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("buffer_capacity"), std::string::npos) << why;
  EXPECT_THROW(Itrpo{bad}, Error);
}

// ---- offline ------------------------------------------------------------------------------

// Maximum likelihood over all logits is the empirical action frequencies at each distinct
// state (the MLE of a categorical); the MLP, free enough to separate three states, reaches it.
TEST(ItrpoBehaviourFit, TheMaximumLikelihoodFitIsTheEmpiricalActionFrequencies) {
  const Eigen::MatrixXd states{{-1.0, 0.0, 1.0}, {0.5, -0.5, 0.0}};  // 2 x 3 distinct states
  const Eigen::MatrixXd freq{{0.7, 0.2, 0.1}, {0.25, 0.25, 0.5}, {0.05, 0.9, 0.05}};  // s x a
  const int per_state = 20;
  Eigen::MatrixXd obs(2, 3 * per_state);
  Eigen::VectorXi actions(3 * per_state);
  for (int s = 0; s < 3; ++s)
    for (int j = 0, a = 0, filled = 0; j < per_state; ++j) {
      while (filled >= std::lround(freq.row(s).head(a + 1).sum() * per_state)) ++a;
      obs.col(s * per_state + j) = states.col(s);
      actions[s * per_state + j] = a;
      ++filled;
    }
  double min_nll = 0.0;  // sum_s (1/3) H(freq_s): the NLL of the frequencies themselves
  for (int s = 0; s < 3; ++s)
    for (int a = 0; a < 3; ++a) min_nll -= freq(s, a) * std::log(freq(s, a)) / 3.0;
  std::mt19937_64 init(1), rng(2);
  const BehaviourFit fit =
      FitBehaviourPolicy(Mlp::Sizes(2, 16, 2, 3), obs, actions, 20000, 1e-3, 60, init, rng);
  const Eigen::MatrixXd logits = fit.policy.Evaluate(states);
  for (int s = 0; s < 3; ++s) {
    const Eigen::ArrayXd z = logits.col(s).array() - logits.col(s).maxCoeff();
    const Eigen::ArrayXd p = z.exp() / z.exp().sum();
    // Minibatches of 60 drawn with replacement keep Adam at 1e-3 jittering about the optimum:
    // measured 8.7e-3 at most over the nine probabilities (6,000 steps were not yet enough:
    // 2.2e-2), so 2e-2 is about twice the jitter.
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(p[a], freq(s, a), 2e-2) << "state " << s;
  }
  EXPECT_GE(fit.mean_nll, min_nll - 1e-12);  // the frequencies minimize it
  EXPECT_NEAR(fit.mean_nll, min_nll, 2e-3);  // measured 3.3e-4 above it
  std::mt19937_64 i2(1), r2(2);
  EXPECT_THROW(FitBehaviourPolicy(Mlp::Sizes(2, 16, 2, 2), obs, actions, 10, 1e-2, 8, i2, r2),
               Error);  // action 2 of 2
}

// A data set of random-policy CartPole episodes written as the transitions CSV that
// `rkhs irl demos` writes (done = termination only).
std::string WriteRandomCartPoleData(const testing::TempDir& dir, int episodes) {
  auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  std::mt19937_64 rng(11);
  std::vector<Eigen::VectorXd> s, ns;
  std::vector<int> a;
  std::vector<double> r, done;
  for (int e = 0; e < episodes; ++e) {
    Eigen::VectorXd obs = env->Reset(100 + e);
    for (;;) {
      const int action = static_cast<int>(rng() % 2);
      const rl::StepResult step = rl::StepAllocating(*env, action);
      s.push_back(obs);
      ns.push_back(step.obs);
      a.push_back(action);
      r.push_back(step.reward);
      done.push_back(step.terminated ? 1.0 : 0.0);
      obs = step.obs;
      if (step.terminated || step.truncated) break;
    }
  }
  base::Transitions t;
  const Eigen::Index n = static_cast<Eigen::Index>(a.size());
  t.states.resize(n, 4);
  t.next_states.resize(n, 4);
  t.actions.resize(n);
  t.rewards.resize(n);
  t.done.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    t.states.row(i) = s[i].transpose();
    t.next_states.row(i) = ns[i].transpose();
    t.actions[i] = a[i];
    t.rewards[i] = r[i];
    t.done[i] = done[i];
  }
  t.num_actions = 2;
  const std::string path = dir.File("data.csv");
  base::WriteTransitionsCsv(path, t);
  return path;
}

TEST(Itrpo, OfflineTrainsOnTheDataSetAloneWithAFixedFittedBehaviour) {
  testing::TempDir dir("itrpo_offline");
  const std::string data = WriteRandomCartPoleData(dir, 20);
  const base::Transitions t = base::ReadTransitionsCsv(data);
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  Itrpo::Options o = SmallOptions();
  o.offline_dataset = data;
  o.offline_updates = 30;
  o.updates_per_iteration = 10;
  o.behaviour_fit_steps = 200;
  o.eval_every = 3;
  o.eval_episodes = 5;
  Itrpo a(o);
  const Itrpo::Summary sa = a.Train(*env);
  ASSERT_EQ(sa.status, rl::TrainingStatus::kCompleted) << sa.message;
  ASSERT_EQ(sa.iterations.size(), 3u);
  EXPECT_EQ(sa.env_steps, 0);  // nothing collected while training
  EXPECT_EQ(sa.updates, 30);
  EXPECT_EQ(sa.dataset_transitions, t.size());
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(sa.iterations[k].env_steps, 0);
    EXPECT_EQ(sa.iterations[k].gradient_steps, 10 * (k + 1));
    EXPECT_EQ(sa.iterations[k].buffer_size, t.size());  // the whole data set, from the start
    EXPECT_EQ(sa.iterations[k].episodes, 0);
  }
  EXPECT_TRUE(std::isfinite(sa.iterations[2].eval_return));
  EXPECT_TRUE(std::isfinite(sa.behaviour_eval_return));
  // pi_beta is the MLE fit of the data: uniform random actions, so its NLL is near log 2 (and,
  // the data's own frequencies being near 1/2 everywhere, not far below it).
  EXPECT_NEAR(sa.behaviour_nll, std::log(2.0), 0.03);
  // The same fit as FitBehaviourPolicy on the same streams.
  std::mt19937_64 fit_init(base::StreamSeed(o.seed, base::Stream::kNetworkInit, 1));
  std::mt19937_64 fit_rng(base::StreamSeed(o.seed, base::Stream::kMinibatches, 1));
  const BehaviourFit fit =
      FitBehaviourPolicy(Mlp::Sizes(4, o.hidden_width, o.hidden_layers, 2),
                         t.states.transpose(), t.actions, o.behaviour_fit_steps,
                         o.behaviour_learning_rate, o.minibatch_size, fit_init, fit_rng);
  EXPECT_EQ(fit.mean_nll, sa.behaviour_nll);
  // One seed fixes the run.
  Itrpo b(o);
  b.Train(*env);
  EXPECT_TRUE(a.actor().params() == b.actor().params());
  // A data set that does not fit the environment is refused naming the option.
  auto acrobot = envs::MakeEnvironment("acrobot", envs::EnvOptions{});
  Itrpo c(o);
  try {
    c.Train(*acrobot);
    ADD_FAILURE() << "a 4-dimensional data set on acrobot was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("offline_dataset"), std::string::npos) << e.what();
  }
  o.updates_per_iteration = 0;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("offline_updates"), std::string::npos) << why;
}

}  // namespace itrpo_test
}  // namespace rkhs::search
