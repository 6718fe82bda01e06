// rkhs/base/threads.hpp — the one owner of the toolkit's thread count (docs/python.md,
// "Threads").
//
// OpenMP's own count (omp_set_num_threads) is a per-thread setting (an ICV of the calling
// thread): a count set in one thread does not reach a parallel region started from another one
// (a Python thread, a std::thread of a caller). The toolkit therefore keeps its own setting,
// process-wide, and every parallel region of the libraries runs with num_threads(Threads()):
//
//   Threads() = the calling thread's override (ThreadsOverride, e.g. a sweep's job), else the
//               process-wide setting (SetThreads: `rkhs ... --threads`, rkhs.set_num_threads),
//               else OpenMP's count of the calling thread (OMP_NUM_THREADS or the cores).
//
// Eigen's own threaded products read the calling thread's OpenMP count: SetThreads and
// ThreadsOverride set it for their thread, and CallerThreads sets it for the duration of a call
// that arrives on another thread (the Python bindings wrap every call that releases the GIL).
// Results never depend on the count (each parallel loop's iterations are independent and its
// reductions are over integers or in a fixed order), only the speed does.
//
// The setting itself (ThreadsSetting, ThreadsOverrideValue) has no OpenMP dependency; the
// functions that read or set OpenMP's count are inline and exist only where OpenMP is enabled
// (the modules that link OpenMP: kernels, eval, policy, search, experiments, the bindings).
#pragma once

#ifdef _OPENMP
#include <omp.h>
#endif

namespace rkhs::base {

/// The process-wide setting: n >= 1, or 0 for none (OpenMP's count of the calling thread).
/// Throws rkhs::Error "threads = N: must be in [0, kMaxThreads]" otherwise.
void SetThreadsSetting(int n);
/// The process-wide setting (0: none). Atomic: any thread may read it.
int ThreadsSetting();
/// The calling thread's override (0: none).
int ThreadsOverrideValue();
/// Sets the calling thread's override (0 clears it); returns the previous one.
int SetThreadsOverrideValue(int n);

#ifdef _OPENMP
/// The thread count of a parallel region started by the calling thread (see the top of the file).
inline int Threads() {
  if (const int t = ThreadsOverrideValue(); t > 0) return t;
  if (const int t = ThreadsSetting(); t > 0) return t;
  return omp_get_max_threads();
}

/// Sets the process-wide count (n >= 1; 0 returns to OpenMP's default) and the calling thread's
/// OpenMP count, which Eigen reads (n, or back to what it was before the first SetThreads).
inline void SetThreads(int n) {
  static thread_local int initial = 0;  // this thread's OpenMP count before its first SetThreads
  SetThreadsSetting(n);                 // checks n
  if (initial == 0) initial = omp_get_max_threads();
  omp_set_num_threads(n > 0 ? n : initial);
}

/// For the scope: the calling thread's override (its parallel regions use n threads, whatever
/// the process-wide setting) and its OpenMP count (Eigen's products); both restored after.
class ThreadsOverride {
 public:
  explicit ThreadsOverride(int n)
      : saved_override_(SetThreadsOverrideValue(n)), saved_omp_(omp_get_max_threads()) {
    omp_set_num_threads(n);
  }
  ~ThreadsOverride() {
    SetThreadsOverrideValue(saved_override_);
    omp_set_num_threads(saved_omp_);
  }
  ThreadsOverride(const ThreadsOverride&) = delete;
  ThreadsOverride& operator=(const ThreadsOverride&) = delete;

 private:
  int saved_override_;
  int saved_omp_;
};

/// For the scope: the calling thread's OpenMP count (what Eigen's products read) set to
/// Threads(), restored after. For calls that arrive on a thread that never called SetThreads
/// (a Python thread entering the bindings); a no-op where they agree already.
class CallerThreads {
 public:
  CallerThreads() : saved_(omp_get_max_threads()) {
    const int n = Threads();
    if (n != saved_) omp_set_num_threads(n);
  }
  ~CallerThreads() {
    if (omp_get_max_threads() != saved_) omp_set_num_threads(saved_);
  }
  CallerThreads(const CallerThreads&) = delete;
  CallerThreads& operator=(const CallerThreads&) = delete;

 private:
  int saved_;
};
#endif  // _OPENMP

}  // namespace rkhs::base
