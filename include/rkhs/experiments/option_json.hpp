// rkhs/experiments/option_json.hpp — option values of base/options.hpp as JSON of their own type,
// for JSON outputs (fit-q's "options", env info's constants and parameters).
#pragma once

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rkhs/base/options.hpp"

namespace rkhs::experiments {

/// A real as JSON; null for NaN and infinities (JSON has no such numbers).
inline nlohmann::json NumberOrNull(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
}

/// A value in its text form (options.hpp) as JSON of `kind`: booleans, integers, reals (null if
/// not finite), lists of reals, strings.
inline nlohmann::json TypedValue(base::ValueKind kind, const std::string& key,
                                 const std::string& text) {
  switch (kind) {
    case base::ValueKind::kBool:
      return text == "true";
    case base::ValueKind::kInteger:
      return std::stoll(text);
    case base::ValueKind::kReal:
      return NumberOrNull(base::internal::ParseRealText(key, text));
    case base::ValueKind::kRealList: {
      nlohmann::json list = nlohmann::json::array();
      for (double x : base::internal::ValueCodec<std::vector<double>>::Parse(key, text))
        list.push_back(NumberOrNull(x));
      return list;
    }
    case base::ValueKind::kText:
    case base::ValueKind::kChoice:
      break;
  }
  return text;
}

/// Every field of `o` as {key: TypedValue}, in schema order.
template <typename O>
nlohmann::json OptionsJson(const base::OptionSchema<O>& schema, const O& o) {
  const std::vector<base::FieldInfo> fields = schema.Fields();
  const auto values = schema.Values(o);
  nlohmann::json j = nlohmann::json::object();
  for (std::size_t i = 0; i < fields.size(); ++i)
    j[fields[i].key] = TypedValue(fields[i].kind, fields[i].key, values[i].second);
  return j;
}

}  // namespace rkhs::experiments
