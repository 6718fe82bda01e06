// `rkhs run` on R ranks without MPI (experiments::RunConfigFileOnRanks on base::InProcessGroup,
// docs/design.md §9.1): rank 0 runs the runner and writes the one run folder, the other ranks
// train with it; the folder's metrics.csv (timings aside) and policy.bin equal the one-process
// `rkhs run` of the same config bit for bit; a config that cannot run on the ranks is refused on
// every rank with the same message, before any folder is made.
#include <gtest/gtest.h>
#include <omp.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace ppo_on_ranks_test {
namespace fs = std::filesystem;

constexpr const char* kConfig = R"(
[experiment]
name = "ranks"
seed = 5
[env]
name = "cartpole"
[samples]
initial = 250
replay_batches = 0
replay_max_transitions = 600
[kernel]
type = "gaussian"
bandwidth = 1.0
[training]
max_iterations = 4
standardize = "first-batch"
collectors = 3
checkpoint_every = 2
[policy]
representation = "landmark"
[landmarks]
ald_threshold = 0.05
max_size = 100
[eval]
every = 2
episodes = 4
)";

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// metrics.csv without the columns whose names end in "seconds" (timings).
std::vector<std::vector<std::string>> MetricsWithoutTimings(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::vector<bool> keep;
  std::istringstream in(ReadFile(p));
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells, kept;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    if (keep.empty())
      for (const std::string& c : cells)
        keep.push_back(c.size() < 7 || c.compare(c.size() - 7, 7, "seconds") != 0);
    for (size_t i = 0; i < cells.size() && i < keep.size(); ++i)
      if (keep[i]) kept.push_back(cells[i]);
    rows.push_back(kept);
  }
  return rows;
}

// The run folders of results/ranks (no temporary ones left).
std::vector<fs::path> RunFolders(const fs::path& results) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(results / "ranks")) {
    const std::string name = e.path().filename().string();
    EXPECT_NE(name.rfind(".tmp", 0), 0u) << name;
    if (name[0] != '.') out.push_back(e.path());
  }
  return out;
}

SweepOptions Options(const fs::path& results) {
  SweepOptions o;
  o.results = results;
  o.progress = false;
  o.label = "run";
  return o;
}

TEST(RunConfigFileOnRanks, TwoAndThreeRanksWriteTheOneProcessRunFolder) {
  testing::TempDir dir("ppo_on_ranks");
  const std::string config = dir.File("ranks.toml");
  std::ofstream(config) << kConfig;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const SweepResult one = RunConfigFile(config, {}, Options(dir.path() / "one"), false);
  ASSERT_EQ(one.completed, 1);
  const std::vector<fs::path> ref = RunFolders(dir.path() / "one");
  ASSERT_EQ(ref.size(), 1u);
  const auto ref_metrics = MetricsWithoutTimings(ref[0] / "metrics.csv");
  ASSERT_EQ(ref_metrics.size(), 5u);  // the header and 4 iterations
  for (int ranks : {2, 3}) {
    const fs::path results = dir.path() / ("r" + std::to_string(ranks));
    std::vector<SweepResult> got(static_cast<size_t>(ranks));
    base::InProcessGroup group(ranks);
    group.Run([&](const base::Comm& comm) {
      omp_set_num_threads(1);
      got[static_cast<size_t>(comm.rank())] =
          RunConfigFileOnRanks(config, {}, Options(results), comm);
    });
    for (int r = 0; r < ranks; ++r) {
      EXPECT_EQ(got[static_cast<size_t>(r)].completed, 1) << "rank " << r;
      EXPECT_EQ(got[static_cast<size_t>(r)].failed, 0) << "rank " << r;
    }
    const std::vector<fs::path> folders = RunFolders(results);
    ASSERT_EQ(folders.size(), 1u);
    EXPECT_EQ(folders[0].filename(), ref[0].filename());
    EXPECT_EQ(MetricsWithoutTimings(folders[0] / "metrics.csv"), ref_metrics) << ranks << " ranks";
    EXPECT_EQ(ReadFile(folders[0] / "policy.bin"), ReadFile(ref[0] / "policy.bin"))
        << ranks << " ranks";
    EXPECT_FALSE(fs::exists(folders[0] / kCheckpointFileName));
  }
  omp_set_num_threads(saved);
}

TEST(RunConfigFileOnRanks, AConfigThatCannotRunOnTheRanksIsRefusedOnEveryRank) {
  testing::TempDir dir("ppo_on_ranks");
  const std::string config = dir.File("ranks.toml");
  std::ofstream(config) << kConfig;
  std::vector<std::string> messages(4);
  base::InProcessGroup group(4);  // 3 collectors for 4 ranks
  group.Run([&](const base::Comm& comm) {
    try {
      RunConfigFileOnRanks(config, {}, Options(dir.path() / "res"), comm);
    } catch (const Error& e) {
      messages[static_cast<size_t>(comm.rank())] = e.what();
    }
  });
  for (int r = 0; r < 4; ++r)
    EXPECT_EQ(messages[static_cast<size_t>(r)],
              "config key 'training.collectors' = 3: under mpirun (4 ranks): every rank needs a "
              "collector (training.collectors >= 4; the run does not depend on the rank count "
              "for a given training.collectors)")
        << "rank " << r;
  EXPECT_FALSE(fs::exists(dir.path() / "res" / "ranks"));
}

}  // namespace ppo_on_ranks_test
}  // namespace rkhs::experiments
