// rkhs/search/ppo_clip.hpp — PPO-clip with GAE (Schulman et al. 2017), the deep-RL baseline,
// with CleanRL's ppo.py defaults so that its numbers compare with the literature: separate
// 2 x 64 tanh MLPs for policy and value (orthogonal initialization, gains sqrt 2 / 0.01 / 1),
// one Adam over both (lr 2.5e-4 annealed linearly to 0, eps 1e-5), 4 environments x 128 steps
// per iteration, 4 epochs of 4 minibatches, clip 0.2 with value clipping, entropy 0.01, value
// coefficient 0.5, global gradient-norm clip 0.5, GAE lambda 0.95, gamma 0.99, per-minibatch
// advantage normalization. The loss of one minibatch (B samples, r = pi_new(a|s)/pi_old(a|s)):
//   L = mean_i max(-A_i r_i, -A_i clip(r_i, 1-c, 1+c))
//       + vf_coef 0.5 mean_i max((V_i - R_i)^2, (V_old_i + clip(V_i - V_old_i, -c, c) - R_i)^2)
//       - ent_coef mean_i H(pi_new(.|s_i)).
// Gradients are hand-written (PpoClipLoss), checked against central differences in the tests.
//
// Seeding (one seed): the networks and the rollouts as rkhs/search/on_policy.hpp says, the
// minibatch shuffles from StreamSeed(seed, kMinibatches, 0). The result does not depend on the
// thread count.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/rl/stochastic_policy.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/mlp.hpp"
#include "rkhs/search/on_policy.hpp"

namespace rkhs::search {

/// A softmax policy whose logits are an Mlp's output (copied in: the rollout sees a fixed net).
class MlpPolicy final : public rl::StochasticPolicy {
 public:
  explicit MlpPolicy(Mlp net);
  int num_actions() const override { return net_.output_dim(); }
  void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                Eigen::Ref<Eigen::VectorXd> logits) const override;
  const Mlp& net() const { return net_; }

  // ---- policy files (rkhs/rl/policy_file.hpp, kind "ppo-clip-mlp"; docs/cli.md) ----
  /// Header fields sizes ({in, hidden..., out}) and activation ("tanh"); one array, params
  /// (num_params x 1, Mlp's flat layout). A policy read back gives bit-identical logits.
  rl::PolicyFile ToPolicyFile(const rl::PolicyProvenance& provenance = {}) const;
  /// The policy of a file of kind "ppo-clip-mlp"; throws rkhs::Error naming the field for
  /// another kind or fields and arrays that disagree.
  static MlpPolicy FromPolicyFile(const rl::PolicyFile& file);
  void Save(const std::string& path, const rl::PolicyProvenance& provenance = {}) const;
  static MlpPolicy Load(const std::string& path);

 private:
  Mlp net_;
};

/// One minibatch of PPO-clip's loss.
struct PpoBatch {
  Eigen::MatrixXd obs;         ///< obs_dim x B
  Eigen::VectorXi actions;     ///< B
  Eigen::VectorXd old_logp;    ///< B: log pi_old(a_i | s_i)
  Eigen::VectorXd advantages;  ///< B (normalized inside the loss when normalize_advantages)
  Eigen::VectorXd returns;     ///< B: value targets R_i
  Eigen::VectorXd old_values;  ///< B: V_old(s_i), the clipping anchor
};

struct PpoLossOptions {
  double clip_coef = 0.2;
  bool clip_value_loss = true;
  double ent_coef = 0.01;
  double vf_coef = 0.5;
  bool normalize_advantages = true;  ///< (A - mean) / (std + 1e-8), std with n - 1 (torch)
};

struct PpoLoss {
  double total = 0.0;
  double policy = 0.0;         ///< the clipped surrogate term
  double value = 0.0;          ///< 0.5 mean max(...) (before vf_coef)
  double entropy = 0.0;        ///< mean entropy
  double approx_kl = 0.0;      ///< mean (r - 1) - log r (CleanRL's unbiased estimator)
  double clip_fraction = 0.0;  ///< fraction with |r - 1| > clip_coef
};

/// The loss of `batch` and, when the pointers are set, its gradients with respect to the
/// actor's and the critic's parameters (written, not accumulated). At a kink of a max or a clip
/// the branch taken is the unclipped one (torch's subgradient of max picks the first).
PpoLoss PpoClipLoss(const Mlp& actor, const Mlp& critic, const PpoBatch& batch,
                    const PpoLossOptions& options, Eigen::VectorXd* actor_grad,
                    Eigen::VectorXd* critic_grad);

/// One PPO-clip iteration (rollout + update) as the callbacks and metrics.csv see it.
struct PpoClipIteration : ActorCriticIteration {
  double learning_rate = 0.0;
  double policy_loss = 0.0;
  double approx_kl = 0.0;      ///< of the last minibatch (as CleanRL logs it)
  double clip_fraction = 0.0;  ///< mean over the iteration's minibatches
};

/// metrics.csv's columns for PPO-clip's iterations: the ppo kind's ten (docs/interfaces.md;
/// step_size is the learning rate, kl PPO's approximate KL, the three RKHS-only columns nan) so
/// both kinds plot on one figure, then episodes, clip_fraction, explained_variance, the loss
/// terms, eval_greedy_return (NaN unless eval_report_greedy) and eval_seconds.
const base::ColumnTable<PpoClipIteration>& PpoClipMetricsTable();
/// Every field of a record in a checkpoint.
void TransferRecord(base::StateArchive& ar, PpoClipIteration& r);

class PpoClip : public OnPolicyTrainer<PpoClipIteration> {
 public:
  /// The common on-policy fields (OnPolicyOptions: batch, GAE, networks, seed, evaluation)
  /// at CleanRL's defaults, then PPO-clip's own.
  struct Options : OnPolicyOptions {
    double learning_rate = 2.5e-4;
    bool anneal_lr = true;  ///< lr_k = (1 - (k - 1) / iterations) lr
    int num_minibatches = 4;
    int update_epochs = 4;
    bool norm_adv = true;
    double clip_coef = 0.2;
    bool clip_vloss = true;
    double ent_coef = 0.01;
    double vf_coef = 0.5;
    double max_grad_norm = 0.5;
    double adam_eps = 1e-5;
    /// A policy file (kind ppo-clip-mlp: the policy.bin of a ppo-clip run) whose actor
    /// Train(environment) starts from, as Train(environment, &its policy) does (every error
    /// names initial); "" = fresh networks. Default "".
    std::string initial_policy;
    /// FNV-1a 64 of that file's bytes (rl::Fnv1a64Hex); when not empty the file must have it.
    /// The ppo-clip kind records it in the resolved config. Default "".
    std::string initial_policy_hash;

    static const base::OptionSchema<Options>& Schema();
    bool IsValid(std::string* why = nullptr) const;
  };

  /// The run's summary (rl::TrainingSummary's figures) and its records.
  struct Summary : rl::TrainingSummary {
    std::vector<PpoClipIteration> iterations;
    double steps_per_second = 0.0;  ///< env_steps / wall_seconds (training incl. updates)
    std::string BriefReport() const;
  };

  /// Throws rkhs::Error naming the field for invalid options.
  explicit PpoClip(Options options);
  const Options& options() const { return options_; }
  /// Trains on clones of `environment` (num_envs for training, fresh ones for evaluation).
  /// Throws rkhs::Error for an environment without observations or actions.
  Summary Train(const rl::Environment& environment);
  /// Train with the actor starting as `initial`'s network instead of a fresh one (a warm start,
  /// e.g. from a policy file): the critic, Adam's moments and the learning-rate schedule start
  /// as without it (the file holds no critic), so the first rollout and everything before the
  /// first update act with `initial` bit for bit. `initial` must have the environment's
  /// observation size and action count and the options' hidden_width and hidden_layers.
  /// nullptr is Train(environment). Throws rkhs::Error naming what does not match; also when
  /// options().initial_policy is set (one initial policy at most) or when resuming (the
  /// checkpoint holds the actor; a resumed run does not read initial_policy).
  Summary Train(const rl::Environment& environment, const MlpPolicy* initial);

  /// The policy file of options().initial_policy as Train reads it: one rkhs::Error line naming
  /// initial when missing, not a policy file, not of kind ppo-clip-mlp (e.g. an RKHS-PPO policy)
  /// or not matching initial_policy_hash.
  static MlpPolicy LoadInitialPolicy(const std::string& path, const std::string& hash);
  /// What Train checks of an initial policy: layer sizes {obs_dim, hidden_width x hidden_layers,
  /// num_actions} of `spec` and `options`; rkhs::Error "NAME: ..." naming them otherwise. The
  /// ppo-clip kind's preflight calls it.
  static void CheckInitialPolicy(const Options& options, const rl::EnvSpec& spec,
                                 const MlpPolicy& initial, const std::string& name);
  // AddCallback, actor(), critic(): OnPolicyTrainer's.

 private:
  Options options_;
};

}  // namespace rkhs::search
