// rkhs/softmax_policy.hpp — a softmax policy whose logits live in an RKHS
// (docs/design.md §4; seed 004, "Policy update").
//
//   pi(a | s) = exp(f(s, a)) / sum_b exp(f(s, b))          (computed by log-sum-exp)
//   f_{k+1} = f_k + Delta_k Q_hat_k                          (exact KL-regularized mirror step:
//                                                             pi_{k+1} ∝ pi_k exp(Delta_k Q_hat_k))
//
// f starts at 0 (the uniform policy) and is a sum of kernel expansions. Representations:
//   exact       every term Delta_k Q_hat_k is kept (all its centres). Terms that share the kernel
//               and the standardizer are stored in one block; with the delta kernel, equal centres
//               are merged (their coefficients add), so tabular and bandit policies stay small.
//   dictionary  f is kept on a fixed dictionary D = {(d_l, a): l < m, a < A} (Nyström centres):
//               each new term h = Delta Q_hat is replaced by its projection
//                 P h = sum_{l,a} alpha_{l,a} k(., (d_l, a)),  alpha_a = (K_DD + rho I)^{-1} h(D,
//                 a)
//               which, when h lives in the dictionary's RKHS (same kernel and standardizer), is
//               the ridge-regularized RKHS-orthogonal projection onto span{k(., (d_l, a))}.
//               Evaluation then costs m kernel values per state, however many steps were taken.
//   landmark    f lives in the span of a dictionary of state-action atoms that grows online
//               (rkhs/policy/landmark_span.hpp): Q_hat is fitted in that span, so the step adds
//               to one coefficient vector and nothing is compressed. The learner owns the atoms
//               and coefficients and hands them over with SetLandmarkExpansion.
//   pruned      each new term drops its smallest coefficients while their l1 mass stays below
//               prune_tolerance * ||c||_1.
// Each step reports its compression error: sup over the term's own centre states and all actions
// of |h - P h| (empirical sup), and ||h - P h||_H where that is defined.
//
// ||f||_H: with one kernel and standardizer for every term, ||f||_H^2 = c^T K c over all centres
// is exact and tracked incrementally: ||f + h||^2 = ||f||^2 + 2 <f, h> + ||h||^2 with
// <f, h> = sum_j c_j f(w_j) (reproducing property), so each step costs one evaluation of f at the
// new term's centres. Terms with different standardizers (per-batch standardization) live in
// different RKHSs; the same formula, with f evaluated at the new centres, is then reported with
// rkhs_norm_exact() == false, together with the triangle bound sum_k |Delta_k| ||Q_hat_k||_{H_k}.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::policy {

enum class Representation { kExact, kDictionary, kPruned, kLandmark };
constexpr auto EnumNamesOf(Representation) {
  return base::EnumTable<Representation, 4>{"policy representation",
                                            {{{Representation::kExact, "exact"},
                                              {Representation::kDictionary, "dictionary"},
                                              {Representation::kPruned, "pruned"},
                                              {Representation::kLandmark, "landmark"}}}};
}

/// What one mirror step f <- f + Delta Q_hat did.
struct PolicyStepReport {
  double step = 0.0;               ///< Delta
  Eigen::Index centers_added = 0;  ///< new stored centres (0 for the dictionary)
  Eigen::Index num_centers = 0;    ///< stored centres after the step
  /// sup over the term's centre states s_j and all actions a of |h(s_j, a) - (P h)(s_j, a)|,
  /// h = Delta Q_hat (logit units); 0 for the exact representation.
  double sup_error = 0.0;
  /// ||h - P h||_H; NaN where h and the dictionary live in different RKHSs (different kernel
  /// or standardizer); 0 for the exact representation.
  double rkhs_error = 0.0;
  /// pruned: Delta sum |c_j| over the dropped coefficients (bounds sup|h - P h| / sup k).
  double dropped_l1 = 0.0;
  Eigen::Index dropped = 0;  ///< pruned: number of dropped centres
};

/// Values a caller of AddStep may already have (e.g. from the rollout), so that the step skips
/// evaluations. Each, when given, must be n x A for the n centres of q, row j at q's centre
/// state j (in q's centre order).
struct StepHints {
  const Eigen::MatrixXd* f_at_centers = nullptr;  ///< f (before the step) at the centre states
  const Eigen::MatrixXd* q_at_centers = nullptr;  ///< q at the centre states, every action
};

class SoftmaxPolicy final : public rl::StochasticPolicy {
 public:
  struct Options {
    Representation representation = Representation::kExact;
    /// pruned: relative l1 mass of the coefficients that may be dropped from each term, in
    /// [0, 1). Default 1e-3: the logit change dropped is then <= 0.1% of the term's l1 mass.
    double prune_tolerance = 1e-3;
    /// dictionary: ridge rho >= 0 of the projection, relative to the mean diagonal of K_DD.
    /// Default 1e-8: keeps the Cholesky of a Gaussian K_DD (eigenvalues down to ~1e-16)
    /// stable while the projection error stays near the best possible on the dictionary.
    double dictionary_ridge = 1e-8;

    /// Keys representation, prune_tolerance, dictionary_ridge.
    static const base::OptionSchema<Options>& Schema();
    /// Schema().Validate.
    bool IsValid(std::string* why) const;
  };

  /// The uniform policy (f = 0) over num_actions >= 1 actions on states of dimension
  /// state_dim >= 1. Throws rkhs::Error on invalid arguments or options.
  SoftmaxPolicy(int num_actions, Eigen::Index state_dim, Options options);
  SoftmaxPolicy(int num_actions, Eigen::Index state_dim);
  ~SoftmaxPolicy();
  SoftmaxPolicy(const SoftmaxPolicy& other);
  SoftmaxPolicy& operator=(const SoftmaxPolicy& other);
  SoftmaxPolicy(SoftmaxPolicy&&) noexcept;
  SoftmaxPolicy& operator=(SoftmaxPolicy&&) noexcept;

  const Options& options() const { return options_; }
  int num_actions() const override { return num_actions_; }
  Eigen::Index state_dim() const { return state_dim_; }

  /// dictionary representation: fixes the dictionary states (m x d, raw), the state-action
  /// kernel and the standardization of the dictionary's coordinates (an empty Standardizer means
  /// the identity). Must be called once, before the first AddStep. Throws rkhs::Error otherwise,
  /// on a dimension mismatch, or if K_DD + rho I is not positive definite.
  void SetDictionary(const kernels::StateActionKernel& kernel,
                     const kernels::Standardizer& standardizer,
                     const Eigen::Ref<const Eigen::MatrixXd>& states);
  bool has_dictionary() const;

  /// landmark representation: f(s, a) = sum_l W(l, a) k_S(T(s), z_l) with atoms Z (m x d, in
  /// the coordinates of `standardizer`) and coefficients W (m x A). Replaces f and counts one
  /// mirror step; `rkhs_norm` is ||f||_H (the learner computes it exactly from its Cholesky
  /// factors) and `step_norm` |Delta| ||Q_hat||_H (added to RkhsNormBound). Throws rkhs::Error on
  /// another representation, mismatched shapes or non-finite values.
  void SetLandmarkExpansion(const kernels::StateActionKernel& kernel,
                            const kernels::Standardizer& standardizer,
                            const Eigen::Ref<const Eigen::MatrixXd>& Z,
                            const Eigen::Ref<const Eigen::MatrixXd>& W, double rkhs_norm,
                            double step_norm);
  /// landmark representation: f's one block as SetLandmarkExpansion (or a policy file) set it.
  struct LandmarkBlock {
    kernels::StateActionKernel kernel;
    kernels::Standardizer standardizer;  ///< d-dimensional (the identity when there was none)
    Eigen::MatrixXd Z;                   ///< m x d atoms, in the standardizer's coordinates
    Eigen::MatrixXd W;                   ///< m x A coefficients
  };
  /// The block; nullopt before the first SetLandmarkExpansion (f = 0). Throws rkhs::Error on
  /// another representation. (RkhsPpo's warm start reads it.)
  std::optional<LandmarkBlock> landmark_block() const;

  /// The mirror step f <- f + step * q. Throws rkhs::Error if q's dimension or action count do
  /// not match, its coefficients or step are not finite, or (dictionary) no dictionary is set.
  PolicyStepReport AddStep(const kernels::KernelExpansion& q, double step, const StepHints& hints);
  PolicyStepReport AddStep(const kernels::KernelExpansion& q, double step) {
    return AddStep(q, step, StepHints{});
  }

  /// f(s_i, a) for raw states: n x A. Threaded over fixed row chunks (thread-count independent).
  Eigen::MatrixXd Logits(const Eigen::Ref<const Eigen::MatrixXd>& states) const;
  /// pi(a | s_i): n x A.
  Eigen::MatrixXd Probabilities(const Eigen::Ref<const Eigen::MatrixXd>& states) const;
  /// The rollout hot path: f(s, .) for one raw state, without allocating (thread-safe).
  void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& state,
                Eigen::Ref<Eigen::VectorXd> logits) const override;
  /// pi(. | s) for one raw state.
  void ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& state,
                       Eigen::Ref<Eigen::VectorXd> probs) const override;
  // Sampling and greedy actions: rl::StochasticPolicy (GreedyAction) and rl::RolloutCollector.

  /// ||f||_H (see the header comment); exact when rkhs_norm_exact().
  double RkhsNorm() const;
  bool rkhs_norm_exact() const;
  /// sum_k |Delta_k| ||Q_hat_k||_{H_k} >= ||f|| in the sum of the terms' RKHSs (before
  /// compression).
  double RkhsNormBound() const;

  /// Stored centres (dictionary: A m).
  Eigen::Index num_centers() const;
  /// Mirror steps taken.
  int num_steps() const;
  /// Blocks evaluated per state (terms after merging); the rollout cost is ~ num_centers().
  int num_blocks() const;
  /// f as a list of kernel expansions (one per block; coefficients include the steps): their
  /// sum is f. For inspection and tests.
  std::vector<kernels::KernelExpansion> Expansions() const;

  // ---- policy files (rkhs/rl/policy_file.hpp, kind "rkhs-softmax"; docs/cli.md) ----
  /// The policy as a policy file: header fields representation, options (base/options.hpp
  /// text forms), steps, the ||f||_H bookkeeping (norm_squared, norm_exact, norm_bound; reals
  /// as 17-digit text), has_dictionary and blocks [{kernel: {KernelParams key: text},
  /// centers: m}]; arrays block<i>.mean, block<i>.scale (1 x d), block<i>.centers (m x d,
  /// standardized), block<i>.coefficients (m x A) and, for the dictionary, dictionary.states
  /// (m x d, raw). A policy read back gives bit-identical logits and trains on as this one.
  rl::PolicyFile ToPolicyFile(const rl::PolicyProvenance& provenance = {}) const;
  /// The policy of a file of kind "rkhs-softmax"; throws rkhs::Error naming the field for
  /// another kind or fields and arrays that disagree.
  static SoftmaxPolicy FromPolicyFile(const rl::PolicyFile& file);
  /// rl::SavePolicyFile(path, ToPolicyFile(provenance)) (atomic).
  void Save(const std::string& path, const rl::PolicyProvenance& provenance = {}) const;
  /// FromPolicyFile(rl::LoadPolicyFile(path)).
  static SoftmaxPolicy Load(const std::string& path);

 private:
  static SoftmaxPolicy FromPolicyFileFields(const rl::PolicyFile& file);
  struct Impl;
  Options options_;
  int num_actions_ = 1;
  Eigen::Index state_dim_ = 1;
  std::unique_ptr<Impl> impl_;
};

/// e(s_i, a) for raw states (n x A): kernels::KernelExpansion::EvaluateAllActions's values (up to
/// round-off) through the policy's chunked evaluation with reused per-thread buffers.
Eigen::MatrixXd EvaluateExpansion(const kernels::KernelExpansion& e,
                                  const Eigen::Ref<const Eigen::MatrixXd>& states);

/// mean_i KL(softmax(p_i) || softmax(q_i)) in nats for two logit matrices of the same shape.
double MeanKl(const Eigen::Ref<const Eigen::MatrixXd>& logits_p,
              const Eigen::Ref<const Eigen::MatrixXd>& logits_q);

}  // namespace rkhs::policy
