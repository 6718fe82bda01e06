// The toolkit's thread setting (rkhs/base/threads.hpp): one atomic for the process, one
// thread_local override per thread.
#include "rkhs/base/threads.hpp"

#include <atomic>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/limits.hpp"

namespace rkhs::base {
namespace {
std::atomic<int> g_threads{0};
thread_local int t_override = 0;

void CheckCount(int n) {
  if (n < 0 || n > kMaxThreads)
    throw Error(FieldValue("threads", n) + ": must be in [0, " + std::to_string(kMaxThreads) +
                "] (0: OpenMP's default)");
}
}  // namespace

void SetThreadsSetting(int n) {
  CheckCount(n);
  g_threads.store(n, std::memory_order_relaxed);
}
int ThreadsSetting() { return g_threads.load(std::memory_order_relaxed); }
int ThreadsOverrideValue() { return t_override; }
int SetThreadsOverrideValue(int n) {
  CheckCount(n);
  const int previous = t_override;
  t_override = n;
  return previous;
}

}  // namespace rkhs::base
