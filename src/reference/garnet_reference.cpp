// The Garnet reference problem: exact Q^pi of a random policy, sampling nu x pi x P x pi.
#include "rkhs/reference/garnet_reference.hpp"

#include <cmath>
#include <cstdio>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::reference {

const base::OptionSchema<GarnetReferenceOptions>& GarnetReferenceOptions::Schema() {
  using O = GarnetReferenceOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest("", &O::mdp, tabular::GarnetOptions::Schema())
          .Add("policy_temperature", &O::policy_temperature,
               "pi(.|s) = softmax(temperature * U[0,1)^A)", base::InRange(0.0, 100.0))
          .Check([](const O& o) -> std::string {
            const double s = o.mdp.num_states;
            if (s * s * o.mdp.num_actions > kMaxDenseEntries) {
              return "states = " + std::to_string(o.mdp.num_states) +
                     ": must have states^2 * actions <= 1e8 (the dense copy of P, 800 MB)";
            }
            return {};
          });
  return schema;
}

bool GarnetReferenceOptions::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

GarnetReference::GarnetReference(GarnetReferenceOptions options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("garnet: " + why);
  mdp_ = tabular::Garnet(options_.mdp);
  const int S = mdp_.num_states, A = mdp_.num_actions;
  std::mt19937_64 rng = base::MakeGenerator(options_.mdp.seed, 1);
  pi_.resize(S, A);
  for (int s = 0; s < S; ++s) {
    for (int a = 0; a < A; ++a)
      pi_(s, a) = std::exp(options_.policy_temperature * base::Uniform01(rng));
    pi_.row(s) /= pi_.row(s).sum();
  }
  q_ = tabular::EvaluatePolicy(mdp_, pi_).q;
  rewards_ = mdp_.Rewards();
  dense_p_ = Eigen::MatrixXd(mdp_.transitions);
}

int GarnetReference::StateIndex(double s, Eigen::Index row) const {
  const double r = std::round(s);
  if (!(r == s && r >= 0 && r < mdp_.num_states)) {
    char b[120];
    std::snprintf(b, sizeof b, "garnet: state %lld = %g: not an integer in [0, %d)",
                  static_cast<long long>(row), s, mdp_.num_states);
    throw Error(b);
  }
  return static_cast<int>(r);
}

base::Transitions GarnetReference::Sample(Eigen::Index n, std::mt19937_64& rng) const {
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

Eigen::MatrixXd GarnetReference::Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1) throw Error("garnet: states must have 1 column");
  Eigen::MatrixXd q(states.rows(), mdp_.num_actions);
  for (Eigen::Index i = 0; i < states.rows(); ++i) q.row(i) = q_.row(StateIndex(states(i, 0), i));
  return q;
}

Eigen::MatrixXd GarnetReference::Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1) throw Error("garnet: states must have 1 column");
  Eigen::MatrixXd p(states.rows(), mdp_.num_actions);
  for (Eigen::Index i = 0; i < states.rows(); ++i) p.row(i) = pi_.row(StateIndex(states(i, 0), i));
  return p;
}

Eigen::MatrixXd GarnetReference::LinfGrid() const {
  return Eigen::VectorXd::LinSpaced(mdp_.num_states, 0, mdp_.num_states - 1);
}

std::string GarnetReference::Describe() const {
  char b[200];
  std::snprintf(b, sizeof b, "garnet S=%d A=%d branching=%d gamma=%g mdp_seed=%llu",
                mdp_.num_states, mdp_.num_actions, options_.mdp.branching, mdp_.gamma,
                static_cast<unsigned long long>(options_.mdp.seed));
  return b;
}

}  // namespace rkhs::reference
