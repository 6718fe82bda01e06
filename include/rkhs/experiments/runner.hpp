// experiments/runner.hpp — results folders, sweeps, shards and resume for `rkhs run` / `rkhs sweep`
// (docs/design.md §8, docs/interfaces.md "Results folder").
//
// A config is a TOML table. Its optional [sweep] table maps dotted keys of the config to lists of
// values ("schedule.power" = [0.2, 0.5, 1.5]; the key `seed` is short for "experiment.seed"); the
// sweep is their Cartesian product. Every run writes results/<experiment>/<run-id>/ with the
// resolved config.toml, metrics.csv and summary.json, built under a temporary name and renamed
// when complete, so a killed sweep restarted redoes only the unfinished runs.
#pragma once

#include <toml++/toml.h>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "rkhs/rl/training_record.hpp"

namespace rkhs::base {
class Comm;  // rkhs/base/comm.hpp
}

namespace rkhs::experiments {

/// A run's checkpoint in its temporary folder (docs/interfaces.md "Checkpoints and --resume"):
/// written by the kinds whose trainers checkpoint (ppo, ppo-clip, trpo), adopted by a --resume
/// run, removed before the folder is published.
inline constexpr const char* kCheckpointFileName = "checkpoint.bin";

/// What the runner needs from an experiment kind (e.g. RKHS-PPO): resolving a config (strict
/// keys, defaults filled in, values validated) and executing one resolved run.
struct ExperimentDriver {
  /// The kind's name, written into every summary.json as `kind` (plots dispatch on it).
  std::string kind;
  /// Returns the resolved config; throws rkhs::Error naming the key and value on a bad config.
  std::function<toml::table(const toml::table& config)> resolve;
  /// Executes one run, writing metrics.csv into `run_dir`; returns the run's summary fields
  /// (final_mean_return, steps_to_threshold, env_steps, ...). Throws on failure.
  std::function<nlohmann::json(const toml::table& resolved, const std::filesystem::path& run_dir)>
      execute;
  /// Optional: the checks of what a run reads from disk (a file a config key names), which
  /// resolve leaves out so that a config stays valid anywhere. RunSweep calls it on every run
  /// it is about to execute, before the first starts; throws rkhs::Error naming the key.
  std::function<void(const toml::table& resolved)> preflight;
  /// Optional: executes one run on the ranks of `comm` (`mpirun -np R rkhs run`,
  /// RunConfigFileOnRanks): every rank calls it with the same resolved config; `run_dir` is the
  /// run folder on rank 0 and empty on the others, which write nothing. Kinds without it run in
  /// one process only.
  std::function<nlohmann::json(const toml::table& resolved, const std::filesystem::path& run_dir,
                               const base::Comm& comm)>
      execute_on_ranks;
  /// Optional, with execute_on_ranks: refuses (rkhs::Error naming the key) a resolved config
  /// that cannot run on `ranks` ranks, before any run starts.
  std::function<void(const toml::table& resolved, int ranks)> check_ranks;
};

/// One run of a sweep.
struct RunSpec {
  std::string experiment;  ///< experiment.name
  std::string run_id;      ///< folder name, e.g. "schedule_power-0.5_seed-3"
  nlohmann::json params;   ///< the swept values, e.g. {"schedule_power": 0.5, "seed": 3}
  toml::table config;      ///< the resolved config of this run
  std::uint64_t seed = 0;
};

/// "i/N" (0 <= i < N): run j belongs to shard j mod N.
struct Shard {
  int index = 0;
  int count = 1;
};
Shard ParseShard(const std::string& text);

/// The most runs one sweep may expand to (the product of its [sweep] list lengths).
inline constexpr std::size_t kMaxRuns = 1'000'000;
/// The most runs one process keeps (those of its shard): a resolved run holds its whole config
/// (a ppo run about 19 KB: 20,000 kept took 382 MB, 10^6 took 11.6 GB and died). A larger sweep
/// runs in shards (--shard i/N).
inline constexpr std::size_t kMaxShardRuns = 20'000;

/// Expands [sweep] into runs (deterministic order: keys sorted, last key fastest), resolving each
/// with the driver (so every bad value is reported before any run starts). Without [sweep],
/// returns the single run of the config. `overrides` ("key=value" strings, TOML values) apply
/// to every run; a swept key that is overridden is no longer swept. Only the runs of `shard`
/// (run j belongs to shard j mod N) are kept: every run is resolved, but memory grows with the
/// shard, not the sweep; a shard of more than kMaxShardRuns runs is refused before any run is
/// resolved (rkhs::Error saying which --shard would do).
std::vector<RunSpec> ExpandRuns(const toml::table& config, const ExperimentDriver& driver,
                                const std::vector<std::string>& overrides = {}, Shard shard = {});

/// A TOML config from its text; a syntax error is an rkhs::Error "config 'SOURCE':LINE: what".
toml::table ParseConfig(std::string_view text, const std::string& source);
/// ParseConfig of a file ("config 'PATH': no such file" if it does not exist).
toml::table LoadConfig(const std::string& path);

struct SweepOptions {
  std::filesystem::path results = "results";
  int jobs = 1;             ///< runs executed concurrently
  int threads_per_run = 1;  ///< OpenMP threads inside each run
  Shard shard;
  /// Progress on stderr: on a terminal one counter line (done, running, elapsed, ETA); otherwise
  /// (nohup, Slurm logs) one line per finished run: id, status, key figure, its time, ETA.
  bool progress = true;
  std::string label = "sweep";  ///< the progress lines' tag: "[sweep]", "[run]"
  /// Redo complete runs whose folder's resolved config differs from the run's (default: refuse
  /// the sweep, naming the differing keys, before any run starts).
  bool rerun_changed = false;
  /// --resume: a run whose killed process left a temporary folder with a checkpoint
  /// (kCheckpointFileName) continues from it (the kind's execute finds the checkpoint in the
  /// run folder it is given); without it such folders are removed like any other.
  bool resume = false;
};

struct SweepResult {
  int total = 0, skipped = 0, completed = 0, failed = 0;
  /// Runs skipped because another live process holds their lock (a second sweep on the folder).
  int in_progress_elsewhere = 0;
  std::vector<nlohmann::json> summaries;  ///< summary.json of every run of this shard
};

/// Runs every run of the shard, skipping those whose folder results/<experiment>/<run-id>/ is
/// complete (summary.json) with the same resolved config (config.toml). A complete folder with a
/// different config is refused (rkhs::Error naming the folders and keys, nothing run) unless
/// options.rerun_changed. Each run is executed under a lock (results/<experiment>/.lock-<run-id>
/// with the owner's pid): a run locked by a live process is skipped and counted in
/// in_progress_elsewhere; a lock of a dead process is taken over. Temporary folders of dead
/// processes (.tmp-<run>-<pid>) are removed at the start, with a line on stderr.
SweepResult RunSweep(const std::vector<RunSpec>& runs, const ExperimentDriver& driver,
                     const SweepOptions& options);

/// Per parameter setting (seeds pooled), as a text table: mean +- std of final_mean_return; the
/// per-batch training figures: the runs that reached the threshold, the median
/// steps_to_threshold, steps_batch_stays and wall_seconds_to_threshold over those runs; then
/// the evaluation-based ones over the runs the criterion applies to (stays_solved not null):
/// solved, the median steps_to_solved over the solved runs, stays solved (bandits: average
/// reward and optimal-arm fraction).
std::string SummaryTable(const std::vector<nlohmann::json>& summaries);

/// "key (was A, now B)" for every leaf that differs between two resolved configs.
std::vector<std::string> ChangedKeys(const toml::table& before, const toml::table& after);

/// TOML text of a config: scalars before sub-tables, floats in their shortest round-trip form
/// (0.99, not 0.98999999999999999), so resolved configs read like hand-written ones.
std::string FormatToml(const toml::table& table);

/// A summary value as JSON (null, integer, real or text).
nlohmann::json ToJson(const rl::SummaryValue& v);
/// The summary.json fields of a trainer's summary: rl::TrainingSummaryFields as JSON (the one
/// writer of those keys; the Python bindings' summary dict reads the same list).
nlohmann::json TrainingSummaryJson(const rl::TrainingSummary& s, std::size_t iterations);

/// The git commit of the source tree the program was built from, or "unknown".
std::string GitCommit();
/// The source folder this program was built from (the plotting scripts, git's commit). Defined
/// alone in source_dir.cpp: the one compilation whose flags carry the absolute path.
std::string SourceDir();

/// Finds a Python interpreter that imports matplotlib ($RKHS_PYTHON, python3 on PATH,
/// /usr/bin/python3); throws rkhs::Error saying what to install if none does.
std::string FindPlotPython();

}  // namespace rkhs::experiments
