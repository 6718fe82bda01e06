// A finite MDP with a fixed policy as a reference problem: exact Q^pi, sampling nu x pi x P x pi.
#include "rkhs/reference/tabular_reference.hpp"

#include <cmath>
#include <cstdio>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::reference {

TabularReference::TabularReference(tabular::TabularMdp mdp, Eigen::MatrixXd pi, std::string name,
                                   std::string description)
    : mdp_(std::move(mdp)),
      pi_(std::move(pi)),
      name_(std::move(name)),
      description_(std::move(description)) {
  mdp_.Validate();
  const double s = mdp_.num_states;
  if (s * s * mdp_.num_actions > kMaxDenseEntries) {
    throw Error(name_ + ": states = " + std::to_string(mdp_.num_states) +
                ": must have states^2 * actions <= 1e8 (the dense copy of P, 800 MB)");
  }
  q_ = tabular::EvaluatePolicy(mdp_, pi_).q;  // checks the policy
  rewards_ = mdp_.Rewards();
  dense_p_ = Eigen::MatrixXd(mdp_.transitions);
}

int TabularReference::StateIndex(double s, Eigen::Index row) const {
  const double r = std::round(s);
  if (!(r == s && r >= 0 && r < mdp_.num_states)) {
    char b[160];
    std::snprintf(b, sizeof b, "%s: state %lld = %g: not an integer in [0, %d)", name_.c_str(),
                  static_cast<long long>(row), s, mdp_.num_states);
    throw Error(b);
  }
  return static_cast<int>(r);
}

base::Transitions TabularReference::Sample(Eigen::Index n, std::mt19937_64& rng) const {
  base::Transitions t;
  t.Resize(n, 1, mdp_.num_actions);
  t.done.setZero();
  t.next_actions.resize(n);
  t.next_action_probs.resize(n, mdp_.num_actions);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int s = base::UniformInt(rng, mdp_.num_states);
    const int a = base::SampleIndex(pi_.row(s).transpose(), rng);
    const int next = base::SampleIndex(dense_p_.row(mdp_.Row(s, a)).transpose(), rng);
    t.states(i, 0) = s;
    t.actions(i) = a;
    t.rewards(i) = rewards_(s, a);
    t.next_states(i, 0) = next;
    t.next_actions(i) = base::SampleIndex(pi_.row(next).transpose(), rng);
    t.next_action_probs.row(i) = pi_.row(next);
  }
  return t;
}

Eigen::MatrixXd TabularReference::Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1) throw Error(name_ + ": states must have 1 column");
  Eigen::MatrixXd q(states.rows(), mdp_.num_actions);
  for (Eigen::Index i = 0; i < states.rows(); ++i) q.row(i) = q_.row(StateIndex(states(i, 0), i));
  return q;
}

Eigen::MatrixXd TabularReference::Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1) throw Error(name_ + ": states must have 1 column");
  Eigen::MatrixXd p(states.rows(), mdp_.num_actions);
  for (Eigen::Index i = 0; i < states.rows(); ++i) p.row(i) = pi_.row(StateIndex(states(i, 0), i));
  return p;
}

Eigen::MatrixXd TabularReference::LinfGrid() const {
  return Eigen::VectorXd::LinSpaced(mdp_.num_states, 0, mdp_.num_states - 1);
}

}  // namespace rkhs::reference
