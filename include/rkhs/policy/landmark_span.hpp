// rkhs/policy/landmark_span.hpp — RKHS-PPO at constant cost per iteration: Q_hat_k and the
// policy's logits in one landmark span (docs/design.md §4.4).
//
// Z = {(z_l, b_l)} is a dictionary of state-action atoms (standardized states), grown online by
// Engel, Mannor and Meir's approximate-linear-dependence (ALD) test, per action block:
//   (s, a) is added when  delta(s, a) = k(s, s) - k_a(s)^T K_a^{-1} k_a(s) > nu,
//   k_a(s) = k_S(Z_a, s) over action a's atoms, K_a = k_S(Z_a, Z_a) = L_a L_a^T (kept by
//   rank-one extension of the Cholesky factor: each pivot is sqrt(delta) > sqrt(nu)),
// until the dictionary holds max_size atoms (then it is frozen). Every f in span k(Z, .) is
//   f(s, a) = sum_{l : b_l = a} theta_l k_S(s, z_l),
// so the mirror step f_{k+1} = f_k + Delta_k Q_hat_k is theta += Delta_k alpha_k on one vector of
// size m (atoms added later start at 0), evaluation costs m kernel values per state, memory
// is constant in k, and nothing is compressed.
//
// Q_hat_k is the fixed-point fit restricted to the span (the kernel-LSTD / Nystrom form of
// rkhs::eval's nystrom solver, with these landmarks), on every replayed transition i <= n:
//   (Phi^T (Phi - gamma G_k) + lambda n K_ZZ) alpha = Phi^T r,
//   Phi_il = k_S(s_i, z_l) [b_l = a_i],
//   G_k,il = (1 - done_i) pi_k(b_l | s'_i) k_S(s'_i, z_l)       (the next action in expectation
//                                                                 under pi_k: off-policy-correct)
// solved in whitened coordinates (alpha = L^-T w, L = blockdiag L_a):
//   (L^-1 Phi^T (Phi - gamma G_k) L^-T + lambda n I) w = L^-1 Phi^T r.
// Phi^T Phi is a running sum over the replay (pi_k does not enter; added per batch, subtracted
// when a batch leaves the window, recomputed when atoms are added); Phi^T G_k is recomputed each
// fit from cached features (pi_k(. | s') from the cached next-state features and theta).
// Cost per fit: n m (pi_k at next states, G_k) + sum_a n_a m_a m (Phi^T G_k) + m^3 (the solve);
// per new batch of n_k: n_k m kernel values, n_k m_a^2 (its running sums), n_k m_a^2 (ALD).
// Memory: 16 n m bytes of cached features (s and s' against every atom) plus a few m x m.
//
// With every fitted pair an atom, the fit equals the exact fixed-point estimator: the stationarity
// condition says f(z_l) = -(1/(lambda n)) sum_i k(z_l, w_i) res_i at every atom, so f lies in
// span{k(., w_i)} with coefficients -res / (lambda n), the exact estimator's condition.
//
// The state-value baseline (QBaseline::kStateValue) fits V_hat in the span of a second ALD
// dictionary over states alone, drawn from the atoms' states (so its features are columns of
// the cached ones): (X^T (X - gamma X') + lambda n K_VV) v = X^T r, all sums running.
//
// Determinism: features are kernel values (each entry a function of its inputs), the reductions
// are single GEMMs over all rows (Eigen splits the output, not the sum), so the coefficients do
// not depend on the thread count.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/standardizer.hpp"

namespace rkhs::policy {

/// What the dictionary does once it holds max_size atoms.
enum class WhenFull {
  kFreeze,  ///< no atom is added any more (the span, and the cost per state, stay fixed)
};
constexpr auto EnumNamesOf(WhenFull) {
  return base::EnumTable<WhenFull, 1>{"landmarks.when_full", {{{WhenFull::kFreeze, "freeze"}}}};
}

/// The landmark span's settings (config keys landmarks.*).
struct LandmarkOptions {
  /// ALD threshold nu > 0 on the residual k(s,s) - k^T K^-1 k (kernel units: k(s,s) = 1 for
  /// the Gaussian and Matern kernels). Default 0.05: on CartPole's standardized states with unit
  /// length scales it keeps a few hundred atoms (docs/results/rkhs_ppo_landmark_span.md).
  double ald_threshold = 0.05;
  /// Most atoms over all actions, m_max >= 1. Default 1000.
  int max_size = 1000;
  /// Default freeze.
  WhenFull when_full = WhenFull::kFreeze;
  /// Bound on the cached features, 16 n_replay m_max bytes, checked before the run when
  /// samples.replay_max_transitions bounds the replay and before every growth otherwise.
  /// Default 8 GiB.
  double max_cache_gib = 8.0;

  static const base::OptionSchema<LandmarkOptions>& Schema();
};

/// The ALD dictionary of state-action atoms (states in the kernel's coordinates).
class LandmarkDictionary {
 public:
  /// Throws rkhs::Error on num_actions < 1, dim < 1, threshold <= 0 or capacity < 1.
  LandmarkDictionary(kernels::Kernel state_kernel, int num_actions, Eigen::Index dim,
                     double threshold, int capacity);

  /// delta(s, a) = k(s, s) - k_a(s)^T K_a^{-1} k_a(s) against action a's atoms (k(s, s) when
  /// there are none).
  double Residual(const Eigen::Ref<const Eigen::VectorXd>& s, int a) const;
  /// Adds (s, a) when Residual > threshold and the dictionary is not full; true if added.
  bool Offer(const Eigen::Ref<const Eigen::VectorXd>& s, int a);

  Eigen::Index size() const { return static_cast<Eigen::Index>(atom_action_.size()); }
  bool full() const { return size() >= capacity_; }
  int num_actions() const { return num_actions_; }
  /// m x d atom states in insertion order, and their actions.
  Eigen::MatrixXd states() const { return Z_.topRows(size()); }
  const std::vector<int>& actions() const { return atom_action_; }
  /// Positions (insertion order) of action a's atoms, increasing.
  const std::vector<Eigen::Index>& block(int a) const { return blocks_[static_cast<size_t>(a)]; }
  /// The lower Cholesky factor of K_a (m_a x m_a).
  Eigen::MatrixXd Cholesky(int a) const;
  const kernels::Kernel& kernel() const { return kernel_; }
  double threshold() const { return threshold_; }

 private:
  /// delta(s, a), with c = L_a^-1 k_a(s) (the new row of L_a should s be added).
  double Projection(const Eigen::Ref<const Eigen::VectorXd>& s, int a, Eigen::VectorXd& c) const;

  kernels::Kernel kernel_;
  int num_actions_;
  double threshold_;
  int capacity_;
  Eigen::MatrixXd Z_;  // capacity x d
  std::vector<int> atom_action_;
  std::vector<std::vector<Eigen::Index>> blocks_;
  std::vector<Eigen::MatrixXd> L_;  // per action: capacity-sized lower factor (top-left used)
};

/// The fit of Q^{pi} in the landmark span from a replay of transitions (see the header comment).
class LandmarkSpanFit {
 public:
  /// What one fit did.
  struct Report {
    bool converged = false;          ///< finite coefficients, residual below 1e-8
    double relative_residual = 0.0;  ///< ||b - M w|| / ||b|| of the whitened system
    double seconds = 0.0;
    std::string message;             ///< why it failed ("" when converged)
  };

  /// A actions; `standardizer` maps raw states to the kernel's coordinates (the dictionary's);
  /// lambda >= 0, gamma in [0, 1). Throws rkhs::Error otherwise.
  LandmarkSpanFit(int num_actions, kernels::Standardizer standardizer, double lambda,
                  double gamma);

  /// Adds a batch of raw transitions (rewards may be rewritten later by SetRewards) with its
  /// features against the dictionary's atoms. The batch is stored with its rows grouped by
  /// action (stable order within each action): batch(j), Evaluate and SetRewards use that order. Grow the dictionary with the batch's pairs and
  /// Sync before.
  void AddBatch(const LandmarkDictionary& dict, base::Transitions batch);
  /// Extends every cached batch with the features of atoms added since the last call, and
  /// recomputes the running sums (and the state-value dictionary's, when on).
  void Sync(const LandmarkDictionary& dict);
  /// Drops the oldest batches while more than max_batches (0: no limit) are held or more than
  /// max_transitions (0: no limit) transitions are, the newest batch always kept whole.
  void Evict(const LandmarkDictionary& dict, int max_batches, std::int64_t max_transitions);

  /// Q_hat of the policy whose logits are f(s, b) = sum_{l in block b} theta_l k(s, z_l): the
  /// coefficients alpha (m, insertion order). `baseline` (m_V, or empty) subtracts
  /// V_hat(s) - gamma (1 - done) V_hat(s') from the rewards (FitStateValue's coefficients).
  Report FitQ(const LandmarkDictionary& dict, const Eigen::VectorXd& theta,
              const Eigen::VectorXd& baseline, Eigen::VectorXd& alpha);

  /// The state-value baseline: a second ALD dictionary (threshold > 0) on the atoms' states,
  /// kept here and grown by Sync once enabled (before the first AddBatch), and V_hat's
  /// coefficients v on it (the fixed point V(s) = r + gamma (1 - done) V(s') on the replay).
  void EnableStateValue(double threshold);
  Report FitStateValue(Eigen::VectorXd& v);
  /// Positions (insertion order, among all atoms) of the state-value dictionary's atoms.
  const std::vector<Eigen::Index>& state_value_atoms() const { return v_atoms_; }

  /// f(s_i, b) = sum_{l in block b} c_l k(s_i, z_l) at batch j's states (n_j x A; j = -1: the
  /// newest batch) from the cached features.
  Eigen::MatrixXd Evaluate(const LandmarkDictionary& dict, const Eigen::VectorXd& c,
                           int j = -1) const;
  /// The same at raw states (features computed here: n m kernel values).
  Eigen::MatrixXd EvaluateAt(const LandmarkDictionary& dict, const Eigen::VectorXd& c,
                             const Eigen::Ref<const Eigen::MatrixXd>& raw_states) const;
  /// V(s_i) = sum_j v_j k(s_i, z_{V,j}) at raw states (v from FitStateValue).
  Eigen::VectorXd StateValueAt(const LandmarkDictionary& dict, const Eigen::VectorXd& v,
                               const Eigen::Ref<const Eigen::MatrixXd>& raw_states) const;
  /// The raw transitions of batch j (oldest first; -1: the newest).
  const base::Transitions& batch(int j = -1) const;
  /// Rewrites batch j's rewards (a learned reward); size n_j, finite. Throws rkhs::Error.
  void SetRewards(int j, const Eigen::VectorXd& rewards);

  std::int64_t size() const { return total_; }
  int num_batches() const { return static_cast<int>(batches_.size()); }
  /// Bytes of cached features (16 n m).
  double cache_bytes() const;
  const kernels::Standardizer& standardizer() const { return standardizer_; }

 private:
  struct Batch {
    base::Transitions data;  // raw, rows grouped by action (stable)
    std::vector<Eigen::Index> row_begin;  // action a's rows: [row_begin[a], row_begin[a + 1])
    Eigen::MatrixXd S, Sn;   // n_b x d: states, next states in the kernel's coordinates
    Eigen::MatrixXd X;       // n_b x m: k_S(s_i, z_l)
    Eigen::MatrixXd Xn;      // n_b x m: k_S(s'_i, z_l)
  };
  void RecomputeSums(const LandmarkDictionary& dict);
  void AddSums(const LandmarkDictionary& dict, const Batch& b, double sign);
  static double* Workspace(Eigen::VectorXd& buffer, Eigen::Index size);

  int num_actions_;
  kernels::Standardizer standardizer_;
  double lambda_, gamma_;
  std::deque<Batch> batches_;
  std::int64_t total_ = 0;
  Eigen::Index m_ = 0;  // atoms the cached features cover
  // Running sums over the replay: per action a, sum_{i : a_i = a} x_i[Z_a] x_i[Z_a]^T.
  std::vector<Eigen::MatrixXd> S_;
  // State-value dictionary (empty unless enabled) and its running sums.
  bool state_value_ = false;
  double v_threshold_ = 0.0;
  std::optional<LandmarkDictionary> v_dict_;  // one action: the atoms' states, ALD on states
  std::vector<Eigen::Index> v_atoms_;          // their positions among all atoms
  Eigen::MatrixXd SV_;    // sum_i x_i[V] x_i[V]^T
  Eigen::MatrixXd SVn_;   // sum_i (1 - done_i) x_i[V] x'_i[V]^T
  Eigen::VectorXd g_ws_, xa_ws_;  // FitQ's reused buffers (G of a batch, a block of Phi)
};

}  // namespace rkhs::policy
