// The toolkit's process-wide thread count (rkhs/base/threads.hpp): set in one thread, it reaches
// parallel regions started from another, where OpenMP's own count (a per-thread setting) does
// not; a thread's override and CallerThreads are scoped.
#include <gtest/gtest.h>
#include <omp.h>

#include <string>
#include <thread>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::base {
namespace threads_test {

// The team size of a region as the libraries start one: num_threads(Threads()).
int TeamSize() {
  int team = 0;
#pragma omp parallel num_threads(Threads())
  {
#pragma omp single
    team = omp_get_num_threads();
  }
  return team;
}

// Runs f on a new std::thread and returns its result.
template <typename F>
auto OnNewThread(F f) {
  decltype(f()) out{};
  std::thread t([&] { out = f(); });
  t.join();
  return out;
}

class BaseThreads : public ::testing::Test {
 protected:
  void TearDown() override { SetThreads(0); }
};

TEST_F(BaseThreads, TheSettingReachesRegionsStartedFromOtherThreads) {
  // What OpenMP alone does: omp_set_num_threads here does not reach a new thread, which starts
  // from the initial count (OMP_NUM_THREADS or the cores).
  const int initial = OnNewThread([] { return omp_get_max_threads(); });
  const int wanted = initial == 3 ? 2 : 3;  // a count the new thread would not have by itself
  omp_set_num_threads(wanted);
  EXPECT_EQ(OnNewThread([] { return omp_get_max_threads(); }), initial);
  omp_set_num_threads(initial);
  // The toolkit's setting does (team sizes are exact: OMP_DYNAMIC is off by default).
  SetThreads(wanted);
  EXPECT_EQ(ThreadsSetting(), wanted);
  EXPECT_EQ(OnNewThread([] { return Threads(); }), wanted);
  EXPECT_EQ(OnNewThread([] { return TeamSize(); }), wanted);
  EXPECT_EQ(TeamSize(), wanted);
  // SetThreads also sets the calling thread's OpenMP count (what Eigen reads); CallerThreads
  // brings another thread's to it for a scope.
  EXPECT_EQ(omp_get_max_threads(), wanted);
  EXPECT_EQ(OnNewThread([] {
              const CallerThreads caller;
              return omp_get_max_threads();
            }),
            wanted);
  EXPECT_EQ(OnNewThread([] {
              { const CallerThreads caller; }
              return omp_get_max_threads();
            }),
            initial);  // restored after the scope
  // 0 returns to OpenMP's count, the calling thread's own restored.
  SetThreads(0);
  EXPECT_EQ(ThreadsSetting(), 0);
  EXPECT_EQ(omp_get_max_threads(), initial);
  EXPECT_EQ(Threads(), initial);
}

TEST_F(BaseThreads, AnOverrideIsTheCallingThreadsForItsScope) {
  SetThreads(3);
  {
    const ThreadsOverride one(1);
    EXPECT_EQ(Threads(), 1);
    EXPECT_EQ(TeamSize(), 1);
    EXPECT_EQ(omp_get_max_threads(), 1);
    EXPECT_EQ(OnNewThread([] { return Threads(); }), 3);  // other threads keep the setting
    {
      const ThreadsOverride two(2);
      EXPECT_EQ(Threads(), 2);
    }
    EXPECT_EQ(Threads(), 1);
  }
  EXPECT_EQ(Threads(), 3);
  EXPECT_EQ(ThreadsOverrideValue(), 0);
  EXPECT_EQ(omp_get_max_threads(), 3);
}

TEST_F(BaseThreads, RefusesCountsOutsideTheBoundsNamingThem) {
  for (const int bad : {-1, 1025}) {
    try {
      SetThreads(bad);
      ADD_FAILURE() << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("threads = " + std::to_string(bad)), std::string::npos)
          << e.what();
    }
  }
  EXPECT_EQ(ThreadsSetting(), 0);
}

}  // namespace threads_test
}  // namespace rkhs::base
