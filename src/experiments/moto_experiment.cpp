// The moto experiment kind (see the header).
#include "rkhs/experiments/moto_experiment.hpp"

#include <cmath>
#include <limits>
#include <memory>
#include <numbers>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/continuous_registry.hpp"
#include "rkhs/experiments/option_json.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/rl/callbacks.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

const base::OptionSchema<MotoRunOptions>& MotoRunOptions::Schema() {
  using O = MotoRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of the episodes, the action noise and samples")
          .Add("method.name", &O::method,
               "moto (time-indexed linear-Gaussian policies) or the episodic baselines reps / "
               "more on a linear feedback u = W obs + w0")
          .Add("env.max_episode_steps", &O::max_episode_steps, "Pendulum's time limit",
               base::InRange(1, 100'000))
          .Nest("pendulum", &O::pendulum, envs::PendulumParameters::Schema())
          .Nest("moto", &O::moto, search::MotoOptions::Schema(), {"seed", "eval_episodes"})
          .Nest("search", &O::search, search::EpisodicSearchOptions::Schema(),
                {"algorithm", "seed"})
          .Add("eval.episodes", &O::eval_episodes,
               "evaluation episodes of the mean policy (and of the reference controller)",
               base::InRange(1, 100'000))
          .Add("reference.switch_angle", &O::switch_angle,
               "[rad] the reference controller's LQR region |angle| < this",
               base::InRange(1e-6, 3.14159));
  return schema;
}

namespace moto_kind {


double ReferenceReturn(const rl::ContinuousEnvironment& env, const MotoRunOptions& o) {
  const envs::PendulumSwingUpController c(o.pendulum, o.switch_angle);
  auto e = env.Clone();
  double total = 0.0;
  for (int j = 0; j < o.eval_episodes; ++j) {
    Eigen::VectorXd obs = e->Reset(base::StreamSeed(o.seed, base::Stream::kEvalEpisodes, j));
    for (;;) {
      const rl::StepOutcome out = e->StepInto(Eigen::VectorXd::Constant(1, c.Act(obs)), obs);
      total += out.reward;
      if (out.terminated || out.truncated) break;
    }
  }
  return total / o.eval_episodes;
}

nlohmann::json Execute(const Run<MotoRunOptions>& run, const fs::path& run_dir) {
  const MotoRunOptions& o = run.options;
  const auto env = std::make_unique<rl::ContinuousTimeLimit>(
      std::make_unique<envs::Pendulum>(o.pendulum), o.max_episode_steps);
  nlohmann::json out;
  if (o.method == MotoMethod::kMoto) {
    search::MotoOptions mo = o.moto;
    mo.seed = o.seed;
    mo.eval_episodes = o.eval_episodes;
    rl::CsvCallback<search::MotoIteration> metrics((run_dir / "metrics.csv").string(),
                                                   search::MotoMetricsTable());
    const search::MotoSummary s = search::RunMoto(*env, mo, {&metrics});
    metrics.Close();
    if (!s.usable()) throw Error("moto failed: " + s.message);
    out = TrainingSummaryJson(s, s.iterations.size());
    out["episodes"] = s.iterations.empty() ? 0 : s.iterations.back().episodes;
    out["horizon"] = static_cast<int>(s.policy.size());
  } else {
    search::EpisodicSearchOptions so = o.search;
    so.algorithm = o.method == MotoMethod::kReps ? search::SearchAlgorithm::kReps
                                                 : search::SearchAlgorithm::kMore;
    so.seed = o.seed;
    so.target_distance = 0.0;
    search::LinearFeedbackReturn objective(*env, 1, o.eval_episodes, o.seed);
    rl::CsvCallback<search::EpisodicSearchIteration> metrics((run_dir / "metrics.csv").string(),
                                                             search::EpisodicSearchMetricsTable());
    const search::EpisodicSearchSummary s = search::RunEpisodicSearch(objective, so, {&metrics});
    metrics.Close();
    if (!s.usable()) throw Error("search failed: " + s.message);
    rl::TrainingSummary common = s;
    common.env_steps = objective.env_steps();
    common.final_mean_return = s.final_objective;
    common.final_eval_return = s.final_objective;
    out = TrainingSummaryJson(common, s.iterations.size());
    out["episodes"] = s.iterations.empty() ? 0 : s.iterations.back().evaluations;
    out["dim"] = objective.dim();
  }
  out["method"] = std::string(base::EnumName(o.method));
  out["reference_return"] = NumberOrNull(ReferenceReturn(*env, o));
  envs::EnvParameters parameters;
  for (const auto& [key, text] : envs::PendulumParameters::Schema().Values(o.pendulum))
    parameters[key] = text;
  out["env_spec"] = nlohmann::json::parse(
      envs::ContinuousEnvSpecJson("pendulum", parameters, o.max_episode_steps));
  return out;
}

}  // namespace moto_kind

ExperimentKind MotoExperimentKind() {
  return MakeKind(KindSpec<MotoRunOptions>{
      "moto",
      "MOTO (step-based MORE, time-indexed linear-Gaussian policies) or its episodic baselines "
      "REPS / MORE on a linear feedback, on Pendulum's swing-up (seed 003)",
      EnvUse::kNone,
      "Every key of a moto config at its default, with its meaning. A [sweep] table maps keys\n"
      "to lists, e.g. seed = [0, 1, 2] or method.name = [\"moto\", \"reps\", \"more\"].",
      moto_kind::Execute, nullptr});
}

}  // namespace rkhs::experiments
