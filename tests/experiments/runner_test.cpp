// The experiment runner: sweep expansion, shards, resume after a kill, failure reporting.
// A small fake experiment kind stands in for RKHS-PPO, so the runner's own logic is tested
// alone; the PPO driver's config handling is tested in experiments_ppo_test.cpp.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "rkhs/base/error.hpp"
#include "rkhs/experiments/runner.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace runner_test {
namespace fs = std::filesystem;

// A fake experiment: metrics.csv holds values derived from the seed and the parameter x; each
// execution appends its run's seed and x to `log` (to count executions across processes).
ExperimentDriver FakeDriver(const fs::path& log, int sleep_ms = 0) {
  ExperimentDriver d;
  d.resolve = [](const toml::table& cfg) {
    for (const auto& [k, v] : cfg)
      if (k.str() != "experiment" && k.str() != "model")
        throw Error("config: unknown table [" + std::string(k.str()) + "]");
    toml::table r = cfg;
    if (!r["experiment"]["name"].value<std::string>())
      throw Error("config: missing experiment.name");
    if (!r["experiment"]["seed"]) r["experiment"].as_table()->insert("seed", 0);
    if (!r["model"]["x"]) {
      if (!r["model"]) r.insert("model", toml::table{});
      r["model"].as_table()->insert("x", 1.0);
    }
    if (r["model"]["x"].value<double>().value_or(-1) < 0)
      throw Error(FieldValue("model.x", *r["model"]["x"].value<double>()) + ": must be >= 0");
    return r;
  };
  d.execute = [log, sleep_ms](const toml::table& cfg, const fs::path& dir) {
    const auto seed = *cfg["experiment"]["seed"].value<std::int64_t>();
    const double x = *cfg["model"]["x"].value<double>();
    if (x == 13.0) throw Error("unlucky x");
    if (sleep_ms) std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms));
    std::ofstream(dir / "metrics.csv") << "iteration,value\n1," << seed * x << "\n";
    std::ofstream(log, std::ios::app) << seed << " " << x << "\n";
    return nlohmann::json{{"final_mean_return", seed * x}, {"steps_to_threshold", nullptr}};
  };
  return d;
}

class Runner : public ::testing::Test {
 protected:
  int LogLines() const {
    std::ifstream in(dir_ / "log");
    int n = 0;
    for (std::string line; std::getline(in, line);) ++n;
    return n;
  }
  // Sweep options writing under dir_/results, without a progress line.
  SweepOptions QuietOptions() const {
    SweepOptions o;
    o.results = dir_ / "results";
    o.progress = false;
    return o;
  }
  // A child process running the sweep of `runs` with `o`, each run taking `sleep_ms`: its pid
  // (negative if fork failed).
  pid_t SweepInAChild(const std::vector<RunSpec>& runs, const SweepOptions& o, int sleep_ms) const {
    const pid_t child = fork();
    if (child == 0) {
      RunSweep(runs, FakeDriver(dir_ / "log", sleep_ms), o);
      _exit(0);
    }
    return child;
  }
  rkhs::testing::TempDir tmp_{"runner"};
  const fs::path& dir_ = tmp_.path();
};

toml::table Config() {
  return toml::parse(R"(
[experiment]
name = "fake"
[sweep]
"model.x" = [0.5, 2.0, 3.0]
seed = [0, 1, 2, 3]
)");
}

TEST_F(Runner, SweepIsTheCartesianProductWithNamedParams) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  ASSERT_EQ(runs.size(), 12u);
  std::set<std::string> ids;
  for (const auto& r : runs) ids.insert(r.run_id);
  EXPECT_EQ(ids.size(), 12u);  // distinct folders
  EXPECT_EQ(runs[0].run_id, "model_x-0.5_seed-0");
  EXPECT_EQ(runs[5].params["model_x"], 2.0);
  EXPECT_EQ(runs[5].params["seed"], 1);
  EXPECT_EQ(runs[5].seed, 1u);
  EXPECT_EQ(*runs[5].config["model"]["x"].value<double>(), 2.0);
  EXPECT_FALSE(runs[5].config.contains("sweep"));
}

TEST_F(Runner, ShardsPartitionTheRunsExactly) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  std::multiset<std::string> seen;
  for (int i = 0; i < 5; ++i) {
    SweepOptions o = QuietOptions();
    o.shard = ParseShard(std::to_string(i) + "/5");
    const SweepResult r = RunSweep(runs, FakeDriver(dir_ / "log"), o);
    for (const auto& s : r.summaries) seen.insert(s["run_id"].get<std::string>());
  }
  ASSERT_EQ(seen.size(), runs.size());
  for (const auto& r : runs) EXPECT_EQ(seen.count(r.run_id), 1u) << r.run_id;
  EXPECT_EQ(LogLines(), 12);
  EXPECT_THROW(ParseShard("5/5"), Error);
  EXPECT_THROW(ParseShard("1-2"), Error);
  EXPECT_THROW(ParseShard("-1/2"), Error);
}

// Hardening, item 4: a sweep keeps only its shard's runs (a resolved run holds its whole config;
// 10^6 of them took 11.6 GB), the same runs RunSweep's sharding picks, and a shard larger than
// kMaxShardRuns is refused before anything is resolved.
toml::table SweepOf(int a, int b) {
  toml::table cfg = toml::parse("[experiment]\nname = \"big\"\n");
  toml::array xs, seeds;
  for (int i = 0; i < a; ++i) xs.push_back(0.5 * i);
  for (int i = 0; i < b; ++i) seeds.push_back(i);
  cfg.insert("sweep", toml::table{{"model.x", xs}, {"seed", seeds}});
  return cfg;
}

TEST_F(Runner, ExpansionKeepsOnlyTheShardAndBoundsIt) {
  const auto all = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  for (int i = 0; i < 5; ++i) {
    const auto mine = ExpandRuns(Config(), FakeDriver(dir_ / "log"), {}, Shard{i, 5});
    std::vector<std::string> expected;
    for (std::size_t j = static_cast<std::size_t>(i); j < all.size(); j += 5)
      expected.push_back(all[j].run_id);
    std::vector<std::string> got;
    for (const auto& r : mine) got.push_back(r.run_id);
    EXPECT_EQ(got, expected) << i;
  }
  // 10^6 runs: refused at once, saying how to shard.
  const auto t0 = std::chrono::steady_clock::now();
  try {
    ExpandRuns(SweepOf(1000, 1000), FakeDriver(dir_ / "log"));
    ADD_FAILURE() << "a sweep of 10^6 runs was expanded in one process";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "config: [sweep] has 1000000 runs; one process runs at most 20000 (kMaxShardRuns): "
              "run it in shards, --shard i/50 or more");
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  // 10^5 runs in shards of 1000: every run is resolved (validated), only the shard is kept.
  const auto shard = ExpandRuns(SweepOf(1000, 100), FakeDriver(dir_ / "log"), {}, Shard{3, 100});
  ASSERT_EQ(shard.size(), 1000u);
  EXPECT_EQ(shard[0].run_id, "model_x-0_seed-3");
  EXPECT_EQ(shard[1].run_id, "model_x-0.5_seed-3");
}

TEST_F(Runner, ASweepKilledAndRestartedRedoesOnlyUnfinishedRuns) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  SweepOptions o = QuietOptions();
  // A child process runs the sweep slowly and is killed (SIGKILL) after a few runs.
  const pid_t child = SweepInAChild(runs, o, 150);
  ASSERT_GE(child, 0);
  const fs::path exp = o.results / "fake";
  // Published runs: run folders with summary.json. A run's temporary folder holds its
  // summary.json for a moment before the rename publishes it; one killed in that moment is
  // unfinished (the restart redoes it), so temporary folders are not counted.
  auto complete = [&] {
    int n = 0;
    if (!fs::exists(exp)) return 0;
    for (const auto& e : fs::directory_iterator(exp)) {
      const std::string name = e.path().filename().string();
      if (name.rfind(".tmp-", 0) != 0 && fs::exists(e.path() / "summary.json")) ++n;
    }
    return n;
  };
  while (complete() < 4) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  const int done_before = complete();
  const int executed_before = LogLines();
  ASSERT_LT(done_before, 12);
  // A killed run leaves at most a temporary folder and its lock, never a run folder without
  // summary.json (the restart below removes the one and takes the other over).
  for (const auto& e : fs::directory_iterator(exp)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(".tmp-", 0) != 0 && name.rfind(".lock-", 0) != 0) {
      EXPECT_TRUE(fs::exists(e.path() / "summary.json")) << name;
    }
  }
  const SweepResult r = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  EXPECT_EQ(r.skipped, done_before);
  EXPECT_EQ(r.completed, 12 - done_before);
  // Executions after the restart: exactly the unfinished runs. (A run killed between its
  // metrics and its rename was executed twice; it has no summary, so it is unfinished.)
  EXPECT_EQ(LogLines() - executed_before, 12 - done_before);
  EXPECT_EQ(complete(), 12);
  for (const auto& e : fs::directory_iterator(exp)) {
    const std::string name = e.path().filename().string();
    EXPECT_NE(name.rfind(".tmp-", 0), 0u) << "left behind: " << name;
    EXPECT_NE(name.rfind(".lock-", 0), 0u) << "left behind: " << name;
  }
}

TEST_F(Runner, AFailedRunIsReportedAndRedoneOnResume) {
  toml::table cfg = Config();
  (*cfg["sweep"].as_table()).insert_or_assign("model.x", toml::array{1.0, 13.0});
  const auto runs = ExpandRuns(cfg, FakeDriver(dir_ / "log"));
  SweepOptions o = QuietOptions();
  o.jobs = 2;
  const SweepResult r = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  EXPECT_EQ(r.failed, 4);
  EXPECT_EQ(r.completed, 4);
  std::ifstream in(o.results / "fake" / "model_x-13_seed-2" / "summary.json");
  ASSERT_TRUE(in) << "failed runs keep their summary";
  const auto s = nlohmann::json::parse(in);
  EXPECT_EQ(s["status"], "failed");
  EXPECT_EQ(s["message"], "unlucky x");
  const SweepResult again = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  EXPECT_EQ(again.skipped, 4);
  EXPECT_EQ(again.failed, 4);
}

TEST_F(Runner, BadConfigsAndOverridesNameTheKey) {
  auto message = [&](const toml::table& cfg, std::vector<std::string> set = {}) -> std::string {
    try {
      ExpandRuns(cfg, FakeDriver(dir_ / "log"), set);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message(Config(), {"model.x=-2"}).find("model.x = -2"), std::string::npos);
  EXPECT_NE(message(Config(), {"model.x"}).find("key=value"), std::string::npos);
  toml::table bad = Config();
  bad.insert("oops", toml::table{});
  EXPECT_NE(message(bad).find("[oops]"), std::string::npos);
  toml::table empty_list = Config();
  (*empty_list["sweep"].as_table()).insert_or_assign("model.x", toml::array{});
  EXPECT_NE(message(empty_list).find("sweep.model.x"), std::string::npos);
}

// An unquoted string in --set gets the hint to quote it (TOML needs "box2d", not box2d).
TEST_F(Runner, AnUnquotedStringInSetSaysToQuoteIt) {
  try {
    ExpandRuns(Config(), FakeDriver(dir_ / "log"), {"env.backend=box2d"});
    ADD_FAILURE() << "accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "a string must be quoted in TOML: --set 'env.backend=\"box2d\"'"),
              std::string::npos)
        << e.what();
  }
  try {
    ExpandRuns(Config(), FakeDriver(dir_ / "log"), {"model.x=[1,"});
    ADD_FAILURE() << "accepted";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).find("quoted"), std::string::npos) << e.what();  // not a word
  }
}

// A --results that is a file fails once, before any run starts, and nothing is executed.
TEST_F(Runner, AResultsPathThatIsAFileFailsBeforeAnyRun) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  std::ofstream(dir_ / "afile") << "x\n";
  for (const fs::path& results : {dir_ / "afile", dir_ / "afile" / "sub"}) {
    SweepOptions o;
    o.results = results;
    o.progress = false;
    try {
      RunSweep(runs, FakeDriver(dir_ / "log"), o);
      ADD_FAILURE() << "accepted " << results;
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind("--results", 0), 0u) << e.what();
    }
  }
  EXPECT_EQ(LogLines(), 0);  // no run executed
}

// Without a terminal (here: stderr captured to a file) every finished run prints one line with
// its id, status, key figure, time and the ETA; the label is the caller's ("[run]").
TEST_F(Runner, WithoutATerminalEachFinishedRunPrintsOneLine) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  SweepOptions o;
  o.results = dir_ / "results";
  o.label = "run";
  ::testing::internal::CaptureStderr();
  const SweepResult r = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  const std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_EQ(r.completed, static_cast<int>(runs.size()));
  std::istringstream lines(err);
  int n = 0;
  for (std::string line; std::getline(lines, line);) {
    ++n;
    EXPECT_EQ(line.rfind("[run] " + std::to_string(n) + "/" + std::to_string(runs.size()) + " ", 0),
              0u)
        << line;
    EXPECT_NE(line.find(" complete final_mean_return="), std::string::npos) << line;
    EXPECT_NE(line.find(", ETA "), std::string::npos) << line;
  }
  EXPECT_EQ(n, static_cast<int>(runs.size())) << err;
  EXPECT_NE(err.find(runs.front().run_id + " complete"), std::string::npos) << err;
  EXPECT_NE(err.find("ETA 0 s"), std::string::npos) << err;  // the last line
  // The summary table says what its wall column measures.
  EXPECT_NE(SummaryTable(r.summaries).find("wall to threshold [s]"), std::string::npos);
}

TEST_F(Runner, SummaryTablePoolsSeeds) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  SweepOptions o = QuietOptions();
  const SweepResult r = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  const std::string table = SummaryTable(r.summaries);
  // x = 2: final returns 0, 2, 4, 6 -> mean 3.0, sample std 2.6.
  EXPECT_NE(table.find("model_x=2 "), std::string::npos) << table;
  EXPECT_NE(table.find("3.0 +- 2.6"), std::string::npos) << table;
}

TEST(SummaryTableSolved, CountsSolvedAndStayingRunsBesideThePerBatchFigures) {
  auto run = [](int seed, nlohmann::json steps_to_solved, nlohmann::json stays) {
    return nlohmann::json{{"status", "complete"},
                          {"params", {{"seed", seed}}},
                          {"final_mean_return", -90.0},
                          {"steps_to_threshold", 1000},
                          {"steps_to_solved", steps_to_solved},
                          {"stays_solved", stays}};
  };
  // Four runs evaluated with 100 episodes: 3 solved (at 2000, 4000, 9000 steps), 1 stays.
  const std::string table = SummaryTable(
      {run(0, 2000, true), run(1, 4000, false), run(2, 9000, false), run(3, nullptr, false)});
  EXPECT_NE(table.find("median to solved"), std::string::npos) << table;
  EXPECT_NE(table.find("batch stays"), std::string::npos) << table;
  EXPECT_NE(table.find(" 3/4 "), std::string::npos) << table;     // solved
  EXPECT_NE(table.find("4000 (3)"), std::string::npos) << table;  // median steps_to_solved
  EXPECT_NE(table.find(" 1/4"), std::string::npos) << table;      // stays solved
  // Runs the criterion does not apply to (stays_solved null): dashes, not 0/n.
  const std::string few = SummaryTable({run(0, nullptr, nullptr), run(1, nullptr, nullptr)});
  EXPECT_EQ(few.find("0/2"), std::string::npos) << few;
}

}  // namespace runner_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace runner_test {

toml::table OneRun(double x, const char* extra = "") {
  return toml::parse("[experiment]\nname = \"fake\"\nseed = 4\n[model]\nx = " + std::to_string(x) +
                     "\n" + extra);
}

TEST_F(Runner, ARunWhoseConfigChangedIsNeverCountedAsDone) {
  const ExperimentDriver driver = FakeDriver(dir_ / "log");
  SweepOptions options = QuietOptions();
  // The same config twice: the second sweep skips the run.
  RunSweep(ExpandRuns(OneRun(2.0), driver), driver, options);
  SweepResult again = RunSweep(ExpandRuns(OneRun(2.0), driver), driver, options);
  EXPECT_EQ(again.skipped, 1);
  EXPECT_EQ(LogLines(), 1);
  // Same run folder (seed-4: x is not swept), another config: refused, naming the key and both
  // values, before anything runs, whether the change comes from the file or from --set.
  for (const auto& runs :
       {ExpandRuns(OneRun(3.0), driver), ExpandRuns(OneRun(2.0), driver, {"model.x=3.0"})}) {
    try {
      RunSweep(runs, driver, options);
      ADD_FAILURE() << "a changed config was counted as done";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("model.x (was 2.0, now 3.0)"), std::string::npos) << m;
      EXPECT_NE(m.find("--rerun-changed"), std::string::npos) << m;
    }
  }
  EXPECT_EQ(LogLines(), 1);
  // --rerun-changed redoes it, and the folder then holds the new config and numbers.
  options.rerun_changed = true;
  const SweepResult redone = RunSweep(ExpandRuns(OneRun(3.0), driver), driver, options);
  EXPECT_EQ(redone.completed, 1);
  EXPECT_EQ(redone.summaries[0]["final_mean_return"], 12.0);
  EXPECT_EQ(LogLines(), 2);
  options.rerun_changed = false;
  EXPECT_EQ(RunSweep(ExpandRuns(OneRun(3.0), driver), driver, options).skipped, 1);
}

TEST(ExpandRuns, DuplicateSweepValuesAreRefused) {
  const ExperimentDriver driver = FakeDriver("/dev/null");
  try {
    ExpandRuns(
        toml::parse("[experiment]\nname = \"fake\"\n[sweep]\n\"model.x\" = [0.5, 1.0, 0.5]\n"),
        driver);
    ADD_FAILURE() << "duplicates accepted";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "config: sweep.model.x lists 0.5 twice (every value names one run folder)");
  }
}

}  // namespace runner_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace runner_test {

TEST_F(Runner, ALiveLockSkipsTheRunAndStaleLocksAndTemporariesAreTakenOver) {
  const ExperimentDriver driver = FakeDriver(dir_ / "log");
  SweepOptions options = QuietOptions();
  const auto runs = ExpandRuns(OneRun(2.0), driver);
  const std::filesystem::path exp = options.results / "fake";
  std::filesystem::create_directories(exp);
  // A live owner (this test's parent process, which outlives the sweep) holds the lock.
  std::ofstream(exp / ".lock-seed-4") << getppid() << "\n";
  SweepResult r = RunSweep(runs, driver, options);
  EXPECT_EQ(r.in_progress_elsewhere, 1);
  EXPECT_EQ(r.completed, 0);
  EXPECT_EQ(LogLines(), 0);
  EXPECT_FALSE(std::filesystem::exists(exp / "seed-4"));
  // The owner died: its lock is taken over; a dead process's temporary folder is removed, a
  // live one's is kept.
  const pid_t dead = fork();
  if (dead == 0) _exit(0);
  waitpid(dead, nullptr, 0);
  std::ofstream(exp / ".lock-seed-4") << dead << "\n";
  std::filesystem::create_directories(exp / (".tmp-seed-9-" + std::to_string(dead)));
  std::filesystem::create_directories(exp / (".tmp-seed-8-" + std::to_string(getppid())));
  r = RunSweep(runs, driver, options);
  EXPECT_EQ(r.completed, 1);
  EXPECT_EQ(r.in_progress_elsewhere, 0);
  EXPECT_EQ(LogLines(), 1);
  EXPECT_FALSE(std::filesystem::exists(exp / ".lock-seed-4"));  // released after the run
  EXPECT_FALSE(std::filesystem::exists(exp / (".tmp-seed-9-" + std::to_string(dead))));
  EXPECT_TRUE(std::filesystem::exists(exp / (".tmp-seed-8-" + std::to_string(getppid()))));
}

}  // namespace runner_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace runner_test {

TEST_F(Runner, TwoSweepsOnOneFolderRunEveryRunOnce) {
  const auto runs = ExpandRuns(Config(), FakeDriver(dir_ / "log"));
  SweepOptions o = QuietOptions();
  const pid_t child = SweepInAChild(runs, o, 40);
  ASSERT_GE(child, 0);
  const SweepResult mine = RunSweep(runs, FakeDriver(dir_ / "log", 40), o);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  // 12 runs, each executed by exactly one of the two processes.
  EXPECT_EQ(LogLines(), 12);
  EXPECT_EQ(mine.completed + mine.skipped + mine.in_progress_elsewhere, 12);
  const SweepResult after = RunSweep(runs, FakeDriver(dir_ / "log"), o);
  EXPECT_EQ(after.skipped, 12);
  EXPECT_EQ(LogLines(), 12);
}

}  // namespace runner_test
}  // namespace rkhs::experiments
