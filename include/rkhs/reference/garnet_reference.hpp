// rkhs/reference/garnet_reference.hpp — the tabular reference problem (the
// tabular regime): a random Garnet MDP (rkhs::tabular::Garnet) with a fixed random stochastic policy,
// Q^pi exact by tabular::EvaluatePolicy (sparse LU, exact to round-off), states encoded as the
// one coordinate s in {0, ..., S-1} (so the delta kernel [s == s'] is the tabular kernel),
// nu = uniform over the states. The L-infinity grid is every state.
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/reference/reference_problem.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::reference {

struct GarnetReferenceOptions {
  /// Sample draws next states from dense rows of P, (S A) x S doubles: S^2 A <= 10^8 keeps that
  /// copy within 800 MB (checked with the MDP's own bounds, tabular::GarnetOptions).
  static constexpr double kMaxDenseEntries = 1e8;

  /// The MDP: tabular::GarnetOptions' keys (states, actions, branching, gamma, mdp_seed); its
  /// seed also draws the policy. Default S = 50, A = 2, branching 5, gamma 0.9, seed 0.
  tabular::GarnetOptions mdp{.num_states = 50, .num_actions = 2, .branching = 5};
  /// pi(.|s) = softmax(temperature * z_s), z_s ~ U[0,1)^A from the MDP seed. Default 2: clearly
  /// stochastic and clearly non-uniform.
  double policy_temperature = 2.0;

  static const base::OptionSchema<GarnetReferenceOptions>& Schema();
  bool IsValid(std::string* why) const;
};

class GarnetReference final : public ReferenceProblem {
 public:
  /// Throws rkhs::Error for invalid options.
  explicit GarnetReference(GarnetReferenceOptions options);

  int dim() const override { return 1; }
  int num_actions() const override { return mdp_.num_actions; }
  double gamma() const override { return mdp_.gamma; }
  base::Transitions Sample(Eigen::Index n, std::mt19937_64& rng) const override;
  Eigen::MatrixXd Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd LinfGrid() const override;
  double DiscretizationError() const override { return 0.0; }
  std::string Describe() const override;

  const tabular::TabularMdp& mdp() const { return mdp_; }
  const Eigen::MatrixXd& policy() const { return pi_; }  ///< S x A
  const Eigen::MatrixXd& q() const { return q_; }        ///< S x A, exact Q^pi

 private:
  int StateIndex(double s, Eigen::Index row) const;
  GarnetReferenceOptions options_;
  tabular::TabularMdp mdp_;
  Eigen::MatrixXd pi_, q_, rewards_;
  Eigen::MatrixXd dense_p_;  // (S A) x S
};

}  // namespace rkhs::reference
