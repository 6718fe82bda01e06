// rkhs/irl/continuous_irl.hpp — inverse RL in continuous state spaces (docs/design.md §6; seed
// 000's functional update, seed 001's GAIL / AIRL / FAIRL): a kernel discriminator between
// expert demonstrations and fresh agent samples gives h ≈ log rho_E / rho_pi, a reward update
// turns it into a learned reward in the RKHS, and RKHS-PPO (rkhs::policy) optimizes the policy
// on that reward.
//
// Reward updates (D = sigmoid(h) is the probability of "expert"):
//   functional   r <- (1 - eps) r + eps beta h    (the function-space counterpart of the tabular
//                                                 theta <- theta - eps (theta - beta log
//                                                 rho_E/rho_pi))
//   gail         r = log D              (gail_form = "log-d"), or -log(1 - D) ("neg-log-1-minus-d")
//   airl         from the discriminator logit f(s, a, s') - log pi(a|s), f = g(s) + gamma
//                (1 - done) phi(s') - phi(s), with state-only g and phi (their Nystrom features
//                on state landmarks; pi is the policy that collected the agent samples, evaluated
//                on the expert's samples as well), the reward (airl_reward):
//                  "log-ratio" (default, seed 001)  r = log D - log(1 - D) = f(s, a, s') -
//                                 log pi_k(a|s), with pi_k the policy that collected the batch
//                                 the reward is evaluated on (the entropy-regularized reward);
//                  "shaping"      r = f(s, a, s') (the shaped reward without -log pi; the only
//                                 form before the seed's was added)
//   fairl        r = exp(h) (-h)                 (the forward-KL reward of FAIRL)
//   f-max        the discriminator fitted by f-MAX's variational objective J_f of an
//                f-divergence (f_divergence; discriminator.hpp's table) has output v with
//                g_f(v) = f'(u) at its optimum, u = rho_E / rho_pi; the reward is f-MAX's
//                policy objective r = f*(g_f(v)) (u f'(u) - f(u) at the optimum):
//                  reverse-kl  r = v - 1 = log u - 1      (AIRL's log-ratio up to a constant)
//                  jensen-shannon  r = softplus(v) - log 2 = -log(1 - D) - log 2 (GAIL's form)
//                  squared-hellinger  r = exp(v) - 1 = sqrt(u) - 1
//                  pearson     r = v^2 / 4 + v = u^2 - 1
//                  forward-kl  f*(g_f(v)) = u has E_pi[u] = 1 whatever pi is (no signal, the
//                              seed's point), so the reward is FAIRL's exp(h)(-h) on the fitted
//                              log-ratio h = v - 1
//   gan-gcl      GAN-GCL's trajectory discriminator D(tau) = exp(f(tau)) / (exp(f(tau)) + q(tau))
//                with f(tau) = sum_t r(s_t, a_t) - log Z and q(tau) = prod_t pi_k(a_t|s_t) (the
//                dynamics cancel in the ratio): its logit sum_t r(s_t, a_t) - log Z - sum_t log
//                pi_k(a_t|s_t) is linear in [w, -log Z] of r = w^T phi(s, a) on state-action
//                features, so the class-weighted logistic fit is the cost update (its gradient is
//                half GCL's importance-weighted MaxEnt gradient with sampler mu~ = (p~ + q)/2, the
//                seed's identity); trajectories are the episodes of each set, cut into segments
//                of at most gcl_segment steps (0: whole); the reward is the sampler's
//                entropy-regularized per-step reward r(s, a) - log pi_k(a|s).
//   vairl        AIRL with a variational discriminator bottleneck (Peng et al. 2019): stochastic
//                encodings z_g ~ N(mu_g(s), sigma^2), z_h ~ N(mu_h(s), sigma^2), z_h' ~
//                N(mu_h(s'), sigma^2) with means linear in the state features (mu_g = a_g^T
//                psi, mu_h = a_h^T psi) and identity decoders, f = z_g + b + gamma (1 - done)
//                z_h' - z_h, D = exp(f) / (exp(f) + pi(a|s)). The discriminator minimizes the
//                expected class-weighted log-loss E_z[...] (f is Gaussian given s, s': its mean
//                AIRL's logit, its variance sigma^2 (2 + gamma^2 (1 - done)); Gauss-Hermite
//                quadrature, 16 nodes) plus beta (E_mix[KL(E(z|s, s') || N(0, I))] - I_c) on
//                the even mixture of the sets, and l2_min |a|^2 / 2: for fixed beta and sigma
//                a convex problem in [a_g, a_h, b] (Newton), sigma by golden section on log
//                sigma in [1e-3, 3] (10 steps, the inner Newton warm-started). Then the dual step
//                beta <- max(0, beta + vairl_beta_step (KL - I_c)), beta carried to the next IRL
//                iteration. The reward is AIRL's (airl_reward) at the encoders' means.
// GAIL, AIRL and FAIRL replace the reward by the new discriminator's; the functional update keeps
// the previous reward with weight (1 - eps), as one kernel expansion (its centres accumulate:
// m landmarks per IRL iteration, terms whose weight fell below 1e-12 relative are dropped; with
// fixed_landmarks every fit uses the first fit's m landmarks and the expansion stays at m).
//
// Terminal states. A true termination (done = 1) leads to an absorbing state; its occupancy
// ratio is estimated from the two samples' termination counts,
//   h_abs = log((k_E + 1/2) / (n_E + 1)) - log((k_A + 1/2) / (n_A + 1)),
// and the same rule updates the absorbing state's reward r_abs. A terminal transition's reward
// is r(s, a) + gamma r_abs / (1 - gamma) (the absorbing state's discounted value), so that an
// agent that terminates where the expert never does is penalized — without it a learned reward
// that is negative on the agent's states would teach the agent to end episodes early. With
// absorbing = false, terminal transitions get r(s, a) only. absorbing_floor and normalize: see
// ContinuousIrlOptions.
//
// The loop (ContinuousIrl, attached to an RkhsPpo trainer as its reward function and a callback):
// IRL iteration j covers PPO iterations (j - 1) m + 1 .. j m (m = ppo_iterations); after PPO
// iteration j m the discriminator is fitted on that iteration's rollout (the fresh agent samples
// of pi_{jm}) against the demonstrations, and the reward is updated. Each IRL iteration records
// the true environment return, the discriminator report, KL(pi_j || pi_{j-1}) on the fresh agent
// states, and the reward's RKHS norm.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/irl/discriminator.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/policy/training_callbacks.hpp"

namespace rkhs::irl {

enum class ContinuousUpdate { kFunctional, kGail, kAirl, kFairl, kFmax, kGanGcl, kVairl };
constexpr auto EnumNamesOf(ContinuousUpdate) {
  return base::EnumTable<ContinuousUpdate, 7>{"continuous reward update",
                                              {{{ContinuousUpdate::kFunctional, "functional"},
                                                {ContinuousUpdate::kGail, "gail"},
                                                {ContinuousUpdate::kAirl, "airl"},
                                                {ContinuousUpdate::kFairl, "fairl"},
                                                {ContinuousUpdate::kFmax, "f-max"},
                                                {ContinuousUpdate::kGanGcl, "gan-gcl"},
                                                {ContinuousUpdate::kVairl, "vairl"}}}};
}

enum class GailForm { kLogD, kNegLogOneMinusD };
constexpr auto EnumNamesOf(GailForm) {
  return base::EnumTable<GailForm, 2>{
      "gail form",
      {{{GailForm::kLogD, "log-d"}, {GailForm::kNegLogOneMinusD, "neg-log-1-minus-d"}}}};
}

enum class AirlRewardForm { kLogRatio, kShaping };
constexpr auto EnumNamesOf(AirlRewardForm) {
  return base::EnumTable<AirlRewardForm, 2>{
      "airl reward",
      {{{AirlRewardForm::kLogRatio, "log-ratio"}, {AirlRewardForm::kShaping, "shaping"}}}};
}

/// GAIL's reward from the logit h: log sigmoid(h) or -log(1 - sigmoid(h)) (overflow-free).
double GailReward(double h, GailForm form);
/// FAIRL's reward exp(h) (-h).
double FairlReward(double h);
/// f-MAX's reward of a discriminator output v (file comment): f*(g_f(v)), or FAIRL's reward of
/// h = v - 1 for forward-kl; v is capped at 50 (continuous_irl.cpp says why).
double FmaxReward(FDivergence divergence, double v);
/// AIRL's shaped reward f = g(s) + gamma (1 - done) phi(s') - phi(s) (airl_reward "shaping").
inline double AirlReward(double g, double phi_s, double phi_next, double done, double gamma) {
  return g + gamma * (1.0 - done) * phi_next - phi_s;
}
/// AIRL's reward of seed 001, log D - log(1 - D) = f - log pi(a|s) (airl_reward "log-ratio").
inline double AirlLogRatioReward(double g, double phi_s, double phi_next, double done, double gamma,
                                 double log_pi) {
  return AirlReward(g, phi_s, phi_next, done, gamma) - log_pi;
}
/// E_{e ~ N(0, 1)}[log(1 + exp(-y (m + s e)))] (y = +1 for an expert sample, -1 for an agent
/// sample) by 16-node Gauss-Hermite quadrature, with its first two derivatives in m (may be
/// null): VAIRL's expected log-loss of a Gaussian logit. s >= 0.
double ExpectedLogLoss(double m, double s, bool expert, double* d1 = nullptr, double* d2 = nullptr);
/// KL(N(mu, sigma^2) || N(0, 1)) = (mu^2 + sigma^2 - 1 - log sigma^2) / 2.
inline double GaussianKlToPrior(double mu, double sigma) {
  return 0.5 * (mu * mu + sigma * sigma - 1.0 - 2.0 * std::log(sigma));
}
/// The absorbing state's log occupancy ratio from termination counts (file comment).
double AbsorbingLogRatio(Eigen::Index expert_terminals, Eigen::Index expert_samples,
                         Eigen::Index agent_terminals, Eigen::Index agent_samples);

struct ContinuousIrlOptions {
  ContinuousUpdate update = ContinuousUpdate::kFunctional;
  /// functional: eps in (0, 1]. Default 0.5.
  double step = 0.5;
  /// functional: the step decays as eps_j = step j^-step_power at IRL iteration j = 1, 2, ...
  /// (a reward that settles instead of following every fit). Default 0 (constant).
  double step_power = 0.0;
  /// The reward is kept, not updated, at an IRL iteration whose discriminator tells the two
  /// sample sets apart no better than this balanced accuracy (h > 0 = expert, on the fit's
  /// samples): the agent's occupancy then matches the expert's as far as the discriminator can
  /// see, and a fit to noise would only move the reward. 0 (the default): always updated.
  double freeze_accuracy = 0.0;
  /// functional: beta > 0 (the KL weight of the write-up; the reward's scale). Default 1.
  double beta = 1.0;
  GailForm gail_form = GailForm::kLogD;
  /// airl: the reward read from the discriminator (file comment). Default "log-ratio", the
  /// seed's log D - log(1 - D).
  AirlRewardForm airl_reward = AirlRewardForm::kLogRatio;
  /// PPO iterations per IRL iteration m >= 1. Default 2.
  int ppo_iterations = 2;
  /// Expert samples per discriminator fit (drawn anew each IRL iteration; all if fewer).
  /// Default 3000.
  int max_expert_samples = 3000;
  /// The absorbing-state treatment of terminations (file comment). Default true.
  bool absorbing = true;
  /// When the expert terminates less often than the agent (h_abs < 0), the absorbing reward is
  /// at most the smallest learned reward on the agent's batch: the absorbing state is taken as
  /// no more expert-like than any state the agent visits (the count estimate alone, ~log(1/n_E),
  /// can be above the learned rewards of bad states, and the agent then learns to terminate).
  /// Default true.
  bool absorbing_floor = true;
  /// f-max: the f-divergence (file comment). Default jensen-shannon.
  FDivergence f_divergence = FDivergence::kJensenShannon;
  /// gan-gcl: steps per trajectory segment, 0 = whole episodes. Default 0 (the seed's form).
  int gcl_segment = 0;
  /// vairl: the information bound I_c [nats per sample]. Default 0.5 (the bottleneck paper's
  /// value for imitation).
  double vairl_ic = 0.5;
  /// vairl: beta at the first fit, and the dual step size (0 keeps beta fixed). Defaults 0, 0.1.
  double vairl_beta = 0.0;
  double vairl_beta_step = 0.1;
  /// Every discriminator fit reuses the landmarks (the Nystrom features) of the loop's first fit
  /// instead of drawing new ones, so every reward is an expansion on the same m centres and the
  /// functional update's r <- (1 - eps) r + eps beta h stays at m centres (its coefficients are
  /// summed) instead of growing by m per IRL iteration. Default false.
  bool fixed_landmarks = false;
  /// Warm-start every discriminator fit from the previous one: the ridge penalty is centred at
  /// the previous fit's weights theta_prev instead of 0, i.e. the fit minimizes
  /// J(theta) + 1/2 sum_j l2_j (theta_j - theta_prev_j)^2 (fitted as delta = theta - theta_prev
  /// with the fixed offset X theta_prev), so the held-out grid chooses how far a fit may move
  /// from the last one. Needs fixed_landmarks (the same features every fit) and the state-action
  /// discriminator (functional, gail, fairl, f-max). Default false.
  bool warm_start = false;
  /// Standardize the learned reward on each batch (LearnedReward::Evaluate). Default true: the
  /// policy step Delta_k Q_hat_k is scale-dependent, and raw log-ratios reach -30.
  bool normalize = true;
  /// Discriminator (keys discriminator.*).
  DiscriminatorOptions discriminator;
  /// Keys irl.* and discriminator.*.
  static const base::OptionSchema<ContinuousIrlOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// A learned reward: a state-action kernel expansion plus a constant (functional, gail, fairl:
/// r = T(h(s, a)) with T the identity for functional), or AIRL's g, phi on states; and the
/// absorbing state's reward.
class LearnedReward {
 public:
  LearnedReward() = default;
  LearnedReward(ContinuousUpdate update, GailForm form, double gamma, bool absorbing,
                AirlRewardForm airl_form = AirlRewardForm::kLogRatio,
                FDivergence divergence = FDivergence::kJensenShannon)
      : update_(update),
        form_(form),
        airl_form_(airl_form),
        divergence_(divergence),
        gamma_(gamma),
        absorbing_(absorbing) {}

  /// True when the reward needs log pi_k(a|s) of the batch (airl and vairl with airl_reward
  /// log-ratio, gan-gcl).
  bool needs_log_pi() const {
    return (is_airl() && airl_form_ == AirlRewardForm::kLogRatio) ||
           update_ == ContinuousUpdate::kGanGcl;
  }
  /// airl or vairl: the reward has AIRL's structure g + gamma phi' - phi.
  bool is_airl() const {
    return update_ == ContinuousUpdate::kAirl || update_ == ContinuousUpdate::kVairl;
  }
  /// r(s, a) (airl: r(s, a, s')) of n transitions (raw states), without the absorbing term.
  /// Zero before the first update. log_pi: log pi_k(a_i|s_i) of the policy that collected the
  /// batch, required when needs_log_pi() (throws rkhs::Error if missing or of the wrong size),
  /// ignored otherwise.
  Eigen::VectorXd StateRewards(const base::Transitions& batch,
                               const Eigen::VectorXd* log_pi = nullptr) const;
  /// The rewards the policy step sees: StateRewards, with normalize standardized on the batch
  /// ((r - mean) / std, the absorbing reward with the same affine map: with the absorbing
  /// state every return shifts by the same constant, so the optimal policy is unchanged), plus
  /// gamma r_abs / (1 - gamma) on terminal transitions (when absorbing).
  Eigen::VectorXd Evaluate(const base::Transitions& batch, bool normalize = false,
                           const Eigen::VectorXd* log_pi = nullptr) const;
  void set_absorbing_reward(double r) { r_abs_ = r; }

  /// functional: r <- (1 - eps) r + eps beta h; gail, fairl: r = T(h); f-max: h is the
  /// discriminator's output v, r = FmaxReward(v) (h_absorbing stays a log-ratio).
  void UpdateFromLogit(const kernels::KernelExpansion& h, double h_bias, double h_absorbing,
                       double eps, double beta);
  /// airl: f = g + gamma phi' - phi (g with bias), r = f - log pi or f (airl_reward), and
  /// r_abs = h_abs.
  void SetAirl(const kernels::KernelExpansion& g, double g_bias,
               const kernels::KernelExpansion& phi, double h_absorbing);
  /// gan-gcl: the per-step reward r = w^T phi(s, a) as an expansion (r - log pi is the reward
  /// the policy sees), r_abs = h_abs.
  void SetGanGcl(const kernels::KernelExpansion& r, double h_absorbing);

  /// ||h||_H of the function the reward is built from (functional: of r itself; gail, fairl:
  /// of the logit h; airl: of g), constants excluded.
  double RkhsNorm() const;
  Eigen::Index num_centers() const { return f_.size() + phi_.size(); }
  double absorbing_reward() const { return r_abs_; }
  bool empty() const { return !set_; }

 private:
  ContinuousUpdate update_ = ContinuousUpdate::kFunctional;
  GailForm form_ = GailForm::kLogD;
  AirlRewardForm airl_form_ = AirlRewardForm::kLogRatio;
  FDivergence divergence_ = FDivergence::kJensenShannon;
  double gamma_ = 0.99;
  bool absorbing_ = true;
  bool set_ = false;
  kernels::KernelExpansion f_;  // r (functional), h (gail, fairl), g (airl)
  double bias_ = 0.0;
  kernels::KernelExpansion phi_;  // airl's potential
  double r_abs_ = 0.0;
};

/// One IRL iteration's record (a row of metrics.csv of kind irl-continuous).
struct IrlIteration {
  int irl_iteration = 0;
  int ppo_iteration = 0;       ///< the last PPO iteration of this IRL iteration
  std::int64_t env_steps = 0;  ///< after it
  double wall_seconds = 0.0;
  /// Mean true (environment) return of the training episodes that ended in this IRL iteration
  /// (NaN if none), and of the evaluation of pi at its end (NaN if not evaluated).
  double true_return = std::numeric_limits<double>::quiet_NaN();
  double eval_return = std::numeric_limits<double>::quiet_NaN();
  int episodes_finished = 0;
  DiscriminatorReport discriminator;
  double kl = 0.0;  ///< mean over the fresh agent states of KL(pi_j || pi_{j-1})
  double reward_rkhs_norm = 0.0;
  std::int64_t reward_centers = 0;
  double absorbing_log_ratio = 0.0;
  double absorbing_reward = 0.0;
  /// On the fresh agent samples, after the update (airl log-ratio: with log pi of the policy
  /// that collected them).
  double mean_learned_reward = 0.0;
  /// functional: the step eps_j of this iteration's update (NaN for the other updates).
  double step = std::numeric_limits<double>::quiet_NaN();
  /// 1 if the reward was updated, 0 if kept (freeze_accuracy).
  int reward_updated = 1;
  double seconds = 0.0;  ///< the discriminator fit and reward update [s]
};

/// The IRL loop on an RkhsPpo trainer (file comment). Construct, Attach(trainer), then
/// trainer.Train(env); iterations() holds the records.
class ContinuousIrl final : public policy::IterationCallback {
 public:
  /// demos: the expert's transitions (raw states). kernel: the discriminator's state kernel
  /// (on states standardized by the demos' standardizer). gamma: the discount of AIRL's shaping
  /// and the absorbing value. Throws rkhs::Error on invalid options or empty demos.
  ContinuousIrl(ContinuousIrlOptions options, base::Transitions demos, kernels::KernelParams kernel,
                double gamma, std::uint64_t seed);

  /// Installs the learned reward as the trainer's reward function and this as its callback.
  /// The trainer must outlive this object's use.
  void Attach(policy::RkhsPpo& trainer);

  void OnRollout(int iteration, const base::Transitions& data) override;
  policy::CallbackAction OnIteration(const policy::IterationSummary& summary) override;

  /// Fits the discriminator on `agent` (with log pi(a|s) of the policy that collected it on
  /// both sets, for airl and gan-gcl: agent_log_pi, expert_log_pi; else empty) and updates the
  /// reward. gan-gcl cuts both sets into TrajectorySegments (so `expert` must hold whole
  /// segments in order). Exposed for tests; OnIteration calls it.
  DiscriminatorReport Update(const base::Transitions& agent, const Eigen::VectorXd& agent_log_pi,
                             const base::Transitions& expert, const Eigen::VectorXd& expert_log_pi,
                             std::uint64_t seed, double* h_absorbing);

  const LearnedReward& reward() const { return reward_; }
  const std::vector<IrlIteration>& iterations() const { return records_; }
  /// The demos' standardizer (every discriminator's inputs).
  const kernels::Standardizer& standardizer() const { return standardizer_; }

 private:
  void FloorAbsorbing(const base::Transitions& agent, double h_abs,
                      const Eigen::VectorXd* agent_log_pi = nullptr);
  DiscriminatorReport UpdateVairl(const base::Transitions& agent,
                                  const Eigen::VectorXd& agent_log_pi,
                                  const base::Transitions& expert,
                                  const Eigen::VectorXd& expert_log_pi, std::uint64_t seed,
                                  double h_abs);
  DiscriminatorReport UpdateGanGcl(const base::Transitions& agent,
                                   const Eigen::VectorXd& agent_log_pi,
                                   const base::Transitions& expert,
                                   const Eigen::VectorXd& expert_log_pi, std::uint64_t seed,
                                   double h_abs);
  ContinuousIrlOptions options_;
  base::Transitions demos_;
  kernels::KernelParams kernel_;
  double gamma_;
  std::uint64_t seed_;
  kernels::Standardizer standardizer_;
  LearnedReward reward_;
  double vairl_beta_ = 0.0;  // vairl's dual variable, carried across IRL iterations
  double step_ = 0.0;        // functional: this IRL iteration's eps (options_.step at first)
  // fixed_landmarks: the first fit's features (state-action for the kernel discriminator and
  // gan-gcl, state-only for airl and vairl).
  std::optional<NystromFeatureMap> fixed_map_;
  // warm_start: the previous fit's weights [w, b] on fixed_map_'s features (empty before it).
  Eigen::VectorXd previous_theta_;
  policy::RkhsPpo* trainer_ = nullptr;
  // State of the IRL iteration in progress.
  base::Transitions batch_;
  Eigen::VectorXd batch_log_pi_, expert_log_pi_;
  base::Transitions expert_fit_;
  std::optional<policy::SoftmaxPolicy> previous_policy_;
  double return_sum_ = 0.0;
  int return_count_ = 0;
  std::vector<IrlIteration> records_;
};

/// log pi(a_i | s_i) of a softmax policy at n states and actions.
Eigen::VectorXd LogPolicyAt(const policy::SoftmaxPolicy& pi,
                            const Eigen::Ref<const Eigen::MatrixXd>& states,
                            const Eigen::Ref<const Eigen::VectorXi>& actions);

/// The trajectory segments [begin, end) of transitions stored in order: a segment ends at a true
/// termination (done), where s'_i differs from s_{i+1} (a time-limit cut or another episode), at
/// the last row, or after max_length steps (max_length > 0).
std::vector<std::pair<Eigen::Index, Eigen::Index>> TrajectorySegments(const base::Transitions& data,
                                                                      int max_length);

/// Rows idx of a transitions set (every field that is present).
base::Transitions SelectTransitions(const base::Transitions& data,
                                    const std::vector<Eigen::Index>& idx);

}  // namespace rkhs::irl
