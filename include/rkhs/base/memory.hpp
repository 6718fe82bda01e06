// rkhs/base/memory.hpp — advice to the kernel about large buffers.
//
// A fresh n x n matrix is mapped page by page on its first write; with 4 KiB pages a 128 MiB
// system costs 32768 page faults (12% of a dense fit at n = 4000, measured with perf). Transparent
// huge pages cut that 512-fold where the kernel allows them (`madvise` or `always` in
// /sys/kernel/mm/transparent_hugepage/enabled).
#pragma once

#include <cstddef>

namespace rkhs::base {

/// Asks for transparent huge pages on the 2 MiB-aligned part of [data, data + bytes), before its
/// first write. Advice only: a no-op on buffers under 4 MiB, where THP are unavailable, and off
/// Linux. Never changes the contents.
void AdviseHugePages(void* data, std::size_t bytes) noexcept;

}  // namespace rkhs::base
