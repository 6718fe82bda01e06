// libFuzzer entry point; RKHS_FUZZ_READER (0 csv, 1 json, 2 toml) is set per target by CMake.
// An exception other than rkhs::Error escapes Feed and aborts: libFuzzer reports it as a crash.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "readers.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rkhs::fuzz::Feed(static_cast<rkhs::fuzz::Reader>(RKHS_FUZZ_READER),
                   std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
