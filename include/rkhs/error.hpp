// rkhs/error.hpp — the toolkit's error type and its internal-invariant check.
//
// Three tiers (STYLE.md point 12): user and configuration errors throw rkhs::Error with a
// message naming the field and the offending value; numerical failure is a status in a
// solver's report, never an exception from a hot loop; internal invariants use RKHS_CHECK.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace rkhs {

/// Invalid input or configuration. The message names the field (or file and line) and value.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace internal {
[[noreturn]] inline void CheckFailed(const char* expr, const char* file, int line,
                                     const std::string& detail) {
  std::ostringstream os;
  os << "internal check failed: " << expr << " at " << file << ":" << line;
  if (!detail.empty()) os << " (" << detail << ")";
  throw std::logic_error(os.str());
}
}  // namespace internal

/// Formats `field = value` for error messages.
template <typename T>
std::string FieldValue(const std::string& field, const T& value) {
  std::ostringstream os;
  os.precision(17);
  os << field << " = " << value;
  return os.str();
}

}  // namespace rkhs

/// Internal invariant: a failure here is a bug in the toolkit, not in the caller's input.
#define RKHS_CHECK(cond, detail)                                                 \
  do {                                                                           \
    if (!(cond)) ::rkhs::internal::CheckFailed(#cond, __FILE__, __LINE__, detail); \
  } while (false)
