// The experiment kinds of the on-policy MLP trainers (ppo-clip, trpo), written once: the run
// options' schema ([experiment] seed, [training] stop_patience, the trainer's options under its
// section), their validation naming the config key, and Execute (metrics.csv as the run goes,
// the early stop, policy.bin, summary.json's training fields). Private to src/experiments.
#pragma once

#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments::on_policy_kind {

/// The schema of RunOptions (fields seed, trainer, stop_patience, stop_on_eval): the trainer's keys under
/// `section` (its seed excluded: experiment.seed sets it).
template <class RunOptions>
base::OptionSchema<RunOptions> Schema(const std::string& section) {
  using O = RunOptions;
  using TrainerOptions = decltype(O::trainer);
  return base::OptionSchema<O>()
      .Add("experiment.seed", &O::seed, "seed of every random stream of the run")
      .Add("training.stop_patience", &O::stop_patience,
           "stop after this many consecutive iterations at or above the threshold (0: never)",
           base::InRange(0, 1'000'000))
      .Add("training.stop_on_eval", &O::stop_on_eval,
           "the stop counts the evaluations (eval_return) instead of the training mean")
      .Nest(section, &O::trainer, TrainerOptions::Schema(), {"seed"});
}

/// The schema's rules, then the trainer's cross-field rules, their message naming the key.
template <class RunOptions>
bool IsValid(const RunOptions& o, const std::string& section, std::string* why) {
  if (!RunOptions::Schema().Validate(o, why)) return false;
  if (o.stop_on_eval && o.trainer.eval_every < 1)
    return base::Fail(why, "training.stop_on_eval = true: needs " + section +
                               ".eval_every >= 1 (the evaluations it counts)");
  if (o.trainer.IsValid(why)) return true;
  // The trainer's own rules name its fields without the section: say the config key.
  if (why != nullptr && why->rfind(section + ".", 0) != 0) *why = section + "." + *why;
  return false;
}

/// One run of Trainer (PpoClip, Trpo or Itrpo) on the run's environment; `extra` (when set)
/// adds the trainer's own summary fields to summary.json.
template <class Trainer, class Record, class RunOptions>
nlohmann::json Execute(
    const Run<RunOptions>& run, const std::filesystem::path& run_dir,
    const base::ColumnTable<Record>& columns, const std::string& section,
    const std::function<void(const typename Trainer::Summary&, nlohmann::json&)>& extra = {}) {
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  Trainer trainer(run.options.trainer);
  rl::CsvCallback<Record> metrics((run_dir / "metrics.csv").string(), columns);
  trainer.AddCallback(&metrics);
  const double threshold = search::ReturnThreshold(run.options.trainer, env->spec());
  std::unique_ptr<rl::EarlyStopOnReturn<Record>> stop;
  if (run.options.stop_patience > 0) {
    if (!std::isfinite(threshold))
      throw Error(
          "config key 'training.stop_patience' = " + std::to_string(run.options.stop_patience) +
          ": the environment has no reward threshold; set " + section + ".return_threshold");
    stop = std::make_unique<rl::EarlyStopOnReturn<Record>>(threshold, run.options.stop_patience,
                                                           run.options.stop_on_eval);
    trainer.AddCallback(stop.get());
  }
  // Checkpoints in the run folder; one found there (an adopted --resume folder) is continued.
  const std::string config_text = FormatToml(run.toml);
  if (std::optional<std::string> state = ReadRunCheckpoint(run_dir, config_text))
    trainer.ResumeFrom(std::move(*state), (run_dir / kCheckpointFileName).string());
  trainer.SetCheckpointSink(
      [&](int, const std::string& state) { WriteRunCheckpoint(run_dir, config_text, state); });
  const auto s = trainer.Train(*env);
  metrics.Close();
  if (!s.usable()) throw Error("training failed: " + s.message);
  search::MlpPolicy(trainer.actor())
      .Save((run_dir / kPolicyFileName).string(),
            RunProvenance(run.env_name, run.env, FormatToml(run.toml)));
  nlohmann::json out = TrainingSummaryJson(s, s.iterations.size());
  out["steps_per_second"] = s.steps_per_second;
  out["env"] = run.env_name;
  out["backend"] = run.env.backend;
  out["env_spec"] = EnvSpecBlock(run.env_name, run.env, env->spec());
  if (extra) extra(s, out);
  return out;
}

}  // namespace rkhs::experiments::on_policy_kind
