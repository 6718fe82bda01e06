// rkhs/policy/landmark_span.hpp — RKHS-PPO at constant cost per iteration: Q_hat_k and the
// policy's logits in one landmark span (docs/design.md §4.4).
//
// Z = {(z_l, b_l)} is a dictionary of state-action atoms (standardized states), grown online by
// Engel, Mannor and Meir's approximate-linear-dependence (ALD) test, per action block:
//   (s, a) is added when  delta(s, a) = k(s, s) - k_a(s)^T K_a^{-1} k_a(s) > nu,
//   k_a(s) = k_S(Z_a, s) over action a's atoms, K_a = k_S(Z_a, Z_a) = L_a L_a^T (kept by
//   rank-one extension of the Cholesky factor: each pivot is sqrt(delta) > sqrt(nu)),
// until the dictionary holds max_size atoms (then it is frozen, or, with when_full = replace,
// trades its atoms with the least replayed data near them for the batch's misses with the most,
// f projected onto the new span: ReplaceAtoms). Every f in span k(Z, .) is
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
// when a batch leaves the window, recomputed when atoms are added, or after a replacement
// restricted to the kept atoms and extended by the new ones); Phi^T G_k is recomputed each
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
#include "rkhs/base/state_archive.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/standardizer.hpp"

namespace rkhs::policy {

/// What the dictionary does once it holds max_size atoms.
enum class WhenFull {
  kFreeze,   ///< no atom is added any more (the span, and the cost per state, stay fixed)
  kReplace,  ///< the atoms with the least replayed data near them make room for the batch's
             ///< misses with the most, f projected onto the new span (ReplaceAtoms)
};
constexpr auto EnumNamesOf(WhenFull) {
  return base::EnumTable<WhenFull, 2>{
      "landmarks.when_full", {{{WhenFull::kFreeze, "freeze"}, {WhenFull::kReplace, "replace"}}}};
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
  /// when_full = replace: at most this many atoms are replaced per iteration. Default 50.
  int replace_per_iteration = 50;
  /// when_full = replace: a miss replaces an atom only when its data mass (LandmarkSpanFit::
  /// PairMass) is at least this many times the atom's, >= 1 (the margin keeps two atoms of
  /// similar mass from trading places every iteration). Default 2.
  double replace_mass_ratio = 2.0;
  /// when_full = replace: the most a replacement may change the policy, mean KL(pi' || pi) on
  /// the batch's states [nats], > 0; beyond it the trades are halved until it holds (or none
  /// is left). Default 0.005 (a tenth of the target configs' first KL-targeted step).
  double replace_max_kl = 0.005;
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
  /// A copy with another capacity (>= other.size()).
  LandmarkDictionary(const LandmarkDictionary& other, int capacity);
  LandmarkDictionary(const LandmarkDictionary&) = default;
  LandmarkDictionary& operator=(const LandmarkDictionary&) = default;

  /// delta(s, a) = k(s, s) - k_a(s)^T K_a^{-1} k_a(s) against action a's atoms (k(s, s) when
  /// there are none).
  double Residual(const Eigen::Ref<const Eigen::VectorXd>& s, int a) const;
  /// Adds (s, a) when Residual > threshold and the dictionary is not full; true if added.
  bool Offer(const Eigen::Ref<const Eigen::VectorXd>& s, int a);
  /// Adds the atoms (s_l, a_l) (rows of `states`, kernel coordinates) in order whatever their
  /// residual (a warm start's: a saved policy's atoms, each with a positive residual against the
  /// ones before it, so the factor extends as Offer's). Throws rkhs::Error if they do not fit the
  /// capacity, an action is out of range, the dimension differs, or a residual is not > 0 (a
  /// repeated atom: K_a would be singular).
  void Seed(const Eigen::Ref<const Eigen::MatrixXd>& states, const std::vector<int>& actions);

  /// Removes the atoms at `positions` (any order, no repeats); the others keep their order
  /// (positions renumbered from 0) and each changed block's factor is recomputed: the Cholesky
  /// factor of a principal submatrix in the same order, whose pivots (residuals against fewer
  /// atoms) are no smaller than before, so still > sqrt(threshold). Throws rkhs::Error on a
  /// position out of range or repeated.
  void Remove(const std::vector<Eigen::Index>& positions);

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
  /// Counts the changes (atoms added, removals): a fit that cached features checks it.
  std::uint64_t version() const { return version_; }
  /// Counts the calls of Remove that removed atoms.
  std::uint64_t removals() const { return removals_; }
  /// Its state, bit for bit (a checkpoint's); load into a dictionary built with the same
  /// kernel, action count, dimension, threshold and capacity.
  void Transfer(base::StateArchive& ar, const std::string& prefix);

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
  std::uint64_t version_ = 0, removals_ = 0;
};

/// What ReplaceAtoms did.
struct Replacement {
  std::vector<Eigen::Index> kept;  ///< old positions of the atoms kept, in their (new) order
  Eigen::Index removed = 0;        ///< atoms removed (as many candidates added, unless rounding
                                   ///< refuses one at the threshold: its slot stays free)
  double kl = 0.0;                 ///< mean KL(pi' || pi) at the check states
  int attempts = 0;                ///< trade sets tried (halved while kl > max_kl)
};

/// The full dictionary's replacement step (landmarks.when_full = replace). Candidates are pairs
/// (states in the kernel's coordinates, one action each) with a data mass each, as are the
/// atoms (LandmarkSpanFit::PairMass). The candidates, the heaviest first, are thinned by the ALD
/// test among themselves on top of the dictionary (each kept one has a residual > threshold
/// against the atoms and the kept candidates before it, so it still passes once atoms are
/// removed); the j-th heaviest kept candidate then replaces the j-th lightest atom (ties: the
/// older atom first) while j < budget and its mass is >= ratio times the atom's. The removed
/// atoms leave (Remove), the candidates are appended, and the logits f = sum_l theta_l k(., z_l)
/// are projected orthogonally in the RKHS onto the new span, per block:
///   theta'_a = K'_a^-1 k(Z'_a, Z_a) theta_a,
/// so f'(z) = f(z) at every atom z of the new dictionary, ||f'_a||_H <= ||f_a||_H, and at any
/// state |f'(s, a) - f(s, a)| <= ||f_a - f'_a||_H sqrt(delta'(s, a)) (delta': the ALD residual
/// against the new block). Blocks that lost no atom keep theta exactly (added atoms start at 0).
/// theta (old size in, new size out) is in insertion order. The projection error is bounded
/// in the policy: with pi = softmax(f), the mean KL(pi' || pi) at `check_states` (kernel
/// coordinates) must be <= max_kl, else the trades are halved (the heaviest kept) and retried
/// from the original dictionary until it holds or none is left.
Replacement ReplaceAtoms(LandmarkDictionary& dict, const Eigen::VectorXd& atom_mass,
                         const Eigen::Ref<const Eigen::MatrixXd>& candidate_states,
                         const std::vector<int>& candidate_actions,
                         const Eigen::VectorXd& candidate_mass, double ratio, int budget,
                         const Eigen::Ref<const Eigen::MatrixXd>& check_states, double max_kl,
                         Eigen::VectorXd& theta);

/// The fit of Q^{pi} in the landmark span from a replay of transitions (see the header comment).
class LandmarkSpanFit {
 public:
  /// What one fit did.
  struct Report {
    bool converged = false;          ///< finite coefficients, residual below 1e-8
    double relative_residual = 0.0;  ///< ||b - M w|| / ||b|| of the whitened system
    double seconds = 0.0;
    std::string message;  ///< why it failed ("" when converged)
  };

  /// A actions; `standardizer` maps raw states to the kernel's coordinates (the dictionary's);
  /// lambda >= 0, gamma in [0, 1). Throws rkhs::Error otherwise.
  LandmarkSpanFit(int num_actions, kernels::Standardizer standardizer, double lambda, double gamma);

  /// Adds a batch of raw transitions (rewards may be rewritten later by SetRewards) with its
  /// features against the dictionary's atoms. The batch is stored with its rows grouped by
  /// action (stable order within each action): batch(j), Evaluate and SetRewards use that order.
  /// An empty batch is held too (a collector that collected nothing this iteration: the batch
  /// counts of a run's fits stay equal). Grow the dictionary with the batch's pairs and Sync
  /// before.
  void AddBatch(const LandmarkDictionary& dict, base::Transitions batch);
  /// Extends every cached batch with the features of atoms added since the last call, and
  /// recomputes the running sums (and the state-value dictionary's, when on).
  void Sync(const LandmarkDictionary& dict);
  /// After dict.Remove (atoms added since then are Sync's): drops the cached features of the
  /// atoms removed (`kept`: the old positions still atoms, increasing, Replacement::kept; they
  /// are the dictionary's first kept.size() atoms) and rebuilds the state-value dictionary from
  /// the atoms' states; the running sums are recomputed by the next Sync, which must come
  /// before any other call.
  void Retain(const LandmarkDictionary& dict, const std::vector<Eigen::Index>& kept);
  /// The data mass of pairs (s_j, a_j) (states in the kernel's coordinates): the sum over the
  /// replayed transitions i with a_i = a_j of the squared normalized kernel value
  /// k(s_i, s_j)^2 / (k(s_i, s_i) k(s_j, s_j)) -- for an atom, the diagonal of the (normalized)
  /// Phi^T Phi, how much data its coefficient is fitted on. n_{a_j} kernel values per pair.
  Eigen::VectorXd PairMass(const LandmarkDictionary& dict,
                           const Eigen::Ref<const Eigen::MatrixXd>& states,
                           const std::vector<int>& actions) const;
  /// Drops the oldest batches while more than max_batches (0: no limit) are held or more than
  /// max_transitions (0: no limit) transitions are, the newest batch always kept whole.
  void Evict(const LandmarkDictionary& dict, int max_batches, std::int64_t max_transitions);

  /// Q_hat of the policy whose logits are f(s, b) = sum_{l in block b} theta_l k(s, z_l): the
  /// coefficients alpha (m, insertion order). `baseline` (m_V, or empty) subtracts
  /// V_hat(s) - gamma (1 - done) V_hat(s') from the rewards (FitStateValue's coefficients).
  /// FitQ = SolveQ(QEquations(...)).
  Report FitQ(const LandmarkDictionary& dict, const Eigen::VectorXd& theta,
              const Eigen::VectorXd& baseline, Eigen::VectorXd& alpha);

  /// A fit's normal equations before whitening and the ridge: B and rhs sums over replayed
  /// transitions, n their count. Fits on disjoint parts of one replay (the collectors of a
  /// distributed run, docs/design.md §9) add theirs, and any of them solves the sum.
  struct NormalEquations {
    Eigen::MatrixXd B;    ///< m x m (Q: atoms grouped by action; V: the state-value atoms)
    Eigen::VectorXd rhs;  ///< m
    std::int64_t n = 0;   ///< transitions summed
    /// this += other (entry by entry, in that order; n added).
    void Add(const NormalEquations& other);
  };
  /// Q's equations on this fit's replay: B = Phi^T (Phi - gamma G_k), rhs = Phi^T r (grouped
  /// order: action 0's atoms, then action 1's, ...).
  NormalEquations QEquations(const LandmarkDictionary& dict, const Eigen::VectorXd& theta,
                             const Eigen::VectorXd& baseline);
  /// Solves (L^-1 B L^-T + lambda n I) w = L^-1 rhs, alpha = L^-T w (insertion order).
  Report SolveQ(const LandmarkDictionary& dict, const NormalEquations& eq,
                Eigen::VectorXd& alpha) const;

  /// The state-value baseline: a second ALD dictionary (threshold > 0) on the atoms' states,
  /// kept here and grown by Sync once enabled (before the first AddBatch), and V_hat's
  /// coefficients v on it (the fixed point V(s) = r + gamma (1 - done) V(s') on the replay).
  void EnableStateValue(double threshold);
  Report FitStateValue(Eigen::VectorXd& v);
  /// V_hat's equations on this fit's replay: B = SV - gamma SVn, rhs = X_V^T r.
  /// FitStateValue = SolveStateValue(StateValueEquations()).
  NormalEquations StateValueEquations() const;
  Report SolveStateValue(const NormalEquations& eq, Eigen::VectorXd& v) const;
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
  /// Its state, bit for bit (a checkpoint's: the replay, its cached features and running sums,
  /// the state-value dictionary); load into a fit built with the same arguments, `dict` the
  /// (already loaded) dictionary of the run.
  void Transfer(base::StateArchive& ar, const LandmarkDictionary& dict);

 private:
  struct Batch {
    base::Transitions data;               // raw, rows grouped by action (stable)
    std::vector<Eigen::Index> row_begin;  // action a's rows: [row_begin[a], row_begin[a + 1])
    Eigen::MatrixXd S, Sn;  // n_b x d: states, next states in the kernel's coordinates
    Eigen::MatrixXd X;      // n_b x m: k_S(s_i, z_l)
    Eigen::MatrixXd Xn;     // n_b x m: k_S(s'_i, z_l)
    Eigen::VectorXd kss;    // n_b: k_S(s_i, s_i) (PairMass's normalization)
  };
  void RecomputeSums(const LandmarkDictionary& dict);
  /// After Retain: the sums restricted to the kept atoms are extended by the rows and columns of
  /// the atoms added since (O(n m r / A) for r new atoms instead of RecomputeSums' n m^2 / A).
  void ExtendSums(const LandmarkDictionary& dict);
  void AddSums(const LandmarkDictionary& dict, const Batch& b, double sign);
  static double* Workspace(Eigen::VectorXd& buffer, Eigen::Index size);

  int num_actions_;
  kernels::Standardizer standardizer_;
  double lambda_, gamma_;
  std::deque<Batch> batches_;
  std::int64_t total_ = 0;
  Eigen::Index m_ = 0;        // atoms the cached features cover
  bool sums_valid_ = true;    // false between Retain and the next Sync
  bool extend_sums_ = false;  // Retain left the sums restricted to the kept atoms
  int extensions_ = 0;        // ExtendSums since the last RecomputeSums (drift bound)
  std::vector<int> actions_;  // the atoms' actions at the last Sync
  std::uint64_t version_ = 0, removals_ = 0;  // the dictionary's, at the last Sync / Retain
  Eigen::Index v_offered_ = 0;                // atoms offered to the state-value dictionary so far
  // Running sums over the replay: per action a, sum_{i : a_i = a} x_i[Z_a] x_i[Z_a]^T.
  std::vector<Eigen::MatrixXd> S_;
  // State-value dictionary (empty unless enabled) and its running sums.
  bool state_value_ = false;
  double v_threshold_ = 0.0;
  std::optional<LandmarkDictionary> v_dict_;  // one action: the atoms' states, ALD on states
  std::vector<Eigen::Index> v_atoms_;         // their positions among all atoms
  Eigen::MatrixXd SV_;                        // sum_i x_i[V] x_i[V]^T
  Eigen::MatrixXd SVn_;                       // sum_i (1 - done_i) x_i[V] x'_i[V]^T
  Eigen::VectorXd g_ws_, xa_ws_;  // FitQ's reused buffers (G of a batch, a block of Phi)
};

}  // namespace rkhs::policy
