// rkhs/experiments/experiment_kind.hpp — the registry of experiment kinds (INTERFACES.md
// "Experiment kinds"). A config names its kind with `[experiment] kind = "..."` ("ppo" when the
// key is absent); `rkhs run`, `rkhs sweep` and `rkhs run --print-defaults --kind K` look the
// kind up here and know nothing else about it.
//
// A new kind (irl-tabular, sample-complexity, reps, ...) is one function returning its
// ExperimentKind, and one line in src/experiments/experiment_kind.cpp's table.
#pragma once

#include <toml++/toml.h>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments {

struct ExperimentKind {
  std::string name;         ///< the value of [experiment] kind, e.g. "ppo"
  std::string description;  ///< one line for `--help` and error messages
  ExperimentDriver driver;  ///< resolve a config, execute one resolved run
  /// Every key of this kind at its default, with one-line descriptions, as TOML text
  /// (`rkhs run --print-defaults --kind NAME`).
  std::function<std::string()> default_config;
};

/// The kind used when a config has no [experiment] kind.
inline constexpr std::string_view kDefaultExperimentKind = "ppo";

/// Every registered kind, in registration order.
const std::vector<ExperimentKind>& ExperimentKinds();
/// Their names.
std::vector<std::string> ExperimentKindNames();
/// The kind called `name`; throws rkhs::Error "FIELD = 'NAME': unknown experiment kind
/// (known: ...)".
const ExperimentKind& FindExperimentKind(std::string_view name,
                                         std::string_view field = "experiment.kind");
/// `rkhs run` / `rkhs sweep` on a config file: loads it, finds its kind, expands its runs with
/// `overrides` ("key=value", TOML values; --set) and runs them with `options`. Without `sweep`
/// (rkhs run) a [sweep] table is ignored, with a line on stderr saying so. The expanded runs are
/// stored in *runs if given. Throws rkhs::Error naming the file, key and value on a bad config.
SweepResult RunConfigFile(const std::string& path, const std::vector<std::string>& overrides,
                          const SweepOptions& options, bool sweep,
                          std::vector<RunSpec>* runs = nullptr);

/// The kind a config names ([experiment] kind, a string; "ppo" if absent). Throws rkhs::Error
/// for a non-string or unknown kind.
const ExperimentKind& KindOfConfig(const toml::table& config);

}  // namespace rkhs::experiments
