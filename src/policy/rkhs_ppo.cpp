#include "rkhs/policy/rkhs_ppo.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <functional>
#include <map>
#include <numeric>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/rl/training_record.hpp"

namespace rkhs::policy {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

using base::Stream;
using base::StreamSeed;

using base::FormatReal;

// The mean entropy of softmax(logits) over rows.
double MeanEntropy(const Eigen::MatrixXd& logits) {
  if (logits.rows() == 0) return 0.0;
  const Eigen::MatrixXd lp = rl::LogSoftmax(logits);
  return -(lp.array().exp() * lp.array()).sum() / static_cast<double>(logits.rows());
}

}  // namespace

// ---- the importance-weighted bandit estimator ----
kernels::KernelExpansion ImportanceWeightedBanditQ(const base::Transitions& data,
                                                   const Eigen::MatrixXd& logits,
                                                   const kernels::StateActionKernel& kernel) {
  const Eigen::Index n = data.size();
  const int A = data.num_actions;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (data.done(i) != 1.0)
      throw Error("training.q_estimator = importance-weighted: transition " + std::to_string(i) +
                  " is not terminal (the estimator needs one-step episodes: a bandit)");
    if (data.states.row(i) != data.states.row(0))
      throw Error("training.q_estimator = importance-weighted: observation " + std::to_string(i) +
                  " differs from observation 0 (the estimator needs a constant observation)");
  }
  const Eigen::MatrixXd probs = rl::LogSoftmax(logits).array().exp().matrix();
  Eigen::VectorXd q = Eigen::VectorXd::Zero(A);
  for (Eigen::Index i = 0; i < n; ++i)
    q(data.actions(i)) += data.rewards(i) / probs(i, data.actions(i));
  q /= static_cast<double>(n);
  kernels::KernelExpansion e;
  e.kernel = kernel;
  e.standardizer = kernels::Standardizer::Identity(data.dim());
  e.centers = data.states.row(0).replicate(A, 1);
  e.center_actions = Eigen::VectorXi::LinSpaced(A, 0, A - 1);
  e.coefficients = q;
  return e;
}

// ---- the state-value baseline ----
eval::SolveReport FitStateValueBaseline(eval::FixedPointKrr& fitter,
                                        const kernels::Kernel& state_kernel, double gamma,
                                        base::Transitions& data) {
  const Eigen::Index n = data.size();
  base::Transitions v = data;
  v.num_actions = 1;
  v.actions.setZero();
  if (v.has_next_actions()) v.next_actions.setZero();
  if (v.has_next_action_probs()) v.next_action_probs = Eigen::MatrixXd::Ones(n, 1);
  eval::SolveReport rep = fitter.Fit(v, kernels::StateActionKernel(state_kernel, 1));
  if (!rep.converged) return rep;
  const kernels::KernelExpansion& e = fitter.expansion();
  const Eigen::VectorXd v_s = EvaluateExpansion(e, data.states).col(0);
  const Eigen::VectorXd v_next = EvaluateExpansion(e, data.next_states).col(0);
  data.rewards.array() += -v_s.array() + gamma * (1.0 - data.done.array()) * v_next.array();
  return rep;
}

// ---- Summary ----
std::string Summary::BriefReport() const {
  std::ostringstream os;
  os << "RKHS-PPO " << base::EnumName(status) << ": " << iterations.size() << " iterations, "
     << env_steps << " env steps, " << FormatReal(wall_seconds) << " s (eval "
     << FormatReal(eval_seconds) << " s), final mean return " << FormatReal(final_mean_return);
  if (!std::isnan(threshold)) {
    os << ", threshold " << FormatReal(threshold) << " reached by a per-batch training mean at ";
    if (steps_to_threshold)
      os << *steps_to_threshold << " steps (iteration " << *iteration_to_threshold << ")";
    else
      os << "never";
    if (batch_stays_from_iteration)
      os << ", per-batch mean stays from iteration " << *batch_stays_from_iteration << " ("
         << *steps_batch_stays << " steps)";
    if (steps_to_solved)
      os << "; solved (" << eval_episodes << "-episode evaluation) at " << *steps_to_solved
         << " steps (iteration " << *iteration_solved << ")"
         << (stays_solved.value_or(false) ? ", stays solved" : ", does not stay");
  }
  if (!message.empty()) os << "; " << message;
  return os.str();
}

std::string Summary::FullReport() const {
  std::ostringstream os;
  os << BriefReport() << "\n";
  os << "  iter   steps    step    mean_ret    eval_ret        kl    ||f||_H  centres  q_res\n";
  for (const auto& r : iterations) {
    char line[200];
    std::snprintf(line, sizeof line, "  %4d %7lld %7.4f %11.3f %11.3f %9.2e %10.3e %8lld %8.1e\n",
                  r.iteration, static_cast<long long>(r.env_steps), r.step_size, r.mean_return,
                  r.eval_return, r.kl, r.policy_rkhs_norm, static_cast<long long>(r.num_centers),
                  r.q_relative_residual);
    os << line;
  }
  return os.str();
}

// ---- Options ----
eval::FixedPointKrr::Options RkhsPpo::Options::DefaultKrrOptions() {
  eval::FixedPointKrr::Options o;
  o.lambda = 1e-4;  // the NumPy prototype's ridge (lambda n = 0.1 at n = 1000)
  o.gamma = 0.99;
  o.next_action = eval::NextActionForm::kExpected;
  o.solver = eval::SolverType::kDenseLu;
  return o;
}

const base::OptionSchema<RkhsPpo::Options>& RkhsPpo::Options::Schema() {
  using O = RkhsPpo::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of every random stream of the run")
          .Add("training.max_iterations", &O::max_iterations, "iterations K",
               base::InRange(1, 10'000'000))
          .Add("training.max_env_steps", &O::max_env_steps,
               "stop after this many transitions (the last batch is cut); 0 = no limit",
               base::InRange(std::int64_t{0}, std::int64_t{1'000'000'000'000}))
          .Nest("schedule", &O::step, StepSchedule::Options::Schema())
          .Nest("samples", &O::samples, SampleSchedule::Options::Schema())
          .Add("schedule.shrink_factor", &O::shrink_factor,
               "Delta_k is multiplied by this when the mean return falls; 1 = off",
               base::Rule<double>(
                   [](const double& v) {
                     return v > 0.0 && v <= 1.0 ? std::string() : std::string("must be in (0, 1]");
                   },
                   "(0, 1]"))
          .Add("schedule.shrink_tolerance", &O::shrink_tolerance,
               "relative fall below the best mean return that shrinks Delta_k",
               base::FiniteAtLeast(0.0))
          .Add("schedule.entropy_tau", &O::entropy_tau,
               "landmark: entropy regularization tau of the step f += Delta (Q_hat - tau f)",
               base::FiniteAtLeast(0.0))
          .Add("samples.replay_batches", &O::replay_batches,
               "fit Q^{pi_k} on the last W batches (expected next action under pi_k); 0 = all",
               base::InRange(0, 1'000'000))
          .Add("samples.replay_max_transitions", &O::replay_max_transitions,
               "drop the oldest replayed batches above this many transitions; 0 = no cap",
               base::InRange(0, limits::kSamples))
          .Add("training.solver_by_size", &O::solver_by_size,
               "choose the Q solver by n: lu, then gmres, then nystrom (krr.landmarks)")
          .Add("training.solver_lu_max", &O::solver_lu_max,
               "solver_by_size: largest n solved by dense LU", base::InRange(1, limits::kSamples))
          .Add("training.solver_gmres_max", &O::solver_gmres_max,
               "solver_by_size: largest n solved by GMRES (nystrom above)",
               base::InRange(1, limits::kSamples))
          .Add("training.q_estimator", &O::q_estimator,
               "Q_hat: fixed-point KRR, or the importance-weighted bandit estimator")
          .Add("training.q_baseline", &O::q_baseline,
               "fit Q_hat around 0, or around a state value V_hat fitted first (the step uses "
               "Q_hat - V_hat)")
          .Nest("kernel", &O::kernel, kernels::KernelParams::Schema())
          .Nest("krr", &O::krr, eval::FixedPointKrr::Options::Schema(), {"standardize", "seed"})
          .Add("training.standardize", &O::standardize,
               "state standardization of Q_hat (first-batch: fitted once, then frozen; running: "
               "every state so far)")
          .Add("training.bandwidth_rule", &O::bandwidth_rule,
               "kernel length scales: as configured, or the median heuristic on the first batch")
          .Add("training.bandwidth_factor", &O::bandwidth_factor,
               "median rule: length scale = factor * median pair distance, per dimension",
               base::FiniteAbove(0.0))
          .Add("training.stop_on_solver_failure", &O::stop_on_solver_failure,
               "a Q solve that fails ends training (true) or is skipped with Delta_k = 0")
          .Nest("policy", &O::policy, SoftmaxPolicy::Options::Schema())
          .Add("policy.dictionary_size", &O::dictionary_size,
               "dictionary: states drawn from the first batch", base::InRange(1, 100'000))
          .Nest("landmarks", &O::landmarks, LandmarkOptions::Schema())
          .Add("training.mirror_steps", &O::mirror_steps,
               "landmark: mirror steps per collected batch, each with its own Q_hat refit",
               base::InRange(1, 1000))
          .Add("training.behavior_epsilon", &O::behavior_epsilon,
               "landmark: collect with (1 - epsilon) pi_k + epsilon uniform (the fit stays "
               "off-policy; evaluations use pi_k)",
               base::Rule<double>(
                   [](const double& v) {
                     return v >= 0.0 && v < 1.0 ? std::string() : std::string("must be in [0, 1)");
                   },
                   "[0, 1)"))
          .Add("training.continue_episodes", &O::continue_episodes,
               "episodes continue across iterations (false: each iteration starts afresh)")
          .Add("eval.every", &O::eval_every, "evaluate every this many iterations; 0 = never",
               base::InRange(0, 10'000'000))
          .Add("eval.episodes", &O::eval_episodes, "episodes per evaluation (common seeds)",
               base::InRange(1, 1'000'000))
          .Add("eval.greedy", &O::eval_greedy, "evaluate argmax_a f(s, a) instead of sampling")
          .Add("eval.report_greedy", &O::eval_report_greedy,
               "also evaluate argmax_a f(s, a) on the same episodes (eval_greedy_return)")
          .Add("eval.max_episode_steps", &O::eval_max_episode_steps,
               "cut evaluation episodes of environments without a time limit",
               base::InRange(1, 100'000'000))
          .Add("eval.q_check_states", &O::q_check_states,
               "landmark: states at which Q_hat is checked against Monte-Carlo Q; 0 = off",
               base::InRange(0, 10'000))
          .Add("eval.q_check_rollouts", &O::q_check_rollouts,
               "rollouts per state and action of the Monte-Carlo Q check",
               base::InRange(1, 100'000))
          .Add("eval.q_check_every", &O::q_check_every, "iterations between Q checks",
               base::InRange(1, 10'000'000))
          .Add("training.checkpoint_every", &O::checkpoint_every,
               "rkhs run: write checkpoint.bin every this many iterations (--resume continues "
               "from it); 0 = never",
               base::InRange(0, 10'000'000))
          .Add("training.return_threshold", &O::return_threshold,
               "return threshold of steps_to_threshold; nan = the environment's",
               base::FiniteOrNan())
          .Check([](const O& o) {
            if (o.eval_greedy && o.eval_report_greedy)
              return std::string(
                  "eval.report_greedy = true: eval.greedy already evaluates the "
                  "greedy policy");
            if (o.replay_batches != 1 && o.krr.next_action != eval::NextActionForm::kExpected)
              return "samples.replay_batches = " + std::to_string(o.replay_batches) +
                     ": replay needs krr.next_action = expected (the old batches' sampled next "
                     "actions come from older policies)";
            if (o.policy.representation == Representation::kLandmark) {
              if (o.standardize != Standardization::kFirstBatch &&
                  o.standardize != Standardization::kNone)
                return "training.standardize = " + std::string(base::EnumName(o.standardize)) +
                       ": policy.representation = landmark needs one RKHS (first-batch or none)";
              if (o.q_estimator != QEstimator::kKrr)
                return std::string(
                    "training.q_estimator = importance-weighted: not with policy.representation "
                    "= landmark");
              if (o.krr.next_action != eval::NextActionForm::kExpected)
                return std::string(
                    "krr.next_action = sampled: policy.representation = landmark fits the replay "
                    "off-policy (expected next action under pi_k)");
              const double bytes = 16.0 * static_cast<double>(o.replay_max_transitions) *
                                   static_cast<double>(o.landmarks.max_size);
              if (bytes > o.landmarks.max_cache_gib * 1073741824.0)
                return "samples.replay_max_transitions = " +
                       std::to_string(o.replay_max_transitions) +
                       ": the cached features would take " + FormatReal(bytes / 1073741824.0) +
                       " GiB at landmarks.max_size = " + std::to_string(o.landmarks.max_size) +
                       " (landmarks.max_cache_gib = " + FormatReal(o.landmarks.max_cache_gib) + ")";
            } else if (o.entropy_tau > 0.0) {
              return "schedule.entropy_tau = " + FormatReal(o.entropy_tau) +
                     ": the entropy-regularized step needs policy.representation = landmark";
            } else if (o.q_check_states > 0) {
              return "eval.q_check_states = " + std::to_string(o.q_check_states) +
                     ": the Monte-Carlo Q check needs policy.representation = landmark";
            } else if (o.behavior_epsilon > 0.0) {
              return "training.behavior_epsilon = " + FormatReal(o.behavior_epsilon) +
                     ": collecting off-policy needs policy.representation = landmark (the other "
                     "fits read the behaviour's next-action probabilities)";
            } else if (o.mirror_steps != 1) {
              return "training.mirror_steps = " + std::to_string(o.mirror_steps) +
                     ": several mirror steps per batch need policy.representation = landmark";
            }
            if (o.solver_by_size && o.solver_gmres_max < o.solver_lu_max)
              return "training.solver_gmres_max = " + std::to_string(o.solver_gmres_max) +
                     ": must be >= training.solver_lu_max = " + std::to_string(o.solver_lu_max);
            if (o.q_estimator == QEstimator::kImportanceWeighted &&
                o.q_baseline != QBaseline::kNone)
              return std::string(
                  "training.q_baseline = state-value: only with training.q_estimator = krr");
            if (o.q_estimator == QEstimator::kImportanceWeighted &&
                (o.kernel.type != kernels::KernelType::kDelta ||
                 o.standardize != Standardization::kNone))
              return std::string(
                  "training.q_estimator = importance-weighted: needs kernel.type = delta and "
                  "training.standardize = none (a bandit's constant observation)");
            return std::string();
          });
  return schema;
}

bool RkhsPpo::Options::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

// ---- trainer state ----
struct RkhsPpo::State {
  SoftmaxPolicy policy;
  explicit State(SoftmaxPolicy p) : policy(std::move(p)) {}
};

RkhsPpo::RkhsPpo() : RkhsPpo(Options{}) {}
RkhsPpo::RkhsPpo(Options options) : options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}
RkhsPpo::~RkhsPpo() = default;
RkhsPpo::RkhsPpo(RkhsPpo&&) noexcept = default;
RkhsPpo& RkhsPpo::operator=(RkhsPpo&&) noexcept = default;

void RkhsPpo::ResumeFrom(std::string state, std::string source) {
  if (state.empty()) throw Error(source + ": an empty checkpoint");
  resume_state_ = std::move(state);
  resume_source_ = std::move(source);
}

void RkhsPpo::AddCallback(IterationCallback* callback) {
  if (callback == nullptr) throw Error("RkhsPpo::AddCallback: null callback");
  callbacks_.push_back(callback);
}

const SoftmaxPolicy& RkhsPpo::policy() const {
  static const SoftmaxPolicy uniform(1, 1);
  if (!state_) return uniform;
  return state_->policy;
}

double RkhsPpo::Evaluate(const SoftmaxPolicy& policy, const rl::Environment& environment,
                         int episodes, std::uint64_t seed, bool greedy, int max_steps) {
  rl::EvaluationOptions eo;
  eo.episodes = episodes;
  eo.seed = seed;
  eo.greedy = greedy;
  eo.max_episode_steps = max_steps;
  return rl::MonteCarloEvaluate(policy, environment, eo).mean_return;
}

// ---- Train: the state of one run, and the stages of one iteration ----
namespace {

// training.solver_by_size: the Q solver of each size class of n, smallest first; a class ends at
// its option's n (the last has no end). The one list of the classes.
struct SizeClass {
  int RkhsPpo::Options::*max_n;  // nullptr: no upper end
  eval::SolverType solver;
};
constexpr SizeClass kSizeClasses[] = {
    {&RkhsPpo::Options::solver_lu_max, eval::SolverType::kDenseLu},
    {&RkhsPpo::Options::solver_gmres_max, eval::SolverType::kGmres},
    {nullptr, eval::SolverType::kNystrom},
};

eval::SolverType SolverBySize(const RkhsPpo::Options& o, Eigen::Index n) {
  for (const SizeClass& c : kSizeClasses)
    if (c.max_n == nullptr || n <= o.*c.max_n) return c.solver;
  return std::end(kSizeClasses)[-1].solver;  // not reached: the last class has no end
}

// What one Train call carries from iteration to iteration, besides the policy (RkhsPpo::State)
// and the summary.
struct Run {
  Run(const RkhsPpo::Options& options, const rl::Environment& environment, int num_actions)
      : o(options),
        collector_env(&environment),
        kernel(kernels::Kernel(options.kernel), num_actions),
        collector(environment.Clone(), RolloutOptions(options)),
        ko(KrrOptions(options)),
        krr(ko),
        step_schedule(options.step),
        sample_schedule(options.samples) {}

  static rl::RolloutCollector::Options RolloutOptions(const RkhsPpo::Options& o) {
    rl::RolloutCollector::Options ro;
    ro.seed = o.seed;
    ro.continue_episodes = o.continue_episodes;
    ro.record_logits = true;  // f_k at the batch states: the step and the KL reuse them
    return ro;
  }
  static eval::FixedPointKrr::Options KrrOptions(const RkhsPpo::Options& o) {
    eval::FixedPointKrr::Options ko = o.krr;
    ko.standardize = o.standardize == Standardization::kPerBatch;
    ko.seed = StreamSeed(o.seed, Stream::kKrrSeed, 0);
    return ko;
  }

  // The solver object of a fit of n pairs; role 0 fits Q, role 1 V_hat (q_baseline). Without
  // solver_by_size, Q always uses krr.
  eval::FixedPointKrr& SolverFor(Eigen::Index n, int role) {
    const eval::SolverType t = !o.solver_by_size ? ko.solver : SolverBySize(o, n);
    if (!o.solver_by_size && role == 0) return krr;
    auto it = by_size.find({t, role});
    if (it == by_size.end()) {
      eval::FixedPointKrr::Options kt = ko;
      kt.solver = t;
      it = by_size.emplace(std::make_pair(t, role), eval::FixedPointKrr(kt)).first;
    }
    return it->second;
  }

  const RkhsPpo::Options& o;
  const rl::Environment*
      collector_env;  ///< the environment Train was given (cloned, never stepped)
  /// The kernel; the median rule replaces it after the first rollout (then it stays fixed).
  kernels::StateActionKernel kernel;
  kernels::RunningMoments moments;
  rl::RolloutCollector collector;
  eval::FixedPointKrr::Options ko;  ///< o.krr with the trainer's standardize and seed
  eval::FixedPointKrr krr;
  /// solver_by_size: one solver object per (size class, role), made when first used.
  std::map<std::pair<eval::SolverType, int>, eval::FixedPointKrr> by_size;
  /// Replay window: the raw batches of the last W iterations, oldest first (W != 1 only).
  std::deque<base::Transitions> window;
  std::int64_t window_size = 0;
  double shrink = 1.0;  ///< the closed-loop factor on Delta_k (shrink_factor ^ number of falls)
  double best_return = -std::numeric_limits<double>::infinity();
  const StepSchedule step_schedule;
  const SampleSchedule sample_schedule;
  /// The standardizer applied to the fit set (first-batch: once; running: this iteration's).
  std::optional<kernels::Standardizer> frozen;
  // ---- policy.representation = landmark ----
  std::optional<LandmarkDictionary> dict;
  std::optional<LandmarkSpanFit> span;
  Eigen::VectorXd theta;       ///< f's coefficients on the atoms (insertion order)
  int mirror_index = 0;        ///< mirror steps taken (the step schedule's index)
  double check_seconds = 0.0;  ///< this iteration's Monte-Carlo Q check (not training time)
};

// The learner's state in a checkpoint (RkhsPpo::SetCheckpointSink): what Run carries from
// iteration to iteration. Loading fills a Run built from the same options and environment.
void TransferRun(base::StateArchive& ar, Run& run, int A, int d) {
  const RkhsPpo::Options& o = run.o;
  run.collector.Transfer(ar);
  // The kernel: the median rule's length scales replace the configured ones after the first
  // batch.
  Eigen::VectorXd bandwidths = run.kernel.state_kernel().params().bandwidths;
  ar.Field("run.bandwidths", bandwidths);
  if (ar.loading() && o.bandwidth_rule == BandwidthRule::kMedian && bandwidths.size() > 0) {
    kernels::KernelParams kp = o.kernel;
    kp.bandwidths = bandwidths;
    run.kernel = kernels::StateActionKernel(kernels::Kernel(kp), A);
  }
  bool has_moments = run.moments.count() > 0;
  ar.Field("run.has_moments", has_moments);
  if (has_moments) run.moments.Transfer(ar);
  bool has_frozen = run.frozen.has_value();
  ar.Field("run.has_frozen", has_frozen);
  if (ar.loading())
    run.frozen =
        has_frozen ? std::optional<kernels::Standardizer>(kernels::Standardizer{}) : std::nullopt;
  if (has_frozen) {
    ar.Field("run.frozen.mean", run.frozen->mean);
    ar.Field("run.frozen.scale", run.frozen->scale);
  }
  int window = static_cast<int>(run.window.size());
  ar.Field("run.window", window);
  if (ar.loading())
    run.window.assign(static_cast<size_t>(std::max(window, 0)), base::Transitions{});
  for (int w = 0; w < window; ++w)
    ar.Field("run.window" + std::to_string(w), run.window[static_cast<size_t>(w)]);
  ar.Field("run.window_size", run.window_size);
  ar.Field("run.shrink", run.shrink);
  ar.Field("run.best_return", run.best_return);
  ar.Field("run.mirror_index", run.mirror_index);
  ar.Field("run.theta", run.theta);
  bool has_span = run.span.has_value();
  ar.Field("run.has_span", has_span);
  if (!has_span) return;
  if (ar.loading()) {
    if (!run.frozen) throw Error(ar.source() + ": a landmark span without its standardizer");
    run.dict.emplace(run.kernel.state_kernel(), A, d, o.landmarks.ald_threshold,
                     o.landmarks.max_size);
    run.span.emplace(A, *run.frozen, run.ko.lambda, run.ko.gamma);
    if (o.q_baseline == QBaseline::kStateValue)
      run.span->EnableStateValue(o.landmarks.ald_threshold);
  }
  run.dict->Transfer(ar, "dict");
  run.span->Transfer(ar, *run.dict);
  if (run.theta.size() != run.dict->size())
    throw Error(ar.source() + ": theta has " + std::to_string(run.theta.size()) +
                " coefficients, the dictionary " + std::to_string(run.dict->size()) + " atoms");
}

// n_k: the sample schedule's size for iteration k, cut to the env-step budget (<= 0: stop).
int BatchSize(const Run& run, const SoftmaxPolicy& pi, int k, int obs_dim, std::int64_t env_steps) {
  const RkhsPpo::Options& o = run.o;
  SampleContext sc;
  sc.gamma = run.ko.gamma;
  sc.dim = obs_dim;
  if (run.sample_schedule.reads_policy_norm()) sc.policy_rkhs_norm = pi.RkhsNorm();
  int n = run.sample_schedule.Size(k, sc);
  if (o.max_env_steps > 0)
    n = static_cast<int>(std::min<std::int64_t>(n, o.max_env_steps - env_steps));
  return n;
}

// ---- collect: roll out pi_k for n transitions; adds them to *env_steps and records the
// rollout's metrics (env_steps, returns, reward, entropy, action counts) in rec ----
rl::Rollout Collect(Run& run, const SoftmaxPolicy& pi, int n, rl::ReturnTracker& returns,
                    std::int64_t* env_steps, IterationSummary& rec) {
  const auto t_roll = Clock::now();
  rl::Rollout b;
  if (run.o.behavior_epsilon > 0.0) {
    b = run.collector.Collect(n, rl::EpsilonMixture(pi, run.o.behavior_epsilon));
    // The entropy column stays pi_k's (the rollout's logits are the behaviour's).
    for (Eigen::Index i = 0; i < b.logits.rows(); ++i) {
      Eigen::VectorXd f(b.logits.cols());
      pi.LogitsAt(b.data.states.row(i).transpose(), f);
      b.logits.row(i) = f.transpose();
    }
  } else {
    b = run.collector.Collect(n, pi);
  }
  const base::Transitions& data = b.data;
  *env_steps += n;
  rec.env_steps = *env_steps;
  rec.rollout_seconds = SecondsSince(t_roll);
  rec.episodes_finished = static_cast<int>(b.episode_returns.size());
  rec.mean_return = returns.AddIteration(rec.iteration, rec.env_steps, b.episode_returns);
  rec.mean_reward = data.rewards.mean();
  rec.policy_entropy = MeanEntropy(b.logits);
  rec.action_counts = b.action_counts;
  return b;
}

// A learned reward (inverse RL) rewrites data.rewards (raw states) for iteration k; throws
// unless it returns one finite reward per transition.
void ApplyReward(const RkhsPpo::RewardFunction& reward, int k, base::Transitions& data) {
  const Eigen::Index before = data.size();
  reward(k, data);
  if (data.rewards.size() != before || !data.rewards.allFinite())
    throw Error("iteration " + std::to_string(k) +
                ": the reward function returned a reward vector of size " +
                std::to_string(data.rewards.size()) + " (expected " + std::to_string(before) +
                ", all finite)");
}

// The outcome of the fit stage.
struct QFit {
  /// The fit set: the batch or the replay window, the learned reward, the frozen standardizer.
  base::Transitions data;
  eval::FixedPointKrr* fitter = nullptr;       ///< the solver object that fitted Q_hat_k
  std::optional<kernels::KernelExpansion> iw;  ///< the importance-weighted bandit estimate
  std::string failure;                         ///< empty unless the fit failed
};

// ---- fit Q_hat_k on the batch b of iteration rec.iteration (and the replay window) ----
// Records fit_samples, q_seconds and the solve's iterations, residual and convergence in rec.
QFit FitQ(Run& run, const RkhsPpo::RewardFunction& reward, const SoftmaxPolicy& pi,
          const rl::Rollout& b, IterationSummary& rec) {
  const RkhsPpo::Options& o = run.o;
  const int k = rec.iteration;
  const int A = run.kernel.num_actions();
  const base::Transitions& data = b.data;
  QFit fit;
  const auto t_fit = Clock::now();
  base::Transitions& fit_data = fit.data;
  if (o.replay_batches == 1) {
    fit_data = data;
  } else {
    // The window, with pi_k(. | s') at the old batches' next states (the current batch's were
    // recorded by the rollout): the expected-next-action fixed point of pi_k on all of them.
    run.window.push_back(data);
    run.window_size += data.size();
    while ((o.replay_batches > 0 && static_cast<int>(run.window.size()) > o.replay_batches) ||
           (o.replay_max_transitions > 0 && run.window.size() > 1 &&
            run.window_size > o.replay_max_transitions)) {
      run.window_size -= run.window.front().size();
      run.window.pop_front();
    }
    for (std::size_t w = 0; w + 1 < run.window.size(); ++w)
      run.window[w].next_action_probs = pi.Probabilities(run.window[w].next_states);
    std::vector<const base::Transitions*> parts;
    for (const auto& w : run.window) parts.push_back(&w);
    fit_data = base::Concatenate(parts);
  }
  rec.fit_samples = fit_data.size();
  // A learned reward (inverse RL) replaces the environment's on the whole fit set, raw states.
  if (reward) ApplyReward(reward, k, fit_data);
  // frozen: the standardizer applied here (first-batch: once; running: this iteration's).
  std::optional<kernels::Standardizer>& frozen = run.frozen;
  if (o.standardize == Standardization::kRunning) {
    run.moments.Add(data.states);
    frozen = run.moments.Current();
  }
  if (o.standardize == Standardization::kFirstBatch && !frozen)
    frozen = kernels::Standardizer::Fit(data.states);
  if (frozen) {
    fit_data.states = frozen->Apply(fit_data.states);
    fit_data.next_states = frozen->Apply(fit_data.next_states);
  }
  if (k == 1 && o.bandwidth_rule == BandwidthRule::kMedian) {
    // The first batch's states as the kernel sees them (per-batch: its own standardization).
    const Eigen::MatrixXd seen = frozen ? Eigen::MatrixXd(fit_data.states)
                                 : o.standardize == Standardization::kPerBatch
                                     ? kernels::Standardizer::Fit(data.states).Apply(data.states)
                                     : Eigen::MatrixXd(data.states);
    kernels::KernelParams kp = o.kernel;
    kp.bandwidths = o.bandwidth_factor * kernels::MedianBandwidths(seen, 1000);
    run.kernel = kernels::StateActionKernel(kernels::Kernel(kp), A);
  }
  eval::SolveReport rep;
  fit.fitter = &run.SolverFor(fit_data.size(), 0);
  try {
    if (o.q_estimator == QEstimator::kImportanceWeighted) {
      fit.iw = ImportanceWeightedBanditQ(data, b.logits, run.kernel);
      rep.converged = true;
      rep.relative_residual = 0.0;
    } else {
      if (o.q_baseline == QBaseline::kStateValue) {
        const eval::SolveReport vrep = FitStateValueBaseline(
            run.SolverFor(fit_data.size(), 1), run.kernel.state_kernel(), run.ko.gamma, fit_data);
        if (!vrep.converged)
          throw Error("training.q_baseline = state-value: the V_hat solve failed: " + vrep.message);
      }
      rep = fit.fitter->Fit(fit_data, run.kernel);
    }
  } catch (const Error& e) {
    fit.failure = "iteration " + std::to_string(k) + ": Q fit: " + e.what();
  }
  rec.q_seconds = SecondsSince(t_fit);
  rec.q_solver_iterations = rep.iterations;
  rec.q_relative_residual = rep.relative_residual;
  rec.q_solver_converged = fit.failure.empty() && rep.converged;
  if (fit.failure.empty() && !rep.converged)
    fit.failure = "iteration " + std::to_string(k) + ": Q solve failed: " + rep.message;
  return fit;
}

// ---- step: f_{k+1} = f_k + Delta_k Q_hat_k when the fit converged (Delta_k = 0 otherwise) ----
// Records the step, its KL, ||Q_hat_k||_H, the compression error and the policy's size in rec;
// a Q_hat that is not finite on the batch clears rec.q_solver_converged and sets fit.failure.
void Step(Run& run, SoftmaxPolicy& pi, int n, const rl::Rollout& b, QFit& fit,
          IterationSummary& rec) {
  const RkhsPpo::Options& o = run.o;
  const int k = rec.iteration;
  const base::Transitions& data = b.data;
  const base::Transitions& fit_data = fit.data;
  const std::optional<kernels::Standardizer>& frozen = run.frozen;
  double step = 0.0;
  if (rec.q_solver_converged) {
    kernels::KernelExpansion q = fit.iw ? *fit.iw : fit.fitter->expansion();
    if (frozen) q.standardizer = *frozen;
    const Eigen::MatrixXd q_states = EvaluateExpansion(q, data.states);
    if (!q_states.allFinite()) {
      rec.q_solver_converged = false;
      fit.failure = "iteration " + std::to_string(k) + ": Q_hat is not finite on the batch";
    } else {
      StepDecision dec = run.step_schedule.Decide(k, b.logits, q_states);
      // The closed-loop shrink: a fall of this rollout's mean return below the best so far.
      if (o.shrink_factor < 1.0 && std::isfinite(rec.mean_return)) {
        if (rec.mean_return < run.best_return - o.shrink_tolerance * std::abs(run.best_return))
          run.shrink *= o.shrink_factor;
        run.best_return = std::max(run.best_return, rec.mean_return);
        if (run.shrink != 1.0) {
          dec.step *= run.shrink;
          dec.kl = MeanKlAfterStep(b.logits, q_states, dec.step);
        }
      }
      step = dec.step;
      rec.kl = dec.kl;
      if (o.policy.representation == Representation::kDictionary && !pi.has_dictionary()) {
        // Dictionary: m distinct-index states of the first batch (partial Fisher-Yates).
        std::mt19937_64 drng(StreamSeed(o.seed, Stream::kDictionaryChoice, 0));
        std::vector<Eigen::Index> idx(static_cast<size_t>(n));
        std::iota(idx.begin(), idx.end(), Eigen::Index{0});
        const int m = std::min(o.dictionary_size, n);
        for (int j = 0; j < m; ++j) {
          const auto r = static_cast<Eigen::Index>(
              j + static_cast<Eigen::Index>(base::Uniform01(drng) * (n - j)));
          std::swap(idx[static_cast<size_t>(j)],
                    idx[static_cast<size_t>(std::min<Eigen::Index>(r, n - 1))]);
        }
        idx.resize(static_cast<size_t>(m));
        const kernels::Standardizer dstd = frozen ? *frozen : q.standardizer;
        pi.SetDictionary(run.kernel, dstd, data.states(idx, Eigen::all));
      }
      // The centres of Q_hat are the batch's pairs in order (every solver but nystrom): f_k and
      // Q_hat at them are then the rollout's logits and q_states, and the step reuses them.
      StepHints hints;
      if (q.size() == n && (q.center_actions.array() == data.actions.array()).all() &&
          q.centers == (frozen ? fit_data.states : q.standardizer.Apply(data.states))) {
        hints.f_at_centers = &b.logits;
        hints.q_at_centers = &q_states;
      }
      // ||Q_hat_k||_H^2 = sum_j c_j Q_hat_k(w_j): O(n) from Q_hat at its centres when the hints
      // hold them, else the dense quadratic form c^T K c.
      double qq = 0.0;
      if (hints.q_at_centers) {
        for (Eigen::Index j = 0; j < q.size(); ++j)
          qq += q.coefficients[j] * q_states(j, q.center_actions[j]);
      } else {
        qq = q.RkhsNormSquared();
      }
      rec.q_rkhs_norm = std::sqrt(std::max(0.0, qq));
      const PolicyStepReport pr = pi.AddStep(q, step, hints);
      rec.compression_sup_error = pr.sup_error;
    }
  }
  rec.step_size = step;
  rec.policy_rkhs_norm = pi.RkhsNorm();
  rec.policy_rkhs_norm_bound = pi.RkhsNormBound();
  rec.policy_rkhs_norm_exact = pi.rkhs_norm_exact();
  rec.num_centers = pi.num_centers();
}

// ---- eval.q_check_states: Q_hat_k (coefficients alpha, baseline v) against Monte-Carlo
// Q^{pi_k} at states evenly spaced along one episode of pi_k (the policy before the step) ----
void CheckQ(Run& run, const SoftmaxPolicy& pi, const Eigen::VectorXd& alpha,
            const Eigen::VectorXd& v, IterationSummary& rec) {
  const RkhsPpo::Options& o = run.o;
  const std::uint64_t index = static_cast<std::uint64_t>(rec.iteration);
  auto env = run.collector_env->Clone();
  Eigen::VectorXd obs = env->Reset(StreamSeed(o.seed, Stream::kQDiagnostic, 2 * index));
  std::mt19937_64 rng(StreamSeed(o.seed, Stream::kQDiagnostic, 2 * index + 1));
  std::vector<Eigen::VectorXd> states, observations;
  Eigen::VectorXd next(obs.size()), probs(pi.num_actions());
  for (int t = 0; t < o.eval_max_episode_steps; ++t) {
    states.push_back(env->state());
    observations.push_back(obs);
    pi.ProbabilitiesAt(obs, probs);
    const rl::StepOutcome out = env->StepInto(base::SampleIndex(probs, rng), next);
    if (out.terminated || out.truncated) break;
    obs.swap(next);
  }
  const int count = std::min<int>(o.q_check_states, static_cast<int>(states.size()));
  Eigen::MatrixXd raw(count, obs.size());
  std::vector<Eigen::VectorXd> picked;
  for (int i = 0; i < count; ++i) {
    const size_t t = states.size() * static_cast<size_t>(i) / static_cast<size_t>(count);
    raw.row(i) = observations[t].transpose();
    picked.push_back(states[t]);
  }
  Eigen::MatrixXd q_hat = run.span->EvaluateAt(*run.dict, alpha, raw);
  if (v.size() > 0) q_hat.colwise() += run.span->StateValueAt(*run.dict, v, raw);
  const int A = pi.num_actions();
  Eigen::MatrixXd q_mc(count, A);
  double se = 0.0;
  for (int i = 0; i < count; ++i) {
    rl::MonteCarloQOptions mo;
    mo.rollouts = o.q_check_rollouts;
    mo.gamma = run.ko.gamma;
    mo.horizon = o.eval_max_episode_steps;
    mo.seed = StreamSeed(o.seed, Stream::kQDiagnostic, 1'000'000 + index * 10'000 + i);
    const rl::MonteCarloQResult r = rl::MonteCarloQ(pi, *env, picked[static_cast<size_t>(i)], mo);
    q_mc.row(i) = r.q.transpose();
    se += r.stderror.mean();
  }
  auto centred = [](const Eigen::MatrixXd& q) {
    return Eigen::MatrixXd(q.colwise() - q.rowwise().mean());
  };
  rec.q_check_bias = (q_hat - q_mc).mean();
  rec.q_check_advantage_rmse = std::sqrt((centred(q_hat) - centred(q_mc)).array().square().mean());
  rec.q_check_advantage_scale = std::sqrt(centred(q_mc).array().square().mean());
  rec.q_check_stderror = se / count;
}

// ---- policy.representation = landmark: grow the dictionary with the batch, add it to the
// replay, then mirror_steps times fit Q_hat on the replay under the current policy and step
// theta += Delta alpha (rkhs/policy/landmark_span.hpp). Records what FitQ and Step record for the
// other representations (step_size and kl summed over the iteration's mirror steps; kl is
// KL(pi_{k+1} || pi_k) on the batch's states); returns the failure ("" when none).
std::string LandmarkIteration(Run& run, const RkhsPpo::RewardFunction& reward, SoftmaxPolicy& pi,
                              const rl::Rollout& b, IterationSummary& rec) {
  const RkhsPpo::Options& o = run.o;
  const int k = rec.iteration;
  const int A = run.kernel.num_actions();
  const base::Transitions& data = b.data;
  const Eigen::Index d = data.dim();
  const auto t_fit = Clock::now();
  if (!run.span) {
    // The one RKHS of the run: the first batch's standardizer (or none) and, with the median
    // rule, the first batch's length scales.
    const kernels::Standardizer t = o.standardize == Standardization::kFirstBatch
                                        ? kernels::Standardizer::Fit(data.states)
                                        : kernels::Standardizer::Identity(d);
    if (o.bandwidth_rule == BandwidthRule::kMedian) {
      kernels::KernelParams kp = o.kernel;
      kp.bandwidths = o.bandwidth_factor * kernels::MedianBandwidths(t.Apply(data.states), 1000);
      run.kernel = kernels::StateActionKernel(kernels::Kernel(kp), A);
    }
    run.frozen = t;
    run.dict.emplace(run.kernel.state_kernel(), A, d, o.landmarks.ald_threshold,
                     o.landmarks.max_size);
    run.span.emplace(A, t, run.ko.lambda, run.ko.gamma);
    if (o.q_baseline == QBaseline::kStateValue)
      run.span->EnableStateValue(o.landmarks.ald_threshold);
  }
  LandmarkDictionary& dict = *run.dict;
  LandmarkSpanFit& span = *run.span;
  // The cache bound before anything grows: the replay after this batch at the largest size.
  const double bytes = 16.0 * static_cast<double>(span.size() + data.size()) *
                       static_cast<double>(o.landmarks.max_size);
  if (bytes > o.landmarks.max_cache_gib * 1073741824.0)
    return "iteration " + std::to_string(k) +
           ": landmarks.max_cache_gib = " + FormatReal(o.landmarks.max_cache_gib) +
           ": the replay of " + std::to_string(span.size() + data.size()) +
           " transitions would cache " + FormatReal(bytes / 1073741824.0) +
           " GiB of features (bound the replay with samples.replay_max_transitions)";
  // ALD: offer every pair of the batch, in order.
  const Eigen::MatrixXd S = run.frozen->Apply(data.states);
  for (Eigen::Index i = 0; i < S.rows(); ++i) dict.Offer(S.row(i).transpose(), data.actions[i]);
  // The ALD residual of each of the batch's pairs against the dictionary: O(m_a^2) per pair,
  // like the offers.
  auto residuals = [&] {
    Eigen::VectorXd r(S.rows());
    for (Eigen::Index i = 0; i < S.rows(); ++i)
      r[i] = dict.Residual(S.row(i).transpose(), data.actions[i]);
    return r;
  };
  span.Sync(dict);
  const Eigen::Index m0 = run.theta.size();
  run.theta.conservativeResize(dict.size());
  run.theta.tail(dict.size() - m0).setZero();  // new atoms start at 0: f is unchanged
  span.AddBatch(dict, data);
  span.Evict(dict, o.replay_batches, o.replay_max_transitions);
  Eigen::VectorXd residual = residuals();
  rec.atoms_replaced = 0;
  rec.replacement_kl = 0.0;
  if (o.landmarks.when_full == WhenFull::kReplace && dict.full()) {
    // The batch's misses with the most replayed data near them replace the atoms with the
    // least; f is projected onto the new span (ReplaceAtoms).
    std::vector<Eigen::Index> miss;
    for (Eigen::Index i = 0; i < S.rows(); ++i)
      if (residual[i] > o.landmarks.ald_threshold) miss.push_back(i);
    std::vector<int> miss_actions;
    for (Eigen::Index i : miss) miss_actions.push_back(data.actions[i]);
    const Eigen::MatrixXd cand = S(miss, Eigen::all);
    const Replacement r =
        ReplaceAtoms(dict, span.PairMass(dict, dict.states(), dict.actions()), cand, miss_actions,
                     span.PairMass(dict, cand, miss_actions), o.landmarks.replace_mass_ratio,
                     o.landmarks.replace_per_iteration, S, o.landmarks.replace_max_kl, run.theta);
    if (r.removed > 0) {
      span.Retain(dict, r.kept);
      span.Sync(dict);
      rec.atoms_replaced = static_cast<int>(r.removed);
      rec.replacement_kl = r.kl;
      residual = residuals();
    }
  }
  // What the span misses of this batch (after the dictionary's growth or replacement).
  {
    Eigen::Index misses = 0;
    double residual_sum = 0.0;
    for (Eigen::Index i = 0; i < S.rows(); ++i) {
      const Eigen::VectorXd s = S.row(i).transpose();
      if (residual[i] > o.landmarks.ald_threshold) ++misses;
      residual_sum += std::max(0.0, residual[i]) / run.kernel.state_kernel()(s, s);
    }
    const double n = static_cast<double>(std::max<Eigen::Index>(1, S.rows()));
    rec.span_miss_fraction = static_cast<double>(misses) / n;
    rec.span_residual_mean = residual_sum / n;
  }
  rec.fit_samples = span.size();
  if (reward) {
    // A learned reward rewrites the rewards of the whole replay (raw states), as for the fit set.
    std::vector<const base::Transitions*> parts;
    for (int j = 0; j < span.num_batches(); ++j) parts.push_back(&span.batch(j));
    base::Transitions all = base::Concatenate(parts);
    ApplyReward(reward, k, all);
    Eigen::Index at = 0;
    for (int j = 0; j < span.num_batches(); ++j) {
      const Eigen::Index nj = span.batch(j).size();
      span.SetRewards(j, all.rewards.segment(at, nj));
      at += nj;
    }
  }
  // ||c||_H^2 = sum_a c_a^T K_a c_a = sum_a ||L_a^T c_a||^2.
  auto norm = [&](const Eigen::VectorXd& c) {
    double sq = 0.0;
    for (int a = 0; a < A; ++a) {
      const std::vector<Eigen::Index>& blk = dict.block(a);
      if (blk.empty()) continue;
      sq += (dict.Cholesky(a).transpose() * c(blk)).squaredNorm();
    }
    return std::sqrt(sq);
  };
  std::string failure;
  double total_step = 0.0, step_norm = 0.0, worst_residual = 0.0;
  const Eigen::MatrixXd logits_before = span.Evaluate(dict, run.theta);
  Eigen::VectorXd v, alpha;
  rec.q_solver_converged = true;
  for (int j = 0; j < o.mirror_steps; ++j) {
    ++run.mirror_index;
    if (o.q_baseline == QBaseline::kStateValue) {
      const LandmarkSpanFit::Report vr = span.FitStateValue(v);
      worst_residual = std::max(worst_residual, vr.relative_residual);
      if (!vr.converged) {
        failure = "iteration " + std::to_string(k) + ": the V_hat fit failed: " + vr.message;
        break;
      }
    }
    const LandmarkSpanFit::Report qr = span.FitQ(dict, run.theta, v, alpha);
    worst_residual = std::max(worst_residual, qr.relative_residual);
    ++rec.q_solver_iterations;
    if (!qr.converged) {
      failure = "iteration " + std::to_string(k) + ": Q solve failed: " + qr.message;
      break;
    }
    if (j == 0 && o.q_check_states > 0 && (k == 1 || k % o.q_check_every == 0)) {
      const auto t_check = Clock::now();
      CheckQ(run, pi, alpha, v, rec);
      run.check_seconds = SecondsSince(t_check);
    }
    const Eigen::MatrixXd logits = j == 0 ? logits_before : span.Evaluate(dict, run.theta);
    const Eigen::MatrixXd q_states = span.Evaluate(dict, alpha);
    if (!q_states.allFinite()) {
      failure = "iteration " + std::to_string(k) + ": Q_hat is not finite on the batch";
      break;
    }
    // The step's direction h = Q_hat - tau f (tau = 0: Q_hat), its coefficients alpha - tau theta.
    const double tau = o.entropy_tau;
    const Eigen::MatrixXd h_states =
        tau > 0.0 ? Eigen::MatrixXd(q_states - tau * logits) : q_states;
    StepDecision dec = run.step_schedule.Decide(run.mirror_index, logits, h_states);
    if (j == 0 && o.shrink_factor < 1.0 && std::isfinite(rec.mean_return)) {
      if (rec.mean_return < run.best_return - o.shrink_tolerance * std::abs(run.best_return))
        run.shrink *= o.shrink_factor;
      run.best_return = std::max(run.best_return, rec.mean_return);
    }
    dec.step *= run.shrink;
    if (tau > 0.0) dec.step = std::min(dec.step, 1.0 / tau);
    const Eigen::VectorXd h = tau > 0.0 ? Eigen::VectorXd(alpha - tau * run.theta) : alpha;
    run.theta += dec.step * h;
    total_step += dec.step;
    rec.q_rkhs_norm = norm(alpha);
    step_norm += std::abs(dec.step) * norm(h);
  }
  if (!failure.empty()) rec.q_solver_converged = false;
  rec.q_relative_residual = worst_residual;
  rec.step_size = total_step;
  rec.kl = MeanKl(span.Evaluate(dict, run.theta), logits_before);
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(dict.size(), A);
  for (Eigen::Index l = 0; l < dict.size(); ++l)
    W(l, dict.actions()[static_cast<size_t>(l)]) = run.theta[l];
  pi.SetLandmarkExpansion(run.kernel, *run.frozen, dict.states(), W, norm(run.theta), step_norm);
  rec.q_seconds = SecondsSince(t_fit) - run.check_seconds;
  rec.policy_rkhs_norm = pi.RkhsNorm();
  rec.policy_rkhs_norm_bound = pi.RkhsNormBound();
  rec.policy_rkhs_norm_exact = true;
  rec.num_centers = dict.size();
  rec.compression_sup_error = 0.0;
  return failure;
}

// ---- evaluate pi_{k+1} on the evaluation episodes: records eval_return and eval_seconds ----
void EvaluatePolicy(const RkhsPpo::Options& o, const SoftmaxPolicy& pi,
                    const rl::Environment& environment, IterationSummary& rec) {
  const auto t_eval = Clock::now();
  rec.eval_return = RkhsPpo::Evaluate(pi, environment, o.eval_episodes, o.seed, o.eval_greedy,
                                      o.eval_max_episode_steps);
  if (o.eval_report_greedy)  // the same seeds: the same episodes' starts
    rec.eval_greedy_return =
        RkhsPpo::Evaluate(pi, environment, o.eval_episodes, o.seed, true, o.eval_max_episode_steps);
  rec.eval_seconds = SecondsSince(t_eval);
}

}  // namespace

Summary RkhsPpo::Train(const rl::Environment& environment) { return Train(environment, nullptr); }

Summary RkhsPpo::Train(const rl::Environment& environment, const SoftmaxPolicy* initial) {
  const Options& o = options_;
  const auto t_start = Clock::now();
  const rl::EnvSpec& spec = environment.spec();
  const int A = spec.num_actions;
  const int d = spec.obs_dim;
  if (A < 1 || d < 1)
    throw Error("environment '" + spec.name + "': num_actions = " + std::to_string(A) +
                ", obs_dim = " + std::to_string(d) + " (both must be >= 1)");

  if (initial != nullptr && !resume_state_.empty())
    throw Error("initial policy: not with a resumed run (the checkpoint holds the policy)");
  if (initial != nullptr) {
    // A warm start: the initial policy's terms stay, the new steps add to them.
    if (initial->num_actions() != A || initial->state_dim() != d)
      throw Error("initial policy: " + std::to_string(initial->num_actions()) + " actions, " +
                  "states of dimension " + std::to_string(initial->state_dim()) +
                  "; environment '" + spec.name + "' has " + std::to_string(A) + " and " +
                  std::to_string(d));
    if (initial->options().representation != o.policy.representation)
      throw Error("initial policy: representation " +
                  std::string(base::EnumName(initial->options().representation)) +
                  ", the options' policy.representation is " +
                  std::string(base::EnumName(o.policy.representation)));
    if (o.policy.representation == Representation::kLandmark)
      throw Error(
          "initial policy: policy.representation = landmark cannot be warm-started "
          "(the landmark learner owns f and starts from its own empty span)");
  }
  Run run(o, environment, A);
  state_ = std::make_unique<State>(initial != nullptr ? *initial : SoftmaxPolicy(A, d, o.policy));

  Summary summary;
  summary.threshold =
      !std::isnan(o.return_threshold) ? o.return_threshold : spec.reward_threshold.value_or(kNaN);
  rl::ReturnTracker returns(summary.threshold);
  double eval_total = 0.0;

  // The state of a checkpoint, in one order for saving and loading.
  int k_done = 0;
  double wall_done = 0.0;
  auto transfer = [&](base::StateArchive& ar) {
    std::string trainer = "rkhs-ppo";
    ar.Field("trainer", trainer);
    if (trainer != "rkhs-ppo")
      throw Error(ar.source() + ": a checkpoint of trainer '" + Excerpt(trainer) +
                  "', not of RKHS-PPO");
    int actions = A, dim = d;
    ar.Field("num_actions", actions);
    ar.Field("obs_dim", dim);
    if (actions != A || dim != d)
      throw Error(ar.source() + ": written for " + std::to_string(actions) + " actions and " +
                  std::to_string(dim) + " observations; environment '" + spec.name + "' has " +
                  std::to_string(A) + " and " + std::to_string(d));
    ar.Field("iteration", k_done);
    ar.Field("wall_seconds", wall_done);
    ar.Field("env_steps", summary.env_steps);
    ar.Field("eval_seconds", eval_total);
    int records = static_cast<int>(summary.iterations.size());
    ar.Field("records", records);
    if (ar.loading()) summary.iterations.assign(static_cast<size_t>(std::max(records, 0)), {});
    for (IterationSummary& r : summary.iterations) TransferRecord(ar, r);
    returns.Transfer(ar);
    std::string policy_bytes;
    if (ar.saving()) policy_bytes = rl::EncodePolicyFile(state_->policy.ToPolicyFile());
    ar.Field("policy", policy_bytes);
    if (ar.loading())
      state_ = std::make_unique<State>(SoftmaxPolicy::FromPolicyFile(
          rl::DecodePolicyFile(policy_bytes, ar.source() + " (its policy)")));
    TransferRun(ar, run, A, d);
  };
  if (!resume_state_.empty()) {
    const std::string bytes = std::move(resume_state_);
    resume_state_.clear();
    base::StateArchive ar = base::StateArchive::ForLoading(bytes, resume_source_);
    transfer(ar);
    ar.ExpectEnd();
    for (IterationCallback* cb : callbacks_) cb->OnResume(summary.iterations);
  }
  const auto t0 = t_start - std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(wall_done));
  SoftmaxPolicy& pi = state_->policy;

  for (int k = k_done + 1; k <= o.max_iterations; ++k) {
    const int n = BatchSize(run, pi, k, d, summary.env_steps);
    if (n <= 0) break;
    IterationSummary rec;
    rec.iteration = k;
    rec.samples = n;

    const auto t_iter = Clock::now();
    const rl::Rollout b = Collect(run, pi, n, returns, &summary.env_steps, rec);
    for (IterationCallback* cb : callbacks_) cb->OnRollout(k, b.data);
    std::string failure;
    if (o.policy.representation == Representation::kLandmark) {
      failure = LandmarkIteration(run, reward_, pi, b, rec);
    } else {
      QFit fit = FitQ(run, reward_, pi, b, rec);
      Step(run, pi, n, b, fit, rec);
      failure = fit.failure;
    }
    rec.train_seconds = SecondsSince(t_iter) - run.check_seconds;
    run.check_seconds = 0.0;

    const bool failed = !rec.q_solver_converged && o.stop_on_solver_failure;
    const bool last = k == o.max_iterations ||
                      (o.max_env_steps > 0 && summary.env_steps >= o.max_env_steps) || failed;
    if (o.eval_every > 0 && !failed && (k % o.eval_every == 0 || last)) {
      EvaluatePolicy(o, pi, environment, rec);
      eval_total += rec.eval_seconds;
    }
    rec.wall_seconds = SecondsSince(t0);

    summary.iterations.push_back(rec);

    if (failed) {
      summary.status = TrainingStatus::kFailed;
      summary.message = failure;
      break;
    }
    bool stop = false;
    for (IterationCallback* cb : callbacks_)
      if (cb->OnIteration(rec) == CallbackAction::kStop && !stop) {
        stop = true;
        summary.status = TrainingStatus::kStopped;
        summary.message = cb->StopReason();
      }
    if (stop) break;
    if (checkpoint_sink_ && o.checkpoint_every > 0 && k % o.checkpoint_every == 0 &&
        k < o.max_iterations) {
      k_done = k;
      wall_done = rec.wall_seconds;
      base::StateArchive ar = base::StateArchive::ForSaving();
      transfer(ar);
      checkpoint_sink_(k, ar.bytes());
    }
  }

  // ---- the end-of-training summary ----
  const kernels::StateActionKernel& kernel = run.kernel;
  summary.RecordReturns(returns);
  summary.eval_episodes = o.eval_every > 0 ? o.eval_episodes : 0;
  summary.eval_greedy = o.eval_greedy;
  summary.RecordIterations(summary.iterations);
  summary.bandwidths = kernel.state_kernel().params().bandwidths;
  summary.eval_seconds = eval_total;
  summary.wall_seconds = SecondsSince(t0);
  return summary;
}

}  // namespace rkhs::policy
