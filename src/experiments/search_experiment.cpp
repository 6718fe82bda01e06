// The reps, more, improvement-bounds and implicit-trust-vi experiment kinds (see the header).
#include "rkhs/experiments/search_experiment.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rkhs/base/columns.hpp"
#include "env_config.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/option_json.hpp"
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

namespace search_kind {


// ---- reps / more -----------------------------------------------------------------------------

// After the fields were read: the kind's algorithm and seed, and [env] only for objective env.
void FinishSearch(Run<SearchRunOptions>& run, search::SearchAlgorithm algo) {
  run.options.search.algorithm = algo;
  run.options.search.seed = run.options.seed;
  if (run.options.objective == SearchObjective::kEnv) {
    env_config::CheckEnv(run.env_name, run.env);
  } else if (!run.env_name.empty()) {
    throw Error("config: [env] name = '" + run.env_name +
                "' is only read with objective.name = \"env\"");
  }
  if (run.options.objective == SearchObjective::kRosenbrock && run.options.dim < 2)
    throw Error("config key 'objective.dim': rosenbrock needs >= 2");
}

nlohmann::json ExecuteSearch(const Run<SearchRunOptions>& run, const fs::path& run_dir) {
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
  rl::CsvCallback<search::EpisodicSearchIteration> metrics((run_dir / "metrics.csv").string(),
                                                          search::EpisodicSearchMetricsTable());
  const search::EpisodicSearchSummary s = search::RunEpisodicSearch(*objective, so, {&metrics});
  metrics.Close();
  if (!s.usable()) throw Error("search failed: " + s.message);
  // The trainers' common summary keys (rl::TrainingSummaryFields); env steps and the final
  // return are the objective's (a return only for objective env).
  rl::TrainingSummary common = s;
  common.env_steps = objective->env_steps();
  common.final_mean_return = o.objective == SearchObjective::kEnv
                                 ? s.final_objective
                                 : std::numeric_limits<double>::quiet_NaN();
  nlohmann::json out = TrainingSummaryJson(common, s.iterations.size());
  out["objective"] = std::string(base::EnumName(o.objective));
  out["dim"] = objective->dim();
  out["evaluations"] = s.iterations.empty() ? 0 : s.iterations.back().evaluations;
  out["final_objective"] = NumberOrNull(s.final_objective);
  out["final_distance"] = NumberOrNull(s.final_distance);
  out["iterations_to_target"] =
      s.iterations_to_target ? nlohmann::json(*s.iterations_to_target) : nlohmann::json();
  out["evaluations_to_target"] =
      s.evaluations_to_target ? nlohmann::json(*s.evaluations_to_target) : nlohmann::json();
  out["target_distance"] = so.target_distance;
  out["target_return"] = NumberOrNull(so.target_return);
  if (env) {
    out["env"] = run.env_name;
    out["backend"] = run.env.backend;
    out["env_spec"] = EnvSpecBlock(run.env_name, run.env, env->spec());
  }
  return out;
}

ExperimentKind SearchKind(search::SearchAlgorithm algo, const char* description) {
  const std::string kind(base::EnumName(algo));
  return MakeKind(KindSpec<SearchRunOptions>{
      kind, description, EnvUse::kOptional,
      "Every key of a " + kind + " config at its default, with its meaning. A [sweep] table\n"
      "maps keys to lists, e.g. seed = [0, 1, 2]. objective.name = \"env\" reads an [env] table\n"
      "as the ppo kind does.",
      ExecuteSearch, [algo](Run<SearchRunOptions>& run) { FinishSearch(run, algo); }});
}

// ---- improvement-bounds ----------------------------------------------------------------------

// metrics.csv of improvement-bounds: one row per policy pair.
struct BoundsRow {
  int pair = 0;
  double step = 0.0;
  bool along_advantage = false;
  double pdl_error = 0.0;
  search::ImprovementBounds bounds;
};

const base::ColumnTable<BoundsRow>& BoundsColumns() {
  using R = BoundsRow;
  using base::Real;
  static const base::ColumnTable<R> table({
      base::Integer<R>("iteration", [](const R& r) { return r.pair; }),
      Real<R>("step", [](const R& r) { return r.step; }),
      base::Integer<R>("direction", [](const R& r) { return r.along_advantage ? 1 : 0; }),
      Real<R>("true_improvement", [](const R& r) { return r.bounds.true_improvement; }),
      Real<R>("pdl_error", [](const R& r) { return r.pdl_error; }),
      Real<R>("surrogate", [](const R& r) { return r.bounds.surrogate; }),
      Real<R>("cpi", [](const R& r) { return r.bounds.cpi; }),
      Real<R>("uspi", [](const R& r) { return r.bounds.uspi; }),
      Real<R>("trpo", [](const R& r) { return r.bounds.trpo; }),
      Real<R>("cpo", [](const R& r) { return r.bounds.cpo; }),
      Real<R>("max_tv", [](const R& r) { return r.bounds.max_tv; }),
      Real<R>("mean_tv", [](const R& r) { return r.bounds.mean_tv; }),
      Real<R>("max_kl", [](const R& r) { return r.bounds.max_kl; }),
      Real<R>("mean_kl", [](const R& r) { return r.bounds.mean_kl; }),
      Real<R>("alpha_cpi", [](const R& r) { return r.bounds.alpha_cpi; }),
      Real<R>("cpi_policy_advantage", [](const R& r) { return r.bounds.cpi_policy_advantage; }),
      Real<R>("cpi_step_alpha", [](const R& r) { return r.bounds.cpi_step_alpha; }),
      Real<R>("cpi_guarantee", [](const R& r) { return r.bounds.cpi_guarantee; }),
      Real<R>("cpi_step_improvement", [](const R& r) { return r.bounds.cpi_step_improvement; }),
  });
  return table;
}

nlohmann::json ExecuteBounds(const Run<BoundsRunOptions>& run, const fs::path& run_dir) {
  const BoundsRunOptions& o = run.options;
  const tabular::TabularMdp mdp = tabular::Garnet(o.mdp);
  auto rng = base::MakeGenerator(o.seed);
  std::vector<BoundsRow> rows;
  int violations = 0, cpi_guarantee_violations = 0, cpi_steps = 0;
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
    // CPI's guarantee is on its conservative step toward new_pi, not on the pair.
    if (b.cpi_step_alpha > 0.0) ++cpi_steps;
    if (b.cpi_guarantee > b.cpi_step_improvement + tol) ++cpi_guarantee_violations;
    rows.push_back({i, step, along_advantage, pdl_error, b});
  }
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), BoundsColumns(), rows);
  nlohmann::json j;
  j["pairs"] = o.pairs;
  j["bound_violations"] = violations;
  j["cpi_steps"] = cpi_steps;
  j["cpi_guarantee_violations"] = cpi_guarantee_violations;
  j["max_pdl_error"] = worst_pdl;
  return j;
}

// ---- implicit-trust-vi -----------------------------------------------------------------------

// metrics.csv of implicit-trust-vi: one row per VI iteration.
struct ViRow {
  int k = 0;
  double policy_gap = 0.0, limit_gap = 0.0, soft_gap = 0.0, bound = 0.0, true_return = 0.0;
};

const base::ColumnTable<ViRow>& ViColumns() {
  using R = ViRow;
  using base::Real;
  static const base::ColumnTable<R> table({
      base::Integer<R>("iteration", [](const R& r) { return r.k; }),
      Real<R>("policy_gap", [](const R& r) { return r.policy_gap; }),
      Real<R>("limit_gap", [](const R& r) { return r.limit_gap; }),
      Real<R>("soft_gap", [](const R& r) { return r.soft_gap; }),
      Real<R>("theorem2_bound", [](const R& r) { return r.bound; }),
      Real<R>("true_return", [](const R& r) { return r.true_return; }),
      Real<R>("mean_return", [](const R& r) { return r.true_return; }),
  });
  return table;
}

nlohmann::json ExecuteImplicitVi(const Run<ImplicitViRunOptions>& run, const fs::path& run_dir) {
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
  std::vector<ViRow> rows;
  double worst_gap = 0.0;
  for (int k = 1; k <= o.iterations; ++k) {
    const double gap = (brac.policies[k] - trust.policies[k]).cwiseAbs().maxCoeff();
    worst_gap = std::max(worst_gap, gap);
    const double limit_gap = (brac.policies[k] - limit.policy).cwiseAbs().maxCoeff();
    const double soft_gap = limit.value - search::SoftReturn(mdp, r_hat, brac.policies[k], lambda);
    const double bound =
        search::Theorem2Bound(o.mdp.gamma, k - 1, a, tau, r_hat_max, o.mdp.num_actions);
    const double ret = tabular::EvaluatePolicy(truth, brac.policies[k]).expected_return;
    rows.push_back({k, gap, limit_gap, soft_gap, bound, ret});
  }
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), ViColumns(), rows);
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

// A kind on a Garnet MDP of its own (no [env], nothing to finish): `kind` names it (it begins
// with a vowel, as "Every key of an KIND config" reads), `execute` runs it.
template <class O>
ExperimentKind GarnetKind(const std::string& kind, const char* description,
                          nlohmann::json (*execute)(const Run<O>&, const fs::path&)) {
  return MakeKind(KindSpec<O>{kind, description, EnvUse::kNone,
                              "Every key of an " + kind + " config at its default.", execute,
                              nullptr});
}

}  // namespace search_kind

ExperimentKind RepsExperimentKind() {
  return search_kind::SearchKind(search::SearchAlgorithm::kReps,
                    "episodic REPS with a Gaussian search distribution, dual by NLopt (seed 003)");
}
ExperimentKind MoreExperimentKind() {
  return search_kind::SearchKind(search::SearchAlgorithm::kMore,
                    "episodic MORE: quadratic surrogate, (eta, omega) dual by NLopt (seed 003)");
}
ExperimentKind ImprovementBoundsExperimentKind() {
  return search_kind::GarnetKind<BoundsRunOptions>(
      "improvement-bounds",
      "CPI / USPI / TRPO / CPO improvement lower bounds vs the true improvement on random "
      "policy pairs of a Garnet MDP, and CPI's guarantee for its conservative step (seed 003)",
      search_kind::ExecuteBounds);
}
ExperimentKind ImplicitTrustViExperimentKind() {
  return search_kind::GarnetKind<ImplicitViRunOptions>(
      "implicit-trust-vi",
      "implicit trust-region VI (BRAC-VI, its trust-region form, the soft-optimal limit) on "
      "offline tabular data (seed 002)",
      search_kind::ExecuteImplicitVi);
}

}  // namespace rkhs::experiments
