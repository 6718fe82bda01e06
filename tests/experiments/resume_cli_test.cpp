// `rkhs run --resume` after a real kill: a run is started, killed with SIGKILL once its first
// checkpoint exists, resumed, and its run folder compared with an uninterrupted run's of the
// same config: metrics.csv (every column but the timings), policy.bin (byte for byte),
// summary.json (every key but the wall times) and config.toml must be identical. For the
// landmark-span RKHS-PPO (replay with eviction, atom replacement, the state-value baseline, the
// median bandwidth, KL-targeted steps with the shrink, an epsilon-mixed behaviour, two mirror
// steps per batch: every piece of state the checkpoint carries), PPO-clip and TRPO.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "testing/metrics_csv.hpp"
#include "testing/run_rkhs.hpp"
#include "testing/temp_dir.hpp"

extern char** environ;

namespace resume_cli_test {
namespace fs = std::filesystem;
using rkhs::testing::RunRkhs;

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// metrics.csv without its timing columns (every *_seconds column: wall, train, rollout, q, eval).
std::vector<std::vector<std::string>> MetricsWithoutTimings(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<std::vector<std::string>> rows;
  std::vector<bool> keep;
  while (std::getline(in, line)) {
    const std::vector<std::string> cells = rkhs::testing::SplitCsvLine(line);
    if (keep.empty())
      for (const std::string& c : cells)
        keep.push_back(c.size() < 8 || c.compare(c.size() - 8, 8, "_seconds") != 0);
    std::vector<std::string> kept;
    for (std::size_t i = 0; i < cells.size() && i < keep.size(); ++i)
      if (keep[i]) kept.push_back(cells[i]);
    rows.push_back(kept);
  }
  return rows;
}

// summary.json without what measures time or the moment.
nlohmann::json SummaryWithoutTimings(const fs::path& path) {
  nlohmann::json j = nlohmann::json::parse(Slurp(path));
  for (auto it = j.begin(); it != j.end();) {
    const std::string& k = it.key();
    if (k.find("seconds") != std::string::npos || k == "steps_per_second" || k == "finished_at")
      it = j.erase(it);
    else
      ++it;
  }
  return j;
}

// The checkpoint of the run's temporary folder, if one exists yet.
bool CheckpointExists(const fs::path& exp_dir) {
  std::error_code ec;
  if (!fs::is_directory(exp_dir, ec)) return false;
  for (const auto& e : fs::directory_iterator(exp_dir, ec))
    if (e.path().filename().string().rfind(".tmp-", 0) == 0 &&
        fs::exists(e.path() / "checkpoint.bin", ec))
      return true;
  return false;
}

// Starts `rkhs run CONFIG --results RESULTS`, kills it with SIGKILL as soon as a checkpoint
// exists; false (with the reason) if the run ended first.
bool RunAndKillAfterCheckpoint(const std::string& config, const fs::path& results,
                               const std::string& experiment, std::string* why) {
  const std::string bin = std::string(RKHS_BINARY_DIR) + "/rkhs";
  const std::string out = (results.parent_path() / "killed.log").string();
  std::vector<std::string> args = {
      bin, "run", config, "--results", results.string(), "--no-progress"};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, bin.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    *why = "cannot start " + bin;
    return false;
  }
  const fs::path exp_dir = results / experiment;
  const auto start = std::chrono::steady_clock::now();
  for (;;) {
    if (CheckpointExists(exp_dir)) {
      ::kill(pid, SIGKILL);
      int status = 0;
      ::waitpid(pid, &status, 0);
      if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) return true;
      *why = "the run ended before the kill reached it: " + Slurp(out);
      return false;
    }
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      *why = "the run ended before its first checkpoint appeared: " + Slurp(out);
      return false;
    }
    // A bound against a hung run (not a timing assertion: the run normally checkpoints within
    // a second).
    if (std::chrono::steady_clock::now() - start > std::chrono::minutes(5)) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      *why = "no checkpoint after 5 minutes";
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

void ExpectResumeIsIdentical(const std::string& name, const std::string& config_text) {
  rkhs::testing::TempDir dir(("resume_" + name).c_str());
  const std::string config = dir.File("config.toml");
  std::ofstream(config) << config_text;
  const fs::path killed = dir.path() / "killed", straight = dir.path() / "straight";
  std::string why;
  ASSERT_TRUE(RunAndKillAfterCheckpoint(config, killed, name, &why)) << why;
  // Killed: the run folder is not published, its temporary holds the checkpoint.
  ASSERT_TRUE(CheckpointExists(killed / name));

  const auto resumed =
      RunRkhs("run " + config + " --results " + killed.string() + " --resume --no-progress");
  ASSERT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("resuming from the checkpoint"), std::string::npos)
      << resumed.output;
  const auto fresh =
      RunRkhs("run " + config + " --results " + straight.string() + " --no-progress");
  ASSERT_EQ(fresh.code, 0) << fresh.output;

  fs::path run_a, run_b;
  for (const auto& e : fs::directory_iterator(killed / name))
    if (e.path().filename().string()[0] != '.') run_a = e.path();
  for (const auto& e : fs::directory_iterator(straight / name))
    if (e.path().filename().string()[0] != '.') run_b = e.path();
  ASSERT_FALSE(run_a.empty());
  ASSERT_EQ(run_a.filename(), run_b.filename());
  // Nothing but the run folder is left: no temporary, no checkpoint in the published folder.
  for (const auto& e : fs::directory_iterator(killed / name))
    EXPECT_EQ(e.path(), run_a) << "left behind: " << e.path();
  EXPECT_FALSE(fs::exists(run_a / "checkpoint.bin"));

  const auto metrics_a = MetricsWithoutTimings(run_a / "metrics.csv");
  const auto metrics_b = MetricsWithoutTimings(run_b / "metrics.csv");
  EXPECT_GT(metrics_a.size(), 4u);
  EXPECT_EQ(metrics_a, metrics_b);
  EXPECT_EQ(Slurp(run_a / "policy.bin"), Slurp(run_b / "policy.bin"));
  EXPECT_FALSE(Slurp(run_a / "policy.bin").empty());
  EXPECT_EQ(SummaryWithoutTimings(run_a / "summary.json"),
            SummaryWithoutTimings(run_b / "summary.json"));
  EXPECT_EQ(Slurp(run_a / "config.toml"), Slurp(run_b / "config.toml"));
}

TEST(ResumeCli, LandmarkRkhsPpoKilledAndResumedEqualsAnUninterruptedRun) {
  ExpectResumeIsIdentical("landmark", R"([experiment]
name = "landmark"
seed = 3
[env]
name = "cartpole"
[policy]
representation = "landmark"
[landmarks]
max_size = 40
when_full = "replace"
replace_per_iteration = 5
[samples]
initial = 300
replay_batches = 0
replay_max_transitions = 900
[schedule]
rule = "kl-target"
kl_target = 0.05
shrink_factor = 0.9
[training]
max_iterations = 14
checkpoint_every = 2
standardize = "first-batch"
bandwidth_rule = "median"
q_baseline = "state-value"
behavior_epsilon = 0.1
mirror_steps = 2
[eval]
every = 3
episodes = 4
)");
}

// An on-policy MLP kind's config (`table` its options' table): two environments of 256 steps,
// a checkpoint every 3 iterations, evaluations on their own grid.
std::string OnPolicyConfig(const std::string& name, const std::string& kind,
                           const std::string& table, int seed, const std::string& env,
                           int total_timesteps, int eval_every, int eval_episodes) {
  return "[experiment]\nname = \"" + name + "\"\nkind = \"" + kind +
         "\"\nseed = " + std::to_string(seed) + "\n[env]\nname = \"" + env + "\"\n[" + table +
         "]\nnum_envs = 2\nnum_steps = 256\ntotal_timesteps = " + std::to_string(total_timesteps) +
         "\ncheckpoint_every = 3\neval_every = " + std::to_string(eval_every) +
         "\neval_episodes = " + std::to_string(eval_episodes) + "\n";
}

TEST(ResumeCli, PpoClipKilledAndResumedEqualsAnUninterruptedRun) {
  ExpectResumeIsIdentical(
      "ppoclip", OnPolicyConfig("ppoclip", "ppo-clip", "ppo_clip", 5, "cartpole", 20480, 4, 3));
}

TEST(ResumeCli, TrpoKilledAndResumedEqualsAnUninterruptedRun) {
  ExpectResumeIsIdentical("trpo",
                          OnPolicyConfig("trpo", "trpo", "trpo", 2, "acrobot", 10240, 5, 2));
}

// Without --resume a killed run starts afresh: its temporary folder, checkpoint and all, is
// removed as before (and said so).
TEST(ResumeCli, WithoutResumeTheRunStartsAgain) {
  rkhs::testing::TempDir dir("resume_fresh");
  const std::string config = dir.File("config.toml");
  std::ofstream(config) << R"([experiment]
name = "fresh"
kind = "ppo-clip"
[env]
name = "cartpole"
[ppo_clip]
num_envs = 2
num_steps = 256
total_timesteps = 20480
checkpoint_every = 2
)";
  const fs::path results = dir.path() / "r";
  std::string why;
  ASSERT_TRUE(RunAndKillAfterCheckpoint(config, results, "fresh", &why)) << why;
  const auto again = RunRkhs("run " + config + " --results " + results.string() + " --no-progress");
  ASSERT_EQ(again.code, 0) << again.output;
  EXPECT_EQ(again.output.find("resuming"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("temporary folder(s) of killed runs"), std::string::npos)
      << again.output;
}

}  // namespace resume_cli_test
