// rkhs/experiments/experiment_kind.hpp — the typed experiment kinds and their registry
// (docs/interfaces.md "Experiment kinds"). A config names its kind with `[experiment] kind =
// "..."` ("ppo" when the key is absent); `rkhs run`, `rkhs sweep` and `rkhs run
// --print-defaults --kind K` look the kind up here and know nothing else about it.
//
// A new kind is an Options struct (its fields published once in `static const
// base::OptionSchema<O>& Schema()`, `bool IsValid(std::string*) const`), an Execute function,
// `MakeKind(KindSpec<Options>{name, description, env use, defaults intro, Execute, finish})` in
// the kind's own source, and one line in src/experiments/experiment_kind.cpp's table (or,
// outside the library, one RegisterExperimentKind call: tests/experiments/toy_kind_test.cpp).
// MakeKind reads the config (one reader for every kind: unknown keys, TOML types and values refused
// naming the key, [experiment] name required, [env] through the environment registry), writes
// `--print-defaults` (one writer), and the runner writes summary.json with the kind recorded;
// metrics.csv is a base::ColumnTable of the kind's records.
#pragma once

#include <toml++/toml.h>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments {

struct ExperimentKind {
  std::string name;         ///< the value of [experiment] kind, e.g. "ppo"
  std::string description;  ///< one line for `--help` and error messages
  ExperimentDriver driver;  ///< resolve a config, execute one resolved run
  /// Every key of this kind at its default, with one-line descriptions, as TOML text
  /// (`rkhs run --print-defaults --kind NAME`).
  std::function<std::string()> default_config;
  /// The kind's option fields (its Options schema: key, kind, default, description, bounds),
  /// without [experiment] kind / name and [env] (tests iterate them over every kind).
  std::function<std::vector<base::FieldInfo>()> fields;
};

/// Whether a kind reads an [env] table (name, backend, max_episode_steps, the environment's
/// parameters; `rkhs env info` lists them).
enum class EnvUse {
  kNone,      ///< no [env]: an [env] key is an unknown key
  kRequired,  ///< [env] name must be given (the environment-based learners)
  kOptional,  ///< read when given (reps / more with objective.name = "env"); Finish decides
};

/// A resolved run of a kind with options O: what its Execute gets.
template <typename O>
struct Run {
  std::string experiment;  ///< [experiment] name: results/<experiment>/ holds the runs
  std::string env_name;    ///< [env] name ("" when the kind reads none or none was given)
  envs::EnvOptions env;    ///< the rest of [env]
  O options;               ///< every other key
  toml::table toml;        ///< the resolved config: kind, name, [env] and every field at its value
};

/// summary.json's `env_spec` block of a run on an environment: envs::EnvSpecJson of the built
/// environment (the one writer of an environment's spec, as `rkhs env info` prints it).
nlohmann::json EnvSpecBlock(const std::string& env_name, const envs::EnvOptions& options,
                            const rl::EnvSpec& spec);

/// What defines a kind: MakeKind turns it into an ExperimentKind.
template <typename O>
struct KindSpec {
  std::string name;         ///< [experiment] kind
  std::string description;  ///< one line (`rkhs run --help`, errors)
  EnvUse env = EnvUse::kNone;
  /// The comment that opens `--print-defaults` (lines without '#'; they are added).
  std::string defaults_intro;
  /// Executes one resolved run, writing metrics.csv (and the kind's other files) into the run
  /// folder; returns the kind's summary fields (summary.json). Throws rkhs::Error on failure.
  std::function<nlohmann::json(const Run<O>&, const std::filesystem::path& run_dir)> execute;
  /// Optional: checks and settings after every field was read and O::IsValid passed (copy the
  /// run's seed into a nested trainer, refuse an [env] a setting does not read). Throws
  /// rkhs::Error naming the key.
  std::function<void(Run<O>&)> finish;
  /// Optional: checks of the files a resolved run will read (ExperimentDriver::preflight),
  /// made before any run of a sweep starts. Throws rkhs::Error naming the key.
  std::function<void(const Run<O>&)> preflight = nullptr;
  /// Optional: executes one run on the ranks of `comm` (ExperimentDriver::execute_on_ranks;
  /// run_dir empty on the ranks other than 0), and the check of a run on `ranks` ranks.
  std::function<nlohmann::json(const Run<O>&, const std::filesystem::path& run_dir,
                               const base::Comm& comm)>
      execute_on_ranks = nullptr;
  std::function<void(const Run<O>&, int ranks)> check_ranks = nullptr;
};

namespace internal {
/// What the one config reader found besides the options.
struct ConfigLeaves {
  std::string experiment, env_name;
  envs::EnvOptions env;
};
/// Reads every leaf of `config` for kind `kind`: experiment.kind (must equal `kind`) and
/// experiment.name (required, one folder name), [env] when `env` is not kNone (checked through
/// the registry when given, required for kRequired), and every other leaf through `set(key,
/// text)` after its TOML type was checked against `fields` (unknown keys refused). Every error
/// is an rkhs::Error naming the config key and value.
ConfigLeaves ReadConfig(
    const toml::table& config, const std::string& kind, EnvUse env,
    const std::vector<base::FieldInfo>& fields,
    const std::function<void(const std::string& key, const std::string& text)>& set);
/// Throws rkhs::Error "config: config key 'K' ..." from a validity message that names key K.
[[noreturn]] void ThrowInvalid(const std::vector<std::string>& keys, const std::string& why);
/// The resolved TOML: [experiment] kind and name, [env] when an environment was read, then
/// every (key, text) of the options schema.
toml::table ResolvedToml(const std::string& kind, const ConfigLeaves& leaves,
                         const std::vector<std::pair<std::string, std::string>>& values);
/// `--print-defaults` text: the intro as comments, [experiment] kind and name, [env] when the
/// kind reads one, then every field with its description, choices and bounds, one TOML table
/// per first key segment (deeper segments as dotted keys).
std::string DefaultsText(const std::string& kind, const std::string& intro, EnvUse env,
                         const std::vector<base::FieldInfo>& fields);
}  // namespace internal

/// Reads and validates a config of the kind `spec` describes (the one config reader).
template <typename O>
Run<O> ResolveRun(const KindSpec<O>& spec, const toml::table& config) {
  const base::OptionSchema<O>& schema = O::Schema();
  Run<O> run;
  internal::ConfigLeaves leaves = internal::ReadConfig(
      config, spec.name, spec.env, schema.Fields(),
      [&](const std::string& key, const std::string& text) { schema.Set(run.options, key, text); });
  std::string why;
  if (!run.options.IsValid(&why)) internal::ThrowInvalid(schema.Keys(), why);
  run.toml = internal::ResolvedToml(spec.name, leaves, schema.Values(run.options));
  run.experiment = std::move(leaves.experiment);
  run.env_name = std::move(leaves.env_name);
  run.env = std::move(leaves.env);
  if (spec.finish) spec.finish(run);
  return run;
}

/// The registry entry of a kind: resolve = ResolveRun, execute = spec.execute on the resolved
/// run, default_config = the one defaults writer over O's schema.
template <typename O>
ExperimentKind MakeKind(KindSpec<O> spec) {
  RKHS_CHECK(static_cast<bool>(spec.execute), "experiment kind without execute: " + spec.name);
  auto shared = std::make_shared<const KindSpec<O>>(std::move(spec));
  ExperimentDriver d;
  d.kind = shared->name;
  d.resolve = [shared](const toml::table& c) { return ResolveRun(*shared, c).toml; };
  d.execute = [shared](const toml::table& c, const std::filesystem::path& dir) {
    return shared->execute(ResolveRun(*shared, c), dir);
  };
  if (shared->preflight)
    d.preflight = [shared](const toml::table& c) { shared->preflight(ResolveRun(*shared, c)); };
  if (shared->execute_on_ranks)
    d.execute_on_ranks = [shared](const toml::table& c, const std::filesystem::path& dir,
                                  const base::Comm& comm) {
      return shared->execute_on_ranks(ResolveRun(*shared, c), dir, comm);
    };
  if (shared->check_ranks)
    d.check_ranks = [shared](const toml::table& c, int ranks) {
      shared->check_ranks(ResolveRun(*shared, c), ranks);
    };
  return {shared->name, shared->description, d,
          [shared] {
            return internal::DefaultsText(shared->name, shared->defaults_intro, shared->env,
                                          O::Schema().Fields());
          },
          [] { return O::Schema().Fields(); }};
}

/// Adds a kind to the registry (after the built-in ones), e.g. from a test or a program that
/// links the library: `static const bool registered = RegisterExperimentKind(MakeKind<...>(...))`.
/// Returns true; throws rkhs::Error if a kind of that name exists.
bool RegisterExperimentKind(ExperimentKind kind);

/// The kind used when a config has no [experiment] kind.
inline constexpr std::string_view kDefaultExperimentKind = "ppo";

/// Every registered kind: the built-in table, then RegisterExperimentKind's, in order.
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

/// `mpirun -np R rkhs run` on a config file (docs/design.md §9): every rank loads and expands
/// the config alike (a [sweep] table is ignored, as by RunConfigFile without `sweep`); the kind
/// must have execute_on_ranks (rkhs::Error otherwise, and from its check_ranks). Rank 0 runs
/// the runner (results folders, skips, locks: RunSweep) and, for each run it executes,
/// broadcasts the resolved config, and every rank executes it together; only rank 0 writes.
/// The other ranks return their own count of runs executed and failed.
SweepResult RunConfigFileOnRanks(const std::string& path, const std::vector<std::string>& overrides,
                                 const SweepOptions& options, const base::Comm& comm,
                                 std::vector<RunSpec>* runs = nullptr);

/// The kind a config names ([experiment] kind, a string; "ppo" if absent). Throws rkhs::Error
/// for a non-string or unknown kind.
const ExperimentKind& KindOfConfig(const toml::table& config);

}  // namespace rkhs::experiments
