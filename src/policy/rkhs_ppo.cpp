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

// ---- text values for Options::Set ----
std::string Quote(std::string_view key, std::string_view value) {
  return "option '" + std::string(key) + "' = '" + std::string(value) + "'";
}

template <typename Int>
Int ParseInteger(std::string_view key, std::string_view v) {
  Int x{};
  const auto [ptr, ec] = std::from_chars(v.data(), v.data() + v.size(), x);
  if (ec != std::errc() || ptr != v.data() + v.size())
    throw Error(Quote(key, v) + ": not an integer in range");
  return x;
}

double ParseReal(std::string_view key, std::string_view v) {
  const std::string s(v);
  if (s == "nan" || s == "NaN") return kNaN;
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size()) throw Error(Quote(key, v) + ": not a number");
  return x;
}

bool ParseBool(std::string_view key, std::string_view v) {
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  throw Error(Quote(key, v) + ": expected true or false");
}

std::string FormatReal(double x) {
  if (std::isnan(x)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

std::string_view NextActionName(eval::NextActionForm f) {
  return f == eval::NextActionForm::kSampled ? "sampled" : "expected";
}

// One named field: how to set it from text and how to print it.
struct Field {
  std::string key;
  std::function<void(RkhsPpo::Options&, std::string_view)> set;
  std::function<std::string(const RkhsPpo::Options&)> get;
};

const std::vector<Field>& Fields() {
  using O = RkhsPpo::Options;
  static const std::vector<Field> fields = [] {
    std::vector<Field> f;
    auto integer = [&f](std::string key, auto member) {
      f.push_back({key,
                   [key, member](O& o, std::string_view v) {
                     auto& ref = member(o);
                     ref = ParseInteger<std::remove_reference_t<decltype(ref)>>(key, v);
                   },
                   [member](const O& o) { return std::to_string(member(const_cast<O&>(o))); }});
    };
    auto real = [&f](std::string key, auto member) {
      f.push_back({key, [key, member](O& o, std::string_view v) { member(o) = ParseReal(key, v); },
                   [member](const O& o) { return FormatReal(member(const_cast<O&>(o))); }});
    };
    auto boolean = [&f](std::string key, auto member) {
      f.push_back({key, [key, member](O& o, std::string_view v) { member(o) = ParseBool(key, v); },
                   [member](const O& o) {
                     return std::string(member(const_cast<O&>(o)) ? "true" : "false");
                   }});
    };
    integer("max_iterations", [](O& o) -> int& { return o.max_iterations; });
    integer("max_env_steps", [](O& o) -> std::int64_t& { return o.max_env_steps; });
    integer("seed", [](O& o) -> std::uint64_t& { return o.seed; });
    f.push_back({"step.rule", [](O& o, std::string_view v) { o.step.rule = base::ParseEnum<StepRule>(v, "step.rule"); },
                 [](const O& o) { return std::string(base::EnumName(o.step.rule)); }});
    real("step.scale", [](O& o) -> double& { return o.step.scale; });
    real("step.power", [](O& o) -> double& { return o.step.power; });
    real("step.kl_target", [](O& o) -> double& { return o.step.kl_target; });
    real("step.max_step", [](O& o) -> double& { return o.step.max_step; });
    real("step.kl_rtol", [](O& o) -> double& { return o.step.kl_rtol; });
    f.push_back({"samples.rule",
                 [](O& o, std::string_view v) { o.samples.rule = base::ParseEnum<SampleRule>(v, "samples.rule"); },
                 [](const O& o) { return std::string(base::EnumName(o.samples.rule)); }});
    integer("samples.initial", [](O& o) -> int& { return o.samples.initial; });
    real("samples.power", [](O& o) -> double& { return o.samples.power; });
    integer("samples.max_samples", [](O& o) -> int& { return o.samples.max_samples; });
    f.push_back({"kernel",
                 [](O& o, std::string_view v) {
                   o.kernel.type = base::ParseEnum<kernels::KernelType>(v, "kernel");
                 },
                 [](const O& o) { return std::string(base::EnumName(o.kernel.type)); }});
    real("kernel.bandwidth", [](O& o) -> double& { return o.kernel.bandwidth; });
    integer("kernel.ntk_depth", [](O& o) -> int& { return o.kernel.ntk_depth; });
    real("kernel.ntk_bias", [](O& o) -> double& { return o.kernel.ntk_bias; });
    integer("kernel.wendland_smoothness",
            [](O& o) -> int& { return o.kernel.wendland_smoothness; });
    real("lambda", [](O& o) -> double& { return o.krr.lambda; });
    real("gamma", [](O& o) -> double& { return o.krr.gamma; });
    f.push_back({"next_action",
                 [](O& o, std::string_view v) {
                   o.krr.next_action = base::ParseEnum<eval::NextActionForm>(v, "next_action");
                 },
                 [](const O& o) { return std::string(NextActionName(o.krr.next_action)); }});
    f.push_back({"solver",
                 [](O& o, std::string_view v) {
                   o.krr.solver = base::ParseEnum<eval::SolverType>(v, "solver");
                 },
                 [](const O& o) { return std::string(base::EnumName(o.krr.solver)); }});
    real("solver.tolerance", [](O& o) -> double& { return o.krr.tolerance; });
    integer("solver.max_iterations", [](O& o) -> int& { return o.krr.max_iterations; });
    real("solver.eta", [](O& o) -> double& { return o.krr.eta; });
    boolean("solver.kgd_auto_eta", [](O& o) -> bool& { return o.krr.kgd_auto_eta; });
    boolean("solver.matrix_free", [](O& o) -> bool& { return o.krr.matrix_free; });
    integer("solver.landmarks", [](O& o) -> int& { return o.krr.landmarks; });
    real("solver.max_condition", [](O& o) -> double& { return o.krr.max_condition; });
    f.push_back({"standardize",
                 [](O& o, std::string_view v) { o.standardize = base::ParseEnum<Standardization>(v, "standardize"); },
                 [](const O& o) { return std::string(base::EnumName(o.standardize)); }});
    boolean("stop_on_solver_failure", [](O& o) -> bool& { return o.stop_on_solver_failure; });
    f.push_back(
        {"policy.representation",
         [](O& o, std::string_view v) { o.policy.representation = base::ParseEnum<Representation>(v, "policy.representation"); },
         [](const O& o) { return std::string(base::EnumName(o.policy.representation)); }});
    real("policy.prune_tolerance", [](O& o) -> double& { return o.policy.prune_tolerance; });
    real("policy.dictionary_ridge", [](O& o) -> double& { return o.policy.dictionary_ridge; });
    integer("policy.dictionary_size", [](O& o) -> int& { return o.dictionary_size; });
    boolean("continue_episodes", [](O& o) -> bool& { return o.continue_episodes; });
    integer("eval.every", [](O& o) -> int& { return o.eval_every; });
    integer("eval.episodes", [](O& o) -> int& { return o.eval_episodes; });
    boolean("eval.greedy", [](O& o) -> bool& { return o.eval_greedy; });
    integer("eval.max_episode_steps", [](O& o) -> int& { return o.eval_max_episode_steps; });
    real("return_threshold", [](O& o) -> double& { return o.return_threshold; });
    return f;
  }();
  return fields;
}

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

bool RkhsPpo::Options::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  std::string inner;
  if (max_iterations < 1)
    return fail(FieldValue("max_iterations", max_iterations) + ": must be >= 1");
  if (max_env_steps < 0)
    return fail(FieldValue("max_env_steps", max_env_steps) + ": must be >= 0 (0 = no limit)");
  if (!step.IsValid(&inner)) return fail(inner);
  if (!samples.IsValid(&inner)) return fail(inner);
  if (!kernel.IsValid(&inner)) return fail("kernel." + inner);
  if (!krr.IsValid(&inner)) return fail(inner);
  if (!policy.IsValid(&inner)) return fail(inner);
  if (dictionary_size < 1)
    return fail(FieldValue("policy.dictionary_size", dictionary_size) + ": must be >= 1");
  if (eval_every < 0)
    return fail(FieldValue("eval.every", eval_every) + ": must be >= 0 (0 = never)");
  if (eval_episodes < 1) return fail(FieldValue("eval.episodes", eval_episodes) + ": must be >= 1");
  if (eval_max_episode_steps < 1)
    return fail(FieldValue("eval.max_episode_steps", eval_max_episode_steps) + ": must be >= 1");
  if (std::isinf(return_threshold))
    return fail(FieldValue("return_threshold", return_threshold) + ": must be finite or nan");
  return true;
}

void RkhsPpo::Options::Set(std::string_view key, std::string_view value) {
  for (const Field& f : Fields())
    if (f.key == key) {
      f.set(*this, value);
      return;
    }
  std::string known;
  for (const Field& f : Fields()) known += (known.empty() ? "" : ", ") + f.key;
  throw Error("unknown option '" + std::string(key) + "' (known: " + known + ")");
}

std::vector<std::string> RkhsPpo::Options::Keys() {
  std::vector<std::string> keys;
  for (const Field& f : Fields()) keys.push_back(f.key);
  return keys;
}

std::vector<std::pair<std::string, std::string>> RkhsPpo::Options::ToKeyValues() const {
  std::vector<std::pair<std::string, std::string>> kv;
  for (const Field& f : Fields()) kv.emplace_back(f.key, f.get(*this));
  return kv;
}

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
