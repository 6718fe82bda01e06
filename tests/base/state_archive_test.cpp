// StateArchive round trips of the entries checkpoints hold, empty ones included.
#include "rkhs/base/state_archive.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/error.hpp"

namespace state_archive_test {

using rkhs::base::StateArchive;

// An empty vector or matrix has no storage (a null data pointer); loading one must not hand that
// pointer to memcpy (undefined even for 0 bytes: the sanitizer job's UBSan found it in the
// checkpoints of RKHS-PPO and its rollout collector, whose buffers are empty before the first
// batch). The round trip keeps the shapes and the entries that follow.

// The entries, saved and loaded by one transfer function (as the checkpoints' own are).
struct Entries {
  Eigen::VectorXd empty_v, v;
  Eigen::MatrixXd empty_m, m;
  int k = 0;
};

void Transfer(StateArchive& ar, Entries& e) {
  ar.Field("empty_v", e.empty_v);
  ar.Field("empty_m", e.empty_m);
  ar.Field("v", e.v);
  ar.Field("m", e.m);
  ar.Field("k", e.k);
}

TEST(StateArchive, EmptyAndNonEmptyEntriesRoundTrip) {
  Entries saved;
  saved.v = Eigen::Vector3d(1.0, -2.5, 3.25);
  saved.empty_m.resize(0, 4);
  saved.m = Eigen::Matrix2d{{1, 2}, {3, 4}};
  saved.k = 7;
  StateArchive out = StateArchive::ForSaving();
  Transfer(out, saved);
  const std::string bytes = out.bytes();
  StateArchive in = StateArchive::ForLoading(bytes, "test");
  Entries loaded;  // the empty entries start non-empty: loading must empty them
  loaded.empty_v = Eigen::VectorXd::Ones(2);
  loaded.empty_m = Eigen::MatrixXd::Ones(1, 1);
  Transfer(in, loaded);
  EXPECT_EQ(loaded.empty_v.size(), 0);
  EXPECT_EQ(loaded.empty_m.rows(), 0);
  EXPECT_EQ(loaded.empty_m.cols(), 4);
  EXPECT_TRUE(loaded.v == saved.v);
  EXPECT_TRUE(loaded.m == saved.m);
  EXPECT_EQ(loaded.k, 7);
  // Truncated bytes are refused, naming the source: the last entry no longer fits.
  StateArchive cut =
      StateArchive::ForLoading(std::string_view(bytes).substr(0, bytes.size() - 2), "cut");
  Entries partial;
  try {
    Transfer(cut, partial);
    ADD_FAILURE() << "truncated bytes were loaded";
  } catch (const rkhs::Error& e) {
    EXPECT_NE(std::string(e.what()).find("cut"), std::string::npos) << e.what();
  }
  EXPECT_EQ(partial.m, saved.m);  // the entries before the cut were read
}

}  // namespace state_archive_test
