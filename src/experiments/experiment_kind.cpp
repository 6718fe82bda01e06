#include "rkhs/experiments/experiment_kind.hpp"

#include <iostream>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/experiments/chain_mirror_descent_experiment.hpp"
#include "rkhs/experiments/irl_continuous_experiment.hpp"
#include "rkhs/experiments/irl_experiment.hpp"
#include "rkhs/experiments/ppo_clip_experiment.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/experiments/sample_complexity_experiment.hpp"
#include "rkhs/experiments/search_experiment.hpp"

namespace rkhs::experiments {

const std::vector<ExperimentKind>& ExperimentKinds() {
  // The table of kinds: one line per kind.
  static const std::vector<ExperimentKind> kinds = {
      PpoExperimentKind(),
      IrlTabularExperimentKind(),
      PpoClipExperimentKind(),
      RepsExperimentKind(),
      MoreExperimentKind(),
      ImprovementBoundsExperimentKind(),
      ImplicitTrustViExperimentKind(),
      SampleComplexityExperimentKind(),
      IrlContinuousExperimentKind(),
      ChainMirrorDescentExperimentKind(),
  };
  return kinds;
}

std::vector<std::string> ExperimentKindNames() {
  std::vector<std::string> names;
  for (const auto& k : ExperimentKinds()) names.push_back(k.name);
  return names;
}

const ExperimentKind& FindExperimentKind(std::string_view name, std::string_view field) {
  for (const auto& k : ExperimentKinds())
    if (k.name == name) return k;
  throw Error(
      std::string(field) + " = '" + std::string(name) +
      "': unknown experiment kind (known: " + base::JoinAlternatives(ExperimentKindNames()) + ")");
}

const ExperimentKind& KindOfConfig(const toml::table& config) {
  const toml::node* node = config.at_path("experiment.kind").node();
  if (node == nullptr) return FindExperimentKind(kDefaultExperimentKind);
  const auto* text = node->as_string();
  if (text == nullptr) throw Error("config key 'experiment.kind': expected a string");
  return FindExperimentKind(text->get());
}

SweepResult RunConfigFile(const std::string& path, const std::vector<std::string>& overrides,
                          const SweepOptions& options, bool sweep, std::vector<RunSpec>* runs) {
  toml::table config = LoadConfig(path);
  const ExperimentDriver& driver = KindOfConfig(config).driver;
  if (!sweep && config.contains("sweep")) {
    std::cerr << "rkhs run: ignoring the [sweep] table of " << path
              << " (use `rkhs sweep` to run it)\n";
    config.erase("sweep");
  }
  std::vector<RunSpec> expanded = ExpandRuns(config, driver, overrides);
  SweepResult result = RunSweep(expanded, driver, options);
  if (runs != nullptr) *runs = std::move(expanded);
  return result;
}

}  // namespace rkhs::experiments
