// Hardening: the rkhs program on hostile input — each test fails on the code before
// the fix. Bad input gets one line naming the flag or field; bounds are checked before
// allocating; nothing incomplete is published.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "testing/run_rkhs.hpp"
#include "testing/temp_dir.hpp"

namespace hardening_cli_test {

namespace fs = std::filesystem;
using rkhs::testing::CliResult;
using rkhs::testing::RunRkhs;

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// Item 1: `rkhs plot` passes the folder to the interpreter as one argument, never through a
// shell: a folder named `x'; touch PWNED; '` runs nothing, and it (and `it's`) arrive verbatim.
TEST(HardeningCli, PlotRunsNoShellAndPassesTheFolderVerbatim) {
  rkhs::testing::TempDir dir("hardening");
  // A stand-in interpreter: "imports matplotlib" (-c) and records the arguments of the plot call.
  const std::string fake = dir.File("fake-python");
  WriteFile(fake,
            "#!/bin/sh\n[ \"$1\" = -c ] && exit 0\nfor a in \"$@\"; do printf '%s\\n' \"$a\"; "
            "done > \"$(dirname \"$0\")/args.txt\"\n");
  fs::permissions(fake, fs::perms::owner_all);
  for (const std::string name : {"x'; touch PWNED; '", "it's"}) {
    fs::create_directory(dir.path() / name);
    fs::remove(dir.path() / "args.txt");
    const std::string quoted = "\"" + name + "\"";  // for the test's own shell
    const CliResult r =
        RunRkhs("plot " + quoted, "cd " + dir.path().string() + " && RKHS_PYTHON=" + fake);
    EXPECT_EQ(r.code, 0) << r.output;
    EXPECT_FALSE(fs::exists(dir.path() / "PWNED")) << "the folder name ran as a command";
    const std::string args = Slurp(dir.File("args.txt"));
    EXPECT_NE(args.find("\n--x\niteration\n--\n" + name + "\n"), std::string::npos) << args;
  }
}

// Item 2: under a file-size limit (ulimit -f 4: 4 KiB) a run whose metrics.csv cannot be
// written fails (exit 1, status failed, never complete) instead of the program being killed by
// SIGXFSZ mid-file or publishing a cut file as complete; fit-q's --output leaves nothing.
TEST(HardeningCli, OutputsThatDoNotFullyWriteFailTheRun) {
  rkhs::testing::TempDir dir("hardening");
  // Runs `config` (written to dir/<file>) under `ulimit -f <blocks>` and checks that the run
  // failed, named as a failed write, in <results>/<run>/summary.json.
  const auto expect_failed_write = [&](const std::string& file, const std::string& config,
                                       const std::string& blocks, const std::string& run) {
    WriteFile(dir.File(file), config);
    const CliResult r =
        RunRkhs("run " + dir.File(file) + " --no-progress --results " + dir.File("results"),
                "ulimit -f " + blocks + " &&");
    EXPECT_EQ(r.code, 1) << r.output;
    EXPECT_NE(r.output.find("1 failed"), std::string::npos) << r.output;
    const std::string summary = Slurp(dir.File("results/" + run + "/summary.json"));
    EXPECT_NE(summary.find("\"status\": \"failed\""), std::string::npos) << summary;
    // Which output hits the limit first (metrics.csv, or a checkpoint when one is due) is the
    // run's business; that it is named as a failed write is the contract.
    EXPECT_NE(summary.find("write failed"), std::string::npos) << summary;
  };
  expect_failed_write(
      "ppo.toml",
      "[experiment]\nname = \"trunc\"\nseed = 1\n[env]\nname = \"cartpole\"\n[samples]\n"
      "initial = 200\n[training]\nmax_iterations = 40\n[eval]\nevery = 1000\nepisodes = 1\n",
      "4", "trunc/seed-1");

  // The same for the irl-tabular kind (40 updates of metrics, ulimit -f 1: 1 KiB; which of its
  // files passes the limit first depends on the folder's path length).
  expect_failed_write("irl.toml",
                      "[experiment]\nkind = \"irl-tabular\"\nname = \"irl_trunc\"\n[mdp]\n"
                      "instance = \"kakade\"\n[update]\niterations = 40\ntolerance = 1e-300\n",
                      "1", "irl_trunc/seed-0");
  EXPECT_FALSE(fs::exists(dir.File("results/irl_trunc/seed-0/metrics.csv")))
      << "a cut metrics.csv was published";

  ASSERT_EQ(RunRkhs("demo-eval --n 300 --write-data " + dir.File("d.csv")).code, 0);
  const CliResult q = RunRkhs(
      "fit-q --data " + dir.File("d.csv") + " --output " + dir.File("q.json"), "ulimit -f 4 &&");
  EXPECT_EQ(q.code, 2) << q.output;
  EXPECT_NE(q.output.find("rkhs: error: --output '" + dir.File("q.json") + "': write failed"),
            std::string::npos)
      << q.output;
  EXPECT_FALSE(fs::exists(dir.File("q.json")));
}

// A transitions CSV of n rows whose actions alternate between 0 and `big` (next actions too).
std::string WideActionCsv(int n, int big) {
  std::string text = "s0,a,r,ns0,done,na\n";
  for (int i = 0; i < n; ++i) {
    const int a = i % 2 == 0 ? 0 : big;
    text += std::to_string(0.01 * i) + "," + std::to_string(a) + "," + std::to_string(i % 3) + "," +
            std::to_string(0.01 * (i + 1)) + ",0," + std::to_string(a) + "\n";
  }
  return text;
}

bool UnderAddressSanitizer() {
#if defined(__SANITIZE_ADDRESS__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  return true;
#endif
#endif
  return false;
}

// Item 3: fit-q's memory does not grow with the square of the largest action id: 60 rows with
// action 65535 (the reader's largest) fit in 3 GB of address space (the A^2 counting sort needed
// 34 GB and threw std::bad_alloc).
TEST(HardeningCli, FitQWithTheLargestActionIdFitsInBoundedMemory) {
  if (UnderAddressSanitizer()) GTEST_SKIP() << "ulimit -v and ASan's shadow memory do not mix";
  rkhs::testing::TempDir dir("hardening");
  WriteFile(dir.File("wide.csv"), WideActionCsv(60, 65535));
  const CliResult r =
      RunRkhs("fit-q --threads 1 --data " + dir.File("wide.csv"), "ulimit -v 3000000 &&");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("\"converged\":true"), std::string::npos) << r.output;
}

// Item 3: a bandit with the largest number of arms (65536) runs in bounded memory (the A^2
// sort of the fit threw std::bad_alloc).
TEST(HardeningCli, ABanditWithTheMostArmsRunsInBoundedMemory) {
  if (UnderAddressSanitizer()) GTEST_SKIP() << "ulimit -v and ASan's shadow memory do not mix";
  rkhs::testing::TempDir dir("hardening");
  WriteFile(dir.File("bandit.toml"),
            "[experiment]\nname = \"bigbandit\"\n[env]\nname = \"bandit\"\nnum_arms = 65536\n"
            "[schedule]\nrule = \"power\"\nc = 1.0\n[samples]\nrule = \"constant\"\n"
            "initial = 1\n[kernel]\ntype = \"delta\"\n[krr]\nlambda = 1e-4\ngamma = 0.0\n"
            "[training]\nmax_iterations = 3\nstandardize = \"none\"\n[eval]\nevery = 0\n");
  const CliResult r = RunRkhs("run " + dir.File("bandit.toml") + " --no-progress --threads 1 " +
                                  "--results " + dir.File("results"),
                              "ulimit -v 3000000 &&");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("1 completed"), std::string::npos) << r.output;
}

// Item 5: unbounded reads are refused quickly, naming the file; item 13: a directory says so.
TEST(HardeningCli, DevZeroAndDirectoriesAreRefusedInOneLine) {
  rkhs::testing::TempDir dir("hardening");
  const CliResult zero = RunRkhs("fit-q --data /dev/zero");
  EXPECT_EQ(zero.code, 2);
  EXPECT_EQ(zero.output, "rkhs: error: /dev/zero:1: line longer than 4 MiB\n");
  const CliResult folder = RunRkhs("fit-q --data " + dir.path().string());
  EXPECT_EQ(folder.code, 2);
  EXPECT_EQ(folder.output, "rkhs: error: transitions file '" + dir.path().string() +
                               "': is a directory, not a file\n");
  const CliResult case_zero = RunRkhs("irl tabular --case /dev/zero");
  EXPECT_EQ(case_zero.code, 2);
  EXPECT_EQ(case_zero.output,
            "rkhs: error: tabular MDP file '/dev/zero': more than the limit of 256 MiB\n");
  const CliResult case_dir = RunRkhs("irl tabular --case " + dir.path().string());
  EXPECT_EQ(case_dir.code, 2);
  EXPECT_EQ(case_dir.output, "rkhs: error: tabular MDP file '" + dir.path().string() +
                                 "': is a directory, not a file\n");
  const CliResult config_zero = RunRkhs("run /dev/zero");
  EXPECT_EQ(config_zero.code, 2) << config_zero.output;
}

// Item 8: 60,000 nested arrays are refused (they overflowed the stack), and a 1 MB string in a
// field is echoed cut to 40 characters.
TEST(HardeningCli, DeepJsonIsRefusedAndLongValuesAreCut) {
  rkhs::testing::TempDir dir("hardening");
  WriteFile(dir.File("deep.json"), std::string(60000, '[') + std::string(60000, ']'));
  const CliResult deep = RunRkhs("irl tabular --case " + dir.File("deep.json"));
  EXPECT_EQ(deep.code, 2) << deep.output.substr(0, 200);
  EXPECT_EQ(deep.output, "rkhs: error: " + dir.File("deep.json") +
                             ": JSON nested deeper than 64 levels (arrays and objects)\n");
  WriteFile(dir.File("long.json"),
            "{\"num_states\": \"" + std::string(1'000'000, 'x') + "\", \"num_actions\": 2}");
  const CliResult long_value = RunRkhs("irl tabular --case " + dir.File("long.json"));
  EXPECT_EQ(long_value.code, 2);
  EXPECT_LT(long_value.output.size(), 300u) << long_value.output.substr(0, 300);
  EXPECT_NE(long_value.output.find("num_states"), std::string::npos) << long_value.output;
}

// Item 11: --threads beyond 1024 is refused before the solve (libgomp failed after it).
TEST(HardeningCli, FitQThreadsAreBounded) {
  rkhs::testing::TempDir dir("hardening");
  ASSERT_EQ(RunRkhs("demo-eval --n 40 --write-data " + dir.File("d.csv")).code, 0);
  const CliResult r = RunRkhs("fit-q --threads 10000 --data " + dir.File("d.csv"));
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.output, "rkhs: error: --threads = 10000: must be in [0, 1024]\n");
  EXPECT_EQ(RunRkhs("demo-eval --n 40 --threads 5000").code, 2);
}

// Item 13: a value that overflows in the system is named by its flag, not reported as a
// singular system.
TEST(HardeningCli, FitQNamesTheFlagWhoseValueOverflows) {
  rkhs::testing::TempDir dir("hardening");
  ASSERT_EQ(RunRkhs("demo-eval --n 40 --write-data " + dir.File("d.csv")).code, 0);
  const CliResult lambda = RunRkhs("fit-q --lambda 1e308 --data " + dir.File("d.csv"));
  EXPECT_EQ(lambda.code, 2);
  EXPECT_EQ(lambda.output.rfind("rkhs: error: --lambda = 1e+308: lambda n overflows (n = 40)", 0),
            0u)
      << lambda.output;
  const CliResult h = RunRkhs("fit-q --bandwidth 1e-320 --data " + dir.File("d.csv"));
  EXPECT_EQ(h.code, 2);
  EXPECT_EQ(h.output.rfind("rkhs: error: --bandwidth = ", 0), 0u) << h.output;
  EXPECT_NE(h.output.find("overflow"), std::string::npos) << h.output;
}

// Item 20: a failing solve leaves an existing --output as it was, and says so; item 21: an
// --output that cannot be written is refused before the solve.
TEST(HardeningCli, FitQWritesNoOutputForAFailedSolveAndChecksTheFolderFirst) {
  rkhs::testing::TempDir dir("hardening");
  const std::string data = dir.File("d.csv");
  ASSERT_EQ(RunRkhs("demo-eval --n 40 --write-data " + data).code, 0);
  const std::string out = dir.File("q.json");
  WriteFile(out, "previous result\n");
  const CliResult r =
      RunRkhs("fit-q --solver gmres --max-iter 1 --data " + data + " --output " + out);
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_EQ(Slurp(out), "previous result\n");
  EXPECT_NE(r.output.find("--output '" + out + "' not written"), std::string::npos) << r.output;
  const CliResult ro = RunRkhs("fit-q --data " + data + " --output /proc/1/q.json");
  EXPECT_EQ(ro.code, 2);
  EXPECT_EQ(ro.output.rfind("rkhs: error: --output '/proc/1/q.json' cannot be written: its "
                            "folder '/proc/1' is not writable",
                            0),
            0u)
      << ro.output;
}

// Item 6: `irl case` refuses a dense JSON that would be too large before solving for the expert
// (a Garnet of 100000 states ran for minutes, then refused).
TEST(HardeningCli, IrlCaseRefusesAnOversizedOutputBeforeTheSolve) {
  const auto t0 = std::chrono::steady_clock::now();
  const CliResult r = RunRkhs("irl case --instance garnet --states 100000");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(
      r.output,
      "rkhs: error: TabularMdpToJson: S * A * S = 20000000000 exceeds 1e8; the dense JSON format "
      "is for small MDPs\n");
  EXPECT_LT(seconds, 10.0);
}

}  // namespace hardening_cli_test
