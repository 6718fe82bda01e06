// Box2D's profiling clock skipped inside the world steps (src/envs/box2d_clock.hpp): the
// trajectories are the same bit for bit with and without the skip, the clock reads are skipped
// only on the stepping thread and only inside the guard.
#include <gtest/gtest.h>
#include <sys/time.h>

#include <thread>

#include "box2d_clock.hpp"
#include "rkhs/envs/registry.hpp"
#include "testing/env_conformance.hpp"

namespace rkhs::envs {
namespace box2d_clock_test {

EnvOptions Box2d() {
  EnvOptions o;
  o.backend = "box2d";
  return o;
}

// Restores the process-wide setting after a test that changes it.
struct SkippingSetting {
  SkippingSetting() : saved(internal::SetBox2dClockSkipping(true)) {}
  ~SkippingSetting() { internal::SetBox2dClockSkipping(saved); }
  bool saved;
};

TEST(Box2dClock, TheTestProgramsGettimeofdayIsTheSkippingOne) {
  // The test executable links the envs module statically, as the rkhs program does: the
  // dynamic linker binds Box2D's gettimeofday to box2d_clock.cpp's definition.
  SkippingSetting setting;
  EXPECT_TRUE(internal::Box2dClockSkipping());
  internal::SetBox2dClockSkipping(false);
  EXPECT_FALSE(internal::Box2dClockSkipping());
}

TEST(Box2dClock, ReadsAreSkippedOnlyInsideTheGuardAndOnlyOnItsThread) {
  SkippingSetting setting;
  struct timeval tv {};
  ASSERT_EQ(gettimeofday(&tv, nullptr), 0);
  EXPECT_GT(tv.tv_sec, 1'500'000'000);  // the real clock (after 2017)
  {
    const internal::Box2dClockSkip skip;
    tv.tv_sec = tv.tv_usec = 123;
    ASSERT_EQ(gettimeofday(&tv, nullptr), 0);
    EXPECT_EQ(tv.tv_sec, 0);
    EXPECT_EQ(tv.tv_usec, 0);
    struct timeval other {};
    std::thread([&other] { gettimeofday(&other, nullptr); }).join();
    EXPECT_GT(other.tv_sec, 1'500'000'000);  // another thread reads the clock
    {
      const internal::Box2dClockSkip nested;
    }
    tv.tv_sec = 7;
    gettimeofday(&tv, nullptr);
    EXPECT_EQ(tv.tv_sec, 0);  // still inside the outer guard
    internal::SetBox2dClockSkipping(false);
    gettimeofday(&tv, nullptr);
    EXPECT_GT(tv.tv_sec, 1'500'000'000);  // switched off for the process
    internal::SetBox2dClockSkipping(true);
  }
  gettimeofday(&tv, nullptr);
  EXPECT_GT(tv.tv_sec, 1'500'000'000);
}

// The profile's clock values never reach the physics: 20,000 seeded random steps of both Box2D
// environments hash the same observations with the reads skipped and with them made.
TEST(Box2dClock, TrajectoriesAreBitIdenticalWithAndWithoutTheClockReads) {
  SkippingSetting setting;
  for (const char* name : {"acrobot", "cartpole"}) {
    internal::SetBox2dClockSkipping(true);
    auto skipped = MakeEnvironment(name, Box2d());
    const std::uint64_t a = testing::conformance::HashRollout(*skipped, 2024, 20000);
    internal::SetBox2dClockSkipping(false);
    auto read = MakeEnvironment(name, Box2d());
    const std::uint64_t b = testing::conformance::HashRollout(*read, 2024, 20000);
    EXPECT_EQ(a, b) << name;
  }
}

}  // namespace box2d_clock_test
}  // namespace rkhs::envs
