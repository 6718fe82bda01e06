// rkhs/base/options.hpp — the one options schema: each Options struct publishes its fields once
// (key, member, one-line description, validity rule; the default is the struct's in-class
// initializer), and configs, `--set`, command-line flags, `--print-defaults`, IsValid and the
// Python bindings are all generated from that list (Ceres' single Solver::Options read by every
// front end).
//
//   const base::OptionSchema<Options>& Options::Schema() {
//     static const auto schema = base::OptionSchema<Options>()
//         .Add("lambda", &Options::lambda, "ridge lambda of K + lambda n I - gamma C",
//              base::AtLeast(0.0))
//         .Add("solver", &Options::solver, "linear solver");
//     return schema;
//   }
//
// Values have one text form, used by every front end: booleans `true` / `false`, integers in
// decimal, reals with 17 significant digits (`nan`, `inf` accepted), enumerations by their
// base::EnumNamesOf name, lists of reals (std::vector<double>, Eigen::VectorXd) as `a,b,c` (or
// TOML's `[a, b, c]`).
// Nested options are composed with Nest("prefix", accessor, Inner::Schema()): the inner keys
// appear as `prefix.key`.
#pragma once

#include <charconv>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::base {

/// How a field's value is written.
enum class ValueKind { kBool, kInteger, kReal, kText, kChoice, kRealList };
constexpr auto EnumNamesOf(ValueKind) {
  return EnumTable<ValueKind, 6>{"value kind",
                                 {{{ValueKind::kBool, "bool"},
                                   {ValueKind::kInteger, "integer"},
                                   {ValueKind::kReal, "real"},
                                   {ValueKind::kText, "text"},
                                   {ValueKind::kChoice, "choice"},
                                   {ValueKind::kRealList, "real list"}}}};
}

/// What a schema says about one field (for help texts, `--print-defaults`, bindings).
struct FieldInfo {
  std::string key;          ///< dotted key, e.g. "krr.lambda"
  std::string description;  ///< one line: meaning, units
  ValueKind kind = ValueKind::kText;
  std::string default_text;          ///< the value of a default-constructed Options, as text
  std::vector<std::string> choices;  ///< kChoice: the accepted names, in table order
  std::vector<std::string> aliases;  ///< further command-line flag names (without "--")
  std::string bounds;  ///< the accepted values as stated by the field's rule ("" if none)
};

// ---- text forms ---------------------------------------------------------------------------------

/// The text form of a real: 17 significant digits, "nan", "inf", "-inf".
inline std::string FormatReal(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

namespace internal {

inline std::string Quoted(std::string_view key, std::string_view text) {
  return std::string(key) + " = '" + Excerpt(text) + "'";
}

inline double ParseRealText(std::string_view key, std::string_view text) {
  const std::string s(text);
  if (s == "nan" || s == "NaN" || s == "nan.0") return std::numeric_limits<double>::quiet_NaN();
  if (s == "inf" || s == "+inf") return std::numeric_limits<double>::infinity();
  if (s == "-inf") return -std::numeric_limits<double>::infinity();
  char* end = nullptr;
  const double x = s.empty() ? 0.0 : std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size()) throw Error(Quoted(key, text) + ": not a number");
  return x;
}

template <typename T>
struct ValueCodec;

template <>
struct ValueCodec<bool> {
  static constexpr ValueKind kKind = ValueKind::kBool;
  static bool Parse(std::string_view key, std::string_view t) {
    if (t == "true" || t == "1") return true;
    if (t == "false" || t == "0") return false;
    throw Error(Quoted(key, t) + ": expected true or false");
  }
  static std::string Format(bool v) { return v ? "true" : "false"; }
};

template <std::integral T>
requires(!std::same_as<T, bool>) struct ValueCodec<T> {
  static constexpr ValueKind kKind = ValueKind::kInteger;
  static T Parse(std::string_view key, std::string_view t) {
    T x{};
    const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), x);
    if (t.empty() || ec != std::errc() || ptr != t.data() + t.size())
      throw Error(Quoted(key, t) + ": not an integer in range");
    return x;
  }
  static std::string Format(T v) { return std::to_string(v); }
};

template <>
struct ValueCodec<double> {
  static constexpr ValueKind kKind = ValueKind::kReal;
  static double Parse(std::string_view key, std::string_view t) { return ParseRealText(key, t); }
  static std::string Format(double v) { return FormatReal(v); }
};

template <>
struct ValueCodec<std::string> {
  static constexpr ValueKind kKind = ValueKind::kText;
  static std::string Parse(std::string_view, std::string_view t) { return std::string(t); }
  static std::string Format(const std::string& v) { return v; }
};

template <NamedEnum E>
struct ValueCodec<E> {
  static constexpr ValueKind kKind = ValueKind::kChoice;
  static E Parse(std::string_view key, std::string_view t) { return ParseEnum<E>(t, key); }
  static std::string Format(E v) { return std::string(EnumName(v)); }
};

template <>
struct ValueCodec<std::vector<double>> {
  static constexpr ValueKind kKind = ValueKind::kRealList;
  static std::vector<double> Parse(std::string_view key, std::string_view t) {
    std::string_view s = t;
    auto trim = [](std::string_view v) {
      while (!v.empty() && (v.front() == ' ' || v.front() == '\t')) v.remove_prefix(1);
      while (!v.empty() && (v.back() == ' ' || v.back() == '\t')) v.remove_suffix(1);
      return v;
    };
    s = trim(s);
    if (!s.empty() && s.front() == '[') {
      if (s.back() != ']') throw Error(Quoted(key, t) + ": expected a list [a, b, ...]");
      s = trim(s.substr(1, s.size() - 2));
    }
    std::vector<double> out;
    while (!s.empty()) {
      const std::size_t comma = s.find(',');
      out.push_back(ParseRealText(key, trim(s.substr(0, comma))));
      if (comma == std::string_view::npos) break;
      s = trim(s.substr(comma + 1));
    }
    return out;
  }
  static std::string Format(const std::vector<double>& v) {
    std::string out = "[";
    for (std::size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + FormatReal(v[i]);
    return out + "]";
  }
};

/// Eigen vectors have the text form of a list of reals ("[]" when empty).
template <>
struct ValueCodec<Eigen::VectorXd> {
  static constexpr ValueKind kKind = ValueKind::kRealList;
  static Eigen::VectorXd Parse(std::string_view key, std::string_view t) {
    const std::vector<double> v = ValueCodec<std::vector<double>>::Parse(key, t);
    return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
  }
  static std::string Format(const Eigen::VectorXd& v) {
    return ValueCodec<std::vector<double>>::Format(
        std::vector<double>(v.data(), v.data() + v.size()));
  }
};

}  // namespace internal

/// Types a field may have.
template <typename T>
concept OptionValue = requires {
  internal::ValueCodec<T>::kKind;
};

// ---- validity rules -----------------------------------------------------------------------------

/// A rule for one value: check(v) is "" if v is valid, else what it must be ("must be >= 0");
/// `text` states the accepted values for help and listings ("[1, 10000]", "finite, >= 0"; "" if
/// a custom rule does not say). Built from the factories below, or from any callable.
template <typename T>
struct Rule {
  std::function<std::string(const T&)> check;
  std::string text;

  Rule() = default;
  template <typename F>
  requires std::is_invocable_r_v<std::string, const F&, const T&> Rule(
      F f, std::string accepted = "")  // NOLINT(google-explicit-constructor): lambdas convert
      : check(std::move(f)), text(std::move(accepted)) {}
  explicit operator bool() const { return static_cast<bool>(check); }
  std::string operator()(const T& v) const { return check(v); }
};

namespace internal {
template <typename T>
std::string Fmt(const T& v) {
  return ValueCodec<T>::Format(v);
}
// "[low, high)" and the like (appended piecewise: GCC 12's -Wrestrict misfires on "[" + s).
template <typename T>
std::string Interval(char open, const T& low, const T& high, char close) {
  std::string out(1, open);
  out.append(Fmt(low)).append(", ").append(Fmt(high)).push_back(close);
  return out;
}
}  // namespace internal

template <typename T>
Rule<T> AtLeast(T low) {
  const std::string text = std::string(">= ").append(internal::Fmt(low));
  return Rule<T>([low, text](const T& v) { return v >= low ? std::string() : "must be " + text; },
                 text);
}
template <typename T>
Rule<T> Above(T low) {
  const std::string text = std::string("> ").append(internal::Fmt(low));
  return Rule<T>([low, text](const T& v) { return v > low ? std::string() : "must be " + text; },
                 text);
}
namespace internal {
// low <= v or low < v, and v <= high or v < high: the one rule behind the interval factories.
template <typename T>
Rule<T> Between(T low, T high, bool low_closed, bool high_closed) {
  const std::string text = Interval(low_closed ? '[' : '(', low, high, high_closed ? ']' : ')');
  return Rule<T>(
      [=](const T& v) {
        const bool ok = (low_closed ? v >= low : v > low) && (high_closed ? v <= high : v < high);
        return ok ? std::string() : "must be in " + text;
      },
      text);
}
}  // namespace internal

/// low <= v <= high.
template <typename T>
Rule<T> InRange(T low, T high) {
  return internal::Between(low, high, true, true);
}
/// low <= v < high.
template <typename T>
Rule<T> InHalfOpen(T low, T high) {
  return internal::Between(low, high, true, false);
}
/// low < v < high.
template <typename T>
Rule<T> InOpen(T low, T high) {
  return internal::Between(low, high, false, false);
}
/// Both rules (the first failure is reported); the texts joined by ", ".
template <typename T>
Rule<T> All(Rule<T> a, Rule<T> b) {
  std::string text = a.text;
  if (!b.text.empty()) text += (text.empty() ? "" : ", ") + b.text;
  return Rule<T>(
      [a, b](const T& v) {
        std::string m = a(v);
        return m.empty() ? b(v) : m;
      },
      text);
}
/// A finite real (NaN and infinities refused).
inline Rule<double> Finite() {
  return Rule<double>(
      [](const double& v) { return std::isfinite(v) ? std::string() : "must be finite"; },
      "finite");
}
/// A finite real or NaN (NaN meaning "not set": a threshold taken from elsewhere); infinities
/// refused.
inline Rule<double> FiniteOrNan() {
  return Rule<double>(
      [](const double& v) { return std::isinf(v) ? std::string("must be finite or nan") : std::string(); },
      "finite or nan");
}
/// A finite real >= low (NaN refused).
inline Rule<double> FiniteAtLeast(double low) { return All(Finite(), AtLeast(low)); }
/// A finite real > low.
inline Rule<double> FiniteAbove(double low) { return All(Finite(), Above(low)); }

// ---- the schema ---------------------------------------------------------------------------------

/// The fields of Options struct O. Copyable; built once per type (a function-local static).
template <typename O>
class OptionSchema {
 public:
  /// Adds field `key` at `member` (a pointer to a data member of O, or a callable O& -> T&).
  /// `rule` (optional) is checked by Validate; `aliases` are extra command-line flag names.
  template <typename Access, typename T = std::remove_reference_t<std::invoke_result_t<Access, O&>>>
  requires OptionValue<T> OptionSchema& Add(std::string key, Access access, std::string description,
                                            Rule<T> rule = {},
                                            std::vector<std::string> aliases = {}) {
    using Codec = internal::ValueCodec<T>;
    Entry e;
    e.info.key = std::move(key);
    e.info.description = std::move(description);
    e.info.kind = Codec::kKind;
    e.info.aliases = std::move(aliases);
    e.info.bounds = rule.text;
    if constexpr (NamedEnum<T>) e.info.choices = EnumNameList<T>();
    const std::string k = e.info.key;
    auto ref = [access](O& o) -> T& { return std::invoke(access, o); };
    e.set = [ref, k](O& o, std::string_view text) { ref(o) = Codec::Parse(k, text); };
    e.get = [ref](const O& o) { return Codec::Format(ref(const_cast<O&>(o))); };
    if (rule) {
      e.check = [ref, rule, k](const O& o) {
        const T& v = ref(const_cast<O&>(o));
        const std::string m = rule(v);
        return m.empty() ? m : k + " = " + Codec::Format(v) + ": " + m;
      };
    }
    const O defaults{};
    e.info.default_text = e.get(defaults);
    entries_.push_back(std::move(e));
    return *this;
  }

  /// Adds every field of `inner` (the schema of a nested Options reached by `access`, a pointer
  /// to member or a callable O& -> Inner&) as `prefix.key`, except the keys in `exclude`.
  /// Defaults are read from a default-constructed O (an outer default may differ from the inner
  /// struct's own).
  template <typename Inner, typename Access>
  OptionSchema& Nest(const std::string& prefix, Access access, const OptionSchema<Inner>& inner,
                     const std::vector<std::string>& exclude = {}) {
    auto ref = [access](O& o) -> Inner& { return std::invoke(access, o); };
    const O defaults{};
    for (const auto& ie : inner.entries_) {
      bool skip = false;
      for (const auto& x : exclude) skip = skip || x == ie.info.key;
      if (skip) continue;
      Entry e;
      e.info = ie.info;
      e.info.key = prefix.empty() ? ie.info.key : prefix + "." + ie.info.key;
      e.info.aliases.clear();
      const std::string full = e.info.key, short_key = ie.info.key;
      auto iset = ie.set;
      auto iget = ie.get;
      e.set = [ref, iset, full, short_key](O& o, std::string_view text) {
        try {
          iset(ref(o), text);
        } catch (const Error& err) {
          throw Error(Requalify(err.what(), short_key, full));
        }
      };
      e.get = [ref, iget](const O& o) { return iget(ref(const_cast<O&>(o))); };
      if (ie.check) {
        auto icheck = ie.check;
        e.check = [ref, icheck, short_key, full](const O& o) {
          return Requalify(icheck(ref(const_cast<O&>(o))), short_key, full);
        };
      }
      e.info.default_text = e.get(defaults);
      entries_.push_back(std::move(e));
    }
    // The inner cross-field rules, their messages prefixed (they start with an inner key).
    for (const auto& rule : inner.cross_checks_) {
      cross_checks_.push_back([ref, rule, prefix](const O& o) {
        const std::string m = rule(ref(const_cast<O&>(o)));
        return m.empty() || prefix.empty() ? m : prefix + "." + m;
      });
    }
    return *this;
  }

  /// A rule over several fields (e.g. low < high), checked after the field rules. It returns ""
  /// or a message that names the fields.
  OptionSchema& Check(std::function<std::string(const O&)> rule) {
    cross_checks_.push_back(std::move(rule));
    return *this;
  }

  bool Has(std::string_view key) const { return Find(key) != nullptr; }

  /// Sets field `key` from its text form; throws rkhs::Error naming the key and value for an
  /// unknown key (listing the known ones) or a malformed value.
  void Set(O& o, std::string_view key, std::string_view text) const {
    const Entry* e = Find(key);
    if (e == nullptr) {
      std::string known;
      for (const auto& x : entries_) known += (known.empty() ? "" : ", ") + x.info.key;
      throw Error("unknown option '" + std::string(key) + "' (known: " + known + ")");
    }
    e->set(o, text);
  }

  /// The text form of field `key` of `o`; throws rkhs::Error for an unknown key.
  std::string Get(const O& o, std::string_view key) const {
    const Entry* e = Find(key);
    if (e == nullptr) throw Error("unknown option '" + std::string(key) + "'");
    return e->get(o);
  }

  /// (key, text value) of every field, in schema order: what Set reads back exactly.
  std::vector<std::pair<std::string, std::string>> Values(const O& o) const {
    std::vector<std::pair<std::string, std::string>> out;
    for (const auto& e : entries_) out.emplace_back(e.info.key, e.get(o));
    return out;
  }

  std::vector<FieldInfo> Fields() const {
    std::vector<FieldInfo> out;
    for (const auto& e : entries_) out.push_back(e.info);
    return out;
  }
  std::vector<std::string> Keys() const {
    std::vector<std::string> out;
    for (const auto& e : entries_) out.push_back(e.info.key);
    return out;
  }

  /// Checks every field rule, then the cross-field rules; false with the first message
  /// ("key = value: must be ...") in *why.
  bool Validate(const O& o, std::string* why) const {
    for (const auto& e : entries_) {
      if (!e.check) continue;
      const std::string m = e.check(o);
      if (!m.empty()) return Fail(why, m);
    }
    for (const auto& rule : cross_checks_) {
      const std::string m = rule(o);
      if (!m.empty()) return Fail(why, m);
    }
    return true;
  }

 private:
  template <typename>
  friend class OptionSchema;

  struct Entry {
    FieldInfo info;
    std::function<void(O&, std::string_view)> set;
    std::function<std::string(const O&)> get;
    std::function<std::string(const O&)> check;  // empty: no rule
  };

  // A message from a nested schema names the inner key; the outer key replaces it at the start.
  static std::string Requalify(const std::string& message, const std::string& inner,
                               const std::string& outer) {
    if (message.rfind(inner, 0) == 0) return outer + message.substr(inner.size());
    return message;
  }

  const Entry* Find(std::string_view key) const {
    for (const auto& e : entries_)
      if (e.info.key == key) return &e;
    return nullptr;
  }

  std::vector<Entry> entries_;
  std::vector<std::function<std::string(const O&)>> cross_checks_;
};

}  // namespace rkhs::base
