// `rkhs run`, `rkhs sweep`, `rkhs plot`: the experiment runner (docs/design.md §8).
#include <omp.h>

#include <algorithm>
#include <filesystem>
#include <iostream>

#include "command.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/process.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::cli {
namespace fs = std::filesystem;
namespace {

struct RunArgs {
  std::string config, results = "results", shard = "0/1";
  std::vector<std::string> set;
  std::string kind;
  int threads = 0, jobs = 0;
  bool print_defaults = false, no_progress = false, rerun_changed = false, resume = false;
};

void PrintSummary(const experiments::SweepResult& r, const std::vector<experiments::RunSpec>& runs,
                  const fs::path& results) {
  std::cout << "\n" << experiments::SummaryTable(r.summaries);
  std::cout << r.completed << " completed, " << r.skipped << " skipped (already complete), "
            << r.failed << " failed, " << r.in_progress_elsewhere << " in progress elsewhere, of "
            << r.total << " runs in this shard\n";
  if (!runs.empty())
    std::cout << "results: " << (results / runs.front().experiment).string() << "\n";
}

int RunCommand(const RunArgs& args, bool sweep) {
  if (args.print_defaults) {
    const std::string kind =
        args.kind.empty() ? std::string(experiments::kDefaultExperimentKind) : args.kind;
    std::cout << experiments::FindExperimentKind(kind, "--kind").default_config();
    return 0;
  }
  if (!args.kind.empty())
    throw Error("--kind: only with --print-defaults (a config names its kind)");
  if (args.config.empty()) throw Error("CONFIG: a config file is required");
  // Under mpirun (docs/design.md §9): `rkhs run` trains one run on every rank together; a
  // sweep stays one process (its runs in parallel: --jobs, over machines: --shard).
  const int launched = base::LaunchedSize();
  if (sweep && launched > 1)
    throw Error("rkhs sweep: under mpirun (" + std::to_string(launched) +
                " ranks): a sweep runs in one process (--jobs J runs in parallel, --shard i/N "
                "across machines); mpirun runs one config: mpirun -np R rkhs run CONFIG");
  const int cores = static_cast<int>(omp_get_num_procs());
  CheckThreads("--threads", args.threads);
  if (args.jobs < 0 || args.jobs > 1024)
    throw Error(FieldValue("--jobs", args.jobs) + ": must be in [0, 1024]");
  experiments::SweepOptions options;
  options.results = args.results;
  options.shard = experiments::ParseShard(args.shard);
  options.progress = !args.no_progress;
  options.rerun_changed = args.rerun_changed;
  options.resume = args.resume;
  options.label = sweep ? "sweep" : "run";
  // Runs in parallel (sweep: one per core by default) and OpenMP threads inside each run (by
  // default the cores left per job, at least 1). Results do not depend on either.
  options.jobs = sweep ? (args.jobs > 0 ? args.jobs : cores) : 1;
  // The process-wide count (base/threads.hpp) is --threads; base::Threads() is OMP_NUM_THREADS
  // or the cores without it. Each job's worker runs with threads_per_run (its override).
  if (args.threads > 0) base::SetThreads(args.threads);
  options.threads_per_run =
      args.threads > 0 ? args.threads : std::max(1, base::Threads() / options.jobs);
  std::vector<experiments::RunSpec> runs;
  const base::Comm& comm = base::WorldComm();
  if (comm.size() > 1) {
    const experiments::SweepResult r =
        experiments::RunConfigFileOnRanks(args.config, args.set, options, comm, &runs);
    if (comm.rank() == 0) PrintSummary(r, runs, options.results);
    return r.failed == 0 ? 0 : 1;
  }
  const experiments::SweepResult r =
      experiments::RunConfigFile(args.config, args.set, options, sweep, &runs);
  PrintSummary(r, runs, options.results);
  return r.failed == 0 ? 0 : 1;
}

void AddRunOptions(CLI::App* cmd, const std::shared_ptr<RunArgs>& args, bool sweep) {
  cmd->add_option("CONFIG", args->config, "experiment config (TOML)");
  cmd->add_option("--results", args->results, "results directory")->capture_default_str();
  cmd->add_option("--set", args->set, "override a config key: key=value (TOML value), repeatable");
  cmd->add_flag("--print-defaults", args->print_defaults,
                "print every config key of an experiment kind with its default and description");
  cmd->add_option("--kind", args->kind,
                  "with --print-defaults: the experiment kind (" +
                      base::JoinAlternatives(experiments::ExperimentKindNames()) + "; default " +
                      std::string(experiments::kDefaultExperimentKind) + ")");
  cmd->add_flag("--no-progress", args->no_progress, "no progress line");
  cmd->add_flag("--rerun-changed", args->rerun_changed,
                "redo complete runs whose results folder holds another config (default: refuse)");
  cmd->add_flag("--resume", args->resume,
                "continue runs a killed process left unfinished from their last checkpoint "
                "(training.checkpoint_every; default: start them again)");
  if (sweep) {
    cmd->add_option("--jobs", args->jobs, "runs in parallel (0: one per core)")
        ->capture_default_str();
    cmd->add_option("--threads", args->threads,
                    "OpenMP threads inside each run (0: OMP_NUM_THREADS or the cores, divided by "
                    "--jobs, at least 1; with the defaults each run gets 1 thread)")
        ->capture_default_str();
    cmd->add_option("--shard", args->shard,
                    "run only shard i of N (0-based): run j belongs to shard j mod N")
        ->capture_default_str();
  } else {
    cmd->add_option("--threads", args->threads, "OpenMP threads of the run (0: all cores)")
        ->capture_default_str();
  }
}

int PlotCommand(const std::string& dir, const std::string& x) {
  if (!fs::is_directory(dir)) throw Error("RESULTS_DIR = '" + dir + "': not a directory");
  const std::string python = experiments::FindPlotPython();
  const std::string script = experiments::SourceDir() + "/experiments/plot/plot_results.py";
  if (!fs::exists(script)) throw Error("plot: script not found: " + script);
  // An argument vector: the folder name reaches the script as one argument, whatever it holds.
  const int rc = base::RunProgram({python, script, "--x", x, "--", dir});
  if (rc < 0) throw Error("plot: cannot start " + python);
  return rc == 0 ? 0 : 1;
}

void InstallRunCommands(CLI::App& app) {
  auto run_args = std::make_shared<RunArgs>();
  CLI::App* run = app.add_subcommand("run", "Run one experiment from a TOML config");
  AddRunOptions(run, run_args, false);
  run->callback([run_args] {
    if (const int rc = RunCommand(*run_args, false); rc != 0) throw CLI::RuntimeError(rc);
  });

  auto sweep_args = std::make_shared<RunArgs>();
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Run the Cartesian product of a config's [sweep] lists (resumable, shardable)");
  AddRunOptions(sweep, sweep_args, true);
  sweep->callback([sweep_args] {
    if (const int rc = RunCommand(*sweep_args, true); rc != 0) throw CLI::RuntimeError(rc);
  });

  auto dir = std::make_shared<std::string>();
  auto x = std::make_shared<std::string>("iteration");
  CLI::App* plot = app.add_subcommand(
      "plot",
      "PNG plots of results/<experiment> (mean +- std over seeds, moving averages, heat maps)");
  plot->add_option("RESULTS_DIR", *dir, "results/<experiment> or results/")->required();
  plot->add_option("--x", *x, "x axis: iteration or env_steps")
      ->check(CLI::IsMember({"iteration", "env_steps"}))
      ->capture_default_str();
  plot->callback([dir, x] {
    if (const int rc = PlotCommand(*dir, *x); rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallRunCommands);

}  // namespace rkhs::cli
