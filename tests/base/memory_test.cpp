// Tests of rkhs/base/memory.hpp: the huge-page advice never changes a buffer's contents (advice
// such as MADV_DONTNEED or MADV_FREE would zero or drop touched pages), and is a no-op on small,
// unaligned or null ranges.
#include "rkhs/base/memory.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "testing/address_space_limit.hpp"

namespace rkhs::base {
namespace memory_test {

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

}  // namespace memory_test
}  // namespace rkhs::base

// Hardening, item 6: work is refused by its memory estimate before allocating.
namespace rkhs {
namespace memory_test {

TEST(CheckMemory, RefusesAnEstimateAboveWhatIsAvailable) {
  EXPECT_NO_THROW(base::CheckMemory(1e9, "small", 2'000'000'000));
  try {
    base::CheckMemory(9.6e9, "OccupancyJacobian (S * A = 20000 pairs)", 7'000'000'000);
    ADD_FAILURE() << "not refused";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "OccupancyJacobian (S * A = 20000 pairs): needs about 9.6 GB, more than the 7.0 GB "
              "of memory available");
  }
  EXPECT_GT(base::AvailableMemoryBytes(), std::uint64_t{1} << 20);
}

TEST(CheckMemory, TheAddressSpaceLimitCounts) {
  if (!testing::AddressSpaceLimit::Supported()) GTEST_SKIP() << "AddressSanitizer";
  const testing::AddressSpaceLimit limit(std::uint64_t{1} << 30);
  ASSERT_TRUE(limit.active());
  EXPECT_LE(base::AvailableMemoryBytes(), (std::uint64_t{1} << 30) + (std::uint64_t{64} << 20));
  EXPECT_THROW(base::CheckMemory(4e9, "four gigabytes"), Error);
}

}  // namespace memory_test
}  // namespace rkhs
