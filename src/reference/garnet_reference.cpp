// The Garnet reference problem: a Garnet MDP and a random policy as a TabularReference.
#include "rkhs/reference/garnet_reference.hpp"

#include <cmath>
#include <cstdio>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::reference {
namespace {

// The validated options (throws naming the key).
const GarnetReferenceOptions& Checked(const GarnetReferenceOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw Error("garnet: " + why);
  return o;
}

// pi(.|s) = softmax(temperature * U[0,1)^A), drawn from the MDP seed's second stream.
Eigen::MatrixXd RandomPolicy(const GarnetReferenceOptions& o) {
  const int S = o.mdp.num_states, A = o.mdp.num_actions;
  std::mt19937_64 rng = base::MakeGenerator(o.mdp.seed, 1);
  Eigen::MatrixXd pi(S, A);
  for (int s = 0; s < S; ++s) {
    for (int a = 0; a < A; ++a) pi(s, a) = std::exp(o.policy_temperature * base::Uniform01(rng));
    pi.row(s) /= pi.row(s).sum();
  }
  return pi;
}

std::string Description(const GarnetReferenceOptions& o) {
  char b[200];
  std::snprintf(b, sizeof b, "garnet S=%d A=%d branching=%d gamma=%g mdp_seed=%llu",
                o.mdp.num_states, o.mdp.num_actions, o.mdp.branching, o.mdp.gamma,
                static_cast<unsigned long long>(o.mdp.seed));
  return b;
}

}  // namespace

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

GarnetReference::GarnetReference(GarnetReferenceOptions options)
    : TabularReference(tabular::Garnet(Checked(options).mdp), RandomPolicy(options), "garnet",
                       Description(options)) {}

}  // namespace rkhs::reference
