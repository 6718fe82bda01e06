// rkhs/base/error.hpp — the toolkit's error type and its internal-invariant check.
//
// Three tiers: user and configuration errors throw rkhs::Error with a message naming the field
// and the offending value; numerical failure is a status in a solver's report, never an
// exception from a hot loop; internal invariants use RKHS_CHECK.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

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

/// At most about `max` characters of `text` for a one-line message: a longer text is cut to its
/// first max - 8 characters and "... (N chars)" (a 2 MB cell is not echoed whole); line breaks
/// and other control characters are shown as '?'.
inline std::string Excerpt(std::string_view text, std::size_t max = 40) {
  const bool cut = text.size() > max;
  std::string out(cut ? text.substr(0, max > 8 ? max - 8 : max) : text);
  for (char& c : out)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  if (cut) out += "... (" + std::to_string(text.size()) + " chars)";
  return out;
}

/// Formats `field = value` for error messages (the value as an Excerpt).
template <typename T>
std::string FieldValue(const std::string& field, const T& value) {
  std::ostringstream os;
  os.precision(17);
  os << value;
  return field + " = " + Excerpt(os.str());
}

}  // namespace rkhs::base

namespace rkhs {
// docs/design.md §10 names the error type rkhs::Error ("invalid input throws rkhs::Error");
// every module throws and catches it under that name.
using base::Error;
using base::Excerpt;
using base::FieldValue;
}  // namespace rkhs

/// Internal invariant: a failure here is a bug in the toolkit, not in the caller's input.
#define RKHS_CHECK(cond, detail)                                                         \
  do {                                                                                   \
    if (!(cond)) ::rkhs::base::internal::CheckFailed(#cond, __FILE__, __LINE__, detail); \
  } while (false)
