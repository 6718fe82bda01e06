// rkhs/rl/stochastic_policy.hpp — a stochastic policy over discrete actions as the rollout
// collector and the Monte-Carlo evaluation see it, and the softmax that turns logits into
// probabilities (the one owner of that computation: policies, collectors and trainers call it).
//
// A policy is a softmax of logits f(s, .):  pi(a | s) = exp(f(s, a)) / sum_b exp(f(s, b)),
// computed with the maximum subtracted first (log-sum-exp), so large logits do not overflow.
// Policies given by probabilities (a table, a hand-written rule, a mixture) derive from
// ProbabilityDefinedPolicy, whose logits are log pi (-inf for a zero probability).
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <functional>

namespace rkhs::rl {

// Inline: they sit in the rollout and KL hot paths, and inlining into the caller is part of
// what fixes their rounding (results are bit-identical to the code they replaced).

/// In place on one vector of logits: v <- softmax(v) (max subtracted first).
inline void SoftmaxInPlace(Eigen::Ref<Eigen::VectorXd> v) {
  const double m = v.maxCoeff();
  v = (v.array() - m).exp();
  v /= v.sum();
}

/// Row-wise log-softmax of an n x A logit matrix by log-sum-exp.
inline Eigen::MatrixXd LogSoftmax(const Eigen::Ref<const Eigen::MatrixXd>& logits) {
  Eigen::MatrixXd out(logits.rows(), logits.cols());
  for (Eigen::Index i = 0; i < logits.rows(); ++i) {
    const double m = logits.row(i).maxCoeff();
    const double lse = m + std::log((logits.row(i).array() - m).exp().sum());
    out.row(i) = logits.row(i).array() - lse;
  }
  return out;
}

/// Row-wise softmax of an n x A logit matrix (exp of LogSoftmax).
inline Eigen::MatrixXd Softmax(const Eigen::Ref<const Eigen::MatrixXd>& logits) {
  return LogSoftmax(logits).array().exp();
}

/// pi(. | s) over num_actions() actions for an observation s. Implementations must be
/// thread-safe for concurrent const calls (the evaluation may run episodes in parallel).
class StochasticPolicy {
 public:
  virtual ~StochasticPolicy() = default;

  /// Number of actions A >= 1.
  virtual int num_actions() const = 0;
  /// The logits f(obs, .) (size A); pi = softmax(f).
  virtual void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                        Eigen::Ref<Eigen::VectorXd> logits) const = 0;
  /// pi(. | obs) (size A): by default softmax(LogitsAt(obs)).
  virtual void ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                               Eigen::Ref<Eigen::VectorXd> probs) const;
  /// Both at once from one evaluation of the policy (what a rollout records): by default
  /// logits = LogitsAt(obs), probs = softmax(logits).
  virtual void DistributionAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                              Eigen::Ref<Eigen::VectorXd> logits,
                              Eigen::Ref<Eigen::VectorXd> probs) const;
  /// argmax_a f(obs, a), the lowest index on ties.
  int GreedyAction(const Eigen::Ref<const Eigen::VectorXd>& obs) const;
};

/// A policy defined by its probabilities: ProbabilitiesAt is the computation, the logits are
/// log pi (-inf for a zero probability: softmax gives it probability 0).
class ProbabilityDefinedPolicy : public StochasticPolicy {
 public:
  void ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                       Eigen::Ref<Eigen::VectorXd> probs) const override = 0;
  /// log ProbabilitiesAt(obs).
  void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                Eigen::Ref<Eigen::VectorXd> logits) const final;
  /// probs = ProbabilitiesAt(obs), logits = log probs.
  void DistributionAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                      Eigen::Ref<Eigen::VectorXd> logits,
                      Eigen::Ref<Eigen::VectorXd> probs) const final;
};

/// A policy given by its probabilities: probs(obs) must return A non-negative numbers summing to
/// 1 within 1e-9 (checked on every call; rkhs::Error otherwise). Logits are log probs.
class ProbabilityPolicy final : public ProbabilityDefinedPolicy {
 public:
  using Probabilities = std::function<Eigen::VectorXd(const Eigen::VectorXd& obs)>;
  /// Throws rkhs::Error if num_actions < 1 or probs is empty.
  ProbabilityPolicy(int num_actions, Probabilities probs);

  int num_actions() const override { return num_actions_; }
  void ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                       Eigen::Ref<Eigen::VectorXd> probs) const override;

 private:
  int num_actions_;
  Probabilities probs_;
};

/// The uniform policy over num_actions >= 1 actions (all logits 0).
class UniformPolicy final : public StochasticPolicy {
 public:
  /// Throws rkhs::Error if num_actions < 1.
  explicit UniformPolicy(int num_actions);
  int num_actions() const override { return num_actions_; }
  void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                Eigen::Ref<Eigen::VectorXd> logits) const override;

 private:
  int num_actions_;
};

/// The behaviour policy (1 - epsilon) pi + epsilon * uniform over a base policy pi (held by
/// reference; it must outlive the mixture): every action keeps probability >= epsilon / A, so
/// data collected with it covers every action in every visited state. Its logits are the log of
/// the mixture's probabilities (softmax(logits) = the mixture). Thread-safe as the base is.
class EpsilonMixture final : public ProbabilityDefinedPolicy {
 public:
  /// Throws rkhs::Error unless 0 <= epsilon <= 1.
  EpsilonMixture(const StochasticPolicy& base, double epsilon);
  int num_actions() const override { return base_.num_actions(); }
  void ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                       Eigen::Ref<Eigen::VectorXd> probs) const override;

 private:
  const StochasticPolicy& base_;
  double epsilon_;
};

}  // namespace rkhs::rl
