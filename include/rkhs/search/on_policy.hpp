// rkhs/search/on_policy.hpp — what the on-policy actor-critic trainers on MLPs (search::PpoClip,
// search::Trpo) share, owned once here: their common options (batch shape, GAE, the networks'
// shape, the seed, evaluation), the batch collector (num_envs rl::RolloutCollectors stepped in
// parallel, the behaviour policy's log-probabilities, the critic's values and GAE per
// environment; docs/design.md §7), the actor and critic construction with CleanRL's
// initialization, and the Monte-Carlo evaluation of an actor on fresh clones.
//
// Seeding (one seed): the networks from StreamSeed(seed, kNetworkInit, 0) (actor first, then the
// critic), environment e's rollout collector from StreamSeed(seed, kVectorEnvs, e) (its episodes
// and action draws follow rl::RolloutCollector's rule). Environments are stepped in parallel;
// each one's stream is its own, so the result does not depend on the thread count.
#pragma once

#include <Eigen/Dense>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/mlp.hpp"

namespace rkhs::search {

/// The options every on-policy MLP trainer has (PpoClip::Options and Trpo::Options derive from
/// it and nest its schema without a prefix, so the keys read `ppo_clip.num_envs`,
/// `trpo.num_envs`). Defaults are CleanRL's ppo.py; a trainer may change them in its Options'
/// constructor.
struct OnPolicyOptions {
  std::int64_t total_timesteps = 500000;  ///< env steps; iterations = total / (envs x steps)
  int num_envs = 4;
  int num_steps = 128;  ///< per environment per iteration
  double gamma = 0.99;
  double gae_lambda = 0.95;
  int hidden_width = 64;
  int hidden_layers = 2;
  std::uint64_t seed = 0;
  /// Monte-Carlo evaluation (rl::MonteCarloEvaluate, sampled actions) every this many
  /// iterations (0: never) over eval_episodes episodes, on fresh clones of the environment:
  /// evaluation steps are not training steps (env_steps, total_timesteps). The "solved"
  /// figures (rl::TrainingSummary) need eval_episodes >= 100.
  int eval_every = 0;
  int eval_episodes = 10;
  /// Also evaluate the greedy policy (argmax of the logits) on the same episodes' seeds,
  /// recorded as eval_greedy_return.
  bool eval_report_greedy = false;
  /// Threshold of the "solved" figures; NaN: the environment's reward_threshold.
  double return_threshold = std::numeric_limits<double>::quiet_NaN();
  /// With a checkpoint sink (OnPolicyTrainer::SetCheckpointSink), the trainer's state is
  /// handed to it after every this many iterations; 0 = never. Default 10.
  int checkpoint_every = 10;

  /// Transitions per iteration: num_envs x num_steps.
  Eigen::Index batch_size() const { return static_cast<Eigen::Index>(num_envs) * num_steps; }
  /// The schema's rules and total_timesteps >= one batch (the message names the field).
  static const base::OptionSchema<OnPolicyOptions>& Schema();
};

/// One iteration's transitions, environment e's num_steps consecutive ones in columns
/// [e T, (e + 1) T), with the behaviour policy's log-probabilities and GAE.
struct OnPolicyBatch {
  Eigen::MatrixXd obs, next_obs;  ///< obs_dim x N
  Eigen::VectorXi actions, truncated;
  Eigen::VectorXd rewards, terminated;
  Eigen::MatrixXd old_logits;     ///< num_actions x N: the actor's logits when acting
  Eigen::VectorXd old_logp;       ///< log pi_old(a_i | s_i)
  Eigen::VectorXd values;         ///< V_old(s_i), the critic before the update
  Eigen::VectorXd advantages;     ///< GAE (search::GeneralizedAdvantages), per environment
  Eigen::VectorXd returns;        ///< advantages + values: the value targets
  std::vector<double> finished;   ///< returns of the training episodes that ended
  double explained_variance = 0;  ///< 1 - Var(R - V_old) / Var(R), NaN if Var(R) = 0
};

/// num_envs clones of an environment, each with its own rl::RolloutCollector (the seeding rule
/// above), collecting one OnPolicyBatch per call.
class OnPolicyCollector {
 public:
  OnPolicyCollector(const rl::Environment& environment, const OnPolicyOptions& options);
  /// num_steps transitions of every environment with `actor` (its softmax), stepped in parallel
  /// on up to num_envs OpenMP threads (the result does not depend on their count); values and
  /// GAE from `critic`. An environment's exception is rethrown (the lowest environment's).
  const OnPolicyBatch& Collect(const Mlp& actor, const Mlp& critic);
  /// Every collector's state (rl::RolloutCollector::Transfer), bit for bit.
  void Transfer(base::StateArchive& ar);
  /// The transitions alone (obs, next_obs, actions, rewards, terminated, truncated, old_logits,
  /// old_logp, finished), for a trainer without a state-value critic (search::Itrpo's replay):
  /// values, advantages and returns are left empty and explained_variance NaN.
  const OnPolicyBatch& CollectTransitions(const Mlp& actor);

 private:
  OnPolicyOptions options_;
  int team_ = 1;
  std::vector<rl::RolloutCollector> collectors_;
  std::vector<rl::Rollout> rollouts_;
  OnPolicyBatch batch_;
};

/// The actor (obs_dim -> num_actions) and critic (obs_dim -> 1) of `options`' shape,
/// initialized as CleanRL's layer_init from StreamSeed(seed, kNetworkInit, 0): orthogonal,
/// hidden gain sqrt 2, output gain 0.01 (actor) and 1 (critic). Throws rkhs::Error for an
/// environment without observations or actions (`who` names the trainer).
struct ActorCritic {
  Mlp actor, critic;
};
ActorCritic MakeActorCritic(const rl::EnvSpec& spec, const OnPolicyOptions& options,
                            const std::string& who);

/// The critic's loss on a batch (obs obs_dim x B, returns R_i and old values V_old(s_i) of
/// length B >= 1), with V_i = critic(s_i):
///   0.5 mean_i max((V_i - R_i)^2, (V_old_i + clip(V_i - V_old_i, -c, c) - R_i)^2)   (c > 0)
///   0.5 mean_i (V_i - R_i)^2                                                         (c = 0)
/// (PPO-clip's clipped value loss and the plain one of TRPO). When `grad` is set, `scale` times
/// the loss's gradient in the critic's parameters is written to it; at a kink the unclipped
/// branch is taken.
double ValueLoss(const Mlp& critic, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                 const Eigen::Ref<const Eigen::VectorXd>& returns,
                 const Eigen::Ref<const Eigen::VectorXd>& old_values, double clip, double scale,
                 Eigen::VectorXd* grad);

/// (A - mean) / (std + 1e-8), std with n - 1 as torch's (PPO-clip's minibatches, TRPO's
/// batch); A of length >= 2 (rkhs::Error otherwise).
Eigen::VectorXd NormalizedAdvantages(const Eigen::Ref<const Eigen::VectorXd>& advantages);

/// The one-line report of an on-policy trainer's run: status, iterations, steps, speed, the
/// final mean return and the threshold figures (PpoClip::Summary and Trpo::Summary's
/// BriefReport).
std::string OnPolicyBriefReport(const rl::TrainingSummary& summary, std::size_t iterations,
                                double steps_per_second);

/// The threshold of the "solved" figures: the options' or, when NaN, the environment's.
double ReturnThreshold(const OnPolicyOptions& options, const rl::EnvSpec& spec);

/// The figures every actor-critic iteration records besides rl::TrainingRecord's (PPO-clip's and
/// TRPO's records derive from it).
struct ActorCriticIteration : rl::TrainingRecord {
  double value_loss = 0.0;          ///< the last value minibatch's loss
  double entropy = 0.0;             ///< mean entropy of the policy on the batch / minibatches
  double explained_variance = 0.0;  ///< 1 - Var(R - V_old) / Var(R), NaN if Var(R) = 0
  int episodes = 0;                 ///< training episodes that ended in this iteration
  double eval_seconds = 0.0;        ///< this iteration's evaluation episodes [s] (0: none)
};

/// metrics.csv's columns of an actor-critic record R after the ppo kind's ten: `episodes`, then
/// the trainer's own `middle` columns, then value_loss, entropy, eval_greedy_return (NaN unless
/// eval_report_greedy) and eval_seconds.
template <class R>
std::vector<base::Column<R>> ActorCriticColumns(std::vector<base::Column<R>> middle) {
  std::vector<base::Column<R>> columns;
  columns.push_back(base::Integer<R>("episodes", [](const R& r) { return r.episodes; }));
  for (auto& c : middle) columns.push_back(std::move(c));
  columns.push_back(base::Real<R>("value_loss", [](const R& r) { return r.value_loss; }));
  columns.push_back(base::Real<R>("entropy", [](const R& r) { return r.entropy; }));
  columns.push_back(
      base::Real<R>("eval_greedy_return", [](const R& r) { return r.eval_greedy_return; }));
  columns.push_back(base::Seconds<R>("eval_seconds", [](const R& r) { return r.eval_seconds; }));
  return columns;
}

/// ActorCriticIteration's fields (after rl::TrainingRecord's) in a checkpoint.
void TransferActorCriticFields(base::StateArchive& ar, ActorCriticIteration& r);

/// An iteration's evaluation: NaN returns and 0 s on iterations without one.
struct EvaluationFigures {
  double eval_return = std::numeric_limits<double>::quiet_NaN();
  double eval_greedy_return = std::numeric_limits<double>::quiet_NaN();
  double eval_seconds = 0.0;
};
/// When `iteration` is a multiple of eval_every > 0: `actor` evaluated on fresh clones of
/// `environment` (eval_episodes episodes seeded by the run's seed; the greedy policy on the same
/// episodes too when eval_report_greedy); no training step and no collector state is touched.
EvaluationFigures EvaluateActor(const Mlp& actor, const rl::Environment& environment,
                                const OnPolicyOptions& options, std::int64_t iteration);

/// EvaluateActor at record.iteration, written into the record (eval_return, eval_greedy_return,
/// eval_seconds) and added to summary.eval_seconds.
template <class Record>
void EvaluateInto(Record& record, rl::TrainingSummary& summary, const Mlp& actor,
                  const rl::Environment& environment, const OnPolicyOptions& options) {
  const EvaluationFigures f = EvaluateActor(actor, environment, options, record.iteration);
  record.eval_return = f.eval_return;
  record.eval_greedy_return = f.eval_greedy_return;
  record.eval_seconds = f.eval_seconds;
  summary.eval_seconds += f.eval_seconds;
}

/// The end of Train: wall time and speed, the tracker's figures, the evaluation-based figures
/// from summary.iterations.
template <class Summary>
void FinishSummary(Summary& summary, const rl::ReturnTracker& tracker,
                   const OnPolicyOptions& options, double wall_seconds) {
  summary.wall_seconds = wall_seconds;
  summary.steps_per_second =
      wall_seconds > 0.0 ? static_cast<double>(summary.env_steps) / wall_seconds : 0.0;
  summary.RecordReturns(tracker);
  summary.eval_episodes = options.eval_every > 0 ? options.eval_episodes : 0;
  summary.RecordIterations(summary.iterations);
}

/// Sets the calling thread's OpenMP default to one thread for its lifetime (restored after):
/// the networks' GEMMs are tiny (64 x 64 x N) and Eigen's OpenMP split of them costs more than
/// it saves (perf: 54% of a PPO-clip run in libgomp's barriers); the rollouts ask for their
/// team explicitly. omp_set_num_threads sets the calling thread's value only, so a sweep's other
/// runs are not affected.
class SingleThreadedGemms {
 public:
  SingleThreadedGemms();
  ~SingleThreadedGemms();
  SingleThreadedGemms(const SingleThreadedGemms&) = delete;
  SingleThreadedGemms& operator=(const SingleThreadedGemms&) = delete;

 private:
  int saved_;
};

/// What an on-policy MLP trainer (PpoClip, Trpo) holds besides its options: the callbacks and
/// the two networks.
template <class Record>
class OnPolicyTrainer {
 public:
  /// Attaches an observer (not owned; it must outlive Train), called in the order added.
  void AddCallback(rl::Callback<Record>* callback) {
    if (!callback) throw Error(name_ + ": null callback");
    callbacks_.push_back(callback);
  }
  /// The policy after Train (initialized networks before it).
  const Mlp& actor() const { return actor_; }
  const Mlp& critic() const { return critic_; }

  // ---- checkpoints (docs/interfaces.md "Checkpoints and --resume") ----
  /// Called by Train after iteration k when k is a multiple of checkpoint_every (and training
  /// goes on) with the trainer's whole state as bytes (a base::StateArchive: iteration, env
  /// steps, the records so far, the return tracker, the actor as a policy file, the critic,
  /// the optimizers' moments, the minibatch generator, every environment's collector).
  using CheckpointSink = std::function<void(int iteration, const std::string& state)>;
  void SetCheckpointSink(CheckpointSink sink) { checkpoint_sink_ = std::move(sink); }
  /// The next Train continues from `state` (a sink's bytes from a trainer with the same options
  /// on the same environment): records, metrics and networks are then those of a run that never
  /// stopped, bit for bit (wall times apart). The callbacks' OnResume gets the restored records
  /// first. `source` names the bytes in messages.
  void ResumeFrom(std::string state, std::string source) {
    if (state.empty()) throw Error(source + ": an empty checkpoint");
    resume_state_ = std::move(state);
    resume_source_ = std::move(source);
  }

 protected:
  explicit OnPolicyTrainer(std::string name) : name_(std::move(name)) {}

  /// The common part of a checkpoint, in one order for saving and loading: trainer name,
  /// iteration, wall time, env steps, evaluation seconds, the records (through
  /// `transfer_record`), the tracker, the actor (a policy file), the critic and the collector.
  template <class Summary, class TransferRecord>
  void TransferCommon(base::StateArchive& ar, int& iteration, double& wall_seconds,
                      Summary& summary, rl::ReturnTracker& tracker, OnPolicyCollector& collector,
                      TransferRecord transfer_record);
  /// With a state from ResumeFrom: loads it through `transfer` (the trainer's one function for
  /// saving and loading its state), checks that nothing is left over, and gives the callbacks
  /// the restored records (OnResume). Without one: nothing.
  template <class Summary, class Transfer>
  void ResumeIfAsked(Summary& summary, Transfer transfer) {
    if (resume_state_.empty()) return;
    const std::string bytes = std::move(resume_state_), source = std::move(resume_source_);
    resume_state_.clear();
    base::StateArchive ar = base::StateArchive::ForLoading(bytes, source);
    transfer(ar);
    ar.ExpectEnd();
    for (auto* cb : callbacks_) cb->OnResume(summary.iterations);
  }
  /// The loop of an on-policy trainer, in one place: the networks from the options, then
  /// `make_step()` (the update's own state: optimizers, generators, buffers; called once the
  /// networks exist, so it may size itself by them), the collector, the summary and its tracker, a
  /// resumed state when asked, and per iteration k = 1 .. total_timesteps / batch: collect a
  /// batch with the actor, `step.Update(rec, data, k, iterations, summary)` (false: the update
  /// was not finite, training fails with "`failure` at iteration k"), EndIteration, a checkpoint
  /// when due; FinishSummary at the end. A checkpoint holds TransferCommon's part, then
  /// `step.Transfer(ar, summary)` (the step's state, in one order for saving and loading).
  /// With `initial_actor` (a warm start; of the options' layer sizes, checked by the caller) the
  /// actor starts as it, the critic as without one.
  template <class Summary, class MakeStep>
  Summary RunIterations(const rl::Environment& environment, const OnPolicyOptions& o,
                        const std::string& failure, MakeStep make_step,
                        const Mlp* initial_actor = nullptr) {
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    ActorCritic nets = MakeActorCritic(environment.spec(), o, name_);
    if (initial_actor != nullptr) {
      RKHS_CHECK(initial_actor->sizes() == nets.actor.sizes(), "the initial actor's sizes");
      nets.actor = *initial_actor;
    }
    actor_ = std::move(nets.actor);
    critic_ = std::move(nets.critic);
    auto step = make_step();
    OnPolicyCollector collector(environment, o);
    Summary summary;
    summary.threshold = ReturnThreshold(o, environment.spec());
    rl::ReturnTracker tracker(summary.threshold);
    const SingleThreadedGemms single_threaded;  // after the collector has chosen its team
    const std::int64_t iterations = o.total_timesteps / o.batch_size();

    int k_done = 0;
    double wall_done = 0.0;
    auto transfer = [&](base::StateArchive& ar) {
      TransferCommon(ar, k_done, wall_done, summary, tracker, collector,
                     [](base::StateArchive& a, Record& r) { TransferRecord(a, r); });
      step.Transfer(ar, summary);
    };
    ResumeIfAsked(summary, transfer);
    const auto t_resumed =
        t0 - std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(wall_done));

    for (std::int64_t k = k_done + 1; k <= iterations; ++k) {
      Record rec;
      rec.iteration = static_cast<int>(k);
      const OnPolicyBatch& data = collector.Collect(actor_, critic_);
      rec.explained_variance = data.explained_variance;
      const bool finite = step.Update(rec, data, k, iterations, summary);
      if (EndIteration<Summary, Clock>(rec, summary, tracker, data, environment, o, t_resumed,
                                       finite, failure))
        break;
      CheckpointIfDue(k, iterations, o.checkpoint_every, rec, k_done, wall_done, transfer);
    }
    FinishSummary(summary, tracker, o,
                  std::chrono::duration<double>(Clock::now() - t_resumed).count());
    return summary;
  }

  /// True when the next Train continues a ResumeFrom state.
  bool resuming() const { return !resume_state_.empty(); }

  /// Hands the state to the sink after iteration k when due (and k < last).
  bool CheckpointDue(std::int64_t k, std::int64_t last, int every) const {
    return checkpoint_sink_ && every > 0 && k % every == 0 && k < last;
  }
  /// After iteration k (its record `rec`), when CheckpointDue: sets the checkpoint's iteration
  /// and wall time (k_done, wall_done: what `transfer` saves) and hands the state that
  /// `transfer` writes to the sink.
  template <class Transfer>
  void CheckpointIfDue(std::int64_t k, std::int64_t last, int every, const Record& rec, int& k_done,
                       double& wall_done, Transfer& transfer) {
    if (!CheckpointDue(k, last, every)) return;
    k_done = static_cast<int>(k);
    wall_done = rec.wall_seconds;
    base::StateArchive ar = base::StateArchive::ForSaving();
    transfer(ar);
    checkpoint_sink_(k_done, ar.bytes());
  }

  /// The end of iteration rec.iteration = k with the batch `data`: the record's env steps
  /// (k x batch, or `env_steps` when >= 0: an offline run's 0), episodes, mean return (into
  /// `tracker`), evaluation and wall time since `t0`, appended to summary.iterations. True when
  /// training stops: the update failed (!finite: status kFailed, "`failure` at iteration k") or
  /// a callback returned kStop (status kStopped, its reason).
  template <class Summary, class Clock>
  bool EndIteration(Record& rec, Summary& summary, rl::ReturnTracker& tracker,
                    const OnPolicyBatch& data, const rl::Environment& environment,
                    const OnPolicyOptions& o, typename Clock::time_point t0, bool finite,
                    const std::string& failure, std::int64_t env_steps = -1) {
    rec.env_steps = env_steps >= 0 ? env_steps : rec.iteration * o.batch_size();
    rec.episodes = static_cast<int>(data.finished.size());
    rec.mean_return = tracker.AddIteration(rec.iteration, rec.env_steps, data.finished);
    EvaluateInto(rec, summary, actor_, environment, o);
    rec.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    summary.iterations.push_back(rec);
    summary.env_steps = rec.env_steps;
    if (!finite) {
      summary.status = rl::TrainingStatus::kFailed;
      summary.message = failure + " at iteration " + std::to_string(rec.iteration);
      return true;
    }
    for (auto* cb : callbacks_)
      if (cb->OnIteration(rec) == rl::CallbackAction::kStop) {
        summary.status = rl::TrainingStatus::kStopped;
        summary.message = cb->StopReason();
        return true;
      }
    return false;
  }

  std::string name_;
  std::vector<rl::Callback<Record>*> callbacks_;
  Mlp actor_, critic_;
  CheckpointSink checkpoint_sink_;
  std::string resume_state_, resume_source_;
};

/// The actor's policy file bytes (MlpPolicy's format), and the actor of such bytes.
std::string ActorPolicyBytes(const Mlp& actor);
Mlp ActorFromPolicyBytes(const std::string& bytes, const std::string& source);

template <class Record>
template <class Summary, class TransferRecord>
void OnPolicyTrainer<Record>::TransferCommon(base::StateArchive& ar, int& iteration,
                                             double& wall_seconds, Summary& summary,
                                             rl::ReturnTracker& tracker,
                                             OnPolicyCollector& collector,
                                             TransferRecord transfer_record) {
  std::string trainer = name_;
  ar.Field("trainer", trainer);
  if (trainer != name_)
    throw Error(ar.source() + ": a checkpoint of trainer '" + Excerpt(trainer) + "', not of " +
                name_);
  ar.Field("iteration", iteration);
  ar.Field("wall_seconds", wall_seconds);
  ar.Field("env_steps", summary.env_steps);
  ar.Field("eval_seconds", summary.eval_seconds);
  int records = static_cast<int>(summary.iterations.size());
  ar.Field("records", records);
  if (ar.loading()) summary.iterations.assign(static_cast<std::size_t>(std::max(records, 0)), {});
  for (Record& r : summary.iterations) transfer_record(ar, r);
  tracker.Transfer(ar);
  std::string actor = ar.saving() ? ActorPolicyBytes(actor_) : std::string();
  ar.Field("policy", actor);
  if (ar.loading()) {
    Mlp loaded = ActorFromPolicyBytes(actor, ar.source() + " (its policy)");
    if (loaded.sizes() != actor_.sizes())
      throw Error(ar.source() + ": its actor's layer sizes differ from the options'");
    actor_ = std::move(loaded);
  }
  Eigen::VectorXd critic = critic_.params();
  ar.Field("critic", critic);
  if (ar.loading()) critic_.set_params(critic);
  collector.Transfer(ar);
}

}  // namespace rkhs::search
