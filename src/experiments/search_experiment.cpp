// The reps, more, improvement-bounds and implicit-trust-vi experiment kinds (see the header).
#include "rkhs/experiments/search_experiment.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "config_fields.hpp"
#include "env_config.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/search/implicit_trust_vi.hpp"
#include "rkhs/search/improvement_bounds.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

// ---- schemas ---------------------------------------------------------------------------------

const base::OptionSchema<SearchRunOptions>& SearchRunOptions::Schema() {
  using O = SearchRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of the samples and the episodes")
          .Add("objective.name", &O::objective,
               "the objective: a rotated ill-conditioned quadratic, Rosenbrock, or a linear "
               "policy's return on [env]")
          .Add("objective.dim", &O::dim, "dimension of quadratic / rosenbrock",
               base::InRange(2, 1000))
          .Add("objective.condition", &O::condition, "quadratic: condition number of the Hessian",
               base::FiniteAtLeast(1.0))
          .Add("objective.rotation_seed", &O::rotation_seed,
               "quadratic: seed of the random rotation (the problem, fixed across run seeds)")
          .Add("objective.episodes", &O::episodes, "env: episodes averaged per evaluation",
               base::InRange(1, 10000))
          .Add("objective.report_episodes", &O::report_episodes,
               "env: evaluation episodes of the mean policy per iteration", base::InRange(1, 10000))
          .Nest("search", &O::search, search::EpisodicSearchOptions::Schema(),
                {"algorithm", "seed"});
  return schema;
}
bool SearchRunOptions::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);  // the nested search schema carries its rules
}

const base::OptionSchema<BoundsRunOptions>& BoundsRunOptions::Schema() {
  using O = BoundsRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of the random policy pairs")
          .Nest("mdp", &O::mdp, tabular::GarnetOptions::Schema())
          .Add("pairs.count", &O::pairs, "random policy pairs", base::InRange(1, 1'000'000))
          .Add("pairs.min_step", &O::min_step, "smallest logit step between a pair",
               base::FiniteAbove(0.0))
          .Add("pairs.max_step", &O::max_step, "largest logit step between a pair",
               base::FiniteAbove(0.0));
  return schema;
}
bool BoundsRunOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;  // the nested [mdp] rules included
  if (max_step < min_step) {
    if (why) *why = "pairs.max_step: must be >= pairs.min_step";
    return false;
  }
  return true;
}

const base::OptionSchema<ImplicitViRunOptions>& ImplicitViRunOptions::Schema() {
  using O = ImplicitViRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of the offline data and of Q_0, pi_0")
          .Nest("mdp", &O::mdp, tabular::GarnetOptions::Schema())
          .Add("vi.alpha", &O::alpha, "behaviour-regularization weight alpha",
               base::FiniteAbove(0.0))
          .Add("vi.tau", &O::tau, "trust-region share tau", base::InRange(0.0, 0.999999))
          .Add("vi.iterations", &O::iterations, "VI iterations", base::InRange(1, 1'000'000))
          .Add("data.behaviour_epsilon", &O::behaviour_epsilon,
               "behaviour policy (1 - eps) optimal + eps uniform", base::InRange(1e-9, 1.0))
          .Add("data.transitions", &O::transitions,
               "offline transitions (0: the true MDP and the true behaviour policy)",
               base::InRange(0, 100'000'000))
          .Add("data.smoothing", &O::smoothing, "additive smoothing of the estimated pi_beta",
               base::FiniteAbove(0.0))
          .Add("data.unseen_reward", &O::unseen_reward,
               "reward of an unvisited (s, a) (which loops on s)", base::Finite());
  return schema;
}
bool ImplicitViRunOptions::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);  // the nested [mdp] rules included
}

namespace {

std::string G17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

nlohmann::json Finite(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

template <typename O>
struct Resolved {
  std::string experiment;
  std::string env_name;
  envs::EnvOptions env;
  O options;
  toml::table toml;
};

// A config of kind `kind` into options O: [experiment], [env] when `env_allowed`, O's schema.
template <typename O>
Resolved<O> ResolveConfig(const toml::table& cfg, const std::string& kind, bool env_allowed) {
  Resolved<O> run;
  const auto& schema = O::Schema();
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  config::Flatten(cfg, "", leaves);
  for (const auto& [path, node] : leaves) {
    if (config::ReadExperimentLeaf(path, *node, kind, run.experiment)) continue;
    if (env_allowed && env_config::ReadEnvLeaf(path, *node, run.env_name, run.env)) continue;
    config::SetConfigField(schema, run.options, path, *node);
  }
  config::CheckExperimentName(run.experiment);
  std::string why;
  if (!run.options.IsValid(&why)) {
    throw Error("config: " + config::QuoteConfigKey(schema.Keys(), why));
  }
  run.toml.insert("experiment", toml::table{{"kind", kind}, {"name", run.experiment}});
  for (const auto& [key, text] : schema.Values(run.options))
    config::InsertTyped(run.toml, key, text);
  return run;
}

// Every key at its default with its description, as TOML text.
template <typename O>
std::string DefaultsToml(const std::string& kind, const std::string& header,
                         const std::string& extra_table) {
  std::ostringstream os;
  os << header << "\n[experiment]\n# the experiment kind\nkind = \"" << kind
     << "\"\n# results/<name>/ holds the runs\nname = \"my_experiment\"\n";
  std::string section = "experiment";
  for (const base::FieldInfo& f : O::Schema().Fields()) {
    const auto dot = f.key.rfind('.');
    const std::string s = f.key.substr(0, dot);
    if (s != section) {
      os << "\n[" << s << "]\n";
      section = s;
    }
    toml::table one;
    config::InsertTyped(one, f.key.substr(dot + 1), f.default_text);
    os << "# " << f.description;
    if (!f.choices.empty()) os << " (" << base::JoinAlternatives(f.choices) << ")";
    if (!f.bounds.empty()) os << "; accepted: " << f.bounds;
    os << "\n" << FormatToml(one);
  }
  os << extra_table;
  return os.str();
}

std::ofstream OpenCsv(const fs::path& path, const std::string& header) {
  std::ofstream out(path);
  if (!out) throw Error("cannot write " + path.string());
  out << header << "\n";
  return out;
}

// ---- reps / more -----------------------------------------------------------------------------

class SearchMetrics final : public rl::Callback<search::EpisodicSearchIteration> {
 public:
  explicit SearchMetrics(const fs::path& path)
      : path_(path),
        out_(OpenCsv(path,
                     "iteration,env_steps,wall_seconds,step_size,mean_return,eval_return,kl,"
                     "policy_rkhs_norm,q_solver_iterations,q_relative_residual,episodes,"
                     "evaluations,distance,best_sample_return,dual_kl,entropy,entropy_loss,eta,"
                     "omega,dual_evaluations,model_r2,std_max")) {}
  rl::CallbackAction OnIteration(const search::EpisodicSearchIteration& r) override {
    out_ << r.iteration << "," << r.env_steps << "," << G17(r.wall_seconds) << "," << G17(r.eta)
         << "," << G17(r.mean_return) << "," << G17(r.eval_return) << "," << G17(r.kl)
         << ",nan,nan,nan," << r.evaluations << "," << r.evaluations << "," << G17(r.distance)
         << "," << G17(r.best_sample_return) << "," << G17(r.dual_kl) << "," << G17(r.entropy)
         << "," << G17(r.entropy_loss) << "," << G17(r.eta) << "," << G17(r.omega) << ","
         << r.dual_evaluations << "," << G17(r.model_r2) << "," << G17(r.std_max) << "\n";
    if (!out_) throw Error("cannot write " + path_.string());
    return rl::CallbackAction::kContinue;
  }

 private:
  fs::path path_;
  std::ofstream out_;
};

Resolved<SearchRunOptions> ResolveSearch(const toml::table& cfg, search::SearchAlgorithm algo) {
  const std::string kind(base::EnumName(algo));
  Resolved<SearchRunOptions> run = ResolveConfig<SearchRunOptions>(cfg, kind, true);
  run.options.search.algorithm = algo;
  run.options.search.seed = run.options.seed;
  if (run.options.objective == SearchObjective::kEnv) {
    env_config::CheckEnv(run.env_name, run.env);
    run.toml.insert("env", env_config::ResolvedEnvTable(run.env_name, run.env));
  } else if (!run.env_name.empty()) {
    throw Error("config: [env] name = '" + run.env_name +
                "' is only read with objective.name = \"env\"");
  }
  if (run.options.objective == SearchObjective::kRosenbrock && run.options.dim < 2)
    throw Error("config key 'objective.dim': rosenbrock needs >= 2");
  return run;
}

nlohmann::json ExecuteSearch(const toml::table& cfg, const fs::path& run_dir,
                             search::SearchAlgorithm algo) {
  const auto run = ResolveSearch(cfg, algo);
  const SearchRunOptions& o = run.options;
  std::unique_ptr<rl::Environment> env;
  std::unique_ptr<search::EpisodicObjective> objective;
  switch (o.objective) {
    case SearchObjective::kQuadratic:
      objective = std::make_unique<search::RotatedQuadratic>(o.dim, o.condition, o.rotation_seed);
      break;
    case SearchObjective::kRosenbrock:
      objective = std::make_unique<search::Rosenbrock>(o.dim);
      break;
    case SearchObjective::kEnv:
      env = envs::MakeEnvironment(run.env_name, run.env);
      objective =
          std::make_unique<search::LinearPolicyReturn>(*env, o.episodes, o.report_episodes, o.seed);
      break;
  }
  search::EpisodicSearchOptions so = o.search;
  if (o.objective == SearchObjective::kEnv && std::isnan(so.target_return) &&
      env->spec().reward_threshold)
    so.target_return = *env->spec().reward_threshold;
  SearchMetrics metrics(run_dir / "metrics.csv");
  const search::EpisodicSearchSummary s = search::RunEpisodicSearch(*objective, so, {&metrics});
  if (s.status == rl::TrainingStatus::kFailed) throw Error("search failed: " + s.message);
  nlohmann::json out;
  out["objective"] = std::string(base::EnumName(o.objective));
  out["dim"] = objective->dim();
  out["iterations"] = s.iterations.size();
  out["evaluations"] = s.iterations.empty() ? 0 : s.iterations.back().evaluations;
  out["env_steps"] = objective->env_steps();
  out["final_objective"] = Finite(s.final_objective);
  out["final_distance"] = Finite(s.final_distance);
  out["final_mean_return"] =
      o.objective == SearchObjective::kEnv ? Finite(s.final_objective) : nlohmann::json();
  out["iterations_to_target"] =
      s.iterations_to_target ? nlohmann::json(*s.iterations_to_target) : nlohmann::json();
  out["evaluations_to_target"] =
      s.evaluations_to_target ? nlohmann::json(*s.evaluations_to_target) : nlohmann::json();
  out["target_distance"] = so.target_distance;
  out["target_return"] = Finite(so.target_return);
  out["training_status"] = std::string(base::EnumName(s.status));
  out["training_message"] = s.message;
  out["train_seconds"] = s.wall_seconds;
  if (env) {
    out["env"] = run.env_name;
    out["backend"] = run.env.backend;
  }
  return out;
}

ExperimentKind SearchKind(search::SearchAlgorithm algo, const char* description) {
  ExperimentDriver d;
  d.resolve = [algo](const toml::table& c) { return ResolveSearch(c, algo).toml; };
  d.execute = [algo](const toml::table& c, const fs::path& dir) {
    return ExecuteSearch(c, dir, algo);
  };
  const std::string kind(base::EnumName(algo));
  return {kind, description, d, [kind] {
            return DefaultsToml<SearchRunOptions>(
                kind,
                "# Every key of a " + kind +
                    " config at its default, with its meaning. A [sweep]\n"
                    "# table maps keys to lists, e.g. seed = [0, 1, 2].",
                "\n# objective.name = \"env\" reads an [env] table as the ppo kind does, e.g.\n"
                "# [env]\n# name = \"cartpole\"\n");
          }};
}

// ---- improvement-bounds ----------------------------------------------------------------------

nlohmann::json ExecuteBounds(const toml::table& cfg, const fs::path& run_dir) {
  const auto run = ResolveConfig<BoundsRunOptions>(cfg, "improvement-bounds", false);
  const BoundsRunOptions& o = run.options;
  const tabular::TabularMdp mdp = tabular::Garnet(o.mdp);
  auto rng = base::MakeGenerator(o.seed);
  std::ofstream out = OpenCsv(run_dir / "metrics.csv",
                              "iteration,step,direction,true_improvement,pdl_error,surrogate,cpi,"
                              "uspi,trpo,cpo,max_tv,mean_tv,max_kl,mean_kl,alpha_cpi");
  int violations = 0;
  double worst_pdl = 0.0;
  for (int i = 0; i < o.pairs; ++i) {
    const Eigen::MatrixXd old_pi =
        search::RowSoftmax(search::StandardNormals(o.mdp.num_states, o.mdp.num_actions, rng));
    const double t = o.pairs == 1 ? 0.0 : static_cast<double>(i) / (o.pairs - 1);
    const double step = o.min_step * std::pow(o.max_step / o.min_step, t);
    // Even pairs: a random direction; odd pairs: the old policy's advantage (scaled to sup norm
    // 1) plus noise, so that most of them improve.
    Eigen::MatrixXd dir = search::StandardNormals(o.mdp.num_states, o.mdp.num_actions, rng);
    const bool along_advantage = i % 2 == 1;
    if (along_advantage) {
      const tabular::PolicyValues v = tabular::EvaluatePolicy(mdp, old_pi);
      const Eigen::MatrixXd adv = v.q.colwise() - v.v;
      dir = 0.3 * dir + adv / std::max(1e-300, adv.cwiseAbs().maxCoeff());
    }
    const Eigen::MatrixXd new_pi = search::RowSoftmax(old_pi.array().log().matrix() + step * dir);
    const search::ImprovementBounds b = search::EvaluateImprovementBounds(mdp, old_pi, new_pi);
    const double pdl_error = std::abs(b.pdl_improvement - b.true_improvement);
    worst_pdl = std::max(worst_pdl, pdl_error);
    const double tol = 1e-10;
    for (double bound : {b.cpi, b.uspi, b.trpo, b.cpo})
      if (bound > b.true_improvement + tol) ++violations;
    out << i << "," << G17(step) << "," << (along_advantage ? 1 : 0) << ","
        << G17(b.true_improvement) << "," << G17(pdl_error) << "," << G17(b.surrogate) << ","
        << G17(b.cpi) << "," << G17(b.uspi) << "," << G17(b.trpo) << "," << G17(b.cpo) << ","
        << G17(b.max_tv) << "," << G17(b.mean_tv) << "," << G17(b.max_kl) << "," << G17(b.mean_kl)
        << "," << G17(b.alpha_cpi) << "\n";
  }
  if (!out) throw Error("cannot write metrics.csv");
  nlohmann::json j;
  j["pairs"] = o.pairs;
  j["bound_violations"] = violations;
  j["max_pdl_error"] = worst_pdl;
  return j;
}

ExperimentKind BoundsKind() {
  ExperimentDriver d;
  d.resolve = [](const toml::table& c) {
    return ResolveConfig<BoundsRunOptions>(c, "improvement-bounds", false).toml;
  };
  d.execute = ExecuteBounds;
  return {"improvement-bounds",
          "CPI / USPI / TRPO / CPO improvement lower bounds vs the true improvement on random "
          "policy pairs of a Garnet MDP (seed 003)",
          d, [] {
            return DefaultsToml<BoundsRunOptions>(
                "improvement-bounds", "# Every key of an improvement-bounds config at its default.",
                "");
          }};
}

// ---- implicit-trust-vi -----------------------------------------------------------------------

nlohmann::json ExecuteImplicitVi(const toml::table& cfg, const fs::path& run_dir) {
  const auto run = ResolveConfig<ImplicitViRunOptions>(cfg, "implicit-trust-vi", false);
  const ImplicitViRunOptions& o = run.options;
  const tabular::TabularMdp truth = tabular::Garnet(o.mdp);
  const tabular::OptimalValues opt = tabular::ValueIteration(truth, 1e-12);
  const Eigen::MatrixXd behaviour =
      (1.0 - o.behaviour_epsilon) * opt.policy +
      Eigen::MatrixXd::Constant(o.mdp.num_states, o.mdp.num_actions,
                                o.behaviour_epsilon / o.mdp.num_actions);
  tabular::TabularMdp mdp = truth;
  Eigen::MatrixXd beta = behaviour;
  double coverage = 1.0;
  if (o.transitions > 0) {
    search::OfflineMdp off = search::SampleOfflineMdp(truth, behaviour, o.transitions, o.smoothing,
                                                      o.unseen_reward, o.seed);
    mdp = std::move(off.mdp);
    beta = off.behaviour;
    coverage = off.coverage;
  }
  const Eigen::MatrixXd r = mdp.Rewards();
  auto rng = base::MakeGenerator(base::StreamSeed(o.seed, base::Stream::kOfflineData, 1));
  const Eigen::MatrixXd pi0 =
      search::RowSoftmax(search::StandardNormals(o.mdp.num_states, o.mdp.num_actions, rng));
  const Eigen::MatrixXd q0 = Eigen::MatrixXd::Zero(o.mdp.num_states, o.mdp.num_actions);
  const double a = o.alpha, tau = o.tau, lambda = a * (1.0 - tau);
  const search::ViSequence brac = search::BracVi(mdp, r, beta, a, tau, q0, pi0, o.iterations);
  const Eigen::MatrixXd q0p = q0 - tau * a * (pi0.array().log() - beta.array().log()).matrix();
  const search::ViSequence trust =
      search::TrustRegionVi(mdp, r, beta, a, tau, q0p, pi0, o.iterations);
  const search::SoftOptimum limit = search::ImplicitTrustViLimit(mdp, r, beta, a, tau);
  const Eigen::MatrixXd r_hat = r + lambda * beta.array().log().matrix();
  const double r_hat_max = r_hat.cwiseAbs().maxCoeff();
  const double behaviour_return = tabular::EvaluatePolicy(truth, behaviour).expected_return;
  const double optimal_return = truth.initial.dot(opt.v);
  std::ofstream out = OpenCsv(run_dir / "metrics.csv",
                              "iteration,policy_gap,limit_gap,soft_gap,theorem2_bound,true_return,"
                              "mean_return");
  double worst_gap = 0.0;
  for (int k = 1; k <= o.iterations; ++k) {
    const double gap = (brac.policies[k] - trust.policies[k]).cwiseAbs().maxCoeff();
    worst_gap = std::max(worst_gap, gap);
    const double limit_gap = (brac.policies[k] - limit.policy).cwiseAbs().maxCoeff();
    const double soft_gap = limit.value - search::SoftReturn(mdp, r_hat, brac.policies[k], lambda);
    const double bound =
        search::Theorem2Bound(o.mdp.gamma, k - 1, a, tau, r_hat_max, o.mdp.num_actions);
    const double ret = tabular::EvaluatePolicy(truth, brac.policies[k]).expected_return;
    out << k << "," << G17(gap) << "," << G17(limit_gap) << "," << G17(soft_gap) << ","
        << G17(bound) << "," << G17(ret) << "," << G17(ret) << "\n";
  }
  if (!out) throw Error("cannot write metrics.csv");
  nlohmann::json j;
  j["max_policy_gap"] = worst_gap;
  j["final_limit_gap"] = (brac.policies.back() - limit.policy).cwiseAbs().maxCoeff();
  j["final_true_return"] = tabular::EvaluatePolicy(truth, brac.policies.back()).expected_return;
  j["limit_true_return"] = tabular::EvaluatePolicy(truth, limit.policy).expected_return;
  j["behaviour_return"] = behaviour_return;
  j["optimal_return"] = optimal_return;
  j["coverage"] = coverage;
  j["lambda"] = lambda;
  return j;
}

ExperimentKind ImplicitViKind() {
  ExperimentDriver d;
  d.resolve = [](const toml::table& c) {
    return ResolveConfig<ImplicitViRunOptions>(c, "implicit-trust-vi", false).toml;
  };
  d.execute = ExecuteImplicitVi;
  return {"implicit-trust-vi",
          "implicit trust-region VI (BRAC-VI, its trust-region form, the soft-optimal limit) on "
          "offline tabular data (seed 002)",
          d, [] {
            return DefaultsToml<ImplicitViRunOptions>(
                "implicit-trust-vi", "# Every key of an implicit-trust-vi config at its default.",
                "");
          }};
}

}  // namespace

ExperimentKind RepsExperimentKind() {
  return SearchKind(search::SearchAlgorithm::kReps,
                    "episodic REPS with a Gaussian search distribution, dual by NLopt (seed 003)");
}
ExperimentKind MoreExperimentKind() {
  return SearchKind(search::SearchAlgorithm::kMore,
                    "episodic MORE: quadratic surrogate, (eta, omega) dual by NLopt (seed 003)");
}
ExperimentKind ImprovementBoundsExperimentKind() { return BoundsKind(); }
ExperimentKind ImplicitTrustViExperimentKind() { return ImplicitViKind(); }

}  // namespace rkhs::experiments
