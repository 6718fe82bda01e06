// rkhs/search/trpo.hpp — trust-region policy optimization (Schulman et al. 2015, "Trust Region
// Policy Optimization") on the MLPs of PPO-clip (docs/design.md §7), in the form of the standard
// implementations (OpenAI baselines' trpo_mpi, Spinning Up's trpo): per iteration, with the
// batch of the on-policy collector (rkhs/search/on_policy.hpp: num_envs x num_steps
// transitions, GAE advantages normalized over the batch),
//   surrogate loss  L(theta) = -mean_i r_i(theta) A_i - ent_coef mean_i H(pi_theta(.|s_i)),
//                   r_i = pi_theta(a_i|s_i) / pi_old(a_i|s_i), gradient g at theta_old;
//   mean KL         Kbar(theta) = mean_i KL(pi_old(.|s_i) || pi_theta(.|s_i));
//   Fisher          F = the Hessian of Kbar at theta_old = (1/N) sum_i J_i^T (diag p_i - p_i p_i^T)
//   J_i,
//                   J_i = d logits(s_i) / d theta, p_i = pi_old(.|s_i) (exact for a softmax
//                   policy: the KL's gradient vanishes at theta_old). Products F v by one
//                   forward-mode pass (Mlp::ForwardTangent: J v), the softmax block, and one
//                   backward pass (Mlp::Backward: J^T u); never forming F;
//   direction       x = (F + damping I)^{-1} (-g) by cg_iters conjugate-gradient iterations;
//   full step       s = sqrt(2 delta / x^T (F + damping I) x) x (the KL's quadratic model = delta);
//   line search     theta = theta_old + c^j s, j = 0, 1, ..., backtrack_iters - 1: the first with a
//                   finite loss, Kbar <= delta and L < L(theta_old) is accepted; none: theta_old
//                   is kept (the iteration's policy step is skipped, not a failure).
// The critic is trained after the policy step by Adam on the plain value loss
// 0.5 mean (V - R)^2 (search::ValueLoss, no clipping) over vf_epochs epochs of shuffled
// minibatches (baselines' vf_iters / minibatch 64; Spinning Up uses 80 full-batch steps).
//
// Seeding (one seed): the networks and the rollouts as rkhs/search/on_policy.hpp says, the value
// minibatch shuffles from StreamSeed(seed, kMinibatches, 0). The result does not depend on the
// thread count.
#pragma once

#include <Eigen/Dense>
#include <functional>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/mlp.hpp"
#include "rkhs/search/on_policy.hpp"

namespace rkhs::search {

/// The batch TRPO's policy step sees.
struct TrpoBatch {
  Eigen::MatrixXd obs;         ///< obs_dim x N
  Eigen::VectorXi actions;     ///< N, in [0, num_actions)
  Eigen::MatrixXd old_logits;  ///< num_actions x N: pi_old's logits (the ratio's and KL's anchor)
  Eigen::VectorXd advantages;  ///< N (the trainer normalizes them over the batch)
};

/// The surrogate loss L(theta) at the actor's parameters; when `grad` is set, its gradient is
/// written to it. Throws rkhs::Error for a batch of inconsistent sizes or actions out of range.
double TrpoSurrogateLoss(const Mlp& actor, const TrpoBatch& batch, double ent_coef,
                         Eigen::VectorXd* grad);
/// The mean KL Kbar(theta) = mean_i KL(pi_old(.|s_i) || pi_theta(.|s_i)) at the actor's
/// parameters; when `grad` is set, its gradient (mean_i J_i^T (p_theta,i - p_old,i)).
double TrpoMeanKl(const Mlp& actor, const TrpoBatch& batch, Eigen::VectorXd* grad);

/// Products with the Fisher matrix of the actor's softmax policy on the states `obs` at the
/// actor's current parameters: F v = (1/N) sum_i J_i^T (diag p_i - p_i p_i^T) J_i v. The
/// forward pass is done at construction (and by Linearize); each product costs one forward-mode
/// and one backward pass (about three forward passes). The actor must outlive the object and
/// keep the parameters of the last forward pass while products are taken.
class FisherVectorProduct {
 public:
  FisherVectorProduct(const Mlp& actor, const Eigen::Ref<const Eigen::MatrixXd>& obs);
  /// Redoes the forward pass at the actor's current parameters on `obs` (the buffers are
  /// reused: a trainer keeps one object across iterations).
  void Linearize(const Eigen::Ref<const Eigen::MatrixXd>& obs);
  /// out = F v (v and out of length num_params; out is resized).
  void Apply(const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::VectorXd& out) const;

 private:
  const Mlp& actor_;
  Mlp::Cache cache_;
  Eigen::MatrixXd logits_;
  Eigen::MatrixXd probs_;  ///< num_actions x N
  mutable Eigen::MatrixXd tangent_;
  mutable Mlp::Scratch scratch_;
};

/// What a conjugate-gradient solve did.
struct CgReport {
  int iterations = 0;
  double residual_norm = 0.0;  ///< |b - A x| of the returned x (the recurrence's residual)
  bool converged = false;      ///< residual_norm <= tolerance |b|
  bool breakdown = false;      ///< p^T A p <= 0 or non-finite: A is not SPD along p (x kept)
};

/// Conjugate gradient on A x = b for an SPD A given by its product (apply(v, out): out = A v),
/// from x = 0, for at most max_iterations iterations or until |r| <= tolerance |b|. `x` is
/// resized to b's length. Throws rkhs::Error for max_iterations < 1 or a negative tolerance.
CgReport ConjugateGradient(
    const std::function<void(const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd&)>& apply,
    const Eigen::Ref<const Eigen::VectorXd>& b, int max_iterations, double tolerance,
    Eigen::VectorXd& x);

/// The policy step's options (nested in Trpo::Options without a prefix: trpo.max_kl, ...).
/// Defaults: Spinning Up's trpo (delta 0.01, damping 0.1, 10 CG iterations, 10 backtracks at
/// 0.8); baselines' trpo_mpi uses the same CG count and a damping of 0.01-0.1.
struct TrpoStepOptions {
  double max_kl = 0.01;         ///< delta: the mean-KL trust region (nats)
  int cg_iters = 10;            ///< conjugate-gradient iterations on (F + damping I) x = -g
  double cg_tolerance = 1e-10;  ///< CG stops early when |r| <= cg_tolerance |g|
  double cg_damping = 0.1;      ///< added to F's diagonal (regularizes the CG solve)
  int backtrack_iters = 10;     ///< line-search trials (step fractions 1, c, c^2, ...)
  double backtrack_coef = 0.8;  ///< c
  double ent_coef = 0.0;        ///< entropy bonus in the surrogate (0 as in both references)

  static const base::OptionSchema<TrpoStepOptions>& Schema();
};

/// The backtracking line search's outcome.
struct TrpoLineSearchResult {
  bool accepted = false;
  int trials = 0;              ///< step fractions tried (the accepted one included)
  double step_fraction = 0.0;  ///< c^j of the accepted step (0: none)
  double loss = 0.0;           ///< L at the parameters kept (L(theta_old) when none accepted)
  double kl = 0.0;             ///< Kbar at the parameters kept (0 when none accepted)
};

/// Tries theta_old + c^j full_step for j = 0 .. backtrack_iters - 1 from the actor's current
/// parameters theta_old (whose loss is loss_old); accepts the first with a finite loss, mean KL
/// <= max_kl and loss < loss_old, leaving the actor at it; otherwise restores theta_old.
TrpoLineSearchResult TrpoLineSearch(Mlp& actor, const TrpoBatch& batch,
                                    const Eigen::Ref<const Eigen::VectorXd>& full_step,
                                    double loss_old, const TrpoStepOptions& options);

/// One policy step's figures.
struct TrpoStepReport {
  double loss_old = 0.0;              ///< L(theta_old)
  double expected_improvement = 0.0;  ///< -g^T s: the linear model's loss decrease of the full step
  double step_scale = 0.0;            ///< sqrt(2 delta / x^T (F + damping I) x)
  double entropy = 0.0;               ///< mean entropy of pi_old on the batch
  CgReport cg;
  TrpoLineSearchResult line_search;
  bool finite = true;  ///< false: a non-finite gradient, CG direction or curvature (no step)
};

/// The whole policy step on `batch` (gradient, CG, scaling, line search), from the actor's
/// current parameters, which must be pi_old's (batch.old_logits its logits).
TrpoStepReport TrpoPolicyStep(Mlp& actor, const TrpoBatch& batch, const TrpoStepOptions& options);

/// One TRPO iteration (rollout + policy step + value fit) as the callbacks and metrics.csv see it.
struct TrpoIteration : ActorCriticIteration {
  double step_size = 0.0;              ///< step_fraction x step_scale (the multiple of x taken)
  double kl = 0.0;                     ///< Kbar of the accepted step (0: none accepted)
  double surrogate_loss = 0.0;         ///< L(theta_old)
  double surrogate_improvement = 0.0;  ///< L(theta_old) - L(theta_new) (0: none accepted)
  double expected_improvement = 0.0;   ///< -g^T s of the full step
  double step_fraction = 0.0;          ///< c^j accepted (0: none)
  int line_search_trials = 0;
  int step_accepted = 0;  ///< 1 when the line search accepted a step
  int cg_iterations = 0;
  double cg_residual = 0.0;  ///< |r| / |g| of the CG solve
  // entropy (ActorCriticIteration): the mean entropy of pi_old on the batch
};

/// metrics.csv's columns for TRPO's iterations: the ppo kind's ten (step_size as above, kl the
/// accepted step's mean KL, the three RKHS-only columns nan), then episodes and the step's and
/// value fit's figures, eval_greedy_return (NaN unless eval_report_greedy) and eval_seconds.
const base::ColumnTable<TrpoIteration>& TrpoMetricsTable();
/// Every field of a record in a checkpoint.
void TransferRecord(base::StateArchive& ar, TrpoIteration& r);

class Trpo : public OnPolicyTrainer<TrpoIteration> {
 public:
  /// The common on-policy fields (OnPolicyOptions) with TRPO's defaults for the batch (4 x 512
  /// = 2048 transitions; baselines 1024, Spinning Up 4000) and GAE lambda 0.97 (Spinning Up),
  /// the policy step's (TrpoStepOptions), and the value fit's.
  struct Options : OnPolicyOptions {
    Options();
    TrpoStepOptions step;
    bool norm_adv = true;            ///< normalize the advantages over the batch (baselines)
    double vf_learning_rate = 1e-3;  ///< the critic's Adam learning rate (Spinning Up's vf_lr)
    int vf_epochs = 5;               ///< epochs of the value fit per iteration
    int vf_minibatches = 32;         ///< minibatches per epoch (64 samples of 2048)
    double adam_eps = 1e-8;          ///< torch's default

    static const base::OptionSchema<Options>& Schema();
    bool IsValid(std::string* why = nullptr) const;
  };

  /// The run's summary (rl::TrainingSummary's figures) and its records.
  struct Summary : rl::TrainingSummary {
    std::vector<TrpoIteration> iterations;
    double steps_per_second = 0.0;  ///< env_steps / wall_seconds (training incl. updates)
    int rejected_steps = 0;         ///< iterations whose line search accepted no step
    std::string BriefReport() const;
  };

  /// Throws rkhs::Error naming the field for invalid options.
  explicit Trpo(Options options);
  const Options& options() const { return options_; }
  /// Trains on clones of `environment` (num_envs for training, fresh ones for evaluation).
  /// Throws rkhs::Error for an environment without observations or actions.
  Summary Train(const rl::Environment& environment);
  // AddCallback, actor(), critic(): OnPolicyTrainer's.

 private:
  Options options_;
};

}  // namespace rkhs::search
