// The experiment runner from Python: rkhs.run / rkhs.sweep do what `rkhs run` / `rkhs sweep`
// do (the same results folders, resume, shards), and return the runs' summaries.
#include <omp.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "options.hpp"
#include "rkhs/base/limits.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::python {
namespace {

py::object JsonToPython(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump());
}

py::dict RunConfig(const std::string& config, const std::string& results, int jobs, int threads,
                   const std::string& shard, const std::vector<std::string>& overrides,
                   bool rerun_changed, bool progress, bool sweep) {
  if (jobs < 1 || jobs > 1024)
    throw base::Error("jobs = " + std::to_string(jobs) + ": must be in [1, 1024]");
  if (threads < 0 || threads > base::kMaxThreads)
    throw base::Error("threads = " + std::to_string(threads) + ": must be in [0, " +
                      std::to_string(base::kMaxThreads) + "]");
  experiments::SweepOptions o;
  o.results = results;
  o.jobs = sweep ? jobs : 1;
  o.threads_per_run = threads > 0 ? threads : std::max(1, base::Threads() / o.jobs);
  o.shard = experiments::ParseShard(shard);
  o.progress = progress;
  o.rerun_changed = rerun_changed;
  o.label = sweep ? "sweep" : "run";
  std::vector<experiments::RunSpec> runs;
  experiments::SweepResult r;
  {
    ReleasedGil release;
    r = experiments::RunConfigFile(config, overrides, o, sweep, &runs);
  }
  py::dict d;
  d["total"] = r.total;
  d["completed"] = r.completed;
  d["skipped"] = r.skipped;
  d["failed"] = r.failed;
  d["in_progress_elsewhere"] = r.in_progress_elsewhere;
  py::list summaries;
  for (const auto& s : r.summaries) summaries.append(JsonToPython(s));
  d["summaries"] = summaries;
  d["results_dir"] = runs.empty() ? std::string() : (o.results / runs.front().experiment).string();
  d["table"] = experiments::SummaryTable(r.summaries);
  return d;
}

}  // namespace

void BindExperiments(py::module_& m) {
  m.def(
      "sweep",
      [](const std::string& config, const std::string& results, int jobs, int threads,
         const std::string& shard, const std::vector<std::string>& overrides, bool rerun_changed,
         bool progress) {
        return RunConfig(config, results, jobs, threads, shard, overrides, rerun_changed, progress,
                         true);
      },
      py::arg("config"), py::arg("results") = "results", py::arg("jobs") = 1,
      py::arg("threads") = 1, py::arg("shard") = "0/1",
      py::arg("overrides") = std::vector<std::string>{}, py::arg("rerun_changed") = false,
      py::arg("progress") = false,
      "`rkhs sweep CONFIG`: every run of the config's [sweep] (resumable: complete runs are "
      "skipped; shard 'i/N'), `jobs` in parallel with `threads` OpenMP threads each (0: the cores "
      "divided by jobs). overrides: 'key=value' strings as --set. Returns a dict: total, "
      "completed, skipped, failed, in_progress_elsewhere, summaries (each run's summary.json), "
      "results_dir, table (the text table `rkhs sweep` prints). The GIL is released while it "
      "runs.");
  m.def(
      "run",
      [](const std::string& config, const std::string& results, int threads,
         const std::vector<std::string>& overrides, bool rerun_changed, bool progress) {
        return RunConfig(config, results, 1, threads, "0/1", overrides, rerun_changed, progress,
                         false);
      },
      py::arg("config"), py::arg("results") = "results", py::arg("threads") = 0,
      py::arg("overrides") = std::vector<std::string>{}, py::arg("rerun_changed") = false,
      py::arg("progress") = false, "`rkhs run CONFIG`: one run ([sweep] ignored); as sweep().");
  m.def("experiment_kinds", &experiments::ExperimentKindNames, "The registered experiment kinds.");
  m.def(
      "default_config",
      [](const std::string& kind) {
        return experiments::FindExperimentKind(kind, "kind").default_config();
      },
      py::arg("kind") = "ppo",
      "Every config key of an experiment kind with its default and description (TOML text, "
      "`rkhs run --print-defaults --kind KIND`).");
}

}  // namespace rkhs::python
