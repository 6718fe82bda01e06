// The clock Box2D's profiling reads, skipped inside the toolkit's world steps.
//
// Box2D 2.4 (Debian's libbox2d) times every b2World::Step for b2Profile with b2Timer, which on
// Linux calls gettimeofday ~22 times per step (the step, collide, solve, the island's init /
// velocity / position phases, the broad phase); Box2D has no switch for it. This file defines
// gettimeofday: where it is linked into the executable, it is the definition the shared libbox2d
// binds to (ELF symbol interposition), so inside a Box2dClockSkip (Box2dDynamics::Integrate
// holds one) the call returns time 0 on that thread without reading the clock, and everywhere
// else it forwards to the C library's gettimeofday (dlsym RTLD_NEXT). Measured on Acrobot with
// 10 sub-steps: 1.47e5 steps/s with the reads, 3.14e5 without (docs/environments.md).
#include "box2d_clock.hpp"

#include <dlfcn.h>
#include <sys/time.h>

#include <atomic>

namespace rkhs::envs::internal {
namespace {

thread_local bool t_box2d_clock_skip = false;
std::atomic<bool> g_box2d_clock_enabled{true};

using GettimeofdayFn = int (*)(struct timeval*, void*);

GettimeofdayFn LibcGettimeofday() {
  static const GettimeofdayFn fn =
      reinterpret_cast<GettimeofdayFn>(dlsym(RTLD_NEXT, "gettimeofday"));
  return fn;
}

bool SkipClockRead() {
  return t_box2d_clock_skip && g_box2d_clock_enabled.load(std::memory_order_relaxed);
}

}  // namespace

Box2dClockSkip::Box2dClockSkip() : saved_(t_box2d_clock_skip) { t_box2d_clock_skip = true; }
Box2dClockSkip::~Box2dClockSkip() { t_box2d_clock_skip = saved_; }

bool Box2dClockSkipping() {
  if (!g_box2d_clock_enabled.load(std::memory_order_relaxed)) return false;
  // Box2D binds to the first gettimeofday of the global scope: this file's only if the
  // executable exports it (not in a module loaded with RTLD_LOCAL, such as the Python one).
  static const bool interposed =
      dlsym(RTLD_DEFAULT, "gettimeofday") == reinterpret_cast<void*>(&::gettimeofday);
  return interposed;
}

bool SetBox2dClockSkipping(bool on) { return g_box2d_clock_enabled.exchange(on); }

}  // namespace rkhs::envs::internal

extern "C" int gettimeofday(struct timeval* tv, void* tz) noexcept {
  if (rkhs::envs::internal::SkipClockRead()) {
    tv->tv_sec = 0;
    tv->tv_usec = 0;
    return 0;
  }
  const rkhs::envs::internal::GettimeofdayFn libc = rkhs::envs::internal::LibcGettimeofday();
  return libc != nullptr ? libc(tv, tz) : -1;
}
