#include "rkhs/rl/stochastic_policy.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {

void StochasticPolicy::ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                       Eigen::Ref<Eigen::VectorXd> probs) const {
  LogitsAt(obs, probs);
  SoftmaxInPlace(probs);
}

void StochasticPolicy::DistributionAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                      Eigen::Ref<Eigen::VectorXd> logits,
                                      Eigen::Ref<Eigen::VectorXd> probs) const {
  LogitsAt(obs, logits);
  probs = logits;
  SoftmaxInPlace(probs);
}

int StochasticPolicy::GreedyAction(const Eigen::Ref<const Eigen::VectorXd>& obs) const {
  Eigen::VectorXd logits(num_actions());
  LogitsAt(obs, logits);
  Eigen::Index best = 0;
  logits.maxCoeff(&best);  // Eigen returns the first maximum
  return static_cast<int>(best);
}

void ProbabilityDefinedPolicy::LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                        Eigen::Ref<Eigen::VectorXd> logits) const {
  ProbabilitiesAt(obs, logits);
  logits = logits.array().log();  // log 0 = -inf: softmax gives it probability 0
}

void ProbabilityDefinedPolicy::DistributionAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                              Eigen::Ref<Eigen::VectorXd> logits,
                                              Eigen::Ref<Eigen::VectorXd> probs) const {
  ProbabilitiesAt(obs, probs);
  logits = probs.array().log();
}

ProbabilityPolicy::ProbabilityPolicy(int num_actions, Probabilities probs)
    : num_actions_(num_actions), probs_(std::move(probs)) {
  if (num_actions_ < 1) throw Error(FieldValue("num_actions", num_actions_) + ": must be >= 1");
  if (!probs_) throw Error("ProbabilityPolicy: probs is empty");
}

void ProbabilityPolicy::ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                        Eigen::Ref<Eigen::VectorXd> probs) const {
  const Eigen::VectorXd p = probs_(obs);
  if (p.size() != num_actions_) {
    throw Error("action probabilities have " + std::to_string(p.size()) +
                " entries: must have num_actions = " + std::to_string(num_actions_));
  }
  if (!(p.minCoeff() >= 0.0) || !(std::abs(p.sum() - 1.0) <= 1e-9)) {
    throw Error(FieldValue("action probabilities sum", p.sum()) +
                ": must be non-negative and sum to 1 within 1e-9");
  }
  probs = p;
}

UniformPolicy::UniformPolicy(int num_actions) : num_actions_(num_actions) {
  if (num_actions_ < 1) throw Error(FieldValue("num_actions", num_actions_) + ": must be >= 1");
}

void UniformPolicy::LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& /*obs*/,
                             Eigen::Ref<Eigen::VectorXd> logits) const {
  logits.setZero();
}

EpsilonMixture::EpsilonMixture(const StochasticPolicy& base, double epsilon)
    : base_(base), epsilon_(epsilon) {
  if (!(epsilon >= 0.0 && epsilon <= 1.0))
    throw Error(FieldValue("epsilon", epsilon) + ": must be in [0, 1]");
}

void EpsilonMixture::ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                                     Eigen::Ref<Eigen::VectorXd> probs) const {
  base_.ProbabilitiesAt(obs, probs);
  probs = (1.0 - epsilon_) * probs.array() + epsilon_ / static_cast<double>(probs.size());
}

}  // namespace rkhs::rl
