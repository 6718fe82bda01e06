// The RKHS-PPO experiment kind: TOML schema <-> RkhsPpo::Options and EnvOptions, one run.
#include "rkhs/experiments/ppo_experiment.hpp"

#include <cmath>
#include <optional>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;
namespace {

using policy::RkhsPpo;
using Options = RkhsPpo::Options;

// metrics.csv: the trainer's columns, plus the bandit's fraction of optimal-arm pulls.
base::ColumnTable<policy::IterationSummary> MetricsColumnsFor(int optimal_arm) {
  base::ColumnTable<policy::IterationSummary> table = policy::MetricsTable();
  if (optimal_arm >= 0)
    table.Append({base::Real<policy::IterationSummary>(
        "optimal_action_fraction", [optimal_arm](const policy::IterationSummary& s) {
          std::int64_t total = 0;
          for (auto c : s.action_counts) total += c;
          return total > 0 && optimal_arm < static_cast<int>(s.action_counts.size())
                     ? static_cast<double>(s.action_counts[optimal_arm]) / total
                     : std::nan("");
        })});
  return table;
}

nlohmann::json Execute(const PpoRunConfig& run, const fs::path& run_dir) {
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  // An environment with a state-independent optimal action (the bandit) reports how often the
  // policy takes it, and its final figure is the last iteration's mean reward.
  const int optimal_arm = env->spec().optimal_action.value_or(-1);

  RkhsPpo trainer(run.options);
  policy::CsvLogger metrics((run_dir / "metrics.csv").string(), MetricsColumnsFor(optimal_arm));
  trainer.AddCallback(&metrics);
  // Checkpoints in the run folder; one found there (an adopted --resume folder) is continued.
  const std::string config_text = FormatToml(run.toml);
  if (std::optional<std::string> state = ReadRunCheckpoint(run_dir, config_text))
    trainer.ResumeFrom(std::move(*state), (run_dir / kCheckpointFileName).string());
  trainer.SetCheckpointSink(
      [&](int, const std::string& state) { WriteRunCheckpoint(run_dir, config_text, state); });
  const policy::Summary s = trainer.Train(*env);
  metrics.Close();
  if (!s.usable()) throw Error("training failed: " + s.message);
  trainer.policy().Save((run_dir / kPolicyFileName).string(),
                        RunProvenance(run.env_name, run.env, FormatToml(run.toml)));

  nlohmann::json out = TrainingSummaryJson(s, s.iterations.size());
  const bool bandit = optimal_arm >= 0;
  // docs/interfaces.md: the bandit's final figure is the last iteration's mean reward.
  if (bandit && !s.iterations.empty()) {
    const double r = s.iterations.back().mean_reward;
    out["final_mean_return"] = std::isfinite(r) ? nlohmann::json(r) : nlohmann::json();
  }
  if (s.bandwidths.size() > 0)
    out["bandwidths"] =
        std::vector<double>(s.bandwidths.data(), s.bandwidths.data() + s.bandwidths.size());
  out["env"] = run.env_name;
  out["backend"] = run.env.backend;
  out["env_spec"] = EnvSpecBlock(run.env_name, run.env, env->spec());
  if (!s.iterations.empty()) {
    out["final_policy_rkhs_norm"] = s.iterations.back().policy_rkhs_norm;
    out["final_num_centers"] = s.iterations.back().num_centers;
  }
  if (bandit) {
    std::int64_t total = 0, optimal = 0;
    for (const auto& it : s.iterations) {
      for (auto c : it.action_counts) total += c;
      if (optimal_arm < static_cast<int>(it.action_counts.size()))
        optimal += it.action_counts[optimal_arm];
    }
    out["optimal_arm"] = optimal_arm;
    out["optimal_action_fraction"] = total ? static_cast<double>(optimal) / total : 0.0;
    double reward = 0.0;
    for (const auto& it : s.iterations) reward += it.mean_reward * it.samples;
    out["average_reward"] = s.env_steps ? reward / static_cast<double>(s.env_steps) : 0.0;
  }
  return out;
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "ppo",
      "RKHS-PPO: KL-regularized policy iteration with fixed-point KRR (docs/design.md §4)",
      EnvUse::kRequired,
      "Every key of an RKHS-PPO config at its default, with its meaning. A [sweep] table maps\n"
      "keys to lists, e.g. \"schedule.power\" = [0.2, 0.5].",
      Execute,
      nullptr};
  return spec;
}

}  // namespace

PpoRunConfig ResolvePpoConfig(const toml::table& config) { return ResolveRun(Spec(), config); }

ExperimentDriver PpoExperimentDriver() { return PpoExperimentKind().driver; }

ExperimentKind PpoExperimentKind() { return MakeKind(Spec()); }

}  // namespace rkhs::experiments
