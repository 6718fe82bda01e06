// rkhs/base/enum_names.hpp — one name table per enumeration, read by every parser and printer.
//
// An enumeration publishes its names once, next to its declaration, as a constexpr function
// found by argument-dependent lookup:
//
//   enum class SolverType { kDenseLu, kKgd };
//   constexpr auto EnumNamesOf(SolverType) {
//     return base::EnumTable<SolverType, 2>{"solver", {{{SolverType::kDenseLu, "lu"},
//                                                      {SolverType::kKgd, "kgd"}}}};
//   }
//
// and then base::EnumName(SolverType::kKgd) == "kgd", base::ParseEnum<SolverType>("kgd", field),
// base::EnumNameList<SolverType>() == {"lu", "kgd"}. The option schema (base/options.hpp), the
// command line, configs and `--print-defaults` all read the same table, so a new value is added
// in one place.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"

namespace rkhs::base {

/// The names of an enumeration: `what` says what the values are ("solver", "kernel") for error
/// messages; `entries` maps every value to its one accepted name.
template <typename E, std::size_t N>
struct EnumTable {
  std::string_view what;
  std::array<std::pair<E, std::string_view>, N> entries;
};

/// True for enumerations that publish a table with EnumNamesOf(E).
template <typename E>
concept NamedEnum = std::is_enum_v<E> && requires(E e) { EnumNamesOf(e); };

/// The name of `value` (throws std::logic_error for a value missing from the table: a bug).
template <NamedEnum E>
std::string_view EnumName(E value) {
  for (const auto& [v, name] : EnumNamesOf(E{}).entries)
    if (v == value) return name;
  RKHS_CHECK(false, "enumeration value without a name");
}

/// Every name, in table order.
template <NamedEnum E>
std::vector<std::string> EnumNameList() {
  std::vector<std::string> names;
  for (const auto& entry : EnumNamesOf(E{}).entries) names.emplace_back(entry.second);
  return names;
}

/// "a, b or c".
inline std::string JoinAlternatives(const std::vector<std::string>& names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? " or " : ", ";
    out += names[i];
  }
  return out;
}

/// The value named `text`; throws rkhs::Error "FIELD = 'TEXT': unknown WHAT (expected a, b or c)".
template <NamedEnum E>
E ParseEnum(std::string_view text, std::string_view field) {
  const auto table = EnumNamesOf(E{});
  for (const auto& [v, name] : table.entries)
    if (name == text) return v;
  throw Error(std::string(field) + " = '" + std::string(text) + "': unknown " +
              std::string(table.what) + " (expected " + JoinAlternatives(EnumNameList<E>()) + ")");
}

}  // namespace rkhs::base
