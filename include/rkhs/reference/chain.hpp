// rkhs/reference/chain.hpp — the continuous-state chain on [0,1]^d with Q^pi known to high
// accuracy (the reference problem for the Gaussian, Sobolev (Matern) and NTK regimes).
//
// State s in [0,1]^d, actions a = 0..A-1. Action a shifts every coordinate by
// delta_a = shift * (a - (A-1)/2); Gaussian noise of standard deviation `noise` is added per
// coordinate and the result is clipped to the box:
//     s'_k = clip(s_k + delta_a + noise * xi_k, 0, 1),   xi ~ N(0, I_d).
// The policy is fixed, stochastic and state independent: pi(a) = (a + 1) / (A (A + 1) / 2).
// The reward is additive over coordinates, r(s, a) = (1/d) sum_k rho(s_k, a), with
//     smooth:   rho(x, a) = cos(2 pi (x - c_a))             (infinitely smooth: Gaussian regime)
//     sobolev:  rho(x, a) = |x - c_a|^q                     (Sobolev H^{q + 1/2 - eps}: Matern)
// and centres c_a = (a + 1) / (A + 1). nu = uniform on [0,1]^d.
//
// Exact reduction to one dimension: since pi does not depend on the state, the action sequence
// is i.i.d. pi and independent of the states, and given the actions the coordinates move
// independently; by linearity of expectation Q^pi(s, a) = (1/d) sum_k q(s_k, a), where q is
// Q^pi of the one-dimensional chain (d = 1) with reward rho. So Q^pi is exact in every d up to
// the 1-D discretization, which can be made very fine.
//
// The 1-D solve (Nystrom's method for the integral equation V = r_pi + gamma P_pi V): m uniform
// nodes y_j on [0,1], the transition operator
//     (P_a V)(x) = Phi(-(x + delta_a)/sigma) V(0) + (1 - Phi((1 - x - delta_a)/sigma)) V(1)
//                  + int_0^1 V(y) phi_sigma(y - x - delta_a) dy
// (the clipped mass sits on the two end points exactly), the integral by the trapezoid rule with
// its weights rescaled so each row's interior mass equals Phi((1-x-delta_a)/sigma) -
// Phi(-(x+delta_a)/sigma) exactly; V at the nodes by one dense LU of I - gamma sum_a pi_a P_a.
// Then q(x, a) = rho(x, a) + gamma g_a(x) with g_a = P_a V, which is C^infinity (a Gaussian
// convolution of a bounded function) whatever rho is: g_a is tabulated at the nodes and
// interpolated by 4-point Lagrange (error O(h^4 / sigma^4)), rho is added exactly. The
// discretization error is measured by solving again on the halved grid ((m + 1) / 2 nodes) and
// comparing on the L-infinity grid: DiscretizationError() (the trapezoid rule is O(h^2), so the
// fine solution's own error is about a third of that figure).
#pragma once

#include <Eigen/Dense>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/reference/reference_problem.hpp"

namespace rkhs::reference {

/// The reward family rho of the chain (see above).
enum class ChainReward { kSmooth, kSobolev };
constexpr auto EnumNamesOf(ChainReward) {
  return base::EnumTable<ChainReward, 2>{
      "chain reward", {{{ChainReward::kSmooth, "smooth"}, {ChainReward::kSobolev, "sobolev"}}}};
}

/// The validity rule of a 1-D quadrature node count: odd (so the halved grid nests), in [9, 20001].
inline auto ChainNodesRule() {
  return base::All(
      base::InRange(9, 20001),
      base::Rule<int>(
          [](const int& v) { return v % 2 == 1 ? std::string() : std::string("must be odd"); },
          "odd"));
}

struct ChainOptions {
  int dim = 1;          ///< d in [1, 16]
  int num_actions = 3;  ///< A in [1, 16]
  /// Shift per action step, in state units (delta_a = shift (a - (A-1)/2)). Default 0.1.
  double shift = 0.1;
  /// Transition noise sigma > 0 per coordinate. Default 0.1: a few grid cells of any kernel
  /// bandwidth, and smooth enough that the quadrature converges fast.
  double noise = 0.1;
  /// Discount in [0, 1). Default 0.9 (the horizon 10 keeps the Q range moderate).
  double gamma = 0.9;
  ChainReward reward = ChainReward::kSmooth;  ///< smooth (Gaussian regime) or sobolev (Matern)
  /// sobolev: the exponent q > 0 of |x - c_a|^q (Q^pi is in H^{q + 1/2 - eps}). Default 2.5.
  double reward_power = 2.5;
  /// Quadrature nodes m >= 9 of the 1-D solve (odd, so the halved grid nests). Default 2001:
  /// one LU of 2001 x 2001, halved-grid discretization estimate 2.7e-7 to 4.4e-6 (README).
  int nodes = 2001;
  /// Points per dimension of the L-infinity grid (including the end points); 0 picks
  /// max(3, round(20000^(1/d))) so the grid has about 2e4 states in every d. Default 0.
  int grid_points = 0;

  static const base::OptionSchema<ChainOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// A state-dependent policy: pi(a | S_i) for the rows of S (n x d) as an n x A matrix whose rows
/// are probabilities.
using ChainPolicy = std::function<Eigen::MatrixXd(const Eigen::Ref<const Eigen::MatrixXd>& states)>;

class ChainProblem final : public ReferenceProblem {
 public:
  /// Solves the 1-D problem (and the halved-grid one for DiscretizationError). Throws
  /// rkhs::Error for invalid options.
  explicit ChainProblem(ChainOptions options);

  const ChainOptions& options() const { return options_; }
  int dim() const override { return options_.dim; }
  int num_actions() const override { return options_.num_actions; }
  double gamma() const override { return options_.gamma; }
  base::Transitions Sample(Eigen::Index n, std::mt19937_64& rng) const override;
  Eigen::MatrixXd Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd LinfGrid() const override;
  double DiscretizationError() const override { return discretization_error_; }
  std::string Describe() const override;
  /// q + 1/2 for the sobolev reward (Q^pi = rho + gamma g_a with g_a C^infinity, and
  /// |x - c|^q is in H^s exactly for s < q + 1/2), +infinity for the smooth one.
  double QSmoothness() const override;

  /// The 1-D reward rho(x, a).
  double Rho(double x, int a) const;
  /// The per-coordinate reward r(s, a) = (1/d) sum_k rho(s_k, a).
  double Reward(const Eigen::Ref<const Eigen::VectorXd>& s, int a) const;
  /// The state-independent policy pi(a), A entries.
  const Eigen::VectorXd& action_probs() const { return pi_; }
  /// One transition s' from s under a (the generator's next draws).
  Eigen::VectorXd Step(const Eigen::Ref<const Eigen::VectorXd>& s, int a,
                       std::mt19937_64& rng) const;
  /// q(x, a) of the 1-D chain at a point x in [0, 1].
  double OneDimQ(double x, int a) const;
  /// n transitions as Sample(n, rng) but under a state-dependent policy: s_i ~ U[0,1]^d (all n
  /// states drawn first), a_i ~ behavior(s_i) (the policy itself when `behavior` is empty),
  /// s'_i ~ P(. | s_i, a_i), a'_i ~ policy(s'_i), and next_action_probs = policy(s'): with the
  /// expected next action the fixed point is Q^policy whatever the behaviour. Throws
  /// rkhs::Error if a policy's output is not n x A rows of probabilities (within 1e-9).
  base::Transitions SampleUnder(Eigen::Index n, std::mt19937_64& rng, const ChainPolicy& policy,
                                const ChainPolicy& behavior = {}) const;
  /// The 1-D solve's P_a at m >= 2 uniform nodes y_j = j / (m - 1), one m x m matrix per action
  /// (d = 1 dynamics): the clipped mass on the end nodes, the interior by the rescaled trapezoid
  /// weights, so every row sums to 1 and the nodes with P_a are a finite MDP.
  std::vector<Eigen::MatrixXd> TransitionMatrices(int m) const;

 private:
  struct Table {  // a 1-D solve on m nodes
    int m = 0;
    Eigen::MatrixXd g;  // m x A: g_a(y_j) = (P_a V)(y_j)
  };
  Table Solve(int m) const;
  double Interpolate(const Table& t, double x, int a) const;
  int GridPoints() const;  // of the L-infinity grid, per dimension
  ChainOptions options_;
  Eigen::VectorXd pi_;
  Table fine_;
  double discretization_error_ = 0.0;
};

/// Q^pi of the one-dimensional chain (options().dim == 1) for a state-dependent policy pi(a | x)
/// (open problem (c): Q^{pi_k} of a mirror-descent iterate pi_k, exactly).
///
/// The same Nystrom method as ChainProblem's solve, with the policy evaluated at the nodes y_j:
///     V(y_i) = sum_a pi(a | y_i) [rho(y_i, a) + gamma (P_a V)(y_i)],
/// one dense LU of I - gamma sum_a diag(pi(a | y)) P_a, then q(x, a) = rho(x, a) + gamma
/// (P_a V)(x) with P_a V tabulated at the nodes and interpolated by 4-point Lagrange. For a
/// constant policy this is ChainProblem's own solve. The discretization error is measured as
/// there: the solve on the nested halved grid (the policy at every other node) against the fine
/// one, max over 4 (m - 1) + 1 points and every action. The transition matrices of both grids
/// are built once in the constructor (2 A m^2 doubles: 96 MB at m = 2001, A = 3; 15 MB at 801).
struct ChainPolicySolution {
  Eigen::VectorXd v;                  ///< V^pi at the fine nodes (m)
  Eigen::MatrixXd g;                  ///< (P_a V^pi)(y_j): m x A
  Eigen::MatrixXd policy;             ///< pi(a | y_j): m x A, as the policy returned it
  double discretization_error = 0.0;  ///< max |q_m - q_{(m+1)/2}| (see above)
};

class ChainPolicyEvaluator {
 public:
  /// Throws rkhs::Error unless problem.dim() == 1 and nodes is odd and in [9, 20001].
  ChainPolicyEvaluator(const ChainProblem& problem, int nodes);

  const ChainProblem& problem() const { return problem_; }
  /// The fine nodes y_j = j / (m - 1) as an m x 1 matrix of states.
  const Eigen::MatrixXd& nodes() const { return nodes_; }

  /// Q^pi for `policy` (evaluated at the fine and the halved nodes). Throws rkhs::Error if the
  /// policy's output is not rows of probabilities of the right shape.
  ChainPolicySolution Evaluate(const ChainPolicy& policy) const;
  /// Q^pi(S_i, a): S.rows() x A for 1-D states S (n x 1, in [0, 1]).
  Eigen::MatrixXd Q(const ChainPolicySolution& solution,
                    const Eigen::Ref<const Eigen::MatrixXd>& states) const;
  /// V^pi(S_i) = sum_a pi(a | S_i) Q^pi(S_i, a), with pi(. | S) given (n x A).
  Eigen::VectorXd V(const ChainPolicySolution& solution,
                    const Eigen::Ref<const Eigen::MatrixXd>& states,
                    const Eigen::Ref<const Eigen::MatrixXd>& policy_at_states) const;
  /// The optimal Q* by policy iteration on the nodes (greedy in Q at the nodes; stops when the
  /// greedy actions repeat, at most max_iterations evaluations). Its `policy` is the greedy one.
  ChainPolicySolution Optimal(int max_iterations = 100) const;

 private:
  ChainPolicySolution SolveOn(const std::vector<Eigen::MatrixXd>& P,
                              const Eigen::MatrixXd& pi_nodes) const;
  ChainProblem problem_;
  Eigen::MatrixXd nodes_, coarse_nodes_;
  std::vector<Eigen::MatrixXd> fine_P_, coarse_P_;
};

/// A standard normal draw from two uniforms of `rng` (Box-Muller, cosine branch): the same on
/// every platform (base::Uniform01), unlike std::normal_distribution.
double StandardNormal(std::mt19937_64& rng);

}  // namespace rkhs::reference
