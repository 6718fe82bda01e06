// Episodic REPS / MORE on an objective; see the header.
#include "rkhs/search/episodic_search.hpp"

#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <numbers>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::search {

Eigen::MatrixXd StandardNormals(int d, int n, std::mt19937_64& rng) {
  Eigen::MatrixXd out(d, n);
  double* p = out.data();
  const Eigen::Index total = out.size();
  for (Eigen::Index i = 0; i < total; i += 2) {
    const double u1 = 1.0 - base::Uniform01(rng);  // (0, 1]
    const double u2 = base::Uniform01(rng);
    const double r = std::sqrt(-2.0 * std::log(u1));
    p[i] = r * std::cos(2.0 * std::numbers::pi * u2);
    if (i + 1 < total) p[i + 1] = r * std::sin(2.0 * std::numbers::pi * u2);
  }
  return out;
}

// ---- objectives ------------------------------------------------------------------------------

RotatedQuadratic::RotatedQuadratic(int dim, double condition, std::uint64_t seed) {
  if (dim < 1) throw Error("dim = " + std::to_string(dim) + ": must be >= 1");
  if (!(condition >= 1.0) || !std::isfinite(condition))
    throw Error("condition = " + std::to_string(condition) + ": must be finite and >= 1");
  auto rng = base::MakeGenerator(seed);
  const Eigen::MatrixXd g = StandardNormals(dim, dim, rng);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(g);
  Eigen::MatrixXd q = qr.householderQ();
  Eigen::VectorXd diag(dim);
  for (int i = 0; i < dim; ++i)
    diag(i) = dim == 1 ? 1.0 : std::pow(condition, static_cast<double>(i) / (dim - 1));
  hessian_ = q * diag.asDiagonal() * q.transpose();
  hessian_ = 0.5 * (hessian_ + hessian_.transpose());
  optimum_ = Eigen::VectorXd::Ones(dim);
}

double RotatedQuadratic::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t) {
  const Eigen::VectorXd e = theta - optimum_;
  return -0.5 * e.dot(hessian_ * e);
}

Rosenbrock::Rosenbrock(int dim) : dim_(dim) {
  if (dim < 2) throw Error("dim = " + std::to_string(dim) + ": Rosenbrock needs >= 2");
}

double Rosenbrock::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x, std::uint64_t) {
  double f = 0.0;
  for (int i = 0; i + 1 < dim_; ++i)
    f += 100.0 * std::pow(x(i + 1) - x(i) * x(i), 2) + std::pow(1.0 - x(i), 2);
  return -f;
}

namespace {

// One episode from Reset(reset_seed) with the actions act(obs): its undiscounted return; counts
// the steps into *env_steps when `count`. The loop of both linear-policy objectives.
template <class Env, class Act>
double RunEpisode(Env& env, Act act, std::uint64_t reset_seed, bool count,
                  std::int64_t* env_steps) {
  Eigen::VectorXd obs = env.Reset(reset_seed);
  double total = 0.0;
  for (;;) {
    const rl::StepOutcome o = env.StepInto(act(obs), obs);
    total += o.reward;
    if (count) ++*env_steps;
    if (o.terminated || o.truncated) break;
  }
  return total;
}

}  // namespace

LinearPolicyObjective::LinearPolicyObjective(const std::string& who, const std::string& env_name,
                                             int obs_dim, bool has_actions,
                                             const char* actions_needed, int max_episode_steps,
                                             int dim, int episodes, int report_episodes,
                                             std::uint64_t seed)
    : obs_dim_(obs_dim),
      dim_(dim),
      episodes_(episodes),
      report_episodes_(report_episodes),
      seed_(seed) {
  if (obs_dim < 1 || !has_actions)
    throw Error(who + ": environment '" + env_name + "' needs observations and " + actions_needed);
  if (max_episode_steps <= 0)
    throw Error(who + ": environment '" + env_name +
                "' has no time limit (episodes could run forever)");
  if (episodes < 1) throw Error("episodes = " + std::to_string(episodes) + ": must be >= 1");
  if (report_episodes < 1)
    throw Error("report_episodes = " + std::to_string(report_episodes) + ": must be >= 1");
}

double LinearPolicyObjective::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta,
                                       std::uint64_t evaluation) {
  double sum = 0.0;
  for (int j = 0; j < episodes_; ++j)
    sum += Episode(theta,
                   base::StreamSeed(seed_, base::Stream::kEpisodes,
                                    evaluation * static_cast<std::uint64_t>(episodes_) + j),
                   true);
  return sum / episodes_;
}

double LinearPolicyObjective::Report(const Eigen::Ref<const Eigen::VectorXd>& theta) {
  double sum = 0.0;
  for (int j = 0; j < report_episodes_; ++j)
    sum += Episode(theta, base::StreamSeed(seed_, base::Stream::kEvalEpisodes, j), false);
  return sum / report_episodes_;
}

namespace {
int LinearPolicyRows(int actions) { return actions == 2 ? 1 : actions; }
}  // namespace

LinearPolicyReturn::LinearPolicyReturn(const rl::Environment& env, int episodes,
                                       int report_episodes, std::uint64_t seed)
    : LinearPolicyObjective("LinearPolicyReturn", env.spec().name, env.spec().obs_dim,
                            env.spec().num_actions >= 2, ">= 2 actions",
                            env.spec().max_episode_steps,
                            LinearPolicyRows(env.spec().num_actions) * (env.spec().obs_dim + 1),
                            episodes, report_episodes, seed),
      env_(env.Clone()),
      actions_(env.spec().num_actions),
      rows_(LinearPolicyRows(actions_)) {}

int LinearPolicyReturn::Act(const Eigen::Ref<const Eigen::VectorXd>& theta,
                            const Eigen::Ref<const Eigen::VectorXd>& obs) const {
  const int cols = obs_dim_ + 1;
  if (rows_ == 1) {
    const double v = theta.head(obs_dim_).dot(obs) + theta(obs_dim_);
    return v > 0.0 ? 1 : 0;
  }
  int best = 0;
  double best_v = -std::numeric_limits<double>::infinity();
  for (int a = 0; a < actions_; ++a) {
    const double v = theta.segment(a * cols, obs_dim_).dot(obs) + theta(a * cols + obs_dim_);
    if (v > best_v) {
      best_v = v;
      best = a;
    }
  }
  return best;
}

double LinearPolicyReturn::Episode(const Eigen::Ref<const Eigen::VectorXd>& theta,
                                   std::uint64_t reset_seed, bool count) {
  return RunEpisode(
      *env_, [&](const Eigen::VectorXd& obs) { return Act(theta, obs); }, reset_seed, count,
      &env_steps_);
}

LinearFeedbackReturn::LinearFeedbackReturn(const rl::ContinuousEnvironment& env, int episodes,
                                           int report_episodes, std::uint64_t seed)
    : LinearPolicyObjective("LinearFeedbackReturn", env.spec().name, env.spec().obs_dim,
                            env.spec().action_dim >= 1, "actions", env.spec().max_episode_steps,
                            env.spec().action_dim * (env.spec().obs_dim + 1), episodes,
                            report_episodes, seed),
      env_(env.Clone()),
      action_dim_(env.spec().action_dim) {}

Eigen::VectorXd LinearFeedbackReturn::Act(const Eigen::Ref<const Eigen::VectorXd>& theta,
                                          const Eigen::Ref<const Eigen::VectorXd>& obs) const {
  const int cols = obs_dim_ + 1;
  Eigen::VectorXd u(action_dim_);
  for (int a = 0; a < action_dim_; ++a)
    u(a) = theta.segment(a * cols, obs_dim_).dot(obs) + theta(a * cols + obs_dim_);
  return u;
}

double LinearFeedbackReturn::Episode(const Eigen::Ref<const Eigen::VectorXd>& theta,
                                     std::uint64_t reset_seed, bool count) {
  return RunEpisode(
      *env_, [&](const Eigen::VectorXd& obs) { return Act(theta, obs); }, reset_seed, count,
      &env_steps_);
}

// ---- options ---------------------------------------------------------------------------------

const base::OptionSchema<EpisodicSearchOptions>& EpisodicSearchOptions::Schema() {
  using O = EpisodicSearchOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("algorithm", &O::algorithm, "the update of the search distribution")
          .Add("samples_per_iteration", &O::samples_per_iteration,
               "parameter samples (objective evaluations) per iteration",
               base::InRange(2, 1'000'000))
          .Add("max_iterations", &O::max_iterations, "iteration budget",
               base::InRange(1, 10'000'000))
          .Add("epsilon", &O::epsilon, "KL bound per iteration", base::FiniteAbove(0.0))
          .Add("entropy_loss", &O::entropy_loss,
               "MORE: bound on the entropy decrease per iteration (<= 0: unconstrained)",
               base::Finite())
          .Add("ridge", &O::ridge, "MORE: ridge penalty of the quadratic regression",
               base::FiniteAtLeast(0.0))
          .Add("reuse_iterations", &O::reuse_iterations,
               "MORE: also regress on the previous this many iterations' samples",
               base::InRange(0, 1000))
          .Add("min_variance", &O::min_variance, "REPS: added to the refit covariance's diagonal",
               base::FiniteAtLeast(0.0))
          .Add("initial_std", &O::initial_std, "initial standard deviation (isotropic)",
               base::FiniteAbove(0.0))
          .Add("initial_mean", &O::initial_mean, "initial mean (every coordinate)", base::Finite())
          .Add("target_distance", &O::target_distance,
               "stop at |mu - optimum| <= this (objectives with a known optimum; 0: never)",
               base::FiniteAtLeast(0.0))
          .Add("target_return", &O::target_return, "stop at R(mu) >= this (nan: never)",
               base::FiniteOrNan())
          .Add("stop_at_target", &O::stop_at_target,
               "stop when a target is met (false: record the first time and run on)")
          .Add("min_trace", &O::min_trace, "stop when trace(Sigma) <= this (0: never)",
               base::FiniteAtLeast(0.0))
          .Add("seed", &O::seed, "seed of the sample stream");
  return schema;
}

bool EpisodicSearchOptions::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

// ---- the loop --------------------------------------------------------------------------------

const base::ColumnTable<EpisodicSearchIteration>& EpisodicSearchMetricsTable() {
  using R = EpisodicSearchIteration;
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<R> table =
      base::ColumnTable<R>(
          rl::TrainingColumns<R>([](const R& r) { return r.eta; }, [](const R& r) { return r.kl; }))
          .Append({
              Integer<R>("episodes", [](const R& r) { return static_cast<double>(r.evaluations); }),
              Integer<R>("evaluations",
                         [](const R& r) { return static_cast<double>(r.evaluations); }),
              Real<R>("distance", [](const R& r) { return r.distance; }),
              Real<R>("best_sample_return", [](const R& r) { return r.best_sample_return; }),
              Real<R>("dual_kl", [](const R& r) { return r.dual_kl; }),
              Real<R>("entropy", [](const R& r) { return r.entropy; }),
              Real<R>("entropy_loss", [](const R& r) { return r.entropy_loss; }),
              Real<R>("eta", [](const R& r) { return r.eta; }),
              Real<R>("omega", [](const R& r) { return r.omega; }),
              Integer<R>("dual_evaluations", [](const R& r) { return r.dual_evaluations; }),
              Real<R>("model_r2", [](const R& r) { return r.model_r2; }),
              Real<R>("std_max", [](const R& r) { return r.std_max; }),
          });
  return table;
}

namespace {

// What a MORE or a REPS step records alike: the KL reached, the dual's KL (`dual_kl`: MORE's
// dual KL, REPS's weights' KL), the entropy loss, the dual's eta and its evaluations.
template <class Step>
void RecordStep(const Step& step, double dual_kl, EpisodicSearchIteration& rec) {
  rec.kl = step.kl;
  rec.dual_kl = dual_kl;
  rec.entropy_loss = step.entropy_loss;
  rec.eta = step.dual.eta;
  rec.dual_evaluations = step.dual.evaluations;
}

}  // namespace

EpisodicSearchSummary RunEpisodicSearch(
    EpisodicObjective& objective, const EpisodicSearchOptions& options,
    const std::vector<rl::Callback<EpisodicSearchIteration>*>& callbacks) {
  std::string why;
  if (!options.IsValid(&why)) throw Error(why);
  const int d = objective.dim();
  if (d < 1) throw Error("objective dimension " + std::to_string(d) + ": must be >= 1");
  const auto start = std::chrono::steady_clock::now();
  const std::optional<Eigen::VectorXd> optimum = objective.optimum();
  EpisodicSearchSummary out;
  Gaussian pi{Eigen::VectorXd::Constant(d, options.initial_mean),
              Eigen::MatrixXd::Identity(d, d) * options.initial_std * options.initial_std};
  std::int64_t evaluations = 0;
  std::deque<std::pair<Eigen::MatrixXd, Eigen::VectorXd>> pool;  // MORE's previous samples
  const int n = options.samples_per_iteration;
  const bool more = options.algorithm == SearchAlgorithm::kMore;
  const double beta =
      options.entropy_loss > 0.0 ? options.entropy_loss : std::numeric_limits<double>::infinity();
  for (int k = 1; k <= options.max_iterations; ++k) {
    auto rng = base::MakeGenerator(base::StreamSeed(options.seed, base::Stream::kSearchSamples, k));
    Eigen::LLT<Eigen::MatrixXd> llt(pi.covariance);
    if (llt.info() != Eigen::Success) {
      out.status = rl::TrainingStatus::kFailed;
      out.message = "iteration " + std::to_string(k) + ": covariance lost positive definiteness";
      break;
    }
    const Eigen::MatrixXd samples =
        (Eigen::MatrixXd(llt.matrixL()) * StandardNormals(d, n, rng)).colwise() + pi.mean;
    Eigen::VectorXd returns(n);
    for (int i = 0; i < n; ++i) returns(i) = objective.Evaluate(samples.col(i), evaluations++);
    if (!returns.allFinite()) {
      out.status = rl::TrainingStatus::kFailed;
      out.message = "iteration " + std::to_string(k) + ": a non-finite return";
      break;
    }
    EpisodicSearchIteration rec;
    rec.iteration = k;
    rec.mean_sample_return = returns.mean();
    rec.best_sample_return = returns.maxCoeff();
    Gaussian next;
    try {
      if (more) {
        Eigen::MatrixXd all = samples;
        Eigen::VectorXd all_r = returns;
        if (!pool.empty()) {
          Eigen::Index cols = samples.cols();
          for (const auto& [s, r] : pool) cols += s.cols();
          all.resize(d, cols);
          all_r.resize(cols);
          all.leftCols(n) = samples;
          all_r.head(n) = returns;
          Eigen::Index at = n;
          for (const auto& [s, r] : pool) {
            all.middleCols(at, s.cols()) = s;
            all_r.segment(at, r.size()) = r;
            at += s.cols();
          }
        }
        const MoreStep step = MoreUpdate(pi, all, all_r, options.epsilon, beta, options.ridge);
        next = step.next;
        RecordStep(step, step.dual.kl, rec);
        rec.omega = step.dual.omega;
        rec.model_r2 = step.model_r2;
        if (options.reuse_iterations > 0) {
          pool.emplace_front(samples, returns);
          while (static_cast<int>(pool.size()) > options.reuse_iterations) pool.pop_back();
        }
      } else {
        const RepsStep step =
            RepsUpdate(pi, samples, returns, options.epsilon, options.min_variance);
        if (step.collapsed) {
          out.status = rl::TrainingStatus::kStopped;
          out.message = "iteration " + std::to_string(k) +
                        ": REPS's refit covariance is singular (the search distribution collapsed)";
          break;
        }
        next = step.next;
        RecordStep(step, step.dual.weights_kl, rec);
      }
    } catch (const Error& e) {
      out.status = rl::TrainingStatus::kFailed;
      out.message = "iteration " + std::to_string(k) + ": " + e.what();
      break;
    }
    pi = next;
    rec.entropy = Entropy(pi);
    rec.mean_objective = objective.Report(pi.mean);
    rec.evaluations = evaluations;
    rec.env_steps = objective.env_steps();
    rec.mean_return = rec.mean_sample_return;
    rec.eval_return = rec.mean_objective;
    if (optimum) rec.distance = (pi.mean - *optimum).norm();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(pi.covariance, Eigen::EigenvaluesOnly);
    rec.std_max = std::sqrt(std::max(0.0, es.eigenvalues().maxCoeff()));
    rec.wall_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    out.iterations.push_back(rec);
    const bool reached_distance =
        optimum && options.target_distance > 0.0 && rec.distance <= options.target_distance;
    const bool reached_return =
        std::isfinite(options.target_return) && rec.mean_objective >= options.target_return;
    if ((reached_distance || reached_return) && !out.iterations_to_target) {
      out.iterations_to_target = k;
      out.evaluations_to_target = evaluations;
    }
    bool stop = false;
    for (auto* c : callbacks)
      if (c->OnIteration(rec) == rl::CallbackAction::kStop) {
        stop = true;
        out.status = rl::TrainingStatus::kStopped;
        out.message = c->StopReason();
      }
    if (options.stop_at_target && (reached_distance || reached_return)) {
      out.status = rl::TrainingStatus::kStopped;
      out.message = reached_distance ? "reached the target distance to the optimum"
                                     : "reached the target return";
      break;
    }
    if (options.min_trace > 0.0 && pi.covariance.trace() <= options.min_trace) {
      out.status = rl::TrainingStatus::kStopped;
      out.message = "the search distribution collapsed (trace(Sigma) <= min_trace)";
      break;
    }
    if (stop) break;
  }
  out.final = pi;
  out.final_objective =
      out.iterations.empty() ? objective.Report(pi.mean) : out.iterations.back().mean_objective;
  if (optimum) out.final_distance = (pi.mean - *optimum).norm();
  out.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace rkhs::search
