#include "rkhs/experiments/experiment_kind.hpp"

#include <iostream>
#include <map>
#include <mutex>

#include "config_fields.hpp"
#include "env_config.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/spec_json.hpp"
#include "rkhs/experiments/chain_mirror_descent_experiment.hpp"
#include "rkhs/experiments/fit_q_experiment.hpp"
#include "rkhs/experiments/irl_continuous_experiment.hpp"
#include "rkhs/experiments/irl_experiment.hpp"
#include "rkhs/experiments/itrpo_experiment.hpp"
#include "rkhs/experiments/moto_experiment.hpp"
#include "rkhs/experiments/ppo_clip_experiment.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/experiments/sample_complexity_experiment.hpp"
#include "rkhs/experiments/search_experiment.hpp"
#include "rkhs/experiments/trpo_experiment.hpp"

namespace rkhs::experiments {

namespace internal {

ConfigLeaves ReadConfig(const toml::table& config, const std::string& kind, EnvUse env,
                        const std::vector<base::FieldInfo>& fields,
                        const std::function<void(const std::string&, const std::string&)>& set) {
  ConfigLeaves out;
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  config::Flatten(config, "", leaves);
  bool have_name = false;
  for (const auto& [path, node] : leaves) {
    if (config::ReadExperimentLeaf(path, *node, kind, out.experiment)) {
      have_name = have_name || path == "experiment.name";
      continue;
    }
    if (env != EnvUse::kNone && env_config::ReadEnvLeaf(path, *node, out.env_name, out.env))
      continue;
    config::SetConfigLeaf(fields, path, *node, set);
  }
  if (!have_name) throw Error("config: missing [experiment] name");
  config::CheckExperimentName(out.experiment);
  // A kind that requires an environment runs the default `--print-defaults` shows.
  if (env == EnvUse::kRequired && out.env_name.empty()) out.env_name = env_config::kDefaultEnvName;
  if (env == EnvUse::kRequired || !out.env_name.empty())
    env_config::CheckEnv(out.env_name, out.env);
  return out;
}

void ThrowInvalid(const std::vector<std::string>& keys, const std::string& why) {
  throw Error("config: " + config::QuoteConfigKey(keys, why));
}

toml::table ResolvedToml(const std::string& kind, const ConfigLeaves& leaves,
                         const std::vector<std::pair<std::string, std::string>>& values) {
  toml::table t;
  t.insert("experiment", toml::table{{"kind", kind}, {"name", leaves.experiment}});
  if (!leaves.env_name.empty())
    t.insert("env", env_config::ResolvedEnvTable(leaves.env_name, leaves.env));
  for (const auto& [key, text] : values) config::InsertTyped(t, key, text);
  return t;
}

std::string DefaultsText(const std::string& kind, const std::string& intro, EnvUse env,
                         const std::vector<base::FieldInfo>& fields) {
  std::vector<base::FieldInfo> all = config::ExperimentFields(kind);
  if (env == EnvUse::kRequired)
    for (base::FieldInfo& f : config::EnvFields()) all.push_back(std::move(f));
  all.insert(all.end(), fields.begin(), fields.end());
  std::string header;
  std::size_t start = 0;
  while (start <= intro.size() && !intro.empty()) {
    const std::size_t end = std::min(intro.find('\n', start), intro.size());
    header += "# " + intro.substr(start, end - start) + "\n";
    start = end + 1;
  }
  std::string text = config::CommentedDefaults(header, all);
  if (env == EnvUse::kOptional) {
    // Read only where a setting asks for an environment: shown commented out, so that the
    // defaults stay a valid config of the kind.
    text +=
        "\n# Where a setting reads an environment, an [env] table as the ppo kind's:\n# [env]\n";
    for (const base::FieldInfo& f : config::EnvFields()) {
      toml::table one;
      config::InsertTyped(one, f.key.substr(f.key.find('.') + 1), f.default_text);
      std::string line = FormatToml(one);
      if (!line.empty() && line.back() == '\n') line.pop_back();
      text += "# " + line + "\n";
    }
  }
  return text;
}

}  // namespace internal

nlohmann::json EnvSpecBlock(const std::string& env_name, const envs::EnvOptions& options,
                            const rl::EnvSpec& spec) {
  return nlohmann::json::parse(envs::EnvSpecJson(env_name, options, spec));
}

namespace {

// The built-in kinds, one line each; then the ones added by RegisterExperimentKind.
std::vector<ExperimentKind>& Registry() {
  static std::vector<ExperimentKind> kinds = {
      PpoExperimentKind(),
      IrlTabularExperimentKind(),
      PpoClipExperimentKind(),
      TrpoExperimentKind(),
      ItrpoExperimentKind(),
      RepsExperimentKind(),
      MoreExperimentKind(),
      ImprovementBoundsExperimentKind(),
      ImplicitTrustViExperimentKind(),
      SampleComplexityExperimentKind(),
      IrlContinuousExperimentKind(),
      ChainMirrorDescentExperimentKind(),
      MotoExperimentKind(),
      FitQExperimentKind(),
  };
  return kinds;
}

std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}

}  // namespace

const std::vector<ExperimentKind>& ExperimentKinds() {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  return Registry();
}

bool RegisterExperimentKind(ExperimentKind kind) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  for (const ExperimentKind& k : Registry())
    if (k.name == kind.name)
      throw Error("experiment kind '" + kind.name + "': a kind of that name exists");
  Registry().push_back(std::move(kind));
  return true;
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
  // Only this shard's runs are kept (every run is still resolved, so a bad value anywhere in
  // the sweep is refused before any run starts).
  std::vector<RunSpec> expanded = ExpandRuns(config, driver, overrides, options.shard);
  SweepOptions mine = options;
  mine.shard = Shard{};
  SweepResult result = RunSweep(expanded, driver, mine);
  if (runs != nullptr) *runs = std::move(expanded);
  return result;
}

SweepResult RunConfigFileOnRanks(const std::string& path, const std::vector<std::string>& overrides,
                                 const SweepOptions& options, const base::Comm& comm,
                                 std::vector<RunSpec>* runs) {
  const bool root = comm.rank() == 0;
  toml::table config = LoadConfig(path);
  const ExperimentDriver& driver = KindOfConfig(config).driver;
  if (config.contains("sweep")) {
    if (root)
      std::cerr << "rkhs run: ignoring the [sweep] table of " << path
                << " (use `rkhs sweep` to run it)\n";
    config.erase("sweep");
  }
  std::vector<RunSpec> expanded = ExpandRuns(config, driver, overrides, options.shard);
  if (!driver.execute_on_ranks)
    throw Error("experiment kind '" + driver.kind + "': under mpirun (" +
                std::to_string(comm.size()) +
                " ranks) only kinds ppo (policy.representation = \"landmark\") and fit-q run "
                "on several ranks; run it without mpirun");
  if (driver.check_ranks)
    for (const RunSpec& r : expanded) driver.check_ranks(r.config, comm.size());
  SweepOptions mine = options;
  mine.shard = Shard{};
  mine.jobs = 1;  // MPI is called from the main thread only
  SweepResult result;
  constexpr const char* kEnd = "end";
  if (root) {
    ExperimentDriver on_ranks = driver;
    on_ranks.execute = [&](const toml::table& resolved, const std::filesystem::path& dir) {
      comm.BroadcastString("run\n" + FormatToml(resolved), 0);
      return driver.execute_on_ranks(resolved, dir, comm);
    };
    try {
      result = RunSweep(expanded, on_ranks, mine);
    } catch (...) {
      comm.BroadcastString(kEnd, 0);
      throw;
    }
    comm.BroadcastString(kEnd, 0);
  } else {
    for (;;) {
      const std::string message = comm.BroadcastString("", 0);
      if (message == kEnd) break;
      const toml::table resolved = ParseConfig(std::string_view(message).substr(4), "rank 0's run");
      ++result.total;
      try {
        driver.execute_on_ranks(resolved, {}, comm);
        ++result.completed;
      } catch (const std::exception&) {
        ++result.failed;  // rank 0 reports it (the same agreed error)
      }
    }
  }
  if (runs != nullptr) *runs = std::move(expanded);
  return result;
}

}  // namespace rkhs::experiments
