// The kinked chain: a state-dependent policy on the chain's dynamics, two actions, the reward
// |x - c_a|; Q^pi by ChainPolicyEvaluator (continuous) or tabular::EvaluatePolicy (finite).
#include "rkhs/reference/kinked_chain.hpp"

#include <cmath>
#include <cstdio>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"

namespace rkhs::reference {
namespace {

const KinkedChainOptions& Checked(const KinkedChainOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw Error("kinked chain: " + why);
  return o;
}

}  // namespace

const base::OptionSchema<KinkedChainOptions>& KinkedChainOptions::Schema() {
  using O = KinkedChainOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("gamma", &O::gamma, "discount", base::InHalfOpen(0.0, 1.0))
          .Add("shift", &O::shift, "each action moves by shift / 2 (state units)",
               base::InRange(0.0, 1.0))
          .Add("noise", &O::noise, "transition noise sigma", base::InRange(1e-3, 10.0))
          .Add("policy_floor", &O::policy_floor,
               "smallest action probability of pi(1|x) = floor + (1 - 2 floor) / (1 + "
               "exp((x - 1/2) / width))",
               base::InHalfOpen(0.0, 0.5))
          .Add("policy_width", &O::policy_width, "width of the policy's logistic (state units)",
               base::InRange(1e-3, 10.0))
          .Add("nodes", &O::nodes, "quadrature nodes of the Nystrom solve (odd)", ChainNodesRule())
          .Add("states", &O::states,
               "0: continuous states in [0, 1]; S >= 2: the finite chain on S nodes (delta kernel)",
               base::All(base::InRange(0, 20001),
                         base::Rule<int>(
                             [](const int& v) {
                               return v != 1 ? std::string() : std::string("must be 0 or >= 2");
                             },
                             "0 or >= 2")));
  return schema;
}

bool KinkedChainOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

ChainOptions KinkedChainOptions::Chain() const {
  ChainOptions c;
  c.dim = 1;
  c.num_actions = 2;
  c.shift = shift;
  c.noise = noise;
  c.gamma = gamma;
  c.reward = ChainReward::kSobolev;
  c.reward_power = 1.0;  // |x - c_a|: the kink
  c.nodes = nodes;
  return c;
}

Eigen::MatrixXd KinkedChainPolicy(const KinkedChainOptions& o,
                                  const Eigen::Ref<const Eigen::MatrixXd>& states) {
  Eigen::MatrixXd p(states.rows(), 2);
  for (Eigen::Index i = 0; i < states.rows(); ++i) {
    const double right =
        o.policy_floor +
        (1.0 - 2.0 * o.policy_floor) / (1.0 + std::exp((states(i, 0) - 0.5) / o.policy_width));
    p(i, 0) = 1.0 - right;
    p(i, 1) = right;
  }
  return p;
}

KinkedChainProblem::KinkedChainProblem(KinkedChainOptions options)
    : options_(Checked(options)),
      chain_(options_.Chain()),
      policy_([o = options_](const Eigen::Ref<const Eigen::MatrixXd>& s) {
        return KinkedChainPolicy(o, s);
      }),
      evaluator_(chain_, options_.nodes) {
  if (options_.states != 0)
    throw Error("kinked chain: states = " + std::to_string(options_.states) +
                ": the continuous problem needs states = 0 (KinkedChainTabular is the finite one)");
  solution_ = evaluator_.Evaluate(policy_);
}

base::Transitions KinkedChainProblem::Sample(Eigen::Index n, std::mt19937_64& rng) const {
  return chain_.SampleUnder(n, rng, policy_);
}

Eigen::MatrixXd KinkedChainProblem::Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  return evaluator_.Q(solution_, states);
}

Eigen::MatrixXd KinkedChainProblem::Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1)
    throw Error("kinked chain: states have " + std::to_string(states.cols()) +
                " columns: expected 1");
  return KinkedChainPolicy(options_, states);
}

std::string KinkedChainProblem::Describe() const {
  char b[256];
  std::snprintf(b, sizeof b,
                "kinked chain gamma=%g shift=%g noise=%g policy_floor=%g policy_width=%g "
                "nodes=%d (discretization error %.2e)",
                options_.gamma, options_.shift, options_.noise, options_.policy_floor,
                options_.policy_width, options_.nodes, solution_.discretization_error);
  return b;
}

TabularReference KinkedChainTabular(const KinkedChainOptions& options) {
  const KinkedChainOptions& o = Checked(options);
  if (o.states < 2)
    throw Error("kinked chain: states = " + std::to_string(o.states) +
                ": the finite chain needs states >= 2");
  const ChainProblem chain(o.Chain());
  const int S = o.states, A = 2;
  const std::vector<Eigen::MatrixXd> P = chain.TransitionMatrices(S);
  tabular::TabularMdp mdp;
  mdp.num_states = S;
  mdp.num_actions = A;
  mdp.gamma = o.gamma;
  std::vector<Eigen::Triplet<double>> entries;
  mdp.theta.resize(S * A);
  const Eigen::MatrixXd nodes = Eigen::VectorXd::LinSpaced(S, 0.0, 1.0);
  for (int s = 0; s < S; ++s) {
    for (int a = 0; a < A; ++a) {
      mdp.theta(mdp.Row(s, a)) = chain.Rho(nodes(s, 0), a);
      for (int j = 0; j < S; ++j)
        if (P[a](s, j) != 0.0) entries.emplace_back(mdp.Row(s, a), j, P[a](s, j));
    }
  }
  mdp.transitions.resize(S * A, S);
  mdp.transitions.setFromTriplets(entries.begin(), entries.end());
  mdp.initial = Eigen::VectorXd::Constant(S, 1.0 / S);
  char b[200];
  std::snprintf(b, sizeof b,
                "kinked chain (finite) S=%d gamma=%g shift=%g noise=%g policy_floor=%g "
                "policy_width=%g",
                S, o.gamma, o.shift, o.noise, o.policy_floor, o.policy_width);
  return TabularReference(std::move(mdp), KinkedChainPolicy(o, nodes), "kinked chain", b);
}

std::unique_ptr<ReferenceProblem> MakeKinkedChain(const KinkedChainOptions& options) {
  if (options.states > 0) return std::make_unique<TabularReference>(KinkedChainTabular(options));
  return std::make_unique<KinkedChainProblem>(options);
}

}  // namespace rkhs::reference
