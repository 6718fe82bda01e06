// The trpo experiment kind: TOML config <-> TrpoRunOptions and EnvOptions, one run
// (on_policy_kind.hpp, shared with the ppo-clip kind).
#include "rkhs/experiments/trpo_experiment.hpp"

#include "on_policy_kind.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

namespace trpo_kind {
constexpr const char* kSection = "trpo";
}  // namespace trpo_kind

const base::OptionSchema<TrpoRunOptions>& TrpoRunOptions::Schema() {
  static const auto schema = on_policy_kind::Schema<TrpoRunOptions>(trpo_kind::kSection);
  return schema;
}

bool TrpoRunOptions::IsValid(std::string* why) const {
  return on_policy_kind::IsValid(*this, trpo_kind::kSection, why);
}

namespace trpo_kind {

using Options = TrpoRunOptions;

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  return on_policy_kind::Execute<search::Trpo, search::TrpoIteration>(
      run, run_dir, search::TrpoMetricsTable(), kSection);
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "trpo",
      "TRPO (natural gradient by CG on exact Fisher-vector products, KL line search) with GAE "
      "on PPO-clip's MLPs (rkhs::search, seed 003)",
      EnvUse::kRequired,
      "Every key of a trpo config at its default, with its meaning (Spinning Up's trpo\n"
      "defaults for the step). A [sweep] table maps keys to lists, e.g. seed = [0, 1, 2].",
      Execute,
      [](Run<Options>& run) { run.options.trainer.seed = run.options.seed; }};
  return spec;
}

}  // namespace trpo_kind

ExperimentKind TrpoExperimentKind() { return MakeKind(trpo_kind::Spec()); }

}  // namespace rkhs::experiments
