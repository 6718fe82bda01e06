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
#include "rkhs/rl/evaluation.hpp"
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

// ---- Summary ----
std::string Summary::BriefReport() const {
  std::ostringstream os;
  os << "RKHS-PPO " << base::EnumName(status) << ": " << iterations.size() << " iterations, "
     << env_steps << " env steps, " << FormatReal(wall_seconds) << " s (eval "
     << FormatReal(eval_seconds) << " s), final mean return " << FormatReal(final_mean_return);
  if (!std::isnan(threshold)) {
    os << ", threshold " << FormatReal(threshold) << " reached at ";
    if (steps_to_threshold)
      os << *steps_to_threshold << " steps (iteration " << *iteration_to_threshold << ")";
    else
      os << "never";
    if (stays_solved_from_iteration)
      os << ", stays solved from iteration " << *stays_solved_from_iteration << " ("
         << *steps_stays_solved << " steps)";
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
          .Nest("kernel", &O::kernel, kernels::KernelParams::Schema())
          .Nest("krr", &O::krr, eval::FixedPointKrr::Options::Schema(), {"standardize", "seed"})
          .Add("training.standardize", &O::standardize,
               "state standardization of Q_hat (first-batch: fitted once, then frozen)")
          .Add("training.stop_on_solver_failure", &O::stop_on_solver_failure,
               "a Q solve that fails ends training (true) or is skipped with Delta_k = 0")
          .Nest("policy", &O::policy, SoftmaxPolicy::Options::Schema())
          .Add("policy.dictionary_size", &O::dictionary_size,
               "dictionary: states drawn from the first batch", base::InRange(1, 100'000))
          .Add("training.continue_episodes", &O::continue_episodes,
               "episodes continue across iterations (false: each iteration starts afresh)")
          .Add("eval.every", &O::eval_every, "evaluate every this many iterations; 0 = never",
               base::InRange(0, 10'000'000))
          .Add("eval.episodes", &O::eval_episodes, "episodes per evaluation (common seeds)",
               base::InRange(1, 1'000'000))
          .Add("eval.greedy", &O::eval_greedy, "evaluate argmax_a f(s, a) instead of sampling")
          .Add("eval.max_episode_steps", &O::eval_max_episode_steps,
               "cut evaluation episodes of environments without a time limit",
               base::InRange(1, 100'000'000))
          .Add("training.return_threshold", &O::return_threshold,
               "return threshold of steps_to_threshold; nan = the environment's",
               base::Rule<double>(
                   [](const double& v) {
                     return std::isinf(v) ? std::string("must be finite or nan") : std::string();
                   },
                   "finite or nan"));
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

Summary RkhsPpo::Train(const rl::Environment& environment) {
  const Options& o = options_;
  const auto t0 = Clock::now();
  const rl::EnvSpec& spec = environment.spec();
  const int A = spec.num_actions;
  const int d = spec.obs_dim;
  if (A < 1 || d < 1)
    throw Error("environment '" + spec.name + "': num_actions = " + std::to_string(A) +
                ", obs_dim = " + std::to_string(d) + " (both must be >= 1)");

  const kernels::StateActionKernel kernel(kernels::Kernel(o.kernel), A);
  state_ = std::make_unique<State>(SoftmaxPolicy(A, d, o.policy));
  SoftmaxPolicy& pi = state_->policy;
  rl::RolloutCollector::Options ro;
  ro.seed = o.seed;
  ro.continue_episodes = o.continue_episodes;
  ro.record_logits = true;  // f_k at the batch states: the step and the KL reuse them
  rl::RolloutCollector collector(environment.Clone(), ro);

  eval::FixedPointKrr::Options ko = o.krr;
  ko.standardize = o.standardize == Standardization::kPerBatch;
  ko.seed = StreamSeed(o.seed, Stream::kKrrSeed, 0);
  eval::FixedPointKrr krr(ko);
  const StepSchedule step_schedule(o.step);
  const SampleSchedule sample_schedule(o.samples);
  std::optional<kernels::Standardizer> frozen;

  Summary summary;
  summary.threshold =
      !std::isnan(o.return_threshold) ? o.return_threshold : spec.reward_threshold.value_or(kNaN);
  rl::ReturnTracker returns(summary.threshold);
  double eval_total = 0.0;

  for (int k = 1; k <= o.max_iterations; ++k) {
    int n = sample_schedule.Size(k);
    if (o.max_env_steps > 0)
      n = static_cast<int>(std::min<std::int64_t>(n, o.max_env_steps - summary.env_steps));
    if (n <= 0) break;
    IterationSummary rec;
    rec.iteration = k;
    rec.samples = n;

    // ---- roll out pi_k ----
    const auto t_roll = Clock::now();
    rl::Rollout b = collector.Collect(n, pi);
    const base::Transitions& data = b.data;
    summary.env_steps += n;
    rec.env_steps = summary.env_steps;
    rec.rollout_seconds = SecondsSince(t_roll);
    rec.episodes_finished = static_cast<int>(b.episode_returns.size());
    rec.mean_return = returns.AddIteration(k, rec.env_steps, b.episode_returns);
    rec.mean_reward = data.rewards.mean();
    rec.policy_entropy = MeanEntropy(b.logits);
    rec.action_counts = b.action_counts;

    for (IterationCallback* cb : callbacks_) cb->OnRollout(k, data);

    // ---- fit Q_hat_k ----
    const auto t_fit = Clock::now();
    base::Transitions fit_data = data;
    if (reward_) {
      reward_(k, fit_data);
      if (fit_data.rewards.size() != data.rewards.size() || !fit_data.rewards.allFinite())
        throw Error("iteration " + std::to_string(k) +
                    ": the reward function returned a reward vector of size " +
                    std::to_string(fit_data.rewards.size()) + " (expected " +
                    std::to_string(data.rewards.size()) + ", all finite)");
    }
    if (o.standardize == Standardization::kFirstBatch) {
      if (!frozen) frozen = kernels::Standardizer::Fit(data.states);
      fit_data.states = frozen->Apply(data.states);
      fit_data.next_states = frozen->Apply(data.next_states);
    }
    eval::SolveReport rep;
    std::string failure;
    try {
      rep = krr.Fit(fit_data, kernel);
    } catch (const Error& e) {
      failure = "iteration " + std::to_string(k) + ": Q fit: " + e.what();
    }
    rec.q_seconds = SecondsSince(t_fit);
    rec.q_solver_iterations = rep.iterations;
    rec.q_relative_residual = rep.relative_residual;
    rec.q_solver_converged = failure.empty() && rep.converged;
    if (failure.empty() && !rep.converged)
      failure = "iteration " + std::to_string(k) + ": Q solve failed: " + rep.message;

    // ---- step ----
    double step = 0.0;
    if (rec.q_solver_converged) {
      kernels::KernelExpansion q = krr.expansion();
      if (frozen) q.standardizer = *frozen;
      const Eigen::MatrixXd q_states = EvaluateExpansion(q, data.states);
      if (!q_states.allFinite()) {
        rec.q_solver_converged = false;
        failure = "iteration " + std::to_string(k) + ": Q_hat is not finite on the batch";
      } else {
        const StepDecision dec = step_schedule.Decide(k, b.logits, q_states);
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
          pi.SetDictionary(kernel, dstd, data.states(idx, Eigen::all));
        }
        // The centres of Q_hat are the batch's pairs in order (every solver but nystrom): f_k and
        // Q_hat at them are then the rollout's logits and q_states, and the step reuses them.
        StepHints hints;
        if (q.size() == n && (q.center_actions.array() == data.actions.array()).all() &&
            q.centers == (frozen ? fit_data.states : q.standardizer.Apply(data.states))) {
          hints.f_at_centers = &b.logits;
          hints.q_at_centers = &q_states;
        }
        const PolicyStepReport pr = pi.AddStep(q, step, hints);
        rec.compression_sup_error = pr.sup_error;
      }
    }
    rec.step_size = step;
    rec.policy_rkhs_norm = pi.RkhsNorm();
    rec.policy_rkhs_norm_bound = pi.RkhsNormBound();
    rec.num_centers = pi.num_centers();

    const bool failed = !rec.q_solver_converged && o.stop_on_solver_failure;
    const bool last = k == o.max_iterations ||
                      (o.max_env_steps > 0 && summary.env_steps >= o.max_env_steps) || failed;
    // ---- evaluate pi_{k+1} ----
    if (o.eval_every > 0 && !failed && (k % o.eval_every == 0 || last)) {
      const auto t_eval = Clock::now();
      rec.eval_return = Evaluate(pi, environment, o.eval_episodes, o.seed, o.eval_greedy,
                                 o.eval_max_episode_steps);
      rec.eval_seconds = SecondsSince(t_eval);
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
  }

  summary.iteration_to_threshold = returns.iteration_to_threshold();
  summary.steps_to_threshold = returns.steps_to_threshold();
  summary.stays_solved_from_iteration = returns.stays_solved_from_iteration();
  summary.steps_stays_solved = returns.steps_stays_solved();
  summary.final_mean_return = returns.final_mean_return();
  summary.episodes_finished = returns.episodes_finished();
  summary.eval_seconds = eval_total;
  summary.wall_seconds = SecondsSince(t0);
  return summary;
}

}  // namespace rkhs::policy
