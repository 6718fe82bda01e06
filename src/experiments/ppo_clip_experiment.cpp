// The ppo-clip experiment kind: TOML config <-> PpoClipRunOptions and EnvOptions, one run
// (on_policy_kind.hpp, shared with the trpo kind).
#include "rkhs/experiments/ppo_clip_experiment.hpp"

#include "on_policy_kind.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

namespace ppo_clip_kind {
constexpr const char* kSection = "ppo_clip";
}  // namespace ppo_clip_kind

const base::OptionSchema<PpoClipRunOptions>& PpoClipRunOptions::Schema() {
  static const auto schema = on_policy_kind::Schema<PpoClipRunOptions>(ppo_clip_kind::kSection);
  return schema;
}

bool PpoClipRunOptions::IsValid(std::string* why) const {
  return on_policy_kind::IsValid(*this, ppo_clip_kind::kSection, why);
}

namespace ppo_clip_kind {

using Options = PpoClipRunOptions;

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  return on_policy_kind::Execute<search::PpoClip, search::PpoClipIteration>(
      run, run_dir, search::PpoClipMetricsTable(), kSection);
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

}  // namespace ppo_clip_kind

ExperimentKind PpoClipExperimentKind() { return MakeKind(ppo_clip_kind::Spec()); }

}  // namespace rkhs::experiments
