#include "rkhs/base/memory.hpp"

#include <sys/resource.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>

#include "rkhs/base/error.hpp"

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace rkhs::base {

void AdviseHugePages(void* data, std::size_t bytes) noexcept {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  if (data == nullptr || bytes < 2 * kHuge) return;
  const auto begin = reinterpret_cast<std::uintptr_t>(data);
  const std::uintptr_t first = (begin + kHuge - 1) & ~(kHuge - 1);
  const std::uintptr_t last = (begin + bytes) & ~(kHuge - 1);
  if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
#endif
}

namespace {

// The first number of a file such as /sys/fs/cgroup/memory.max ("max": none).
bool ReadNumber(const char* path, std::uint64_t* out) {
  std::ifstream in(path);
  std::string word;
  if (!(in >> word) || word == "max") return false;
  try {
    *out = std::stoull(word);
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

// "Key: N kB" of /proc/meminfo or /proc/self/status, in bytes.
bool ReadKilobytes(const char* path, const std::string& key, std::uint64_t* out) {
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(key + ":", 0) != 0) continue;
    try {
      *out = std::stoull(line.substr(key.size() + 1)) * 1024;
    } catch (const std::exception&) {
      return false;
    }
    return true;
  }
  return false;
}

std::string Gigabytes(double bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f GB", bytes / 1e9);
  return buf;
}

}  // namespace

std::uint64_t AvailableMemoryBytes() {
  std::uint64_t available = std::numeric_limits<std::uint64_t>::max();
  std::uint64_t v = 0;
  if (ReadKilobytes("/proc/meminfo", "MemAvailable", &v)) available = std::min(available, v);
  std::uint64_t limit = 0, current = 0;
  if (ReadNumber("/sys/fs/cgroup/memory.max", &limit) &&
      ReadNumber("/sys/fs/cgroup/memory.current", &current))
    available = std::min(available, limit > current ? limit - current : 0);
  rlimit as{};
  if (::getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY) {
    std::uint64_t size = 0;
    ReadKilobytes("/proc/self/status", "VmSize", &size);
    const auto cap = static_cast<std::uint64_t>(as.rlim_cur);
    available = std::min(available, cap > size ? cap - size : 0);
  }
  return available;
}

void CheckMemory(double bytes, const std::string& what, std::uint64_t available) {
  if (bytes <= static_cast<double>(available)) return;
  throw Error(what + ": needs about " + Gigabytes(bytes) + ", more than the " +
              Gigabytes(static_cast<double>(available)) + " of memory available");
}

void CheckMemory(double bytes, const std::string& what) {
  CheckMemory(bytes, what, AvailableMemoryBytes());
}

}  // namespace rkhs::base
