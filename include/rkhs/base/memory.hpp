// rkhs/base/memory.hpp — advice to the kernel about large buffers, and the memory bound of work
// whose size follows from its input (refused before allocating, not by std::bad_alloc).
//
// A fresh n x n matrix is mapped page by page on its first write; with 4 KiB pages a 128 MiB
// system costs 32768 page faults (12% of a dense fit at n = 4000, measured with perf). Transparent
// huge pages cut that 512-fold where the kernel allows them (`madvise` or `always` in
// /sys/kernel/mm/transparent_hugepage/enabled).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace rkhs::base {

/// Asks for transparent huge pages on the 2 MiB-aligned part of [data, data + bytes), before its
/// first write. Advice only: a no-op on buffers under 4 MiB, where THP are unavailable, and off
/// Linux. Never changes the contents.
void AdviseHugePages(void* data, std::size_t bytes) noexcept;

/// The memory this process may still allocate, in bytes: MemAvailable of /proc/meminfo, capped
/// by the cgroup v2 limit (memory.max - memory.current) and by the address-space limit
/// (RLIMIT_AS, `ulimit -v`, minus the current size). UINT64_MAX when none is known.
std::uint64_t AvailableMemoryBytes();

/// Refuses, before allocating, work whose estimated memory `bytes` exceeds `available`:
/// rkhs::Error "<what>: needs about X GB, more than the Y GB of memory available".
void CheckMemory(double bytes, const std::string& what, std::uint64_t available);
/// CheckMemory against AvailableMemoryBytes().
void CheckMemory(double bytes, const std::string& what);

}  // namespace rkhs::base
