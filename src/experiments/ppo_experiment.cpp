// The RKHS-PPO experiment kind: TOML schema <-> RkhsPpo::Options and EnvOptions, one run.
#include "rkhs/experiments/ppo_experiment.hpp"

#include <cmath>
#include <optional>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/policy_file.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;
namespace ppo_kind {

using policy::RkhsPpo;
using Options = RkhsPpo::Options;

// metrics.csv: the trainer's columns, plus the bandit's fraction of optimal-arm pulls.
base::ColumnTable<policy::IterationSummary> MetricsColumnsFor(int optimal_arm) {
  base::ColumnTable<policy::IterationSummary> table = policy::MetricsTable();
  if (optimal_arm >= 0)
    table.Append({base::Real<policy::IterationSummary>(
        "optimal_action_fraction", [optimal_arm](const policy::IterationSummary& s) {
          std::int64_t total = 0;
          for (auto c : s.action_counts) total += c;
          return total > 0 && optimal_arm < static_cast<int>(s.action_counts.size())
                     ? static_cast<double>(s.action_counts[optimal_arm]) / total
                     : std::nan("");
        })});
  return table;
}

// One run on the ranks of `comm` (one process: a SerialComm). Only rank 0 writes the run folder
// (metrics.csv, checkpoints, policy.bin; the runner summary.json); the others train with it
// (docs/design.md §9) and return an empty summary.
nlohmann::json ExecuteOn(const PpoRunConfig& run, const fs::path& run_dir, const base::Comm& comm) {
  const bool root = comm.rank() == 0;
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  // An environment with a state-independent optimal action (the bandit) reports how often the
  // policy takes it, and its final figure is the last iteration's mean reward.
  const int optimal_arm = env->spec().optimal_action.value_or(-1);

  RkhsPpo trainer(run.options);
  if (comm.size() > 1) trainer.SetComm(&comm);
  std::optional<policy::CsvLogger> metrics;
  // Checkpoints in the run folder; one found there (an adopted --resume folder) is continued
  // (on every rank: rank 0 reads it).
  const std::string config_text = FormatToml(run.toml);
  std::string state;
  base::Collectively(comm, [&] {
    if (!root) return;
    metrics.emplace((run_dir / "metrics.csv").string(), MetricsColumnsFor(optimal_arm));
    if (std::optional<std::string> found = ReadRunCheckpoint(run_dir, config_text))
      state = std::move(*found);
  });
  if (comm.size() > 1) state = comm.BroadcastString(state, 0);
  if (!state.empty())
    trainer.ResumeFrom(std::move(state),
                       root ? (run_dir / kCheckpointFileName).string() : "rank 0's checkpoint");
  if (root) {
    trainer.AddCallback(&*metrics);
    trainer.SetCheckpointSink(
        [&](int, const std::string& bytes) { WriteRunCheckpoint(run_dir, config_text, bytes); });
  }
  const policy::Summary s = trainer.Train(*env);
  if (metrics) metrics->Close();
  if (!s.usable()) throw Error("training failed: " + s.message);
  if (!root) return nlohmann::json::object();
  trainer.policy().Save((run_dir / kPolicyFileName).string(),
                        RunProvenance(run.env_name, run.env, FormatToml(run.toml)));

  nlohmann::json out = TrainingSummaryJson(s, s.iterations.size());
  const bool bandit = optimal_arm >= 0;
  // docs/interfaces.md: the bandit's final figure is the last iteration's mean reward.
  if (bandit && !s.iterations.empty()) {
    const double r = s.iterations.back().mean_reward;
    out["final_mean_return"] = std::isfinite(r) ? nlohmann::json(r) : nlohmann::json();
  }
  if (s.bandwidths.size() > 0)
    out["bandwidths"] =
        std::vector<double>(s.bandwidths.data(), s.bandwidths.data() + s.bandwidths.size());
  out["env"] = run.env_name;
  out["backend"] = run.env.backend;
  out["env_spec"] = EnvSpecBlock(run.env_name, run.env, env->spec());
  if (!s.iterations.empty()) {
    out["final_policy_rkhs_norm"] = s.iterations.back().policy_rkhs_norm;
    out["final_num_centers"] = s.iterations.back().num_centers;
  }
  if (bandit) {
    std::int64_t total = 0, optimal = 0;
    for (const auto& it : s.iterations) {
      for (auto c : it.action_counts) total += c;
      if (optimal_arm < static_cast<int>(it.action_counts.size()))
        optimal += it.action_counts[optimal_arm];
    }
    out["optimal_arm"] = optimal_arm;
    out["optimal_action_fraction"] = total ? static_cast<double>(optimal) / total : 0.0;
    double reward = 0.0;
    for (const auto& it : s.iterations) reward += it.mean_reward * it.samples;
    out["average_reward"] = s.env_steps ? reward / static_cast<double>(s.env_steps) : 0.0;
  }
  return out;
}

nlohmann::json Execute(const PpoRunConfig& run, const fs::path& run_dir) {
  static const base::SerialComm one;
  return ExecuteOn(run, run_dir, one);
}

// What RkhsPpo::Train refuses on several ranks, named by the config key before any run starts.
void CheckRanks(const PpoRunConfig& run, int ranks) {
  const Options& o = run.options;
  const std::string where = "under mpirun (" + std::to_string(ranks) + " ranks): ";
  if (o.policy.representation != policy::Representation::kLandmark)
    throw Error("config key 'policy.representation' = \"" +
                std::string(base::EnumName(o.policy.representation)) + "\": " + where +
                "only policy.representation = \"landmark\" runs on several ranks");
  if (o.collectors < ranks)
    throw Error("config key 'training.collectors' = " + std::to_string(o.collectors) + ": " +
                where +
                "every rank needs a collector (training.collectors >= " + std::to_string(ranks) +
                "; the run does not depend on the rank count for a given training.collectors)");
}

// policy.initial: the resolved config records the file's content hash (policy.initial_hash,
// FNV-1a 64 of its bytes) when the file can be read and the config gives none, so that the run's
// config.toml (and policy.bin's provenance) name the very file it started from, and re-running
// that config checks it is unchanged. A missing file is the preflight's error.
void RecordInitialPolicyHash(PpoRunConfig& run) {
  Options& o = run.options;
  if (o.initial_policy.empty() || !o.initial_policy_hash.empty()) return;
  std::error_code ec;
  if (!fs::is_regular_file(o.initial_policy, ec)) return;
  o.initial_policy_hash = rl::Fnv1a64Hex(base::ReadInputFile(
      o.initial_policy, "config key 'policy.initial'", rl::kMaxPolicyFileBytes));
  if (toml::table* policy = run.toml["policy"].as_table())
    policy->insert_or_assign("initial_hash", o.initial_policy_hash);
}

// The initial policy file, checked before any run starts: it exists, is an RKHS-PPO policy file
// with the recorded hash, and fits the environment and the options as RkhsPpo::Train checks
// (action count, observation size, representation, the landmark span's kernel and sizes).
void PreflightInitialPolicy(const PpoRunConfig& run) {
  const Options& o = run.options;
  if (o.initial_policy.empty()) return;
  if (!fs::exists(o.initial_policy))
    throw Error("config key 'policy.initial' = '" + o.initial_policy +
                "': no such file (a policy.bin of an RKHS-PPO run)");
  const policy::SoftmaxPolicy pi =
      RkhsPpo::LoadInitialPolicy(o.initial_policy, o.initial_policy_hash);
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  RkhsPpo::CheckInitialPolicy(o, env->spec(), pi,
                              "config key 'policy.initial' = '" + o.initial_policy + "'");
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "ppo",
      "RKHS-PPO: KL-regularized policy iteration with fixed-point KRR (docs/design.md §4)",
      EnvUse::kRequired,
      "Every key of an RKHS-PPO config at its default, with its meaning. A [sweep] table maps\n"
      "keys to lists, e.g. \"schedule.power\" = [0.2, 0.5].",
      Execute,
      RecordInitialPolicyHash,
      PreflightInitialPolicy,
      ExecuteOn,
      CheckRanks};
  return spec;
}

}  // namespace ppo_kind

PpoRunConfig ResolvePpoConfig(const toml::table& config) {
  return ResolveRun(ppo_kind::Spec(), config);
}

ExperimentDriver PpoExperimentDriver() { return PpoExperimentKind().driver; }

ExperimentKind PpoExperimentKind() { return MakeKind(ppo_kind::Spec()); }

}  // namespace rkhs::experiments
