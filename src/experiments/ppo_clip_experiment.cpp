// The ppo-clip experiment kind: TOML config <-> PpoClipRunOptions and EnvOptions, one run.
#include "rkhs/experiments/ppo_clip_experiment.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "config_fields.hpp"
#include "env_config.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

const base::OptionSchema<PpoClipRunOptions>& PpoClipRunOptions::Schema() {
  using O = PpoClipRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seed of every random stream of the run")
          .Add("training.stop_patience", &O::stop_patience,
               "stop after this many consecutive iterations at or above the threshold (0: never)",
               base::InRange(0, 1'000'000))
          .Nest("ppo_clip", &O::trainer, search::PpoClip::Options::Schema(), {"seed"});
  return schema;
}

bool PpoClipRunOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  return trainer.IsValid(why);
}

namespace {

constexpr const char* kKind = "ppo-clip";

struct ResolvedRun {
  std::string experiment;
  std::string env_name;
  envs::EnvOptions env;
  PpoClipRunOptions options;
  toml::table toml;
};

ResolvedRun Resolve(const toml::table& cfg) {
  ResolvedRun run;
  const auto& schema = PpoClipRunOptions::Schema();
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  config::Flatten(cfg, "", leaves);
  for (const auto& [path, node] : leaves) {
    if (config::ReadExperimentLeaf(path, *node, kKind, run.experiment)) continue;
    if (env_config::ReadEnvLeaf(path, *node, run.env_name, run.env)) continue;
    config::SetConfigField(schema, run.options, path, *node);
  }
  config::CheckExperimentName(run.experiment);
  env_config::CheckEnv(run.env_name, run.env);
  std::string why;
  if (!run.options.IsValid(&why)) {
    // The trainer's own rules name its fields without the section: say the config key.
    if (why.rfind("ppo_clip.", 0) != 0 && why.rfind("experiment.", 0) != 0 &&
        why.rfind("training.", 0) != 0)
      why = "ppo_clip." + why;
    throw Error("config: " + config::QuoteConfigKey(schema.Keys(), why));
  }
  run.options.trainer.seed = run.options.seed;
  run.toml.insert("experiment", toml::table{{"kind", kKind}, {"name", run.experiment}});
  run.toml.insert("env", env_config::ResolvedEnvTable(run.env_name, run.env));
  for (const auto& [key, text] : schema.Values(run.options)) config::InsertTyped(run.toml, key, text);
  return run;
}

using config::G17;

// metrics.csv: the ppo kind's columns first (INTERFACES.md), then PPO-clip's own.
class MetricsWriter final : public rl::Callback<search::PpoClipIteration> {
 public:
  explicit MetricsWriter(const fs::path& path) : path_(path), out_(path) {
    if (!out_) throw Error("cannot write " + path.string());
    out_ << "iteration,env_steps,wall_seconds,step_size,mean_return,eval_return,kl,"
            "policy_rkhs_norm,q_solver_iterations,q_relative_residual,episodes,clip_fraction,"
            "explained_variance,policy_loss,value_loss,entropy\n";
  }
  rl::CallbackAction OnIteration(const search::PpoClipIteration& r) override {
    out_ << r.iteration << "," << r.env_steps << "," << G17(r.wall_seconds) << ","
         << G17(r.learning_rate) << "," << G17(r.mean_return) << "," << G17(r.eval_return) << ","
         << G17(r.approx_kl) << ",nan,nan,nan," << r.episodes << "," << G17(r.clip_fraction)
         << "," << G17(r.explained_variance) << "," << G17(r.policy_loss) << ","
         << G17(r.value_loss) << "," << G17(r.entropy) << "\n";
    if (!out_) throw Error("cannot write " + path_.string());
    return rl::CallbackAction::kContinue;
  }

 private:
  fs::path path_;
  std::ofstream out_;
};

nlohmann::json Optional(const std::optional<std::int64_t>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json();
}

nlohmann::json Execute(const toml::table& cfg, const fs::path& run_dir) {
  const ResolvedRun run = Resolve(cfg);
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  search::PpoClip trainer(run.options.trainer);
  MetricsWriter metrics(run_dir / "metrics.csv");
  trainer.AddCallback(&metrics);
  const double threshold = std::isnan(run.options.trainer.return_threshold) &&
                                   env->spec().reward_threshold
                               ? *env->spec().reward_threshold
                               : run.options.trainer.return_threshold;
  std::unique_ptr<rl::EarlyStopOnReturn<search::PpoClipIteration>> stop;
  if (run.options.stop_patience > 0) {
    if (!std::isfinite(threshold))
      throw Error("config key 'training.stop_patience' = " +
                  std::to_string(run.options.stop_patience) +
                  ": the environment has no reward threshold; set ppo_clip.return_threshold");
    stop = std::make_unique<rl::EarlyStopOnReturn<search::PpoClipIteration>>(
        threshold, run.options.stop_patience);
    trainer.AddCallback(stop.get());
  }
  const search::PpoClip::Summary s = trainer.Train(*env);
  if (s.status == rl::TrainingStatus::kFailed) throw Error("training failed: " + s.message);
  nlohmann::json out;
  out["final_mean_return"] =
      std::isfinite(s.final_mean_return) ? nlohmann::json(s.final_mean_return) : nlohmann::json();
  out["steps_to_threshold"] = Optional(s.steps_to_threshold);
  out["steps_stays_solved"] = Optional(s.steps_stays_solved);
  out["wall_seconds_to_threshold"] = s.wall_seconds_to_threshold
                                         ? nlohmann::json(*s.wall_seconds_to_threshold)
                                         : nlohmann::json();
  out["threshold"] = std::isfinite(s.threshold) ? nlohmann::json(s.threshold) : nlohmann::json();
  out["env_steps"] = s.env_steps;
  out["iterations"] = s.iterations.size();
  out["episodes_finished"] = s.episodes_finished;
  out["training_status"] = std::string(base::EnumName(s.status));
  out["training_message"] = s.message;
  out["train_seconds"] = s.wall_seconds;
  out["steps_per_second"] = s.steps_per_second;
  out["env"] = run.env_name;
  out["backend"] = run.env.backend;
  return out;
}

std::string DefaultConfig() {
  std::ostringstream os;
  os << "# Every key of a ppo-clip config at its default, with its meaning (CleanRL's ppo.py\n"
        "# defaults). A [sweep] table maps keys to lists, e.g. seed = [0, 1, 2].\n";
  os << "\n[experiment]\n# the experiment kind\nkind = \"ppo-clip\"\n"
        "# results/<name>/ holds the runs\nname = \"my_experiment\"\n";
  const std::string env_table =
      "\n[env]\n# environment; `rkhs env info` lists them and their [env] keys\n"
      "name = \"cartpole\"\n# analytic or box2d\nbackend = \"analytic\"\n"
      "# time limit: -1 the environment's default, 0 none\nmax_episode_steps = -1\n";
  std::string section = "experiment";
  bool env_written = false;
  for (const base::FieldInfo& f : PpoClipRunOptions::Schema().Fields()) {
    const std::string s = f.key.substr(0, f.key.find('.'));
    if (s != section) {
      if (!env_written) os << env_table;  // [env] after [experiment]'s keys
      env_written = true;
      os << "\n[" << s << "]\n";
      section = s;
    }
    toml::table one;
    config::InsertTyped(one, f.key.substr(s.size() + 1), f.default_text);
    os << "# " << f.description;
    if (!f.choices.empty()) os << " (" << base::JoinAlternatives(f.choices) << ")";
    if (!f.bounds.empty()) os << "; accepted: " << f.bounds;
    os << "\n" << FormatToml(one);
  }
  if (!env_written) os << env_table;
  return os.str();
}

}  // namespace

ExperimentKind PpoClipExperimentKind() {
  ExperimentDriver d;
  d.resolve = [](const toml::table& c) { return Resolve(c).toml; };
  d.execute = Execute;
  return {kKind,
          "PPO-clip with GAE, CleanRL's defaults: the deep-RL baseline (rkhs::search, seed 003)",
          d, DefaultConfig};
}

}  // namespace rkhs::experiments
