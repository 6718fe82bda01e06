// rkhs/reference/garnet_reference.hpp — the tabular reference problem (the
// tabular regime): a random Garnet MDP (rkhs::tabular::Garnet) with a fixed random stochastic
// policy, as a TabularReference (tabular_reference.hpp): Q^pi exact by tabular::EvaluatePolicy,
// states encoded as the one coordinate s in {0, ..., S-1}, nu = uniform over the states, the
// L-infinity grid every state.
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/reference/tabular_reference.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::reference {

struct GarnetReferenceOptions {
  /// The dense copy of P (TabularReference::kMaxDenseEntries), checked with the MDP's own bounds
  /// (tabular::GarnetOptions) before the MDP is built.
  static constexpr double kMaxDenseEntries = TabularReference::kMaxDenseEntries;

  /// The MDP: tabular::GarnetOptions' keys (states, actions, branching, gamma, mdp_seed); its
  /// seed also draws the policy. Default S = 50, A = 2, branching 5, gamma 0.9, seed 0.
  tabular::GarnetOptions mdp{.num_states = 50, .num_actions = 2, .branching = 5};
  /// pi(.|s) = softmax(temperature * z_s), z_s ~ U[0,1)^A from the MDP seed. Default 2: clearly
  /// stochastic and clearly non-uniform.
  double policy_temperature = 2.0;

  static const base::OptionSchema<GarnetReferenceOptions>& Schema();
  bool IsValid(std::string* why) const;
};

class GarnetReference final : public TabularReference {
 public:
  /// Throws rkhs::Error for invalid options.
  explicit GarnetReference(GarnetReferenceOptions options);
};

}  // namespace rkhs::reference
