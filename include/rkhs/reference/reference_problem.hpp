// rkhs/reference/reference_problem.hpp — a policy-evaluation problem whose Q^pi is known to high
// accuracy: what the sample-complexity experiments (seed 004's convergence rates) fit
// fixed-point KRR on and measure ||Q^pi - Q_hat|| against.
//
// A problem fixes a state space, A discrete actions, a discount gamma, a fixed stochastic policy
// pi and a sampling distribution nu over states. Sample(n) draws the data of seed 004's
// representer theorem: s_i ~ nu, a_i ~ pi(.|s_i), s'_i ~ P(.|s_i, a_i), a'_i ~ pi(.|s'_i), with
// r_i = r(s_i, a_i) and pi(.|s'_i) (so both next-action forms of rkhs::eval can be used). Q(S)
// is the reference Q^pi at arbitrary states; LinfGrid() the states where the sup-norm error is
// measured.
#pragma once

#include <Eigen/Dense>
#include <random>
#include <string>

#include "rkhs/base/transitions.hpp"

namespace rkhs::reference {

class ReferenceProblem {
 public:
  virtual ~ReferenceProblem() = default;

  virtual int dim() const = 0;          ///< state dimension d
  virtual int num_actions() const = 0;  ///< A
  virtual double gamma() const = 0;     ///< discount

  /// n transitions (s, a) ~ nu x pi, s' ~ P, a' ~ pi, rewards r(s, a), pi(.|s') and done = 0
  /// (the problems are continuing). Deterministic for the generator's state.
  virtual base::Transitions Sample(Eigen::Index n, std::mt19937_64& rng) const = 0;
  /// Q^pi(S_i, a) for every action: S.rows() x A. Throws rkhs::Error for states outside the
  /// state space or of the wrong dimension.
  virtual Eigen::MatrixXd Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const = 0;
  /// pi(a | S_i): S.rows() x A.
  virtual Eigen::MatrixXd Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const = 0;
  /// The states where ||Q^pi - Q_hat||_inf is measured (every action at each), one per row.
  virtual Eigen::MatrixXd LinfGrid() const = 0;
  /// An estimate of max |Q_reference - Q^pi| over LinfGrid() x actions (0 for exact solutions),
  /// measured (for discretized problems: the solve on the halved grid against this one).
  virtual double DiscretizationError() const = 0;
  /// One line: the problem and its parameters.
  virtual std::string Describe() const = 0;
  /// The Sobolev smoothness s of Q^pi that seed 004's Sobolev rate n^{-s/(2s+d)} refers to: the
  /// supremum of the s with Q^pi in H^s (+infinity for an infinitely smooth Q^pi; 0 when not
  /// defined, e.g. on a finite state set).
  virtual double QSmoothness() const { return 0.0; }
};

}  // namespace rkhs::reference
