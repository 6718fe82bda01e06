// The irl-tabular experiment kind: TOML config <-> IrlTabularOptions, one reward-update run.
#include "rkhs/experiments/irl_experiment.hpp"

#include <chrono>
#include <cmath>
#include <random>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

const base::OptionSchema<IrlTabularOptions>& IrlTabularOptions::Schema() {
  using O = IrlTabularOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of the start point theta0")
          .Add("mdp.instance", &O::instance, "kakade, garnet or gridworld",
               base::Rule<std::string>(tabular::CheckInstanceName, "kakade, garnet, gridworld"))
          .Add("mdp.gamma", &O::gamma, "discount", base::InHalfOpen(0.0, 1.0))
          .Add("mdp.beta", &O::beta, "KL weight beta of the dual", base::FiniteAbove(0.0))
          .Add("mdp.initial0", &O::initial0, "kakade: mu0(state 0)", base::InRange(0.0, 1.0))
          .Nest("mdp", &O::garnet, tabular::GarnetOptions::Schema(), {"gamma"})
          .Add("mdp.width", &O::width, "gridworld: width", base::InRange(1, 100))
          .Add("mdp.height", &O::height, "gridworld: height", base::InRange(1, 100))
          .Add("start.scale", &O::start_scale, "theta0 = scale * N(0, I) (0: zeros)",
               base::FiniteAtLeast(0.0))
          .Add("search.best_step", &O::best_step,
               "grid-search the step (fewest iterations to update.tolerance) or use update.step")
          .Nest("update", &O::update, irl::RewardUpdateOptions::Schema());
  return schema;
}

bool IrlTabularOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

tabular::InstanceOptions IrlTabularOptions::Instance() const {
  tabular::InstanceOptions i;
  i.kakade_gamma = gamma;
  i.kakade_initial0 = initial0;
  i.garnet = garnet;
  i.garnet.gamma = gamma;
  i.gridworld.width = width;
  i.gridworld.height = height;
  i.gridworld.gamma = gamma;
  return i;
}

namespace irl_kind {

constexpr const char* kKind = "irl-tabular";

tabular::TabularMdp MakeCase(const IrlTabularOptions& o) {
  tabular::TabularMdp mdp = tabular::MakeInstance(o.instance, o.Instance());
  mdp.beta = o.beta;
  return irl::WithSoftOptimalExpert(mdp);
}

// metrics.csv: one row per reward update, with the updates' cumulative time.
struct Row {
  const irl::RewardIteration* record;
  double wall_seconds;
};

const base::ColumnTable<Row>& Columns() {
  using base::Real;
  static const base::ColumnTable<Row> table({
      base::Integer<Row>("iteration", [](const Row& r) { return r.record->iteration; }),
      Real<Row>("dual", [](const Row& r) { return r.record->dual; }),
      Real<Row>("gap", [](const Row& r) { return r.record->gap; }),
      Real<Row>("gradient_norm", [](const Row& r) { return r.record->gradient_norm; }),
      Real<Row>("step", [](const Row& r) { return r.record->step; }),
      Real<Row>("kl", [](const Row& r) { return r.record->kl; }),
      base::Seconds<Row>("wall_seconds", [](const Row& r) { return r.wall_seconds; }),
  });
  return table;
}

nlohmann::json Execute(const Run<IrlTabularOptions>& run, const fs::path& run_dir) {
  const IrlTabularOptions& o = run.options;
  const tabular::TabularMdp mdp = MakeCase(o);
  // theta0 from the run's seed (one stream; std::normal_distribution is libstdc++'s, fixed here).
  std::mt19937_64 rng = base::MakeGenerator(o.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd theta0(mdp.feature_dim());
  for (Eigen::Index k = 0; k < theta0.size(); ++k) theta0(k) = o.start_scale * normal(rng);
  const irl::DualNewtonReport newton = irl::MinimizeDualNewton(mdp, theta0);
  if (!newton.converged()) throw Error("G* not found: " + newton.BriefReport());
  irl::RewardUpdateReport report;
  nlohmann::json grid;
  if (o.best_step) {
    const irl::StepSearchResult s = irl::SearchBestStep(mdp, theta0, newton.dual, o.update);
    report = s.best;
    grid = {{"steps", s.steps}, {"iterations_to_tol", s.iterations_to_tol}};
  } else {
    report = irl::RunRewardUpdates(mdp, theta0, newton.dual, o.update);
  }
  std::vector<Row> rows;
  double wall = 0.0;
  for (const auto& r : report.records) {
    wall += r.seconds;
    rows.push_back({&r, wall});
  }
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), Columns(), rows);
  nlohmann::json j;
  j["rule"] = std::string(base::EnumName(report.rule));
  j["step"] = report.step;
  j["g_star"] = newton.dual;
  j["iterations_to_tol"] =
      report.iterations_to_tol >= 0 ? nlohmann::json(report.iterations_to_tol) : nlohmann::json();
  j["final_gap"] = report.records.back().gap;
  j["termination"] = std::string(base::EnumName(report.termination));
  j["theta0"] = std::vector<double>(theta0.data(), theta0.data() + theta0.size());
  if (!grid.is_null()) j["step_search"] = grid;
  j["final_mean_return"] = nullptr;  // not a return-based experiment
  j["steps_to_threshold"] = nullptr;
  j["env_steps"] = 0;
  return j;
}

}  // namespace irl_kind

ExperimentKind IrlTabularExperimentKind() {
  return MakeKind(KindSpec<IrlTabularOptions>{
      irl_kind::kKind,
      "tabular MaxEnt IRL: functional / vanilla / natural / natural-occupancy / trust-region reward "
      "updates, G - G* per iteration (seed 000)",
      EnvUse::kNone,
      "Every key of an irl-tabular config at its default, with its meaning. A [sweep] table\n"
      "maps keys to lists, e.g. \"update.rule\" = [\"functional\", \"vanilla\"].",
      irl_kind::Execute,
      nullptr});
}

}  // namespace rkhs::experiments
