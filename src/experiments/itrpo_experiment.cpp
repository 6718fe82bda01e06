// The itrpo experiment kind: TOML config <-> ItrpoRunOptions and EnvOptions, one run
// (on_policy_kind.hpp, shared with the ppo-clip and trpo kinds).
#include "rkhs/experiments/itrpo_experiment.hpp"

#include "on_policy_kind.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/experiments/option_json.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

namespace itrpo_kind {
constexpr const char* kSection = "itrpo";
}  // namespace itrpo_kind

const base::OptionSchema<ItrpoRunOptions>& ItrpoRunOptions::Schema() {
  static const auto schema = on_policy_kind::Schema<ItrpoRunOptions>(itrpo_kind::kSection);
  return schema;
}

bool ItrpoRunOptions::IsValid(std::string* why) const {
  return on_policy_kind::IsValid(*this, itrpo_kind::kSection, why);
}

namespace itrpo_kind {

using Options = ItrpoRunOptions;

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  return on_policy_kind::Execute<search::Itrpo, search::ItrpoIteration>(
      run, run_dir, search::ItrpoMetricsTable(), kSection,
      [](const search::Itrpo::Summary& s, nlohmann::json& out) {
        out["gradient_steps"] = s.updates;
        if (s.dataset_transitions == 0) return;
        out["offline_dataset_transitions"] = s.dataset_transitions;
        out["behaviour_nll"] = NumberOrNull(s.behaviour_nll);
        out["behaviour_eval_return"] = NumberOrNull(s.behaviour_eval_return);
      });
}

// The offline data set exists and is a readable file of bounded size (before any run starts).
void Preflight(const Run<Options>& run) {
  const std::string& path = run.options.trainer.offline_dataset;
  if (path.empty()) return;
  if (!fs::is_regular_file(path))
    throw Error("config key 'itrpo.offline_dataset' = '" + path +
                "': no such file (write one with `rkhs irl demos --expert POLICY`)");
  base::CheckInputFile(path, "config key 'itrpo.offline_dataset'", base::kMaxCsvFileBytes);
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "itrpo",
      "implicit trust-region policy optimization: behaviour-regularized soft actor-critic with "
      "the shaped reward r + tau alpha log(pi / pi_beta), replay, pi_beta a lagged copy of the "
      "actor (rkhs::search, seed 002)",
      EnvUse::kRequired,
      "Every key of an itrpo config at its default, with its meaning. A [sweep] table maps keys\n"
      "to lists, e.g. seed = [0, 1, 2] or itrpo.tau = [0.0, 0.5, 0.9, 1.0].",
      Execute,
      [](Run<Options>& run) { run.options.trainer.seed = run.options.seed; },
      Preflight};
  return spec;
}

}  // namespace itrpo_kind

ExperimentKind ItrpoExperimentKind() { return MakeKind(itrpo_kind::Spec()); }

}  // namespace rkhs::experiments
