// rkhs/reference/tabular_reference.hpp — a finite MDP with a fixed stochastic policy as a
// reference problem (the tabular regime): Q^pi exact by tabular::EvaluatePolicy (sparse LU, exact
// to round-off), states encoded as the one coordinate s in {0, ..., S-1} (so the delta kernel
// [s == s'] is the tabular kernel), nu = uniform over the states, the L-infinity grid every
// state. The Garnet (garnet_reference.hpp) and the kinked chain on S nodes (kinked_chain.hpp)
// are built on it.
#pragma once

#include <string>

#include "rkhs/reference/reference_problem.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::reference {

class TabularReference : public ReferenceProblem {
 public:
  /// Sample draws next states from dense rows of P, (S A) x S doubles: S^2 A <= 10^8 keeps that
  /// copy within 800 MB.
  static constexpr double kMaxDenseEntries = 1e8;

  /// `name` prefixes error messages ("garnet"), `description` is Describe()'s line. Throws
  /// rkhs::Error for an invalid MDP (TabularMdp::Validate), a policy that is not S x A rows of
  /// probabilities, or S^2 A > kMaxDenseEntries.
  TabularReference(tabular::TabularMdp mdp, Eigen::MatrixXd pi, std::string name,
                   std::string description);

  int dim() const override { return 1; }
  int num_actions() const override { return mdp_.num_actions; }
  double gamma() const override { return mdp_.gamma; }
  base::Transitions Sample(Eigen::Index n, std::mt19937_64& rng) const override;
  Eigen::MatrixXd Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd LinfGrid() const override;
  double DiscretizationError() const override { return 0.0; }
  std::string Describe() const override { return description_; }

  const tabular::TabularMdp& mdp() const { return mdp_; }
  const Eigen::MatrixXd& policy() const { return pi_; }  ///< S x A
  const Eigen::MatrixXd& q() const { return q_; }        ///< S x A, exact Q^pi

 private:
  int StateIndex(double s, Eigen::Index row) const;
  tabular::TabularMdp mdp_;
  Eigen::MatrixXd pi_, q_, rewards_;
  Eigen::MatrixXd dense_p_;  // (S A) x S
  std::string name_, description_;
};

}  // namespace rkhs::reference
