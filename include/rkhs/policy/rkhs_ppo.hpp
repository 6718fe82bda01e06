// rkhs/rkhs_ppo.hpp — RKHS-PPO: KL-regularized policy iteration with fixed-point KRR policy
// evaluation (docs/design.md §4; seed 004, "Policy update" and the CartPole / Acrobot / bandit
// experiments).
//
//   for k = 1, 2, ...:
//     roll out pi_k for n_k transitions (episodes continue across iterations by default;
//       done_i = 1 only for a true terminal state, a time-limit truncation bootstraps), recording
//       pi_k(. | s'_i) for the expected next-action form and a sampled a'_i ~ pi_k(. | s'_i)
//     fit Q_hat_k by fixed-point KRR (rkhs::eval::FixedPointKrr, any solver)
//     Delta_k from the step schedule (power, constant, or KL-targeted on the batch's states)
//     f_{k+1} = f_k + Delta_k Q_hat_k                  (pi_{k+1} ∝ pi_k exp(Delta_k Q_hat_k))
//     record docs/interfaces.md's metrics (IterationSummary), evaluate pi_{k+1} every eval_every
//       iterations on eval_episodes separate seeded episodes, call the callbacks
//
// With policy.representation = landmark (rkhs/policy/landmark_span.hpp) the fit and the step are
// those of the landmark span: the batch grows an ALD dictionary of state-action atoms, joins the
// replay, and training.mirror_steps times Q_hat is fitted in the span on the whole replay (next
// action in expectation under the current policy) and theta += Delta alpha. The cost per
// iteration is then constant once the dictionary is full and the replay window capped.
//
// Bandits use the same loop: a one-step episodic environment with a constant observation and
// the delta kernel (Q_hat is then a ridge-shrunk mean reward per arm).
//
// Determinism: Options::seed fixes every stream (training episodes and action draws through
// rl::RolloutCollector, the dictionary choice, evaluation episodes through
// rl::MonteCarloEvaluate), each derived from it by base::StreamSeed. Results do not depend on
// the number of OpenMP threads, nor on runs executing in parallel.
//
// The trainer uses only the rkhs::rl::Environment interface (spec, Reset, StepInto, Clone):
// rkhs::policy links rl, not envs. Build the environment with envs::MakeEnvironment and pass
// it to Train.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rkhs/base/options.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/landmark_span.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/policy/step_schedule.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/training_record.hpp"

namespace rkhs::base {
class Comm;  // rkhs/base/comm.hpp
}

namespace rkhs::policy {

/// How Q_hat's state coordinates are standardized.
enum class Standardization {
  kPerBatch,    ///< fit on each iteration's states (the NumPy prototype; ||f||_H approximate)
  kFirstBatch,  ///< fit on the first iteration's states, then frozen (one RKHS: exact ||f||_H)
  kRunning,     ///< running mean and scale of every state collected so far, updated each iteration
  kNone,        ///< raw states
};
constexpr auto EnumNamesOf(Standardization) {
  return base::EnumTable<Standardization, 4>{"standardization",
                                             {{{Standardization::kPerBatch, "per-batch"},
                                               {Standardization::kFirstBatch, "first-batch"},
                                               {Standardization::kRunning, "running"},
                                               {Standardization::kNone, "none"}}}};
}

/// How the state kernel's length scales are set.
enum class BandwidthRule {
  kFixed,   ///< kernel.bandwidth / kernel.bandwidths as configured
  kMedian,  ///< per dimension: bandwidth_factor * the median pair distance on the first batch
};
constexpr auto EnumNamesOf(BandwidthRule) {
  return base::EnumTable<BandwidthRule, 2>{
      "bandwidth rule", {{{BandwidthRule::kFixed, "fixed"}, {BandwidthRule::kMedian, "median"}}}};
}

/// How Q_hat_k is estimated.
enum class QEstimator {
  kKrr,                 ///< fixed-point KRR (every environment)
  kImportanceWeighted,  ///< bandits: Q_hat(a) = mean_i r_i 1[a_i = a] / pi_k(a) (unbiased)
};
constexpr auto EnumNamesOf(QEstimator) {
  return base::EnumTable<QEstimator, 2>{
      "Q estimator",
      {{{QEstimator::kKrr, "krr"}, {QEstimator::kImportanceWeighted, "importance-weighted"}}}};
}

/// The state function Q_hat_k is fitted around (a prior mean shared by the actions).
enum class QBaseline {
  kNone,        ///< Q_hat_k fitted directly (the ridge shrinks it towards 0)
  kStateValue,  ///< V_hat fitted first (state kernel alone), then Q - V_hat: see Options
};
constexpr auto EnumNamesOf(QBaseline) {
  return base::EnumTable<QBaseline, 2>{
      "Q baseline", {{{QBaseline::kNone, "none"}, {QBaseline::kStateValue, "state-value"}}}};
}

using rl::TrainingStatus;  // the one definition is rl's (every trainer reports it)

/// What a training run did.
struct Summary : rl::TrainingSummary {
  std::vector<IterationSummary> iterations;  ///< one record per completed iteration
  /// The state kernel's per-dimension length scales used (the median rule's, or the configured
  /// ones; empty when a single bandwidth was used).
  Eigen::VectorXd bandwidths;

  /// One line: status, iterations, steps, time, final return, steps to threshold.
  std::string BriefReport() const;
  /// Several lines: the brief report and a compact table of the iterations.
  std::string FullReport() const;
};

/// The importance-weighted bandit estimate Q_hat(a) = (1/n) sum_i r_i [a_i = a] / pi(a | s_i)
/// (unbiased: E[r [a_i = a] / pi(a)] = E[r | a]) with pi = softmax(logits) (n x A, the rollout's
/// logits), as a kernel expansion with one centre per action at the constant observation (with
/// the delta kernel its coefficient a is Q_hat(a)). Throws rkhs::Error unless every transition is
/// terminal and every observation equals the first (a bandit).
kernels::KernelExpansion ImportanceWeightedBanditQ(const base::Transitions& data,
                                                   const Eigen::MatrixXd& logits,
                                                   const kernels::StateActionKernel& kernel);

/// The state-value baseline of Options::q_baseline: fits V_hat(s) = r + gamma V_hat(s') on
/// `data` with the state kernel alone (every action mapped to one; the next action's form is
/// irrelevant with one action), then replaces data.rewards by r - V_hat(s) + gamma (1 - done)
/// V_hat(s'), whose fixed point is Q - V_hat. Returns the V_hat solve's report (data untouched
/// when it did not converge).
eval::SolveReport FitStateValueBaseline(eval::FixedPointKrr& fitter,
                                        const kernels::Kernel& state_kernel, double gamma,
                                        base::Transitions& data);

class RkhsPpo {
 public:
  struct Options {
    // ---- budget ----
    /// Iterations K >= 1. Default 50 (CartPole needs ~10 with the defaults).
    int max_iterations = 50;
    /// Stop once this many transitions were collected (the last batch is cut to fit);
    /// 0 = no limit. Default 0.
    std::int64_t max_env_steps = 0;

    // ---- schedules ----
    /// Delta_k. Default c k^{-p} with c = 0.3, p = 0.5 (the prototype's setting).
    StepSchedule::Options step;
    /// n_k. Default constant 1000 (the prototype's setting).
    SampleSchedule::Options samples;
    /// Delta_k is multiplied by shrink_factor (and stays multiplied) whenever an iteration's
    /// training mean return falls below the best mean return so far by more than
    /// shrink_tolerance * |best| (closed-loop "shrink when the return falls": the training
    /// episodes that ended in the iteration's rollout). 1 = off. Default 1.
    double shrink_factor = 1.0;
    /// Relative drop that triggers the shrink, >= 0. Default 0.05.
    double shrink_tolerance = 0.05;
    /// landmark representation: entropy regularization tau >= 0 of the mirror step,
    ///   pi_{k+1} ∝ pi_k^{1 - Delta tau} exp(Delta Q_hat_k),  f_{k+1} = f_k + Delta (Q_hat_k - tau
    ///   f_k)
    /// (mirror descent on E[Q] + tau H(pi) with the KL proximity term), whose fixed point is the
    /// soft-optimal softmax(Q / tau): the logits stay bounded and the policy keeps exploring. The
    /// schedule's Delta (the KL-targeted one on the direction Q_hat - tau f) is capped at 1 / tau,
    /// where the step is soft policy iteration f = Q_hat / tau. 0 = off. Default 0.
    double entropy_tau = 0.0;

    // ---- off-policy reuse ----
    /// Fit Q^{pi_k} on the last W batches (the current one included; 0 = every batch so far),
    /// with the next action taken in expectation under the current policy pi_k (the fixed-point
    /// estimator is then off-policy-correct; old batches' pi_k(. | s') are recomputed each
    /// iteration). W = 1 is the on-policy fit. Default 1.
    int replay_batches = 1;
    /// Drop the oldest batches of the window while it holds more than this many transitions
    /// (the current batch is always kept whole); 0 = no cap. Default 0.
    int replay_max_transitions = 0;
    /// Choose the Q solver by the fit's size n: lu for n <= solver_lu_max, gmres (dense
    /// operator) for n <= solver_gmres_max, nystrom (krr.landmarks, from the window) above.
    /// false = krr.solver always. Default false.
    bool solver_by_size = false;
    /// Largest fit solved by dense LU when solver_by_size. Default 3000 (LU ~0.4 s there).
    int solver_lu_max = 3000;
    /// Largest fit solved by GMRES when solver_by_size (the dense operator takes 8 n^2 / A
    /// bytes per action block). Default 12000.
    int solver_gmres_max = 12000;

    // ---- policy evaluation ----
    /// State kernel k_S of k((s, a), (s', a')) = k_S(s, s') [a == a']. Default Gaussian with unit
    /// length scale on standardized states (the prototype's setting).
    kernels::KernelParams kernel;
    /// Fixed-point KRR. Defaults set here: lambda = 1e-4 (the prototype's), gamma = 0.99,
    /// expected next-action form, dense LU. Its `standardize` field is ignored: use
    /// `standardize` below.
    eval::FixedPointKrr::Options krr = DefaultKrrOptions();
    /// Default per-batch (the prototype's).
    Standardization standardize = Standardization::kPerBatch;
    /// Default fixed. median: kernel.bandwidths = bandwidth_factor * the per-dimension median
    /// pair distance of the first batch's states (after its standardization; on at most 1000
    /// states), then kept for the whole run (one RKHS). Recorded in the summary.
    BandwidthRule bandwidth_rule = BandwidthRule::kFixed;
    /// median rule: the factor (> 0). Default 1.
    double bandwidth_factor = 1.0;
    /// Default krr. importance-weighted needs a bandit: one-step episodes, the delta kernel.
    QEstimator q_estimator = QEstimator::kKrr;
    /// Default none. state-value: first the fixed point V_hat(s) = r + gamma V_hat(s') with
    /// the state kernel alone (one action), then the action part Q_tilde = Q - V_hat from the
    /// same fixed point with rewards r - V_hat(s) + gamma (1 - done) V_hat(s') (exact for any
    /// V_hat: Q_hat = V_hat + Q_tilde), and the step uses Q_tilde (softmax ignores V_hat(s)).
    /// Without it the ridge shrinks Q_hat(s, a) towards 0 where action a has few samples
    /// near s, which on Acrobot (Q ~ -60) makes the rarely taken action look better by tens.
    QBaseline q_baseline = QBaseline::kNone;
    /// A Q solve that does not converge ends training with status kFailed (true) or is skipped
    /// (false: Delta_k = 0 for that iteration, recorded with q_solver_converged = 0). Default
    /// true: a failed solve is not silently absorbed.
    bool stop_on_solver_failure = true;

    // ---- policy representation ----
    /// Default exact (every term kept). landmark: Q_hat and f in one ALD landmark span
    /// (rkhs/policy/landmark_span.hpp), fitted on the replay (samples.replay_batches,
    /// samples.replay_max_transitions) with the next action in expectation under pi_k.
    SoftmaxPolicy::Options policy;
    /// landmark representation: the dictionary (landmarks.*).
    LandmarkOptions landmarks;
    /// landmark representation: mirror steps per collected batch, each with its own Q_hat
    /// refit on the replay under the current policy and its own Delta from the step schedule
    /// (whose index counts mirror steps). Default 1.
    int mirror_steps = 1;
    /// landmark representation: collect with the behaviour policy (1 - epsilon) pi_k + epsilon *
    /// uniform (rl::EpsilonMixture) so that the replay holds every action near the visited
    /// states; the fit stays off-policy-correct (next action in expectation under pi_k), the
    /// evaluations use pi_k itself, and the per-batch training returns are the behaviour's.
    /// 0 = on-policy collection. Default 0.
    double behavior_epsilon = 0.0;
    /// A policy file (kind rkhs-softmax: the policy.bin of an RKHS-PPO run) that
    /// Train(environment) starts from, as Train(environment, &its policy) does (every error
    /// names policy.initial); "" = the uniform policy. Default "".
    std::string initial_policy;
    /// FNV-1a 64 of that file's bytes (rl::Fnv1a64Hex, 16 hex digits); when not empty the file
    /// must have it. The ppo kind records it in the resolved config. Default "".
    std::string initial_policy_hash;
    /// dictionary representation: m dictionary states, drawn uniformly without replacement
    /// from the first iteration's states (all if fewer). Default 500 (evaluation cost m A per
    /// state; ~1e-3 sup compression error on CartPole, see the report).
    int dictionary_size = 500;

    // ---- rollouts ----
    /// Keep the episode in progress across iterations (true) or start every iteration with a
    /// fresh episode (false; the unfinished episode is dropped). Default true (the prototype).
    bool continue_episodes = true;
    /// The batch of n_k transitions is collected in parts by this many collectors, each with
    /// its own environment clone, episodes and action draws (collector c's streams are
    /// StreamSeed(seed, kVectorEnvs, c); with 1, the run's own: the single collector of
    /// before), part c the next n_k / C transitions (the first n_k mod C parts one more), the
    /// batch their concatenation in collector order. The ranks of a distributed run (SetComm)
    /// take the collectors in contiguous blocks, so the run does not depend on the rank count
    /// (docs/design.md §9). Default 1.
    int collectors = 1;

    // ---- evaluation ----
    /// Evaluate pi_{k+1} every eval_every iterations (and at the last one); 0 = never.
    /// Default 5: evaluation costs as much as a rollout per episode.
    int eval_every = 5;
    /// Episodes per evaluation (>= 1), with the same seeds every time (common random numbers,
    /// so evaluations of successive policies are comparable). Default 5.
    int eval_episodes = 5;
    /// Evaluate the greedy policy argmax_a f(s, a) instead of sampling. Default false. (The
    /// "solved" figures are defined on sampled actions: null with eval_greedy.)
    bool eval_greedy = false;
    /// Also evaluate the greedy policy on the same episodes' seeds, recorded beside
    /// eval_return as eval_greedy_return (not with eval_greedy). Default false.
    bool eval_report_greedy = false;
    /// Evaluation episodes are cut after this many steps when the environment has no time
    /// limit of its own (spec().max_episode_steps == 0). Default 100000.
    int eval_max_episode_steps = 100000;

    /// landmark representation: every q_check_every iterations (and at the first), check
    /// Q_hat_k against Monte-Carlo Q^{pi_k} at this many states, evenly spaced along one
    /// episode of pi_k, q_check_rollouts rollouts per state and action (IterationSummary's
    /// q_check_*; the check's episodes count neither as training steps nor in train_seconds).
    /// 0 = off. Default 0.
    int q_check_states = 0;
    int q_check_rollouts = 20;
    int q_check_every = 10;

    // ---- bookkeeping ----
    /// Return threshold for steps-to-threshold; NaN uses the environment's reward_threshold
    /// (CartPole 475, Acrobot -100, none for the bandit). Default NaN.
    double return_threshold = std::numeric_limits<double>::quiet_NaN();
    /// Seed of every random stream. Default 0.
    std::uint64_t seed = 0;
    /// With a checkpoint sink (SetCheckpointSink), the trainer's state is handed to it after
    /// every this many iterations; 0 = never. Without a sink it does nothing. Default 10.
    int checkpoint_every = 10;

    /// Schema().Validate: false with "KEY = VALUE: must ..." naming the config key.
    bool IsValid(std::string* why) const;

    /// Every field, keyed by its config path (the TOML key of an RKHS-PPO config):
    /// experiment.seed, training.*, schedule.* (StepSchedule), samples.* (SampleSchedule),
    /// kernel.* (KernelParams), krr.* (FixedPointKrr; without standardize and seed, which the
    /// trainer sets), policy.* (SoftmaxPolicy and dictionary_size), eval.*. IsValid, configs,
    /// `--set` and `rkhs run --print-defaults` read it.
    static const base::OptionSchema<Options>& Schema();

    static eval::FixedPointKrr::Options DefaultKrrOptions();
  };

  RkhsPpo();
  /// Throws rkhs::Error if the options are invalid.
  explicit RkhsPpo(Options options);
  ~RkhsPpo();
  RkhsPpo(RkhsPpo&&) noexcept;
  RkhsPpo& operator=(RkhsPpo&&) noexcept;

  const Options& options() const { return options_; }

  /// Attaches an observer (not owned; it must outlive Train). Called in the order added.
  void AddCallback(IterationCallback* callback);

  /// A learned reward in place of the environment's (inverse RL): called once per iteration k
  /// on a copy of the rollout (raw observations, after the callbacks' OnRollout) and rewrites
  /// its `rewards`; Q_hat_k is fitted to them. Returns, mean_return, eval_return and
  /// mean_reward stay the environment's (the true return of the policy). Empty (the default):
  /// the environment's reward.
  using RewardFunction = std::function<void(int iteration, base::Transitions& batch)>;
  void SetRewardFunction(RewardFunction reward) { reward_ = std::move(reward); }

  /// Trains from the uniform policy on clones of `environment` (one for training, fresh clones
  /// for evaluation). Throws rkhs::Error for an environment that does not fit the options
  /// (e.g. no actions); numerical failure is reported in the Summary.
  Summary Train(const rl::Environment& environment);
  /// Train starting from `initial` instead of the uniform policy (a warm start, e.g. from a
  /// policy file): its terms are kept, the new mirror steps are added to them and the schedules
  /// start again at k = 1 (the step schedule's index, the shrink factor and the best return
  /// restart; the replay starts empty). `initial` must have the environment's action count and
  /// observation size and the options' policy.representation. A landmark-span `initial`
  /// (docs/design.md "Warm-starting the landmark span") becomes the learner's state: the
  /// dictionary Z = its atoms, in its order (the ALD test continues from them; landmarks.max_size
  /// counts them), theta = their coefficients, its kernel (with the median rule its length
  /// scales are kept, not re-estimated) and its standardizer (kept and frozen: with
  /// training.standardize = first-batch it is not refitted; with none it must be the identity).
  /// Its kernel must be the options' (kernel.*; with the median rule all but the length scales).
  /// Before the first step the trainer's policy is `initial` bit for bit. nullptr is
  /// Train(environment). Throws rkhs::Error naming what does not match; also when
  /// options().initial_policy is set (one initial policy at most).
  Summary Train(const rl::Environment& environment, const SoftmaxPolicy* initial);

  /// The policy file of options().initial_policy, read as Train(environment) reads it: refused
  /// with one rkhs::Error line naming policy.initial when missing, not a policy file, not of kind
  /// rkhs-softmax (e.g. a PPO-clip network) or not matching initial_policy_hash.
  static SoftmaxPolicy LoadInitialPolicy(const std::string& path, const std::string& hash);
  /// What Train checks of an initial policy before training (the action count and observation
  /// size of `spec`, the representation, and for the landmark span the kernel, length scales,
  /// standardizer, atom count and atoms' actions): rkhs::Error "NAME: ..." naming the field
  /// that does not match. The ppo kind's preflight calls it.
  static void CheckInitialPolicy(const Options& options, const rl::EnvSpec& spec,
                                 const SoftmaxPolicy& initial, const std::string& name);

  /// The policy after Train (the uniform policy before).
  const SoftmaxPolicy& policy() const;

  /// Train on the ranks of `comm` (not owned; nullptr: one process), docs/design.md §9: every
  /// rank calls Train with the same options and environment. Rank r of R runs the collectors
  /// [C r / R, C (r + 1) / R) of training.collectors = C and holds their parts of the replay
  /// (cached features, running sums); the batch's cheap columns (states, actions, rewards,
  /// logits: n (2d + 2A + 4) numbers) are gathered on every rank, which grows the same
  /// dictionary; each fit's normal equations are gathered per collector and summed in
  /// collector order, so every rank solves the same system and takes the same step, and the
  /// run equals a one-process run with the same C bit for bit. Evaluation episodes are split
  /// over the ranks by index. Local work runs inside base::Collectively: a failure on one rank
  /// is the same CollectiveError on every rank. With R > 1: policy.representation = landmark,
  /// C >= R, no reward function (rkhs::Error otherwise, on every rank); an initial policy must
  /// be the same on every rank (each rebuilds the learner's state from it; policy.initial is
  /// read by every rank).
  /// Callbacks and the checkpoint sink are called on the ranks that have them (a stop asked on
  /// any rank stops all); checkpoints hold every collector's part (gathered on rank 0).
  void SetComm(const base::Comm* comm) { comm_ = comm; }

  // ---- checkpoints (docs/interfaces.md "Checkpoints and --resume") ----
  /// Called by Train after iteration k when k is a multiple of options().checkpoint_every
  /// (and training goes on) with the trainer's whole state as bytes (a base::StateArchive: the
  /// iteration, env steps, the records so far, the return tracker, the policy as a policy
  /// file, the rollout collector's streams and episode in progress, and the learner's state:
  /// the landmark span's dictionary, replay, cached features and running sums, theta, the
  /// step schedule's index and shrink factor; the replay window and running moments of the
  /// other representations). Empty: no checkpoints.
  using CheckpointSink = std::function<void(int iteration, const std::string& state)>;
  void SetCheckpointSink(CheckpointSink sink) { checkpoint_sink_ = std::move(sink); }
  /// The next Train continues from `state` (a sink's bytes, written by a trainer with the same
  /// options on the same environment) instead of starting: its records, metrics and policy are
  /// then those of a run that never stopped, bit for bit (wall times apart). The callbacks'
  /// OnResume gets the restored records first. `source` names the bytes in messages; a state
  /// that does not fit is one rkhs::Error naming the entry.
  void ResumeFrom(std::string state, std::string source);

  /// Mean return of `policy` over `episodes` episodes of clones of `environment`, episode j
  /// reset with seed SplitMix-derived from (seed, j) and actions sampled with its own stream
  /// (or greedy). Cut at max_steps per episode when the environment has no time limit.
  static double Evaluate(const SoftmaxPolicy& policy, const rl::Environment& environment,
                         int episodes, std::uint64_t seed, bool greedy, int max_steps = 100000);

 private:
  struct State;
  Options options_;
  std::vector<IterationCallback*> callbacks_;
  RewardFunction reward_;
  std::unique_ptr<State> state_;
  CheckpointSink checkpoint_sink_;
  std::string resume_state_, resume_source_;
  const base::Comm* comm_ = nullptr;
};

}  // namespace rkhs::policy
