// Tests of rkhs/base/memory.hpp: the huge-page advice never changes a buffer's contents (advice
// such as MADV_DONTNEED or MADV_FREE would zero or drop touched pages), and is a no-op on small,
// unaligned or null ranges.
#include "rkhs/base/memory.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>
#include <vector>

namespace rkhs::base {
namespace {

TEST(AdviseHugePages, KeepsTheContentsOfATouchedBuffer) {
  // 9 MiB + 3 doubles, offset by one double: the advised part is strictly inside the buffer.
  std::vector<double> buffer((9u << 20) / sizeof(double) + 3);
  std::iota(buffer.begin(), buffer.end(), 1.0);
  AdviseHugePages(buffer.data() + 1, (buffer.size() - 1) * sizeof(double));
  for (std::size_t i = 0; i < buffer.size(); ++i)
    ASSERT_EQ(buffer[i], static_cast<double>(i + 1)) << "at " << i;
  // Writes after the advice land as usual.
  for (double& x : buffer) x = -x;
  EXPECT_EQ(buffer.front(), -1.0);
  EXPECT_EQ(buffer.back(), -static_cast<double>(buffer.size()));
}

TEST(AdviseHugePages, IsANoOpOnSmallAndNullRanges) {
  std::vector<char> small(1000, 'x');
  AdviseHugePages(small.data(), small.size());
  AdviseHugePages(nullptr, 1u << 30);
  AdviseHugePages(small.data(), 0);
  for (char c : small) ASSERT_EQ(c, 'x');
}

}  // namespace
}  // namespace rkhs::base
