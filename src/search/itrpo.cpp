// iTRPO (rkhs/search/itrpo.hpp): the critic targets, the actor's and critics' losses with their
// gradients, and the replay-based trainer.
#include "rkhs/search/itrpo.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/search/adam.hpp"

namespace rkhs::search {

namespace {

// Column-wise log-softmax of logits (num_actions x N).
Eigen::MatrixXd LogSoftmaxColumns(const Eigen::Ref<const Eigen::MatrixXd>& z) {
  Eigen::MatrixXd out(z.rows(), z.cols());
  for (Eigen::Index i = 0; i < z.cols(); ++i) {
    const double m = z.col(i).maxCoeff();
    const double lse = m + std::log((z.col(i).array() - m).exp().sum());
    out.col(i) = z.col(i).array() - lse;
  }
  return out;
}

// The losses' weights: `weights` checked, or uniform 1/N when empty.
Eigen::VectorXd Weights(const Eigen::Ref<const Eigen::VectorXd>& weights, Eigen::Index n,
                        const char* who) {
  if (weights.size() == 0) return Eigen::VectorXd::Constant(n, 1.0 / static_cast<double>(n));
  if (weights.size() != n)
    throw Error(std::string(who) + ": weights has " + std::to_string(weights.size()) +
                " entries, the batch " + std::to_string(n));
  if (!weights.allFinite() || (weights.array() < 0.0).any())
    throw Error(std::string(who) + ": weights must be finite and >= 0");
  return weights;
}

void CheckActions(const Eigen::Ref<const Eigen::VectorXi>& actions, int A, const char* who) {
  for (Eigen::Index i = 0; i < actions.size(); ++i)
    if (actions[i] < 0 || actions[i] >= A)
      throw Error(std::string(who) + ": " +
                  FieldValue("actions[" + std::to_string(i) + "]", actions[i]) +
                  ": must be in [0, " + std::to_string(A) + ")");
}

void CheckOutputs(const Eigen::Ref<const Eigen::MatrixXd>& m, Eigen::Index A, Eigen::Index N,
                  const char* what) {
  if (m.rows() != A || m.cols() != N)
    throw Error(std::string("itrpo targets: ") + what + " is " + std::to_string(m.rows()) + " x " +
                std::to_string(m.cols()) + ", expected " + std::to_string(A) + " x " +
                std::to_string(N));
}

// The actor's loss from its logits; dlogits (when set) = d loss / d logits.
double ActorLossFromLogits(const Eigen::MatrixXd& logits,
                           const Eigen::Ref<const Eigen::MatrixXd>& q,
                           const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                           const Eigen::VectorXd& w, double alpha, Eigen::MatrixXd* dlogits) {
  const Eigen::MatrixXd logp = LogSoftmaxColumns(logits);
  const Eigen::MatrixXd logb = LogSoftmaxColumns(behaviour_logits);
  if (dlogits) dlogits->resize(logits.rows(), logits.cols());
  double loss = 0.0;
  for (Eigen::Index i = 0; i < logits.cols(); ++i) {
    const Eigen::ArrayXd p = logp.col(i).array().exp();
    const Eigen::ArrayXd g = alpha * (logp.col(i) - logb.col(i)).array() - q.col(i).array();
    const double pg = (p * g).sum();
    loss += w[i] * pg;
    if (dlogits) dlogits->col(i) = w[i] * p * (g - pg);
  }
  return loss;
}

// The critic's loss from its outputs Q (A x N); dq (when set) = d loss / d Q.
double CriticLossFromOutputs(const Eigen::MatrixXd& q, const Eigen::Ref<const Eigen::VectorXi>& a,
                             const Eigen::Ref<const Eigen::VectorXd>& y, const Eigen::VectorXd& w,
                             Eigen::MatrixXd* dq) {
  if (dq) dq->setZero(q.rows(), q.cols());
  double loss = 0.0;
  for (Eigen::Index i = 0; i < q.cols(); ++i) {
    const double e = q(a[i], i) - y[i];
    loss += 0.5 * w[i] * e * e;
    if (dq) (*dq)(a[i], i) = w[i] * e;
  }
  return loss;
}

}  // namespace

Eigen::MatrixXd ItrpoActorOptimum(const Eigen::Ref<const Eigen::MatrixXd>& q,
                                  const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                                  double alpha) {
  if (q.rows() != behaviour_logits.rows() || q.cols() != behaviour_logits.cols())
    throw Error("itrpo actor optimum: q and behaviour_logits must have one shape");
  if (!(alpha > 0.0)) throw Error(FieldValue("alpha", alpha) + ": must be > 0");
  return LogSoftmaxColumns(LogSoftmaxColumns(behaviour_logits) + q / alpha).array().exp();
}

Eigen::VectorXd ItrpoCriticTargets(const ItrpoBatch& b,
                                   const Eigen::Ref<const Eigen::MatrixXd>& actor_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_actor_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_behaviour_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_q,
                                   const ItrpoCoefficients& c) {
  const Eigen::Index N = b.actions.size(), A = actor_logits.rows();
  if (N < 1 || b.rewards.size() != N || b.terminated.size() != N)
    throw Error("itrpo targets: actions, rewards and terminated must have one batch size >= 1");
  CheckOutputs(actor_logits, A, N, "actor_logits");
  CheckOutputs(behaviour_logits, A, N, "behaviour_logits");
  CheckOutputs(next_actor_logits, A, N, "next_actor_logits");
  CheckOutputs(next_behaviour_logits, A, N, "next_behaviour_logits");
  CheckOutputs(next_q, A, N, "next_q");
  CheckActions(b.actions, static_cast<int>(A), "itrpo targets");
  const Eigen::MatrixXd lp = LogSoftmaxColumns(actor_logits),
                        lb = LogSoftmaxColumns(behaviour_logits);
  const Eigen::MatrixXd nlp = LogSoftmaxColumns(next_actor_logits);
  const Eigen::MatrixXd nlb = LogSoftmaxColumns(next_behaviour_logits);
  Eigen::VectorXd y(N);
  for (Eigen::Index i = 0; i < N; ++i) {
    const int a = b.actions[i];
    const double shaping = c.tau * c.alpha * std::max(lp(a, i) - lb(a, i), c.log_ratio_clip);
    const Eigen::ArrayXd p = nlp.col(i).array().exp();
    const double v =
        (p * (next_q.col(i).array() - c.alpha * (nlp.col(i) - nlb.col(i)).array())).sum();
    y[i] = b.rewards[i] + shaping + c.gamma * (1.0 - b.terminated[i]) * v;
  }
  return y;
}

double ItrpoActorLoss(const Mlp& actor, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                      const Eigen::Ref<const Eigen::MatrixXd>& q,
                      const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                      const Eigen::Ref<const Eigen::VectorXd>& weights, double alpha,
                      Eigen::VectorXd* grad) {
  const Eigen::Index N = obs.cols();
  const int A = actor.output_dim();
  if (N < 1 || q.rows() != A || q.cols() != N || behaviour_logits.rows() != A ||
      behaviour_logits.cols() != N)
    throw Error(
        "itrpo actor loss: obs (N >= 1 columns), q and behaviour_logits (num_actions x N) "
        "must agree");
  const Eigen::VectorXd w = Weights(weights, N, "itrpo actor loss");
  Mlp::Cache cache;
  Eigen::MatrixXd logits, dlogits;
  actor.Forward(obs, cache, logits);
  const double loss =
      ActorLossFromLogits(logits, q, behaviour_logits, w, alpha, grad ? &dlogits : nullptr);
  if (grad) {
    grad->setZero(actor.num_params());
    actor.Backward(cache, dlogits, *grad);
  }
  return loss;
}

double ItrpoCriticLoss(const Mlp& critic, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                       const Eigen::Ref<const Eigen::VectorXi>& actions,
                       const Eigen::Ref<const Eigen::VectorXd>& targets,
                       const Eigen::Ref<const Eigen::VectorXd>& weights, Eigen::VectorXd* grad) {
  const Eigen::Index N = obs.cols();
  if (N < 1 || actions.size() != N || targets.size() != N)
    throw Error("itrpo critic loss: obs, actions and targets must have one batch size >= 1");
  CheckActions(actions, critic.output_dim(), "itrpo critic loss");
  const Eigen::VectorXd w = Weights(weights, N, "itrpo critic loss");
  Mlp::Cache cache;
  Eigen::MatrixXd q, dq;
  critic.Forward(obs, cache, q);
  const double loss = CriticLossFromOutputs(q, actions, targets, w, grad ? &dq : nullptr);
  if (grad) {
    grad->setZero(critic.num_params());
    critic.Backward(cache, dq, *grad);
  }
  return loss;
}

// ---- options ------------------------------------------------------------------------------

Itrpo::Options::Options() {
  num_envs = 4;
  num_steps = 32;
}

ItrpoCoefficients Itrpo::Options::Coefficients() const {
  return {.alpha = alpha, .tau = tau, .gamma = gamma, .log_ratio_clip = log_ratio_clip};
}

const base::OptionSchema<Itrpo::Options>& Itrpo::Options::Schema() {
  using O = Itrpo::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest(
              "", [](O& o) -> OnPolicyOptions& { return o; }, OnPolicyOptions::Schema())
          .Add("alpha", &O::alpha, "strength of both behaviour regularizations",
               base::FiniteAbove(0.0))
          .Add("tau", &O::tau,
               "trade-off: tau alpha KL(pi || pi_k) + (1 - tau) alpha KL(pi || pi_beta)",
               base::InRange(0.0, 1.0))
          .Add("log_ratio_clip", &O::log_ratio_clip,
               "lower bound of the shaping term's log(pi / pi_beta) (l_clip)",
               base::FiniteAtLeast(-1e6))
          .Add("behaviour_lag", &O::behaviour_lag,
               "iterations between refreshes of pi_beta (a frozen copy of the actor; 1: pi_k)",
               base::InRange(1, 1'000'000))
          .Add("actor_learning_rate", &O::actor_learning_rate, "the actor's Adam learning rate",
               base::InOpen(0.0, 1.0))
          .Add("critic_learning_rate", &O::critic_learning_rate, "the critics' Adam learning rate",
               base::InOpen(0.0, 1.0))
          .Add("adam_eps", &O::adam_eps, "Adam's epsilon", base::Above(0.0))
          .Add("minibatch_size", &O::minibatch_size, "transitions per gradient step",
               base::InRange(1, 1'000'000))
          .Add("updates_per_iteration", &O::updates_per_iteration, "gradient steps per iteration",
               base::InRange(0, 1'000'000))
          .Add("buffer_capacity", &O::buffer_capacity, "replay buffer size (transitions)",
               base::InRange<std::int64_t>(1, 100'000'000))
          .Add("learning_starts", &O::learning_starts,
               "buffered transitions before the first gradient step",
               base::InRange<std::int64_t>(0, 1'000'000'000))
          .Add("target_rate", &O::target_rate, "kappa of the target critics' Polyak update",
               base::InRange(0.0, 1.0))
          .Add("twin_critics", &O::twin_critics, "two critics and the min over them (double Q)")
          .Add("offline_dataset", &O::offline_dataset,
               "offline training on this transitions CSV (pi_beta fitted to it, no env steps); "
               "\"\": online")
          .Add("offline_updates", &O::offline_updates, "offline: gradient steps in all",
               base::InRange<std::int64_t>(1, 1'000'000'000))
          .Add("behaviour_fit_steps", &O::behaviour_fit_steps,
               "offline: Adam steps of pi_beta's maximum-likelihood fit",
               base::InRange(0, 100'000'000))
          .Add("behaviour_learning_rate", &O::behaviour_learning_rate,
               "offline: the learning rate of pi_beta's fit", base::InOpen(0.0, 1.0));
  return schema;
}

bool Itrpo::Options::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  if (!offline_dataset.empty()) {
    // Offline: the buffer is the data set (buffer_capacity, learning_starts and behaviour_lag
    // are not read); an iteration is updates_per_iteration gradient steps.
    if (updates_per_iteration < 1 || offline_updates < updates_per_iteration) {
      if (why)
        *why = FieldValue("offline_updates", offline_updates) +
               ": offline training needs updates_per_iteration >= 1 (it is " +
               std::to_string(updates_per_iteration) + ") and at least one iteration of them";
      return false;
    }
    return true;
  }
  if (buffer_capacity < minibatch_size) {
    if (why)
      *why = FieldValue("buffer_capacity", buffer_capacity) + ": must hold one minibatch (" +
             std::to_string(minibatch_size) + ")";
    return false;
  }
  if (buffer_capacity < batch_size()) {
    if (why)
      *why = FieldValue("buffer_capacity", buffer_capacity) +
             ": must hold one iteration's transitions (num_envs x num_steps = " +
             std::to_string(batch_size()) + ")";
    return false;
  }
  return true;
}

// ---- trainer ------------------------------------------------------------------------------

Itrpo::Itrpo(Options options) : OnPolicyTrainer("itrpo"), options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("itrpo options: " + why);
}

const base::ColumnTable<ItrpoIteration>& ItrpoMetricsTable() {
  using R = ItrpoIteration;
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<R> table =
      base::ColumnTable<R>(
          rl::TrainingColumns<R>([](const R&) { return std::numeric_limits<double>::quiet_NaN(); },
                                 [](const R& r) { return r.kl_behaviour; }))
          .Append({
              Integer<R>("episodes", [](const R& r) { return r.episodes; }),
              Integer<R>("updates", [](const R& r) { return r.updates; }),
              Integer<R>("gradient_steps",
                         [](const R& r) { return static_cast<double>(r.gradient_steps); }),
              Integer<R>("buffer_size",
                         [](const R& r) { return static_cast<double>(r.buffer_size); }),
              Real<R>("actor_loss", [](const R& r) { return r.actor_loss; }),
              Real<R>("critic_loss", [](const R& r) { return r.critic_loss; }),
              Real<R>("q_mean", [](const R& r) { return r.q_mean; }),
              Real<R>("target_mean", [](const R& r) { return r.target_mean; }),
              Real<R>("shaping_mean", [](const R& r) { return r.shaping_mean; }),
              Real<R>("entropy", [](const R& r) { return r.entropy; }),
              Real<R>("eval_greedy_return", [](const R& r) { return r.eval_greedy_return; }),
              base::Seconds<R>("eval_seconds", [](const R& r) { return r.eval_seconds; }),
          });
  return table;
}

std::string Itrpo::Summary::BriefReport() const {
  std::string s = OnPolicyBriefReport(*this, iterations.size(), steps_per_second) + ", " +
                  std::to_string(updates) + " gradient steps";
  if (dataset_transitions > 0)
    s += ", offline on " + std::to_string(dataset_transitions) + " transitions";
  return s;
}

namespace {

// The FIFO replay buffer (columns in a ring).
class ReplayBuffer {
 public:
  ReplayBuffer(int obs_dim, Eigen::Index capacity)
      : obs_(obs_dim, capacity),
        next_obs_(obs_dim, capacity),
        actions_(capacity),
        rewards_(capacity),
        terminated_(capacity) {}
  void Add(const OnPolicyBatch& b) {
    for (Eigen::Index i = 0; i < b.actions.size(); ++i) {
      obs_.col(head_) = b.obs.col(i);
      next_obs_.col(head_) = b.next_obs.col(i);
      actions_[head_] = b.actions[i];
      rewards_[head_] = b.rewards[i];
      terminated_[head_] = b.terminated[i];
      head_ = (head_ + 1) % capacity();
      size_ = std::min(size_ + 1, capacity());
    }
  }
  // The rows of an offline data set (states n x d; its rows become columns).
  void Add(const base::Transitions& t) {
    for (Eigen::Index i = 0; i < t.size(); ++i) {
      obs_.col(head_) = t.states.row(i).transpose();
      next_obs_.col(head_) = t.next_states.row(i).transpose();
      actions_[head_] = t.actions[i];
      rewards_[head_] = t.rewards[i];
      terminated_[head_] = t.done[i];
      head_ = (head_ + 1) % capacity();
      size_ = std::min(size_ + 1, capacity());
    }
  }
  Eigen::Index size() const { return size_; }
  Eigen::Index capacity() const { return actions_.size(); }
  // n uniform draws with replacement into `out` (sizes kept).
  void Sample(Eigen::Index n, std::mt19937_64& rng, ItrpoBatch& out) const {
    out.obs.resize(obs_.rows(), n);
    out.next_obs.resize(obs_.rows(), n);
    out.actions.resize(n);
    out.rewards.resize(n);
    out.terminated.resize(n);
    std::uniform_int_distribution<Eigen::Index> pick(0, size_ - 1);
    for (Eigen::Index j = 0; j < n; ++j) {
      const Eigen::Index i = pick(rng);
      out.obs.col(j) = obs_.col(i);
      out.next_obs.col(j) = next_obs_.col(i);
      out.actions[j] = actions_[i];
      out.rewards[j] = rewards_[i];
      out.terminated[j] = terminated_[i];
    }
  }

 private:
  Eigen::MatrixXd obs_, next_obs_;
  Eigen::VectorXi actions_;
  Eigen::VectorXd rewards_, terminated_;
  Eigen::Index head_ = 0, size_ = 0;
};

Eigen::MatrixXd MinOver(const std::vector<Eigen::MatrixXd>& m) {
  Eigen::MatrixXd out = m.front();
  for (std::size_t j = 1; j < m.size(); ++j) out = out.cwiseMin(m[j]);
  return out;
}

}  // namespace

BehaviourFit FitBehaviourPolicy(const std::vector<int>& sizes,
                                const Eigen::Ref<const Eigen::MatrixXd>& obs,
                                const Eigen::Ref<const Eigen::VectorXi>& actions, int steps,
                                double learning_rate, int minibatch, std::mt19937_64& init_rng,
                                std::mt19937_64& rng) {
  const Eigen::Index n = obs.cols();
  if (n < 1 || actions.size() != n || sizes.size() < 2 || obs.rows() != sizes.front())
    throw Error("behaviour fit: obs (input_dim x n, n >= 1) and actions (n) must agree");
  if (steps < 0 || minibatch < 1 || !(learning_rate > 0.0))
    throw Error("behaviour fit: steps >= 0, minibatch >= 1 and learning_rate > 0 are required");
  CheckActions(actions, sizes.back(), "behaviour fit");
  BehaviourFit fit{Mlp(sizes), 0.0};
  fit.policy.Initialize(std::sqrt(2.0), 0.01, init_rng);
  Adam::Options ao;
  ao.learning_rate = learning_rate;
  Adam opt(fit.policy.num_params(), ao);
  const Eigen::Index B = minibatch;
  Eigen::MatrixXd x(obs.rows(), B), logits, dlogits;
  Eigen::VectorXi a(B);
  Eigen::VectorXd grad;
  Mlp::Cache cache;
  std::uniform_int_distribution<Eigen::Index> pick(0, n - 1);
  for (int t = 0; t < steps; ++t) {
    for (Eigen::Index j = 0; j < B; ++j) {
      const Eigen::Index i = pick(rng);
      x.col(j) = obs.col(i);
      a[j] = actions[i];
    }
    fit.policy.Forward(x, cache, logits);
    // d/dz of -(1/B) sum_j log softmax(z_j)[a_j] = (softmax(z_j) - e_{a_j}) / B.
    dlogits = LogSoftmaxColumns(logits).array().exp() / static_cast<double>(B);
    for (Eigen::Index j = 0; j < B; ++j) dlogits(a[j], j) -= 1.0 / static_cast<double>(B);
    grad.setZero(fit.policy.num_params());
    fit.policy.Backward(cache, dlogits, grad);
    if (!grad.allFinite()) throw Error("behaviour fit: non-finite gradient at step " +
                                       std::to_string(t + 1));
    opt.Step(fit.policy.mutable_params(), grad);
  }
  const Eigen::MatrixXd lp = LogSoftmaxColumns(fit.policy.Evaluate(obs));
  for (Eigen::Index i = 0; i < n; ++i) fit.mean_nll -= lp(actions[i], i);
  fit.mean_nll /= static_cast<double>(n);
  return fit;
}

namespace {

// The offline data set at `path`, checked against the environment (messages name the option).
base::Transitions ReadOfflineDataset(const std::string& path, const rl::EnvSpec& spec) {
  base::Transitions t = base::ReadTransitionsCsv(path);
  const std::string what = "itrpo offline_dataset '" + path + "'";
  if (t.size() < 1) throw Error(what + ": no transitions");
  if (t.dim() != spec.obs_dim)
    throw Error(what + ": states of dimension " + std::to_string(t.dim()) + ", environment '" +
                spec.name + "' has " + std::to_string(spec.obs_dim));
  if (t.actions.maxCoeff() >= spec.num_actions)
    throw Error(what + ": action " + std::to_string(t.actions.maxCoeff()) + ", environment '" +
                spec.name + "' has " + std::to_string(spec.num_actions) + " actions");
  return t;
}

}  // namespace

Itrpo::Summary Itrpo::Train(const rl::Environment& environment) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const Options& o = options_;
  const rl::EnvSpec& spec = environment.spec();
  if (spec.obs_dim < 1 || spec.num_actions < 1)
    throw Error("itrpo: environment '" + spec.name + "' has " + std::to_string(spec.obs_dim) +
                " observations and " + std::to_string(spec.num_actions) + " actions");
  const int d = spec.obs_dim, A = spec.num_actions;
  const std::vector<int> sizes = Mlp::Sizes(d, o.hidden_width, o.hidden_layers, A);
  std::mt19937_64 init_rng(base::StreamSeed(o.seed, base::Stream::kNetworkInit, 0));
  actor_ = Mlp(sizes);
  actor_.Initialize(std::sqrt(2.0), 0.01, init_rng);
  std::vector<Mlp> critics(o.twin_critics ? 2 : 1, Mlp(sizes));
  for (Mlp& c : critics) c.Initialize(std::sqrt(2.0), 1.0, init_rng);
  std::vector<Mlp> targets = critics;
  Mlp behaviour = actor_;

  Adam::Options ao;
  ao.eps = o.adam_eps;
  ao.learning_rate = o.actor_learning_rate;
  Adam actor_opt(actor_.num_params(), ao);
  ao.learning_rate = o.critic_learning_rate;
  std::vector<Adam> critic_opts(critics.size(), Adam(critics.front().num_params(), ao));
  std::mt19937_64 mb_rng(base::StreamSeed(o.seed, base::Stream::kMinibatches, 0));
  OnPolicyCollector collector(environment, o);
  const bool offline = !o.offline_dataset.empty();
  base::Transitions dataset;
  if (offline) dataset = ReadOfflineDataset(o.offline_dataset, spec);
  ReplayBuffer buffer(d, offline ? dataset.size() : o.buffer_capacity);
  const ItrpoCoefficients coef = o.Coefficients();
  const Eigen::Index B = o.minibatch_size;
  const Eigen::VectorXd w = Eigen::VectorXd::Constant(B, 1.0 / static_cast<double>(B));

  Summary summary;
  summary.threshold = ReturnThreshold(o, spec);
  rl::ReturnTracker tracker(summary.threshold);
  if (offline) {
    // pi_beta fitted once to the data set and held fixed (its own streams: index 1 of the
    // network-init and minibatch streams, so the actor's and critics' draws are the online ones).
    buffer.Add(dataset);
    std::mt19937_64 fit_init(base::StreamSeed(o.seed, base::Stream::kNetworkInit, 1));
    std::mt19937_64 fit_rng(base::StreamSeed(o.seed, base::Stream::kMinibatches, 1));
    BehaviourFit fit = FitBehaviourPolicy(sizes, dataset.states.transpose(), dataset.actions,
                                          o.behaviour_fit_steps, o.behaviour_learning_rate,
                                          o.minibatch_size, fit_init, fit_rng);
    behaviour = std::move(fit.policy);
    summary.dataset_transitions = dataset.size();
    summary.behaviour_nll = fit.mean_nll;
    if (o.eval_every > 0) {
      const EvaluationFigures f = EvaluateActor(behaviour, environment, o, 0);
      summary.behaviour_eval_return = f.eval_return;
      summary.eval_seconds += f.eval_seconds;
    }
  }
  const std::int64_t iterations = offline ? o.offline_updates / o.updates_per_iteration
                                          : o.total_timesteps / o.batch_size();
  const OnPolicyBatch no_data;  // offline: nothing collected
  ItrpoBatch mb;
  std::vector<Mlp::Cache> critic_caches(critics.size());
  std::vector<Eigen::MatrixXd> q(critics.size()), next_q(critics.size());
  Mlp::Cache actor_cache;
  Eigen::MatrixXd logits, dlogits, dq;
  Eigen::VectorXd grad;
  const SingleThreadedGemms single_threaded;  // after the collector has chosen its team

  for (std::int64_t k = 1; k <= iterations; ++k) {
    ItrpoIteration rec;
    rec.iteration = static_cast<int>(k);
    if (!offline && (k - 1) % o.behaviour_lag == 0) behaviour = actor_;  // pi_beta <- pi_k
    const OnPolicyBatch& data = offline ? no_data : collector.CollectTransitions(actor_);
    if (!offline) buffer.Add(data);
    rec.buffer_size = buffer.size();
    bool finite = true;
    const bool learn =
        offline || buffer.size() >= std::max<std::int64_t>(o.learning_starts, B);
    double s_actor = 0, s_critic = 0, s_q = 0, s_y = 0, s_shape = 0, s_kl = 0, s_h = 0;
    for (int u = 0; learn && u < o.updates_per_iteration && finite; ++u) {
      buffer.Sample(B, mb_rng, mb);
      // Actor: one step on L_pi with Q = min over the critics at s (their forward passes are
      // kept for the critics' own steps below: the critics do not change in between).
      for (std::size_t j = 0; j < critics.size(); ++j)
        critics[j].Forward(mb.obs, critic_caches[j], q[j]);
      const Eigen::MatrixXd q_min = MinOver(q);
      const Eigen::MatrixXd behaviour_logits = behaviour.Evaluate(mb.obs);
      actor_.Forward(mb.obs, actor_cache, logits);
      const double actor_loss =
          ActorLossFromLogits(logits, q_min, behaviour_logits, w, o.alpha, &dlogits);
      grad.setZero(actor_.num_params());
      actor_.Backward(actor_cache, dlogits, grad);
      if (!std::isfinite(actor_loss) || !grad.allFinite()) {
        finite = false;
        break;
      }
      actor_opt.Step(actor_.mutable_params(), grad);
      // Targets with the updated actor (pi_{k+1}) and the target critics.
      const Eigen::MatrixXd new_logits = actor_.Evaluate(mb.obs);
      const Eigen::MatrixXd next_logits = actor_.Evaluate(mb.next_obs);
      const Eigen::MatrixXd next_behaviour = behaviour.Evaluate(mb.next_obs);
      for (std::size_t j = 0; j < targets.size(); ++j) next_q[j] = targets[j].Evaluate(mb.next_obs);
      const Eigen::VectorXd y = ItrpoCriticTargets(mb, new_logits, behaviour_logits, next_logits,
                                                   next_behaviour, MinOver(next_q), coef);
      double critic_loss = 0.0;
      for (std::size_t j = 0; j < critics.size(); ++j) {
        critic_loss += CriticLossFromOutputs(q[j], mb.actions, y, w, &dq);
        grad.setZero(critics[j].num_params());
        critics[j].Backward(critic_caches[j], dq, grad);
        if (!grad.allFinite()) finite = false;
        critic_opts[j].Step(critics[j].mutable_params(), grad);
        targets[j].mutable_params() =
            (1.0 - o.target_rate) * targets[j].params() + o.target_rate * critics[j].params();
      }
      critic_loss /= static_cast<double>(critics.size());
      if (!std::isfinite(critic_loss)) finite = false;
      // Figures of the step.
      const Eigen::MatrixXd lp = LogSoftmaxColumns(new_logits);
      const Eigen::MatrixXd lb = LogSoftmaxColumns(behaviour_logits);
      double kl = 0.0, h = 0.0, shape = 0.0, qa = 0.0;
      for (Eigen::Index i = 0; i < B; ++i) {
        const Eigen::ArrayXd p = lp.col(i).array().exp();
        kl += (p * (lp.col(i) - lb.col(i)).array()).sum();
        h -= (p * lp.col(i).array()).sum();
        const int a = mb.actions[i];
        shape += coef.tau * coef.alpha * std::max(lp(a, i) - lb(a, i), coef.log_ratio_clip);
        qa += q_min(a, i);
      }
      s_actor += actor_loss;
      s_critic += critic_loss;
      s_q += qa / B;
      s_y += y.mean();
      s_shape += shape / B;
      s_kl += kl / B;
      s_h += h / B;
      ++rec.updates;
    }
    if (rec.updates > 0) {
      const double n = rec.updates;
      rec.actor_loss = s_actor / n;
      rec.critic_loss = s_critic / n;
      rec.q_mean = s_q / n;
      rec.target_mean = s_y / n;
      rec.shaping_mean = s_shape / n;
      rec.kl_behaviour = s_kl / n;
      rec.entropy = s_h / n;
    }
    summary.updates += rec.updates;
    rec.gradient_steps = summary.updates;
    critic_ = critics.front();
    if (EndIteration<Summary, Clock>(rec, summary, tracker, data, environment, o, t0, finite,
                                     "non-finite actor or critic loss or gradient",
                                     offline ? 0 : -1))
      break;
  }
  FinishSummary(summary, tracker, o, std::chrono::duration<double>(Clock::now() - t0).count());
  return summary;
}

}  // namespace rkhs::search
