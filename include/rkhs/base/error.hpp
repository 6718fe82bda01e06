// rkhs/base/error.hpp — the toolkit's error type and its internal-invariant check.
//
// Three tiers (STYLE.md point 12): user and configuration errors throw rkhs::Error with a
// message naming the field and the offending value; numerical failure is a status in a
// solver's report, never an exception from a hot loop; internal invariants use RKHS_CHECK.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace rkhs::base {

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

/// Writes `message` to *why (if given) and returns false: the IsValid(std::string* why) idiom.
inline bool Fail(std::string* why, const std::string& message) {
  if (why) *why = message;
  return false;
}

/// Formats `field = value` for error messages.
template <typename T>
std::string FieldValue(const std::string& field, const T& value) {
  std::ostringstream os;
  os.precision(17);
  os << field << " = " << value;
  return os.str();
}

}  // namespace rkhs::base

namespace rkhs {
// DESIGN.md's contract names the error type rkhs::Error ("invalid input throws rkhs::Error");
// every module throws and catches it under that name.
using base::Error;
using base::FieldValue;
}  // namespace rkhs

/// Internal invariant: a failure here is a bug in the toolkit, not in the caller's input.
#define RKHS_CHECK(cond, detail)                                                 \
  do {                                                                           \
    if (!(cond)) ::rkhs::base::internal::CheckFailed(#cond, __FILE__, __LINE__, detail); \
  } while (false)
