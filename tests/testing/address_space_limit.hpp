// testing/address_space_limit.hpp — RLIMIT_AS for the scope of a test: the process may grow by
// at most `extra_bytes` beyond its current size (restored on destruction). For tests of checks
// that refuse work by its memory estimate (base::CheckMemory). Not under AddressSanitizer (its
// shadow memory reserves terabytes of address space): Supported() says so.
#pragma once

#include <sys/resource.h>

#include <cstdint>
#include <fstream>
#include <string>

namespace rkhs::testing {

class AddressSpaceLimit {
 public:
  explicit AddressSpaceLimit(std::uint64_t extra_bytes) {
    ::getrlimit(RLIMIT_AS, &saved_);
    rlimit limit = saved_;
    limit.rlim_cur = static_cast<rlim_t>(CurrentSize() + extra_bytes);
    active_ = ::setrlimit(RLIMIT_AS, &limit) == 0;
  }
  ~AddressSpaceLimit() {
    if (active_) ::setrlimit(RLIMIT_AS, &saved_);
  }
  AddressSpaceLimit(const AddressSpaceLimit&) = delete;
  AddressSpaceLimit& operator=(const AddressSpaceLimit&) = delete;
  bool active() const { return active_; }

  static bool Supported() {
#if defined(__SANITIZE_ADDRESS__)
    return false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
    return false;
#endif
#endif
    return true;
  }

 private:
  static std::uint64_t CurrentSize() {
    std::ifstream in("/proc/self/status");
    for (std::string line; std::getline(in, line);)
      if (line.rfind("VmSize:", 0) == 0) return std::stoull(line.substr(7)) * 1024;
    return 0;
  }
  rlimit saved_{};
  bool active_ = false;
};

}  // namespace rkhs::testing
