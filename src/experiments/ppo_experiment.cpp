// The RKHS-PPO experiment kind: TOML schema <-> RkhsPpo::Options and EnvOptions, one run.
#include "rkhs/experiments/ppo_experiment.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "config_fields.hpp"
#include "env_config.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;
namespace {

using policy::RkhsPpo;
using config::Flatten;
using config::InsertTyped;
using config::NodeText;
using config::QuoteConfigKey;
using config::SetConfigField;

using ResolvedRun = PpoRunConfig;

}  // namespace

PpoRunConfig ResolvePpoConfig(const toml::table& config) {
  ResolvedRun run;
  const base::OptionSchema<RkhsPpo::Options>& schema = RkhsPpo::Options::Schema();
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  Flatten(config, "", leaves);
  bool have_name = false;
  for (const auto& [path, node] : leaves) {
    if (config::ReadExperimentLeaf(path, *node, "ppo", run.experiment)) {
      have_name = have_name || path == "experiment.name";
      continue;
    }
    if (env_config::ReadEnvLeaf(path, *node, run.env_name, run.env)) continue;
    SetConfigField(schema, run.ppo, path, *node);
  }
  if (!have_name) throw Error("config: missing [experiment] name");
  config::CheckExperimentName(run.experiment);
  env_config::CheckEnv(run.env_name, run.env);
  std::string why;
  if (!run.ppo.IsValid(&why)) throw Error("config: " + QuoteConfigKey(schema.Keys(), why));

  // The resolved config: every key, with its value.
  run.toml.insert("experiment", toml::table{{"kind", "ppo"}, {"name", run.experiment}});
  run.toml.insert("env", env_config::ResolvedEnvTable(run.env_name, run.env));
  for (const auto& [key, text] : schema.Values(run.ppo)) InsertTyped(run.toml, key, text);
  return run;
}

namespace {

ResolvedRun Resolve(const toml::table& config) { return ResolvePpoConfig(config); }

// Writes metrics.csv (the trainer's columns, plus the bandit's fraction of optimal-arm pulls).
class MetricsWriter final : public policy::IterationCallback {
 public:
  MetricsWriter(const fs::path& path, int optimal_arm) : out_(path), optimal_arm_(optimal_arm) {
    if (!out_) throw Error("cannot write " + path.string());
    const auto columns = policy::MetricsColumns();
    for (std::size_t i = 0; i < columns.size(); ++i) out_ << (i ? "," : "") << columns[i];
    if (optimal_arm_ >= 0) out_ << ",optimal_action_fraction";
    out_ << "\n";
  }
  policy::CallbackAction OnIteration(const policy::IterationSummary& s) override {
    out_ << policy::FormatMetricsRow(s);
    if (optimal_arm_ >= 0) {
      std::int64_t total = 0;
      for (auto c : s.action_counts) total += c;
      const double frac = total > 0 && optimal_arm_ < static_cast<int>(s.action_counts.size())
                              ? static_cast<double>(s.action_counts[optimal_arm_]) / total
                              : std::nan("");
      char buf[40];
      std::snprintf(buf, sizeof buf, ",%.17g", frac);
      out_ << buf;
    }
    out_ << "\n";
    out_.flush();
    return policy::CallbackAction::kContinue;
  }

 private:
  std::ofstream out_;
  int optimal_arm_;
};

nlohmann::json Optional(const std::optional<std::int64_t>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json();
}

nlohmann::json Execute(const toml::table& config, const fs::path& run_dir) {
  const ResolvedRun run = Resolve(config);
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  // An environment with a state-independent optimal action (the bandit) reports how often the
  // policy takes it, and its final figure is the last iteration's mean reward.
  const int optimal_arm = env->spec().optimal_action.value_or(-1);

  RkhsPpo trainer(run.ppo);
  MetricsWriter metrics(run_dir / "metrics.csv", optimal_arm);
  trainer.AddCallback(&metrics);
  const policy::Summary s = trainer.Train(*env);
  if (!s.usable()) throw Error("training failed: " + s.message);

  nlohmann::json out;
  const bool bandit = optimal_arm >= 0;
  // INTERFACES.md: the bandit's final figure is the last iteration's mean reward.
  double final_return = s.final_mean_return;
  if (bandit && !s.iterations.empty()) final_return = s.iterations.back().mean_reward;
  out["final_mean_return"] =
      std::isfinite(final_return) ? nlohmann::json(final_return) : nlohmann::json();
  out["steps_to_threshold"] = Optional(s.steps_to_threshold);
  out["steps_stays_solved"] = Optional(s.steps_stays_solved);
  out["iteration_to_threshold"] =
      s.iteration_to_threshold ? nlohmann::json(*s.iteration_to_threshold) : nlohmann::json();
  out["stays_solved_from_iteration"] = s.stays_solved_from_iteration
                                           ? nlohmann::json(*s.stays_solved_from_iteration)
                                           : nlohmann::json();
  // Training wall time (evaluation included) at the end of those iterations.
  auto wall_at = [&](const std::optional<int>& k) {
    return k && *k >= 1 && *k <= static_cast<int>(s.iterations.size())
               ? nlohmann::json(s.iterations[*k - 1].wall_seconds)
               : nlohmann::json();
  };
  out["wall_seconds_to_threshold"] = wall_at(s.iteration_to_threshold);
  out["wall_seconds_stays_solved"] = wall_at(s.stays_solved_from_iteration);
  out["threshold"] = std::isfinite(s.threshold) ? nlohmann::json(s.threshold) : nlohmann::json();
  out["env_steps"] = s.env_steps;
  out["iterations"] = s.iterations.size();
  out["episodes_finished"] = s.episodes_finished;
  out["training_status"] = std::string(base::EnumName(s.status));
  out["training_message"] = s.message;
  out["train_seconds"] = s.wall_seconds;
  out["eval_seconds"] = s.eval_seconds;
  if (s.bandwidths.size() > 0)
    out["bandwidths"] = std::vector<double>(s.bandwidths.data(),
                                            s.bandwidths.data() + s.bandwidths.size());
  out["env"] = run.env_name;
  out["backend"] = run.env.backend;
  if (!s.iterations.empty()) {
    out["final_eval_return"] = nullptr;
    for (auto it = s.iterations.rbegin(); it != s.iterations.rend(); ++it)
      if (std::isfinite(it->eval_return)) {
        out["final_eval_return"] = it->eval_return;
        break;
      }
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

}  // namespace

ExperimentDriver PpoExperimentDriver() {
  ExperimentDriver d;
  d.resolve = [](const toml::table& config) { return Resolve(config).toml; };
  d.execute = Execute;
  return d;
}

std::string PpoDefaultConfig() {
  std::vector<base::FieldInfo> fields = config::ExperimentAndEnvFields("ppo");
  for (const base::FieldInfo& f : RkhsPpo::Options::Schema().Fields()) fields.push_back(f);
  return config::CommentedDefaults(
      "# Every key of an RKHS-PPO config at its default, with its meaning. A [sweep] table maps\n"
      "# keys to lists, e.g. \"schedule.power\" = [0.2, 0.5].\n",
      fields);
}

ExperimentKind PpoExperimentKind() {
  return {"ppo", "RKHS-PPO: KL-regularized policy iteration with fixed-point KRR (DESIGN.md 4)",
          PpoExperimentDriver(), PpoDefaultConfig};
}

}  // namespace rkhs::experiments
