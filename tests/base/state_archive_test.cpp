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
TEST(StateArchive, EmptyAndNonEmptyEntriesRoundTrip) {
  StateArchive out = StateArchive::ForSaving();
  Eigen::VectorXd empty_v, v(3);
  v << 1.0, -2.5, 3.25;
  Eigen::MatrixXd empty_m(0, 4), m(2, 2);
  m << 1, 2, 3, 4;
  int k = 7;
  out.Field("empty_v", empty_v);
  out.Field("empty_m", empty_m);
  out.Field("v", v);
  out.Field("m", m);
  out.Field("k", k);
  const std::string bytes = out.bytes();
  StateArchive in = StateArchive::ForLoading(bytes, "test");
  Eigen::VectorXd ev = Eigen::VectorXd::Ones(2), lv;
  Eigen::MatrixXd em = Eigen::MatrixXd::Ones(1, 1), lm;
  int lk = 0;
  in.Field("empty_v", ev);
  in.Field("empty_m", em);
  in.Field("v", lv);
  in.Field("m", lm);
  in.Field("k", lk);
  EXPECT_EQ(ev.size(), 0);
  EXPECT_EQ(em.rows(), 0);
  EXPECT_EQ(em.cols(), 4);
  EXPECT_TRUE(lv == v);
  EXPECT_TRUE(lm == m);
  EXPECT_EQ(lk, 7);
  // Truncated bytes are refused, naming the source.
  StateArchive cut =
      StateArchive::ForLoading(std::string_view(bytes).substr(0, bytes.size() - 2), "cut");
  Eigen::VectorXd a, b;
  Eigen::MatrixXd c, d;
  int e = 0;
  cut.Field("empty_v", a);
  cut.Field("empty_m", c);
  cut.Field("v", b);
  cut.Field("m", d);
  EXPECT_THROW(cut.Field("k", e), rkhs::Error);
}

}  // namespace state_archive_test
