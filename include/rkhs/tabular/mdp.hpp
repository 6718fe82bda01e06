// rkhs/tabular_mdp.hpp — finite MDPs (S, A, P, mu0, gamma, features psi, reward theta . psi)
// shared by policy optimisation and inverse RL (docs/design.md §5-6), their JSON format
// (docs/interfaces.md "Tabular MDP JSON"), the standard instances (Kakade's two-state MDP, Garnet
// MDPs, gridworlds) and exact policy evaluation.
//
// P is an Eigen::SparseMatrix with one row per state-action pair, row index s * A + a, and one
// column per next state s', so gridworlds of 10^6 states fit in memory (nnz ~ 5 S A). Policies,
// rewards and Q-functions are dense S x A matrices (row s, column a).
#pragma once

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <cstdint>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::tabular {

/// A finite discounted MDP with linear rewards r(s, a) = theta . psi(s, a).
struct TabularMdp {
  using SparseMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor>;

  int num_states = 0;   ///< S >= 1
  int num_actions = 0;  ///< A >= 1
  double gamma = 0.9;   ///< discount in [0, 1)
  /// (S * A) x S, P(s' | s, a) at row s * A + a, column s'; rows sum to 1.
  SparseMatrix transitions;
  /// S, the initial distribution mu0 (sums to 1).
  Eigen::VectorXd initial;
  /// (S * A) x d features psi(s, a) at row s * A + a; EMPTY (0 x 0) means one-hot, d = S * A,
  /// stored implicitly (so large MDPs do not materialise an identity).
  Eigen::MatrixXd features;
  /// d reward weights; r(s, a) = theta . psi(s, a) (= theta[s * A + a] for one-hot features).
  Eigen::VectorXd theta;
  /// IRL: the KL weight beta > 0 of the dual (docs/design.md §6). Default 1.
  double beta = 1.0;
  /// IRL, optional: S x A expert occupancy rho_E (non-negative, sums to 1) or 0 x 0.
  Eigen::MatrixXd expert_occupancy;

  Eigen::Index Row(int s, int a) const { return static_cast<Eigen::Index>(s) * num_actions + a; }
  bool one_hot_features() const { return features.size() == 0; }
  /// d: features.cols(), or S * A for one-hot features.
  Eigen::Index feature_dim() const;
  /// S x A matrix of r(s, a) = theta . psi(s, a).
  Eigen::MatrixXd Rewards() const;
  /// Throws rkhs::Error naming the field and the offending state / action (or index): wrong
  /// sizes, non-finite numbers, negative probabilities, transition rows or `initial` not
  /// summing to 1 within 1e-9, gamma outside [0, 1), beta <= 0, a bad expert occupancy.
  void Validate() const;
};

/// Parses docs/interfaces.md's JSON (text from `source`, used in messages) and validates it. Throws
/// rkhs::Error naming the source, the field and the state / action on malformed input.
TabularMdp ParseTabularMdpJson(const std::string& text, const std::string& source = "<json>");
/// Reads and parses a file.
TabularMdp LoadTabularMdpJson(const std::string& path);
/// docs/interfaces.md's JSON (dense transitions, 17 significant digits). Features are written only
/// when not one-hot, expert_occupancy only when present. Throws if S * A * S > 10^8 (the dense
/// JSON would not be useful).
std::string TabularMdpToJson(const TabularMdp& mdp);
/// The size check of TabularMdpToJson alone (S * A * S <= 10^8), for callers that must refuse
/// before the work that precedes the output (`rkhs irl case` solves for the expert first).
void CheckDenseJsonSize(long long num_states, long long num_actions);
/// Writes TabularMdpToJson to PATH.tmp and renames it to PATH.
void SaveTabularMdpJson(const std::string& path, const TabularMdp& mdp);

// ---- instances
// -----------------------------------------------------------------------------------

/// Kakade (2001, "A natural policy gradient")'s two-state MDP, as in seed 000: deterministic;
/// action 0 stays, action 1 moves to the other state; staying in state 0 pays 1, staying in
/// state 1 pays 2, moving pays 0. One-hot features, theta = (1, 0, 2, 0). The optimal policy
/// moves from state 0 and stays in state 1 (for gamma > 1/2). mu0 = (initial0, 1 - initial0).
TabularMdp KakadeTwoStateMdp(double gamma = 0.9, double initial0 = 0.5);

/// Random Garnet MDPs (Archibald, McKinnon & Thomas 1995; Bhatnagar et al. 2009): every (s, a)
/// reaches `branching` distinct next states drawn uniformly, with probabilities given by the
/// gaps between branching - 1 sorted U(0, 1) cut points; rewards r(s, a) ~ U[0, 1); mu0
/// uniform; one-hot features. Deterministic for a seed.
///
/// The one owner of a Garnet's parameters: every config that builds a Garnet nests these keys
/// (states, actions, branching, gamma, mdp_seed), so all of them accept the same values. The
/// bounds are the instance's own, not an algorithm's:
///   states     S in [1, 10^6] (the gridworlds' size),
///   actions    A in [1, 1000] (one action is a valid, if trivial, MDP),
///   branching  in [1, S] (distinct next states),
///   gamma      in [0, 1) (TabularMdp::Validate's range),
/// and S * A * branching <= kMaxTransitionEntries = 10^8 (memory), checked before anything is
/// allocated. A consumer with a tighter need checks it on top (reference::GarnetReferenceOptions:
/// S^2 A <= 10^8 for its dense copy of P).
struct GarnetOptions {
  /// P stores S A branching (value, column) pairs of 8 + 4 bytes: 10^8 entries are 1.2 GB,
  /// built in O(S A branching) time. Above that a Garnet is no longer a tabular test problem.
  static constexpr double kMaxTransitionEntries = 1e8;
  static constexpr int kMaxStates = 1000000;  ///< states (and branching) <= 10^6
  static constexpr int kMaxActions = 1000;    ///< actions <= 1000

  int num_states = 10;     ///< states: S in [1, 10^6]
  int num_actions = 2;     ///< actions: A in [1, 1000]
  int branching = 3;       ///< branching: next states per (s, a), in [1, S]
  double gamma = 0.9;      ///< gamma: discount in [0, 1)
  std::uint64_t seed = 0;  ///< mdp_seed: the seed of the transitions and rewards

  /// Keys states, actions, branching, gamma, mdp_seed (the keys of the committed configs).
  static const base::OptionSchema<GarnetOptions>& Schema();
  /// The schema's rules; false with "key = value: must be ..." in *why.
  bool IsValid(std::string* why) const;
};
/// Throws rkhs::Error "Garnet: key = value: must be ..." for invalid options.
TabularMdp Garnet(const GarnetOptions& options);
/// Garnet(GarnetOptions) from the fields in order (tests and examples).
TabularMdp Garnet(int num_states, int num_actions, int branching, std::uint64_t seed,
                  double gamma = 0.9);

/// A width x height gridworld, state s = y * width + x. Actions 0..3 = up (+y), right (+x),
/// down (-y), left (-x); a move into the border stays. With probability `slip` the action is
/// replaced by a uniformly random one of the four (so the intended move has 1 - 3 slip / 4).
/// The goal cell (default the last, (width-1, height-1)) is absorbing and pays `goal_reward`
/// for every action; every other (s, a) pays `step_reward`. mu0 is a point mass on `start`
/// (default 0). One-hot features. Sparse: at most 5 entries per row, so 10^6 states are fine.
struct GridworldOptions {
  int width = 5;
  int height = 5;
  double slip = 0.1;  ///< in [0, 1]
  double gamma = 0.95;
  double goal_reward = 1.0;
  double step_reward = 0.0;
  int start = 0;  ///< start state index
  int goal = -1;  ///< goal state index; -1: the last state
  bool IsValid(std::string* why) const;
};
TabularMdp Gridworld(const GridworldOptions& options);

/// The parameters of the standard instances that MakeInstance builds by name: each instance
/// reads its own member (kakade: gamma and initial0; garnet; gridworld).
struct InstanceOptions {
  double kakade_gamma = 0.9;     ///< kakade: discount
  double kakade_initial0 = 0.5;  ///< kakade: mu0(state 0)
  GarnetOptions garnet;          ///< garnet
  GridworldOptions gridworld;    ///< gridworld
};
/// The names MakeInstance knows, in order: "kakade", "garnet", "gridworld".
const std::vector<std::string>& InstanceNames();
/// "" if `name` is one of InstanceNames(), else "must be kakade, garnet or gridworld" (the
/// message of a validity rule).
std::string CheckInstanceName(const std::string& name);
/// The instance `name` (KakadeTwoStateMdp, Garnet or Gridworld) with its options. Throws
/// rkhs::Error "instance = NAME: must be kakade, garnet or gridworld" for an unknown name, and
/// the instance's own error for invalid options.
TabularMdp MakeInstance(const std::string& name, const InstanceOptions& options);

// ---- exact policy evaluation
// -------------------------------------------------------------------------

/// Throws rkhs::Error naming the state unless pi is S x A, finite, non-negative and every row
/// sums to 1 within 1e-9.
void CheckPolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi);
/// P_pi (S x S): P_pi(s, s') = sum_a pi(a | s) P(s' | s, a).
TabularMdp::SparseMatrix PolicyTransitions(const TabularMdp& mdp,
                                           const Eigen::Ref<const Eigen::MatrixXd>& pi);

struct PolicyEvaluationOptions {
  enum class Method {
    kSparseLu,  ///< Eigen::SparseLU (COLAMD) on I - gamma P_pi: exact to round-off
    kBiCgStab,  ///< Eigen::BiCGSTAB with a diagonal preconditioner: for very large MDPs
  };
  Method method = Method::kSparseLu;
  double tolerance = 1e-12;    ///< BiCGSTAB relative residual
  int max_iterations = 10000;  ///< BiCGSTAB
};

/// V^pi and Q^pi of a policy.
struct PolicyValues {
  Eigen::VectorXd v;             ///< S: V^pi = (I - gamma P_pi)^{-1} r_pi
  Eigen::MatrixXd q;             ///< S x A: Q^pi(s, a) = r(s, a) + gamma sum_s' P(s'|s,a) V^pi(s')
  double expected_return = 0.0;  ///< mu0 . V^pi (discounted)
  double relative_residual = 0.0;  ///< |(I - gamma P_pi) V - r_pi| / |r_pi|
  int iterations = 0;              ///< BiCGSTAB iterations (0 for LU)
};

/// Exact policy evaluation with the MDP's reward (Rewards()) or with a given S x A reward.
/// Throws rkhs::Error for an invalid policy, and if the solve fails (singular / not converged).
PolicyValues EvaluatePolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi,
                            const PolicyEvaluationOptions& options = {});
PolicyValues EvaluatePolicy(const TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& pi,
                            const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                            const PolicyEvaluationOptions& options = {});

/// How DiscountedOccupancy solves (I - gamma P_pi^T) rho = (1 - gamma) mu0. The direct methods
/// give the same answer to round-off (the system is an M-matrix, cond_1 <= (1 + gamma) / (1 -
/// gamma)); anderson to its guaranteed l1 bound OccupancyOptions::tolerance.
enum class OccupancyMethod {
  kAuto,      ///< dense LU for S <= OccupancyOptions::dense_max_states, else UMFPACK
  kDenseLu,   ///< Eigen partial-pivot LU on the dense S x S matrix: O(S^3), small MDPs
  kSparseLu,  ///< Eigen::SparseLU (COLAMD)
  kUmfpack,   ///< SuiteSparse UMFPACK: large sparse MDPs (gridworlds of 10^6 states)
  /// Anderson-accelerated sweeps rho <- (1 - gamma) mu0 + gamma P_pi^T rho from a warm start
  /// (the previous occupancy in reward-update loops): no factorization, O(nnz(P)) per sweep,
  /// stopped when |rho - rho*|_1 <= tolerance is guaranteed (gamma-contraction in l1).
  kAnderson,
};
constexpr auto EnumNamesOf(OccupancyMethod) {
  return base::EnumTable<OccupancyMethod, 5>{"occupancy method",
                                             {{{OccupancyMethod::kAuto, "auto"},
                                               {OccupancyMethod::kDenseLu, "dense-lu"},
                                               {OccupancyMethod::kSparseLu, "sparse-lu"},
                                               {OccupancyMethod::kUmfpack, "umfpack"},
                                               {OccupancyMethod::kAnderson, "anderson"}}}};
}

struct OccupancyOptions {
  /// The linear solver. Default auto: dense LU while it is cheap, UMFPACK beyond.
  OccupancyMethod method = OccupancyMethod::kAuto;
  /// auto: the largest S solved densely. Default 1000 (a dense 1000 x 1000 LU takes ~30 ms;
  /// beyond it the O(S^3) cost and S^2 memory lose to a sparse factorization).
  int dense_max_states = 1000;
  /// anderson: the guaranteed bound on |rho - rho*|_1 (rho sums to 1). Default 1e-12: relative
  /// error <= 1e-12 / rho(s) at any state, below 2e-5 at the 10^6-state gridworld's smallest
  /// occupancy (1 - gamma) / S with mu0 uniform.
  double tolerance = 1e-12;
  /// anderson: sweeps cap (reached: rkhs::Error with the bound reached). Default 100000.
  int max_iterations = 100000;
  /// anderson: the residual differences the mixer keeps. Default 10 (at 10^6 gridworld states
  /// ~45% fewer sweeps than 5 once warm-started, docs/performance.md).
  int anderson_depth = 10;

  /// Keys method, dense_max_states, tolerance, max_iterations, anderson_depth.
  static const base::OptionSchema<OccupancyOptions>& Schema();
  /// Schema().Validate.
  bool IsValid(std::string* why) const;
};

/// Normalised discounted occupancy rho(s, a) = rho(s) pi(a | s) with
/// (I - gamma P_pi^T) rho = (1 - gamma) mu0; S x A, sums to 1. Throws rkhs::Error for an invalid
/// policy or options, or a failed factorization.
Eigen::MatrixXd DiscountedOccupancy(const TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                    const OccupancyOptions& options = {});
/// The state occupancy rho(s) alone (S), by the same solve. `warm` (S, optional): anderson's
/// starting point (the other methods ignore it); `sweeps` (optional): anderson's sweep count
/// (0 for the direct methods).
Eigen::VectorXd DiscountedStateOccupancy(const TabularMdp& mdp,
                                         const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                         const OccupancyOptions& options = {},
                                         const Eigen::VectorXd* warm = nullptr,
                                         int* sweeps = nullptr);

/// How SolveTransitionSystemAnderson stops, and the names its error message gives the fields.
struct TransitionSolveOptions {
  double tolerance = 1e-12;    ///< the guaranteed bound (absolute, in the system's norm)
  int depth = 10;              ///< Anderson's mixer depth
  int max_iterations = 100000; ///< sweeps cap
  std::string tolerance_name = "tolerance", max_iterations_name = "max_iterations";
};

/// The two linear systems of pi's transitions without a factorization: x with (I - gamma P_pi) x
/// = b (policy evaluation; `transpose` false) or (I - gamma P_pi^T) x = b (occupancy-type;
/// `transpose` true), b of any sign, by Anderson(depth)-accelerated sweeps x <- T x = b + gamma
/// P_pi x (resp. P_pi^T x, scattered from P's rows), from `warm` (S, optional) or b / (1 - gamma).
/// T is a gamma-contraction in the sup norm (resp. l1: P_pi^T is column-stochastic), so |T x -
/// x*| <= gamma / (1 - gamma) |T x - x| for any x; the solve returns T x once that bound is <=
/// options.tolerance or the change is at the round-off floor, and throws rkhs::Error ("`what`:
/// anderson reached ..., above TOLERANCE_NAME = ..., in N sweeps (MAX_ITERATIONS_NAME)") when the
/// cap comes first. `sweeps` (optional): the sweeps taken. Serial, in a fixed order: the result
/// does not depend on the thread count.
Eigen::VectorXd SolveTransitionSystemAnderson(const TabularMdp& mdp,
                                              const Eigen::Ref<const Eigen::MatrixXd>& pi,
                                              const Eigen::Ref<const Eigen::VectorXd>& b,
                                              bool transpose, const TransitionSolveOptions& options,
                                              const Eigen::VectorXd* warm, int* sweeps,
                                              const std::string& what);

/// Optimal values by value iteration, stopped when the sup-norm change is <= tolerance * (1 -
/// gamma) / gamma (so |V - V*| <= tolerance), or after max_iterations.
struct OptimalValues {
  Eigen::VectorXd v;       ///< S, V*
  Eigen::MatrixXd q;       ///< S x A, Q*
  Eigen::MatrixXd policy;  ///< S x A deterministic greedy policy (lowest action on ties)
  int iterations = 0;
  bool converged = false;
};
OptimalValues ValueIteration(const TabularMdp& mdp, double tolerance = 1e-10,
                             int max_iterations = 100000);

}  // namespace rkhs::tabular
