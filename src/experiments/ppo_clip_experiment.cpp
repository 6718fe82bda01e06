// The ppo-clip experiment kind: TOML config <-> PpoClipRunOptions and EnvOptions, one run.
#include "rkhs/experiments/ppo_clip_experiment.hpp"

#include <cmath>
#include <memory>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/rl/callbacks.hpp"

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
  if (trainer.IsValid(why)) return true;
  // The trainer's own rules name its fields without the section: say the config key.
  if (why != nullptr && why->rfind("ppo_clip.", 0) != 0) *why = "ppo_clip." + *why;
  return false;
}

namespace {

using Options = PpoClipRunOptions;

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  search::PpoClip trainer(run.options.trainer);
  rl::CsvCallback<search::PpoClipIteration> metrics((run_dir / "metrics.csv").string(),
                                                    search::PpoClipMetricsTable());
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
  return out;
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "ppo-clip",
      "PPO-clip with GAE, CleanRL's defaults: the deep-RL baseline (rkhs::search, seed 003)",
      EnvUse::kRequired,
      "Every key of a ppo-clip config at its default, with its meaning (CleanRL's ppo.py\n"
      "defaults). A [sweep] table maps keys to lists, e.g. seed = [0, 1, 2].",
      Execute,
      [](Run<Options>& run) { run.options.trainer.seed = run.options.seed; }};
  return spec;
}

}  // namespace

ExperimentKind PpoClipExperimentKind() { return MakeKind(Spec()); }

}  // namespace rkhs::experiments
