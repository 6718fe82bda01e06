// rkhs::base::Comm: the in-process group's collectives, the agreement on failures
// (Collectively) and the distributed CSV reader (ReadTransitionsCsvShard) against the
// single-process one.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <string>
#include <vector>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/transitions.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::base {
namespace comm_test {

// Sums in rank order, the same on every rank; max, broadcast and gathers of uneven sizes.
TEST(InProcessGroup, CollectivesGiveEveryRankTheSameResults) {
  InProcessGroup group(3);
  std::mutex mu;
  std::vector<std::vector<double>> sums(3);
  group.Run([&](const Comm& comm) {
    const int r = comm.rank();
    std::vector<double> x = {1.0 + r, 0.1 * r};
    comm.AllreduceSum(x.data(), x.size());
    std::int64_t top[2] = {r, -r};
    comm.AllreduceMax(top, 2);
    EXPECT_EQ(top[0], 2);
    EXPECT_EQ(top[1], 0);
    double b = r == 1 ? 42.0 : 0.0;
    comm.Broadcast(&b, sizeof b, 1);
    EXPECT_EQ(b, 42.0);
    EXPECT_EQ(comm.BroadcastString(r == 2 ? "from two" : "", 2), "from two");
    EXPECT_EQ(comm.Allgather(10 * r), (std::vector<std::int64_t>{0, 10, 20}));
    std::vector<int> mine(static_cast<std::size_t>(r), r);  // rank 0 gives none
    std::vector<std::size_t> counts;
    EXPECT_EQ(comm.Allgatherv(mine, &counts), (std::vector<int>{1, 2, 2}));
    EXPECT_EQ(counts, (std::vector<std::size_t>{0, 1, 2}));
    const std::vector<int> root = comm.Gatherv(mine, 0);
    const std::vector<int> want = r == 0 ? std::vector<int>{1, 2, 2} : std::vector<int>{};
    EXPECT_EQ(root, want);
    std::lock_guard<std::mutex> lock(mu);
    sums[static_cast<std::size_t>(r)] = x;
  });
  for (const auto& s : sums) {
    EXPECT_EQ(s[0], 6.0);
    EXPECT_EQ(s[1], (0.0 + 0.1) + 0.2);  // rank order
  }
}

// A failure on some ranks becomes the lowest failing rank's error on every rank.
TEST(Collectively, ThrowsTheLowestFailingRanksErrorOnEveryRank) {
  InProcessGroup group(4);
  std::vector<std::string> messages(4);
  group.Run([&](const Comm& comm) {
    try {
      Collectively(comm, [&] {
        if (comm.rank() == 2) throw Error("bad value in rank two's rows");
        if (comm.rank() == 3) throw Error("also bad");
      });
    } catch (const CollectiveError& e) {
      EXPECT_EQ(e.failed_rank(), 2);
      messages[static_cast<std::size_t>(comm.rank())] = e.what();
    }
    Collectively(comm, [] {});  // no failure: no throw, and the group still works
  });
  for (const auto& m : messages) EXPECT_EQ(m, "rank 2: bad value in rank two's rows");
}

TEST(Collectively, OnOneRankRethrowsTheErrorUnchanged) {
  SerialComm comm;
  try {
    Collectively(comm, [] { throw Error("lambda = -1: must be >= 0"); });
    FAIL() << "no error";
  } catch (const CollectiveError&) {
    FAIL() << "a single rank's error is not renamed";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "lambda = -1: must be >= 0");
  }
}

// Reads `path` on every rank of a group of `ranks`, checks each shard's bookkeeping (its first
// row, the totals, the whole set's num_actions and optional columns) and that the shards stacked
// in rank order are `whole` bit for bit; returns how many ranks got rows.
int ExpectShardsStackToWhole(const std::string& path, int ranks, const Transitions& whole) {
  InProcessGroup group(ranks);
  std::vector<TransitionsShard> shards(static_cast<std::size_t>(ranks));
  group.Run([&](const Comm& comm) {
    shards[static_cast<std::size_t>(comm.rank())] = ReadTransitionsCsvShard(path, comm);
  });
  std::vector<const Transitions*> parts;
  Eigen::Index row = 0;
  for (const TransitionsShard& s : shards) {
    EXPECT_EQ(s.first_row, row);
    EXPECT_EQ(s.total_rows, whole.size());
    EXPECT_EQ(s.data.num_actions, whole.num_actions);
    EXPECT_EQ(s.has_next_actions, whole.has_next_actions());
    EXPECT_EQ(s.has_next_action_probs, whole.has_next_action_probs());
    row += s.data.size();
    if (s.data.size() > 0) parts.push_back(&s.data);  // Concatenate wants like columns
  }
  const Transitions stacked = Concatenate(parts);
  EXPECT_EQ(stacked.size(), whole.size());
  if (stacked.size() != whole.size()) return static_cast<int>(parts.size());
  EXPECT_TRUE(stacked.states == whole.states);
  EXPECT_TRUE(stacked.next_states == whole.next_states);
  EXPECT_TRUE(stacked.actions == whole.actions);
  EXPECT_TRUE(stacked.rewards == whole.rewards);
  EXPECT_TRUE(stacked.done == whole.done);
  EXPECT_TRUE(stacked.next_actions == whole.next_actions);
  EXPECT_TRUE(stacked.next_action_probs == whole.next_action_probs);
  return static_cast<int>(parts.size());
}

// Shards of every rank count, stacked in rank order, are the file as ReadTransitionsCsv reads
// it (bit for bit), with comments, blank lines, a last line without '\n', and more ranks than
// rows (empty shards; num_actions is the whole file's).
TEST(TransitionsShard, ShardsInRankOrderAreTheWholeFile) {
  testing::TempDir dir("comm");
  const std::string path = dir.File("data.csv");
  std::ofstream(path) << "# comment\n\ns0,a,r,ns0,done,na\n"
                         "0.5,0,1.25,0.25,0,1\n"
                         "# inside\n"
                         "-1e-3,1,0,0.125,1,0\n"
                         "\n"
                         "3,0,-2,0.5,0,2\n"
                         "0.75,1,1,1.5,0,1\n"
                         "1,2,0.5,2,0,0";
  const Transitions whole = ReadTransitionsCsv(path);
  EXPECT_TRUE(whole.has_next_actions());
  for (const int ranks : {1, 2, 3, 4, 7, 12}) {
    SCOPED_TRACE("ranks = " + std::to_string(ranks));
    ExpectShardsStackToWhole(path, ranks, whole);
  }
}

// Errors name the line the single-process reader names, prefixed by the rank whose range holds
// it; an error of the header (every rank's) is rank 0's.
TEST(TransitionsShard, ErrorsNameTheRankAndTheLine) {
  testing::TempDir dir("comm");
  const std::string path = dir.File("data.csv");
  std::string text = "s0,a,r,ns0,done\n";
  for (int i = 0; i < 40; ++i) text += std::to_string(i) + ",0,1,0.5,0\n";
  text += "7,0,1,0.5,2\n";  // line 42, the last: in the last rank's range
  std::ofstream(path) << text;
  std::string single;
  try {
    ReadTransitionsCsv(path);
  } catch (const Error& e) {
    single = e.what();
  }
  ASSERT_NE(single.find(":42: column 'done'"), std::string::npos) << single;
  InProcessGroup group(3);
  std::vector<std::string> messages(3);
  group.Run([&](const Comm& comm) {
    try {
      ReadTransitionsCsvShard(path, comm);
    } catch (const CollectiveError& e) {
      messages[static_cast<std::size_t>(comm.rank())] = e.what();
    }
  });
  for (const auto& m : messages) EXPECT_EQ(m, "rank 2: " + single);

  std::ofstream(path) << "s0,a,r,ns0\n1,0,1,0.5\n";
  group.Run([&](const Comm& comm) {
    try {
      ReadTransitionsCsvShard(path, comm);
      ADD_FAILURE() << "no error";
    } catch (const CollectiveError& e) {
      EXPECT_NE(std::string(e.what()).find("rank 0: "), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("missing column 'done'"), std::string::npos);
    }
  });
}

// A glob pattern of shard files is their concatenation in name order (each with its own header
// and comments), bit for bit the rows of one file holding them all, on every rank count; each
// rank reads whole files (at most one file per rank here: the files have nearly equal sizes).
TEST(TransitionsShard, AGlobOfShardFilesIsTheirConcatenationInNameOrder) {
  testing::TempDir dir("comm_glob");
  const std::string header = "s0,a,r,ns0,done,pi0,pi1\n";
  const std::vector<std::string> bodies = {"0.5,0,1.25,0.25,0,0.5,0.5\n-1e-3,1,0,0.125,1,1,0\n",
                                           "# part 1\n3,0,-2,0.5,0,0.25,0.75\n",
                                           "0.75,1,1,1.5,0,0,1\n\n1,0,0.5,2,0,0.125,0.875"};
  // Written out of name order (part-10 sorts before part-2 by bytes: the order is the names').
  const std::vector<std::string> names = {"part-0.csv", "part-10.csv", "part-2.csv"};
  std::string all = header;
  for (std::size_t f = 0; f < names.size(); ++f) {
    std::ofstream(dir.File(names[f])) << (f == 1 ? "# shard\n" : "") << header << bodies[f];
    all += bodies[f] + (bodies[f].back() == '\n' ? "" : "\n");
  }
  std::ofstream(dir.File("other.txt")) << "not a shard\n";
  std::ofstream(dir.File("whole.csv")) << all;
  const Transitions whole = ReadTransitionsCsv(dir.File("whole.csv"));
  ASSERT_EQ(whole.size(), 5);
  const std::string pattern = dir.File("part-*.csv");
  EXPECT_TRUE(whole.has_next_action_probs());
  for (const int ranks : {1, 2, 3, 5}) {
    SCOPED_TRACE("ranks = " + std::to_string(ranks));
    EXPECT_EQ(ExpectShardsStackToWhole(pattern, ranks, whole), std::min(ranks, 3));
  }
}

// A pattern that matches nothing, and a shard whose columns differ, are one error naming the
// pattern or the file (and, on several ranks, the rank that read it).
TEST(TransitionsShard, AGlobThatMatchesNothingOrMixesColumnsIsRefused) {
  testing::TempDir dir("comm_glob_bad");
  SerialComm one;
  try {
    ReadTransitionsCsvShard(dir.File("nothing-*.csv"), one);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("the pattern matches no file"), std::string::npos)
        << e.what();
  }
  std::ofstream(dir.File("p-0.csv")) << "s0,a,r,ns0,done\n1,0,1,0.5,0\n";
  std::ofstream(dir.File("p-1.csv")) << "s0,a,r,ns0,done\n2,0,1,0.5,0\n";
  std::ofstream(dir.File("p-2.csv")) << "s0,r,a,ns0,done\n3,1,0,0.5,0\n";  // columns swapped
  const std::string want = dir.File("p-2.csv") + ": its header differs from that of ";
  try {
    ReadTransitionsCsvShard(dir.File("p-?.csv"), one);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
  }
  InProcessGroup group(3);
  std::vector<std::string> messages(3);
  group.Run([&](const Comm& comm) {
    try {
      ReadTransitionsCsvShard(dir.File("p-?.csv"), comm);
    } catch (const CollectiveError& e) {
      messages[static_cast<std::size_t>(comm.rank())] = e.what();
    }
  });
  for (const auto& m : messages) {
    EXPECT_EQ(m.rfind("rank 2: ", 0), 0u) << m;
    EXPECT_NE(m.find(want), std::string::npos) << m;
  }
}

// The world of a process that mpirun did not start is one rank, without initializing MPI; a
// build without MPI started by mpirun with several ranks refuses to run (each rank would fit
// the whole file alone).
TEST(WorldComm, IsOneRankWithoutMpirunAndRefusesSeveralRanksWithoutMpi) {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "PMI_SIZE"}) unsetenv(v);
  EXPECT_EQ(LaunchedSize(), 1);
  EXPECT_EQ(WorldComm().size(), 1);
  EXPECT_EQ(WorldComm().rank(), 0);
  if (HasMpi()) return;
  setenv("OMPI_COMM_WORLD_SIZE", "2", 1);
  try {
    WorldComm();
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("built without MPI (RKHS_WITH_MPI=OFF"), std::string::npos)
        << e.what();
  }
  unsetenv("OMPI_COMM_WORLD_SIZE");
}

}  // namespace comm_test
}  // namespace rkhs::base
