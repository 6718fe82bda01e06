#include "rkhs/policy/rkhs_ppo.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>
#include <sstream>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/rl/training_record.hpp"

namespace rkhs::policy {
namespace {

using Clock = std::chrono::steady_clock;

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
          .Add("policy.initial", &O::initial_policy,
               "a policy file (an RKHS-PPO run's policy.bin) to warm-start from; \"\" = the "
               "uniform policy")
          .Add("policy.initial_hash", &O::initial_policy_hash,
               "FNV-1a 64 (16 hex digits) of policy.initial's bytes, checked when not empty "
               "(rkhs run records it)",
               rl::PolicyHashRule())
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
          .Add("training.collectors", &O::collectors,
               "collect each batch in parts by this many collectors, each with its own episode "
               "and action streams (1: the run's own streams); mpirun ranks take them in "
               "contiguous blocks, so results do not depend on the rank count",
               base::InRange(1, 4096))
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
            if (o.initial_policy.empty() && !o.initial_policy_hash.empty())
              return "policy.initial_hash = \"" + o.initial_policy_hash +
                     "\": without policy.initial";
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
  Run(const RkhsPpo::Options& options, const rl::Environment& environment, int num_actions,
      const base::Comm& communicator)
      : o(options),
        comm(communicator),
        collector_env(&environment),
        kernel(kernels::Kernel(options.kernel), num_actions),
        ko(KrrOptions(options)),
        krr(ko),
        step_schedule(options.step),
        sample_schedule(options.samples) {
    A = num_actions;
    d = static_cast<Eigen::Index>(environment.spec().obs_dim);
    C = options.collectors;
    const int R = comm.size(), r = comm.rank();
    c_begin = static_cast<int>(static_cast<std::int64_t>(C) * r / R);
    c_end = static_cast<int>(static_cast<std::int64_t>(C) * (r + 1) / R);
    for (int c = c_begin; c < c_end; ++c)
      collectors.emplace_back(environment.Clone(), RolloutOptions(options, c));
  }

  static rl::RolloutCollector::Options RolloutOptions(const RkhsPpo::Options& o, int c) {
    rl::RolloutCollector::Options ro;
    // One collector: the run's own streams (the single collector of before); several: each
    // its own, by its index (the same whichever rank runs it).
    ro.seed = o.collectors == 1
                  ? o.seed
                  : StreamSeed(o.seed, Stream::kVectorEnvs, static_cast<std::uint64_t>(c));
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

  /// Part c of a batch of n: its first row and its size (n / C, the first n mod C one more).
  Eigen::Index PartBegin(Eigen::Index n, int c) const {
    return c * (n / C) + std::min<Eigen::Index>(c, n % C);
  }
  Eigen::Index PartSize(Eigen::Index n, int c) const {
    return PartBegin(n, c + 1) - PartBegin(n, c);
  }
  bool distributed() const { return comm.size() > 1; }

  const RkhsPpo::Options& o;
  const base::Comm& comm;  ///< the ranks (a SerialComm for one process)
  int A = 1;
  Eigen::Index d = 1;
  /// training.collectors; this rank's are [c_begin, c_end), collectors[c - c_begin].
  int C = 1, c_begin = 0, c_end = 1;
  const rl::Environment*
      collector_env;  ///< the environment Train was given (cloned, never stepped)
  /// The kernel; the median rule replaces it after the first rollout (then it stays fixed).
  kernels::StateActionKernel kernel;
  kernels::RunningMoments moments;
  std::vector<rl::RolloutCollector> collectors;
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
  /// This rank's collectors' parts of the replay (spans[c - c_begin]: collector c's); empty
  /// before the first batch.
  std::vector<LandmarkSpanFit> spans;
  /// The replay's batch sizes n_k (every collector's parts together), oldest first.
  std::deque<std::int64_t> replay_sizes;
  Eigen::VectorXd theta;       ///< f's coefficients on the atoms (insertion order)
  int mirror_index = 0;        ///< mirror steps taken (the step schedule's index)
  double check_seconds = 0.0;  ///< this iteration's Monte-Carlo Q check (not training time)
};

// Collector c's part of a checkpoint (c one of this rank's): its rollout collector and, once the
// span exists, its part of the replay.
std::string SaveCollectorPart(Run& run, int c) {
  base::StateArchive ar = base::StateArchive::ForSaving();
  const size_t i = static_cast<size_t>(c - run.c_begin);
  run.collectors[i].Transfer(ar);
  if (!run.spans.empty()) run.spans[i].Transfer(ar, *run.dict);
  return ar.bytes();
}

// Every collector's part, in collector order, on rank 0 (empty elsewhere): one gather.
std::vector<std::string> GatherCollectorParts(Run& run) {
  std::vector<std::string> mine;
  base::Collectively(run.comm, [&] {
    for (int c = run.c_begin; c < run.c_end; ++c) mine.push_back(SaveCollectorPart(run, c));
  });
  if (!run.distributed()) return mine;
  std::vector<std::int64_t> sizes;
  std::string bytes;
  for (const std::string& m : mine) {
    sizes.push_back(static_cast<std::int64_t>(m.size()));
    bytes += m;
  }
  const std::vector<std::int64_t> all_sizes = run.comm.Gatherv(sizes, 0);
  const std::vector<char> all = run.comm.Gatherv(std::vector<char>(bytes.begin(), bytes.end()), 0);
  std::vector<std::string> parts;
  std::size_t at = 0;
  for (const std::int64_t n : all_sizes) {
    parts.emplace_back(all.data() + at, static_cast<std::size_t>(n));
    at += static_cast<std::size_t>(n);
  }
  return parts;
}

// The learner's state in a checkpoint (RkhsPpo::SetCheckpointSink): what Run carries from
// iteration to iteration. Loading fills a Run built from the same options and environment (on
// any number of ranks: each loads its own collectors' parts). Saving writes `parts` (every
// collector's, GatherCollectorParts).
void TransferRun(base::StateArchive& ar, Run& run, int A, int d,
                 const std::vector<std::string>* parts) {
  const RkhsPpo::Options& o = run.o;
  int collectors = run.C;
  ar.Field("run.collectors", collectors);
  if (collectors != run.C)
    throw Error(ar.source() + ": written with training.collectors = " + std::to_string(collectors) +
                ", the run has " + std::to_string(run.C));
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
  std::vector<std::int64_t> replay(run.replay_sizes.begin(), run.replay_sizes.end());
  ar.Field("run.replay_sizes", replay);
  if (ar.loading()) run.replay_sizes.assign(replay.begin(), replay.end());
  bool has_span = !run.spans.empty();
  ar.Field("run.has_span", has_span);
  if (has_span) {
    if (ar.loading()) {
      if (!run.frozen) throw Error(ar.source() + ": a landmark span without its standardizer");
      run.dict.emplace(run.kernel.state_kernel(), A, d, o.landmarks.ald_threshold,
                       o.landmarks.max_size);
      run.spans.clear();
      for (int c = run.c_begin; c < run.c_end; ++c) {
        run.spans.emplace_back(A, *run.frozen, run.ko.lambda, run.ko.gamma);
        if (o.q_baseline == QBaseline::kStateValue)
          run.spans.back().EnableStateValue(o.landmarks.ald_threshold);
      }
    }
    run.dict->Transfer(ar, "dict");
    if (run.theta.size() != run.dict->size())
      throw Error(ar.source() + ": theta has " + std::to_string(run.theta.size()) +
                  " coefficients, the dictionary " + std::to_string(run.dict->size()) + " atoms");
  }
  // Every collector's part (its rollout collector, its part of the replay), in collector order;
  // a rank loads its own.
  for (int c = 0; c < run.C; ++c) {
    std::string part;
    if (ar.saving()) part = parts->at(static_cast<size_t>(c));
    ar.Field("run.collector" + std::to_string(c), part);
    if (ar.saving() || c < run.c_begin || c >= run.c_end) continue;
    const size_t i = static_cast<size_t>(c - run.c_begin);
    base::StateArchive pa = base::StateArchive::ForLoading(
        part, ar.source() + " (collector " + std::to_string(c) + ")");
    run.collectors[i].Transfer(pa);
    if (has_span) run.spans[i].Transfer(pa, *run.dict);
    pa.ExpectEnd();
  }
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

// ---- the ranks' shares: rows of a batch stacked in collector (= rank) order ----

// The rows of every rank's `local` (cols columns), stacked in rank order, on every rank (one
// rank: `local` itself).
Eigen::MatrixXd GatherRows(const base::Comm& comm, const Eigen::MatrixXd& local,
                           Eigen::Index cols) {
  if (comm.size() == 1) return local;
  const Eigen::MatrixXd t = local.rows() > 0 ? Eigen::MatrixXd(local.transpose())
                                             : Eigen::MatrixXd(cols, 0);  // column i = row i
  const std::vector<double> all =
      comm.Allgatherv(std::vector<double>(t.data(), t.data() + t.size()));
  const Eigen::Index n = static_cast<Eigen::Index>(all.size()) / cols;
  return Eigen::Map<const Eigen::MatrixXd>(all.data(), cols, n).transpose();
}
template <typename Vector>
Vector GatherVector(const base::Comm& comm, const Vector& local) {
  if (comm.size() == 1) return local;
  using T = typename Vector::Scalar;
  const std::vector<T> all =
      comm.Allgatherv(std::vector<T>(local.data(), local.data() + local.size()));
  return Eigen::Map<const Vector>(all.data(), static_cast<Eigen::Index>(all.size()));
}

// The rows of `parts` (each n_j x cols) stacked in order.
Eigen::MatrixXd StackRows(const std::vector<const Eigen::MatrixXd*>& parts, Eigen::Index cols) {
  Eigen::Index n = 0;
  for (const auto* p : parts) n += p->rows();
  Eigen::MatrixXd out(n, cols);
  Eigen::Index at = 0;
  for (const auto* p : parts) {
    if (p->rows() == 0) continue;
    out.middleRows(at, p->rows()) = *p;
    at += p->rows();
  }
  return out;
}
template <typename Vector>
Vector StackVectors(const std::vector<const Vector*>& parts) {
  Eigen::Index n = 0;
  for (const auto* p : parts) n += p->size();
  Vector out(n);
  Eigen::Index at = 0;
  for (const auto* p : parts) {
    out.segment(at, p->size()) = *p;
    at += p->size();
  }
  return out;
}

// The collectors' rollouts of one iteration as one (their rows in collector order, the counts
// added, the episodes in order); one part is returned as it is.
rl::Rollout ConcatenateRollouts(std::vector<rl::Rollout> parts, Eigen::Index d, int A) {
  if (parts.size() == 1) return std::move(parts.front());
  rl::Rollout b;
  b.data.num_actions = A;
  b.action_counts.assign(static_cast<size_t>(A), 0);
  std::vector<const Eigen::MatrixXd*> states, next_states, probs, logits;
  std::vector<const Eigen::VectorXd*> rewards, done;
  std::vector<const Eigen::VectorXi*> actions, next_actions, truncated;
  for (const rl::Rollout& p : parts) {
    states.push_back(&p.data.states);
    next_states.push_back(&p.data.next_states);
    probs.push_back(&p.data.next_action_probs);
    logits.push_back(&p.logits);
    rewards.push_back(&p.data.rewards);
    done.push_back(&p.data.done);
    actions.push_back(&p.data.actions);
    next_actions.push_back(&p.data.next_actions);
    truncated.push_back(&p.truncated);
    for (int a = 0; a < A; ++a)
      b.action_counts[static_cast<size_t>(a)] += p.action_counts.at(static_cast<size_t>(a));
    b.episode_returns.insert(b.episode_returns.end(), p.episode_returns.begin(),
                             p.episode_returns.end());
    b.episode_lengths.insert(b.episode_lengths.end(), p.episode_lengths.begin(),
                             p.episode_lengths.end());
  }
  b.data.states = StackRows(states, d);
  b.data.next_states = StackRows(next_states, d);
  b.data.next_action_probs = StackRows(probs, A);
  b.logits = StackRows(logits, A);
  b.data.rewards = StackVectors(rewards);
  b.data.done = StackVectors(done);
  b.data.actions = StackVectors(actions);
  b.data.next_actions = StackVectors(next_actions);
  b.truncated = StackVectors(truncated);
  return b;
}

// Every rank's rollout (its collectors' parts) as one, on every rank, rows in rank order: the
// batch of a one-process run with the same collectors.
rl::Rollout GatherRollout(const base::Comm& comm, const rl::Rollout& local, Eigen::Index d, int A) {
  rl::Rollout b;
  b.data.num_actions = A;
  b.data.states = GatherRows(comm, local.data.states, d);
  b.data.next_states = GatherRows(comm, local.data.next_states, d);
  b.data.next_action_probs = GatherRows(comm, local.data.next_action_probs, A);
  b.logits = GatherRows(comm, local.logits, A);
  b.data.rewards = GatherVector(comm, local.data.rewards);
  b.data.done = GatherVector(comm, local.data.done);
  b.data.actions = GatherVector(comm, local.data.actions);
  b.data.next_actions = GatherVector(comm, local.data.next_actions);
  b.truncated = GatherVector(comm, local.truncated);
  std::vector<std::int64_t> counts = local.action_counts;
  counts.resize(static_cast<size_t>(A), 0);
  const std::vector<std::int64_t> all = comm.Allgatherv(counts);
  b.action_counts.assign(static_cast<size_t>(A), 0);
  for (size_t i = 0; i < all.size(); ++i) b.action_counts[i % static_cast<size_t>(A)] += all[i];
  b.episode_returns = comm.Allgatherv(local.episode_returns);
  b.episode_lengths = comm.Allgatherv(local.episode_lengths);
  return b;
}

// ---- collect: roll out pi_k for n transitions (collector c its part, on its rank; the parts
// gathered on every rank); adds them to *env_steps and records the rollout's metrics
// (env_steps, returns, reward, entropy, action counts) in rec ----
rl::Rollout Collect(Run& run, const SoftmaxPolicy& pi, int n, rl::ReturnTracker& returns,
                    std::int64_t* env_steps, IterationSummary& rec) {
  const auto t_roll = Clock::now();
  std::vector<rl::Rollout> parts;
  base::Collectively(run.comm, [&] {
    for (int c = run.c_begin; c < run.c_end; ++c) {
      const int nc = static_cast<int>(run.PartSize(n, c));
      if (nc == 0) continue;
      rl::RolloutCollector& collector = run.collectors[static_cast<size_t>(c - run.c_begin)];
      rl::Rollout p;
      if (run.o.behavior_epsilon > 0.0) {
        p = collector.Collect(nc, rl::EpsilonMixture(pi, run.o.behavior_epsilon));
        // The entropy column stays pi_k's (the rollout's logits are the behaviour's).
        for (Eigen::Index i = 0; i < p.logits.rows(); ++i) {
          Eigen::VectorXd f(p.logits.cols());
          pi.LogitsAt(p.data.states.row(i).transpose(), f);
          p.logits.row(i) = f.transpose();
        }
      } else {
        p = collector.Collect(nc, pi);
      }
      parts.push_back(std::move(p));
    }
  });
  rl::Rollout local;
  if (parts.empty()) {  // every part of this rank empty (n < C)
    local.data.Resize(0, run.d, run.A);
    local.action_counts.assign(static_cast<size_t>(run.A), 0);
  } else {
    local = ConcatenateRollouts(std::move(parts), run.d, run.A);
  }
  rl::Rollout b =
      run.distributed() ? GatherRollout(run.comm, local, run.d, run.A) : std::move(local);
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
  // Any part's fit evaluates (they share the dictionary, the standardizer and V_hat's atoms).
  const LandmarkSpanFit& span = run.spans.front();
  Eigen::MatrixXd q_hat = span.EvaluateAt(*run.dict, alpha, raw);
  if (v.size() > 0) q_hat.colwise() += span.StateValueAt(*run.dict, v, raw);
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

// ---- the landmark span over the collectors' parts (docs/design.md §9) ----

// Runs work(collector c's fit, c) for this rank's collectors, inside base::Collectively (a
// failure on any rank is the same error on every rank).
void OnEveryPart(Run& run, const std::function<void(LandmarkSpanFit&, int)>& work) {
  base::Collectively(run.comm, [&] {
    for (int c = run.c_begin; c < run.c_end; ++c)
      work(run.spans[static_cast<size_t>(c - run.c_begin)], c);
  });
}

// f(s_i, .) = sum_l c_l k(s_i, z_l) at the newest batch's states (n x A): every collector's
// part (its rows grouped by action, LandmarkSpanFit::AddBatch), stacked in collector order.
Eigen::MatrixXd EvaluateBatch(Run& run, const Eigen::VectorXd& c) {
  std::vector<Eigen::MatrixXd> local;
  OnEveryPart(run, [&](LandmarkSpanFit& s, int) { local.push_back(s.Evaluate(*run.dict, c)); });
  if (local.size() == 1 && !run.distributed()) return std::move(local.front());
  std::vector<const Eigen::MatrixXd*> parts;
  for (const Eigen::MatrixXd& x : local) parts.push_back(&x);
  return GatherRows(run.comm, StackRows(parts, run.A), run.A);
}

// Every collector's normal equations (`local` on its fit), summed in collector order on every
// rank: the same additions in the same order for any number of ranks (each collector's part is
// computed by the same code on the same rows whichever rank holds it), so every rank solves
// the one-process system bit for bit. Communication: C (m^2 + m + 1) doubles.
LandmarkSpanFit::NormalEquations SumEquations(
    Run& run, const std::function<LandmarkSpanFit::NormalEquations(LandmarkSpanFit&)>& local) {
  using Eq = LandmarkSpanFit::NormalEquations;
  std::vector<Eq> mine;
  OnEveryPart(run, [&](LandmarkSpanFit& s, int) { mine.push_back(local(s)); });
  if (!run.distributed()) {
    Eq sum = std::move(mine.front());
    for (size_t i = 1; i < mine.size(); ++i) sum.Add(mine[i]);
    return sum;
  }
  const Eigen::Index rows = mine.front().B.rows(), cols = mine.front().B.cols();
  const Eigen::Index stride = rows * cols + rows + 1;
  std::vector<double> flat;
  flat.reserve(mine.size() * static_cast<size_t>(stride));
  for (const Eq& e : mine) {
    flat.insert(flat.end(), e.B.data(), e.B.data() + e.B.size());
    flat.insert(flat.end(), e.rhs.data(), e.rhs.data() + e.rhs.size());
    flat.push_back(static_cast<double>(e.n));  // exact below 2^53
  }
  const std::vector<double> all = run.comm.Allgatherv(flat);
  auto part = [&](int c) {
    const double* p = all.data() + static_cast<std::ptrdiff_t>(c) * stride;
    Eq e;
    e.B = Eigen::Map<const Eigen::MatrixXd>(p, rows, cols);
    e.rhs = Eigen::Map<const Eigen::VectorXd>(p + rows * cols, rows);
    e.n = static_cast<std::int64_t>(p[stride - 1]);
    return e;
  };
  Eq sum = part(0);
  for (int c = 1; c < run.C; ++c) sum.Add(part(c));
  return sum;
}

// Every collector's vector (`local` on its fit, all of one size), summed in collector order on
// every rank.
Eigen::VectorXd SumVectors(Run& run,
                           const std::function<Eigen::VectorXd(LandmarkSpanFit&)>& local) {
  std::vector<Eigen::VectorXd> mine;
  OnEveryPart(run, [&](LandmarkSpanFit& s, int) { mine.push_back(local(s)); });
  std::vector<const Eigen::VectorXd*> parts;
  for (const Eigen::VectorXd& v : mine) parts.push_back(&v);
  const Eigen::Index size = mine.front().size();
  const Eigen::VectorXd all = GatherVector(run.comm, StackVectors(parts));
  Eigen::VectorXd sum = all.head(size);
  for (int c = 1; c < run.C; ++c) sum += all.segment(static_cast<Eigen::Index>(c) * size, size);
  return sum;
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
  if (run.spans.empty()) {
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
    // One fit per collector of this rank: collector c's parts of the replay.
    for (int c = run.c_begin; c < run.c_end; ++c) {
      run.spans.emplace_back(A, t, run.ko.lambda, run.ko.gamma);
      if (o.q_baseline == QBaseline::kStateValue)
        run.spans.back().EnableStateValue(o.landmarks.ald_threshold);
    }
  }
  LandmarkDictionary& dict = *run.dict;
  std::int64_t replayed = 0;  // the replay's transitions before this batch (every part)
  for (const std::int64_t nk : run.replay_sizes) replayed += nk;
  // The cache bound before anything grows: the replay after this batch at the largest size.
  const double bytes = 16.0 * static_cast<double>(replayed + data.size()) *
                       static_cast<double>(o.landmarks.max_size);
  if (bytes > o.landmarks.max_cache_gib * 1073741824.0)
    return "iteration " + std::to_string(k) +
           ": landmarks.max_cache_gib = " + FormatReal(o.landmarks.max_cache_gib) +
           ": the replay of " + std::to_string(replayed + data.size()) +
           " transitions would cache " + FormatReal(bytes / 1073741824.0) +
           " GiB of features (bound the replay with samples.replay_max_transitions)";
  // ALD: offer every pair of the batch, in order.
  const Eigen::MatrixXd S = run.frozen->Apply(data.states);
  for (Eigen::Index i = 0; i < S.rows(); ++i) dict.Offer(S.row(i).transpose(), data.actions[i]);
  // The ALD residual of each of the batch's pairs against the dictionary: O(m_a^2) per pair,
  // like the offers; each rank its collectors' rows, gathered (each value a function of its
  // pair: the same whichever rank computes it).
  auto residuals = [&] {
    std::vector<Eigen::VectorXd> mine;
    OnEveryPart(run, [&](LandmarkSpanFit&, int c) {
      const Eigen::Index i0 = run.PartBegin(S.rows(), c), nc = run.PartSize(S.rows(), c);
      Eigen::VectorXd r(nc);
      for (Eigen::Index i = 0; i < nc; ++i)
        r[i] = dict.Residual(S.row(i0 + i).transpose(), data.actions[i0 + i]);
      mine.push_back(std::move(r));
    });
    std::vector<const Eigen::VectorXd*> parts;
    for (const Eigen::VectorXd& r : mine) parts.push_back(&r);
    return GatherVector(run.comm, StackVectors(parts));
  };
  OnEveryPart(run, [&](LandmarkSpanFit& s, int) { s.Sync(dict); });
  const Eigen::Index m0 = run.theta.size();
  run.theta.conservativeResize(dict.size());
  run.theta.tail(dict.size() - m0).setZero();  // new atoms start at 0: f is unchanged
  // Collector c's part of the batch joins its fit.
  OnEveryPart(run, [&](LandmarkSpanFit& s, int c) {
    const Eigen::Index i0 = run.PartBegin(data.size(), c), nc = run.PartSize(data.size(), c);
    base::Transitions part;
    part.num_actions = data.num_actions;
    part.states = data.states.middleRows(i0, nc);
    part.next_states = data.next_states.middleRows(i0, nc);
    part.actions = data.actions.segment(i0, nc);
    part.rewards = data.rewards.segment(i0, nc);
    part.done = data.done.segment(i0, nc);
    if (data.has_next_actions()) part.next_actions = data.next_actions.segment(i0, nc);
    if (data.has_next_action_probs())
      part.next_action_probs = data.next_action_probs.middleRows(i0, nc);
    s.AddBatch(dict, std::move(part));
  });
  // The replay window over whole batches (every collector drops the same ones).
  run.replay_sizes.push_back(data.size());
  replayed += data.size();
  while (run.replay_sizes.size() > 1 &&
         ((o.replay_batches > 0 && static_cast<int>(run.replay_sizes.size()) > o.replay_batches) ||
          (o.replay_max_transitions > 0 && replayed > o.replay_max_transitions))) {
    replayed -= run.replay_sizes.front();
    run.replay_sizes.pop_front();
  }
  const int keep = static_cast<int>(run.replay_sizes.size());
  OnEveryPart(run, [&](LandmarkSpanFit& s, int) { s.Evict(dict, keep, 0); });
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
    // The data masses over the whole replay: every collector's part, summed in order.
    const Eigen::VectorXd atom_mass = SumVectors(
        run, [&](LandmarkSpanFit& s) { return s.PairMass(dict, dict.states(), dict.actions()); });
    const Eigen::VectorXd cand_mass =
        SumVectors(run, [&](LandmarkSpanFit& s) { return s.PairMass(dict, cand, miss_actions); });
    const Replacement r =
        ReplaceAtoms(dict, atom_mass, cand, miss_actions, cand_mass, o.landmarks.replace_mass_ratio,
                     o.landmarks.replace_per_iteration, S, o.landmarks.replace_max_kl, run.theta);
    if (r.removed > 0) {
      OnEveryPart(run, [&](LandmarkSpanFit& s, int) {
        s.Retain(dict, r.kept);
        s.Sync(dict);
      });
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
  rec.fit_samples = replayed;
  if (reward) {
    LandmarkSpanFit& span = run.spans.front();  // one collector, one process (Train checks)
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
  const Eigen::MatrixXd logits_before = EvaluateBatch(run, run.theta);
  Eigen::VectorXd v, alpha;
  rec.q_solver_converged = true;
  for (int j = 0; j < o.mirror_steps; ++j) {
    ++run.mirror_index;
    if (o.q_baseline == QBaseline::kStateValue) {
      const LandmarkSpanFit::Report vr = run.spans.front().SolveStateValue(
          SumEquations(run, [](LandmarkSpanFit& s) { return s.StateValueEquations(); }), v);
      worst_residual = std::max(worst_residual, vr.relative_residual);
      if (!vr.converged) {
        failure = "iteration " + std::to_string(k) + ": the V_hat fit failed: " + vr.message;
        break;
      }
    }
    const LandmarkSpanFit::Report qr = run.spans.front().SolveQ(
        dict,
        SumEquations(run, [&](LandmarkSpanFit& s) { return s.QEquations(dict, run.theta, v); }),
        alpha);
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
    const Eigen::MatrixXd logits = j == 0 ? logits_before : EvaluateBatch(run, run.theta);
    const Eigen::MatrixXd q_states = EvaluateBatch(run, alpha);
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
  rec.kl = MeanKl(EvaluateBatch(run, run.theta), logits_before);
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

// The mean return of pi over the evaluation episodes (RkhsPpo::Evaluate); on several ranks
// rank r runs the episodes [E r / R, E (r + 1) / R) (each seeded by its index), the returns are
// gathered and added in episode order: one process's mean bit for bit.
double EvaluateOnRanks(const Run& run, const SoftmaxPolicy& pi, const rl::Environment& environment,
                       bool greedy) {
  const RkhsPpo::Options& o = run.o;
  if (!run.distributed())
    return RkhsPpo::Evaluate(pi, environment, o.eval_episodes, o.seed, greedy,
                             o.eval_max_episode_steps);
  const std::int64_t E = o.eval_episodes, R = run.comm.size(), r = run.comm.rank();
  const int first = static_cast<int>(E * r / R), count = static_cast<int>(E * (r + 1) / R) - first;
  std::vector<double> mine;
  base::Collectively(run.comm, [&] {
    if (count == 0) return;
    rl::EvaluationOptions eo;
    eo.episodes = count;
    eo.first_episode = first;
    eo.seed = o.seed;
    eo.greedy = greedy;
    eo.max_episode_steps = o.eval_max_episode_steps;
    mine = rl::MonteCarloEvaluate(pi, environment, eo).returns;
  });
  double total = 0.0;
  for (const double x : run.comm.Allgatherv(mine)) total += x;
  return total / static_cast<double>(E);
}

// ---- evaluate pi_{k+1} on the evaluation episodes: records eval_return and eval_seconds ----
void EvaluatePolicy(const Run& run, const SoftmaxPolicy& pi, const rl::Environment& environment,
                    IterationSummary& rec) {
  const RkhsPpo::Options& o = run.o;
  const auto t_eval = Clock::now();
  rec.eval_return = EvaluateOnRanks(run, pi, environment, o.eval_greedy);
  if (o.eval_report_greedy)  // the same seeds: the same episodes' starts
    rec.eval_greedy_return = EvaluateOnRanks(run, pi, environment, true);
  rec.eval_seconds = SecondsSince(t_eval);
}

// ---- warm-starting the landmark span (docs/design.md "Warm-starting the landmark span") ----

// The atoms' actions of a landmark block: the column of each row's one non-zero coefficient
// (the learner writes W(l, b_l) = theta_l and zeros elsewhere). Throws naming `name` for a row
// with none (its action is not recorded) or several (not a landmark block).
std::vector<int> AtomActions(const Eigen::MatrixXd& W, const std::string& name) {
  std::vector<int> actions(static_cast<size_t>(W.rows()), -1);
  for (Eigen::Index l = 0; l < W.rows(); ++l) {
    int nonzero = 0;
    for (Eigen::Index a = 0; a < W.cols(); ++a)
      if (W(l, a) != 0.0) {
        actions[static_cast<size_t>(l)] = static_cast<int>(a);
        ++nonzero;
      }
    if (nonzero != 1)
      throw Error(name + ": atom " + std::to_string(l) + " has " + std::to_string(nonzero) +
                  " non-zero coefficients (a landmark atom has exactly one, at its action)");
  }
  return actions;
}

bool SameKernelExceptBandwidths(const kernels::KernelParams& a, const kernels::KernelParams& b) {
  return a.type == b.type && a.ntk_depth == b.ntk_depth && a.ntk_bias == b.ntk_bias &&
         a.wendland_smoothness == b.wendland_smoothness;
}

// The length scales as text ("bandwidth = h" or "bandwidths = [..]").
std::string BandwidthText(const kernels::KernelParams& p) {
  if (p.bandwidths.size() == 0) return "kernel.bandwidth = " + FormatReal(p.bandwidth);
  std::string t = "kernel.bandwidths = [";
  for (Eigen::Index i = 0; i < p.bandwidths.size(); ++i)
    t += (i ? ", " : "") + FormatReal(p.bandwidths[i]);
  return t + "]";
}

// What a landmark-span warm start needs of the options and the initial policy (the same
// checks on every rank).
void CheckLandmarkWarmStart(const RkhsPpo::Options& o, const SoftmaxPolicy& initial,
                            const std::string& name) {
  const std::optional<SoftmaxPolicy::LandmarkBlock> block = initial.landmark_block();
  if (!block) return;  // f = 0: the uniform policy, a fresh start
  const kernels::KernelParams& kp = block->kernel.state_kernel().params();
  if (!SameKernelExceptBandwidths(kp, o.kernel))
    throw Error(name + ": its kernel (kernel.type = " + std::string(base::EnumName(kp.type)) +
                ") differs from the options' kernel.* (kernel.type = " +
                std::string(base::EnumName(o.kernel.type)) + ")");
  if (o.bandwidth_rule == BandwidthRule::kFixed) {
    const bool same = kp.bandwidths.size() == o.kernel.bandwidths.size() &&
                      (kp.bandwidths.size() > 0 ? kp.bandwidths == o.kernel.bandwidths
                                                : kp.bandwidth == o.kernel.bandwidth);
    if (!same)
      throw Error(name + ": its length scales " + BandwidthText(kp) + " differ from the options' " +
                  BandwidthText(o.kernel) +
                  " (training.bandwidth_rule = fixed; median keeps the policy's)");
  }
  if (o.standardize == Standardization::kNone &&
      !((block->standardizer.mean.array() == 0.0).all() &&
        (block->standardizer.scale.array() == 1.0).all()))
    throw Error(name +
                ": its states are standardized, training.standardize = none (use first-batch: "
                "the policy's standardizer is then kept, not refitted)");
  if (block->Z.rows() > o.landmarks.max_size)
    throw Error(name + ": " + std::to_string(block->Z.rows()) +
                " atoms, more than landmarks.max_size = " + std::to_string(o.landmarks.max_size));
  AtomActions(block->W, name);
}

// The learner's state from a landmark-span policy (CheckLandmarkWarmStart passed): its kernel
// and standardizer (frozen), Z = its atoms, theta = their coefficients, one empty replay part
// per collector of this rank. A policy with no block (f = 0) leaves the fresh start.
void WarmStartLandmark(Run& run, const SoftmaxPolicy& initial, const std::string& name) {
  const RkhsPpo::Options& o = run.o;
  const std::optional<SoftmaxPolicy::LandmarkBlock> block = initial.landmark_block();
  if (!block) return;
  const int A = run.A;
  run.kernel = block->kernel;
  run.frozen = block->standardizer;
  run.dict.emplace(run.kernel.state_kernel(), A, run.d, o.landmarks.ald_threshold,
                   o.landmarks.max_size);
  const std::vector<int> actions = AtomActions(block->W, name);
  try {
    run.dict->Seed(block->Z, actions);
  } catch (const Error& e) {
    throw Error(name + ": " + e.what());
  }
  run.theta.resize(block->Z.rows());
  for (Eigen::Index l = 0; l < block->Z.rows(); ++l)
    run.theta[l] = block->W(l, actions[static_cast<size_t>(l)]);
  run.spans.clear();
  for (int c = run.c_begin; c < run.c_end; ++c) {
    run.spans.emplace_back(A, *run.frozen, run.ko.lambda, run.ko.gamma);
    if (o.q_baseline == QBaseline::kStateValue)
      run.spans.back().EnableStateValue(o.landmarks.ald_threshold);
  }
}

}  // namespace

SoftmaxPolicy RkhsPpo::LoadInitialPolicy(const std::string& path, const std::string& hash) {
  const std::string key = "policy.initial = '" + path + "'";
  const rl::PolicyFile file = rl::LoadWarmStartFile(
      path, key, hash, "policy.initial_hash", "rkhs-softmax", "an RKHS-PPO policy",
      "; a PPO-clip network cannot warm-start RKHS-PPO");
  try {
    return SoftmaxPolicy::FromPolicyFile(file);
  } catch (const Error& e) {
    throw Error(key + ": " + e.what());
  }
}

void RkhsPpo::CheckInitialPolicy(const Options& o, const rl::EnvSpec& spec,
                                 const SoftmaxPolicy& initial, const std::string& name) {
  if (initial.num_actions() != spec.num_actions || initial.state_dim() != spec.obs_dim)
    throw Error(name + ": " + std::to_string(initial.num_actions()) + " actions, " +
                "states of dimension " + std::to_string(initial.state_dim()) + "; environment '" +
                spec.name + "' has " + std::to_string(spec.num_actions) + " and " +
                std::to_string(spec.obs_dim));
  if (initial.options().representation != o.policy.representation)
    throw Error(name + ": representation " +
                std::string(base::EnumName(initial.options().representation)) +
                ", the options' policy.representation is " +
                std::string(base::EnumName(o.policy.representation)));
  if (o.policy.representation == Representation::kLandmark)
    CheckLandmarkWarmStart(o, initial, name);
}

namespace {

// The initial policy of one Train call: the one given to it, or policy.initial's file (read on
// every rank, collectively; not when resuming, as the checkpoint holds the policy), checked
// against the options and the environment; policy() is null for the uniform start. `name` is
// how messages call it (the config key when it came from one).
struct InitialPolicy {
  const SoftmaxPolicy* given = nullptr;
  std::optional<SoftmaxPolicy> from_file;
  std::string name;
  const SoftmaxPolicy* policy() const { return from_file ? &*from_file : given; }
};

InitialPolicy ResolveInitialPolicy(const RkhsPpo::Options& o, const rl::EnvSpec& spec,
                                   const SoftmaxPolicy* given, bool resuming,
                                   const base::Comm& comm) {
  InitialPolicy start;
  start.given = given;
  if (!o.initial_policy.empty()) {
    if (given != nullptr)
      throw Error("policy.initial = '" + o.initial_policy +
                  "': and an initial policy given to Train (one at most)");
    if (!resuming)
      base::Collectively(comm, [&] {
        start.from_file.emplace(
            RkhsPpo::LoadInitialPolicy(o.initial_policy, o.initial_policy_hash));
      });
  }
  start.name = start.from_file ? "policy.initial = '" + o.initial_policy + "'"
                               : std::string("initial policy");
  if (start.policy() != nullptr && resuming)
    throw Error("initial policy: not with a resumed run (the checkpoint holds the policy)");
  // A warm start: the initial policy's terms stay, the new steps add to them.
  if (start.policy() != nullptr) RkhsPpo::CheckInitialPolicy(o, spec, *start.policy(), start.name);
  return start;
}

// What a run on several ranks needs (errors every rank meets alike: the same options on every
// rank), and a learned reward's single collector.
void CheckTrainingShape(const RkhsPpo::Options& o, const base::Comm& comm, bool learned_reward) {
  if (comm.size() > 1) {
    const std::string where = "training on " + std::to_string(comm.size()) + " ranks: ";
    if (o.policy.representation != Representation::kLandmark)
      throw Error(where + "policy.representation = " +
                  std::string(base::EnumName(o.policy.representation)) +
                  ": only the landmark representation is distributed");
    if (o.collectors < comm.size())
      throw Error(where + "training.collectors = " + std::to_string(o.collectors) +
                  ": needs at least one collector per rank (set training.collectors >= " +
                  std::to_string(comm.size()) + ")");
  }
  if (learned_reward && o.collectors > 1)
    throw Error("training.collectors = " + std::to_string(o.collectors) +
                ": a learned reward rewrites the whole replay; it needs training.collectors = 1");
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

  static const base::SerialComm serial;
  const base::Comm& comm = comm_ != nullptr ? *comm_ : serial;
  const InitialPolicy start = ResolveInitialPolicy(o, spec, initial, !resume_state_.empty(), comm);
  initial = start.policy();
  const std::string& initial_name = start.name;
  CheckTrainingShape(o, comm, reward_ != nullptr);
  Run run(o, environment, A, comm);
  state_ = std::make_unique<State>(initial != nullptr ? *initial : SoftmaxPolicy(A, d, o.policy));
  if (initial != nullptr && o.policy.representation == Representation::kLandmark)
    WarmStartLandmark(run, *initial, initial_name);

  Summary summary;
  summary.threshold =
      !std::isnan(o.return_threshold)
          ? o.return_threshold
          : spec.reward_threshold.value_or(std::numeric_limits<double>::quiet_NaN());
  rl::ReturnTracker returns(summary.threshold);
  double eval_total = 0.0;

  // The state of a checkpoint, in one order for saving and loading.
  int k_done = 0;
  double wall_done = 0.0;
  std::vector<std::string> parts;  // saving: every collector's part (GatherCollectorParts)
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
    TransferRun(ar, run, A, d, &parts);
  };
  if (run.distributed()) {
    // Every rank resumes from the same checkpoint, or none does.
    std::int64_t flags[2] = {resume_state_.empty() ? 0 : 1, resume_state_.empty() ? 1 : 0};
    comm.AllreduceMax(flags, 2);
    if (flags[0] == 1 && flags[1] == 1)
      throw Error("training on " + std::to_string(comm.size()) +
                  " ranks: a checkpoint to resume from was given to some ranks only");
  }
  if (!resume_state_.empty()) {
    const std::string bytes = std::move(resume_state_);
    resume_state_.clear();
    base::Collectively(comm, [&] {  // a rank's own parts may fail alone
      base::StateArchive ar = base::StateArchive::ForLoading(bytes, resume_source_);
      transfer(ar);
      ar.ExpectEnd();
    });
    for (IterationCallback* cb : callbacks_) cb->OnResume(summary.iterations);
  }
  // Checkpoints gather every rank's parts: the ranks agree whether any has a sink (rank 0's, by
  // the rule that only rank 0 writes).
  bool any_sink = static_cast<bool>(checkpoint_sink_);
  if (run.distributed()) {
    std::int64_t flag = any_sink ? 1 : 0;
    comm.AllreduceMax(&flag, 1);
    any_sink = flag != 0;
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
    // The callbacks (rank 0's metrics file) may fail on one rank: agreed (Collectively).
    base::Collectively(comm, [&] {
      for (IterationCallback* cb : callbacks_) cb->OnRollout(k, b.data);
    });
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
      EvaluatePolicy(run, pi, environment, rec);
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
    base::Collectively(comm, [&] {
      for (IterationCallback* cb : callbacks_)
        if (cb->OnIteration(rec) == CallbackAction::kStop && !stop) {
          stop = true;
          summary.status = TrainingStatus::kStopped;
          summary.message = cb->StopReason();
        }
    });
    if (run.distributed()) {
      // A stop asked on any rank (its callbacks) stops every rank.
      std::int64_t any = stop ? 1 : 0;
      comm.AllreduceMax(&any, 1);
      if (any != 0 && !stop) {
        stop = true;
        summary.status = TrainingStatus::kStopped;
        summary.message = "stopped by another rank's callback";
      }
    }
    if (stop) break;
    if (any_sink && o.checkpoint_every > 0 && k % o.checkpoint_every == 0 && k < o.max_iterations) {
      k_done = k;
      wall_done = rec.wall_seconds;
      parts = GatherCollectorParts(run);  // on rank 0 (a collective)
      base::Collectively(comm, [&] {
        if (!checkpoint_sink_ || comm.rank() != 0) return;  // the parts are gathered there
        base::StateArchive ar = base::StateArchive::ForSaving();
        transfer(ar);
        checkpoint_sink_(k, ar.bytes());
      });
      parts.clear();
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
