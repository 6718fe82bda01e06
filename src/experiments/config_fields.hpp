// src/experiments/config_fields.hpp (private) — TOML config leaves <-> option schema fields, shared
// by every experiment kind: dotted paths of a config, a TOML value in the schema's text form and
// back, and setting a schema field from a config leaf with its TOML type checked.
#pragma once

#include <toml++/toml.h>

#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments::config {

/// A leaf's value in the schema's text form (lists of numbers as "[a, b, ...]", reals with 17
/// digits). Throws rkhs::Error naming `path` for other node types.
std::string NodeText(const std::string& path, const toml::node& node);

/// Flattens nested tables into dotted paths (arrays stay leaves).
void Flatten(const toml::table& t, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>& out);

/// A value in the schema's text form (OptionSchema::Values), back as a typed TOML value at the
/// dotted `path` of `t`.
void InsertTyped(toml::table& t, const std::string& path, const std::string& text);

/// Consumes experiment.kind (must equal `kind`: a config of another kind handed to this kind's
/// driver is refused naming the key) and experiment.name (into `name`): true for those two keys.
bool ReadExperimentLeaf(const std::string& path, const toml::node& node, const std::string& kind,
                        std::string& name);

/// Throws rkhs::Error naming experiment.name unless it is one folder name under --results
/// (non-empty, no '/', not . or ..).
void CheckExperimentName(const std::string& name);

/// A commented TOML config with every field at its default: `header` (comment lines), then one
/// [section] per first key segment in order of first appearance, each key preceded by its
/// description (choices, accepted range) as a comment.
std::string CommentedDefaults(const std::string& header, const std::vector<base::FieldInfo>& fields);

/// The [experiment] (kind, name) and [env] (name, backend, max_episode_steps) entries of
/// CommentedDefaults for an environment-based kind.
std::vector<base::FieldInfo> ExperimentAndEnvFields(const std::string& kind);

/// "config key 'KEY' = VALUE: must ..." from a schema validity message that starts with a key.
std::string QuoteConfigKey(const std::vector<std::string>& keys, std::string why);

/// A real with 17 significant digits (metrics.csv cells: round-trip exact).
std::string G17(double v);

/// `rkhs run --print-defaults` text of a kind: the intro as a comment, [experiment] kind and
/// name, then every field (key at its default, its description, choices and bounds), one TOML
/// table per key prefix (everything before the last dot).
std::string DefaultConfigText(const std::string& kind, const std::string& intro,
                              const std::vector<base::FieldInfo>& fields);

/// Sets schema field `path` of `o` from a config leaf: an unknown key, a TOML type that is not
/// the field's ("4", a string, for an integer) or a malformed value throws rkhs::Error naming the
/// key and value.
template <typename O>
void SetConfigField(const base::OptionSchema<O>& schema, O& o, const std::string& path,
                    const toml::node& node) {
  if (!schema.Has(path)) {
    throw Error("config key '" + path +
                "': unknown key (`rkhs run --print-defaults` lists "
                "every key with its default)");
  }
  base::ValueKind kind = base::ValueKind::kText;
  for (const base::FieldInfo& f : schema.Fields())
    if (f.key == path) kind = f.kind;
  const bool type_ok =
      (kind == base::ValueKind::kInteger && node.is_integer()) ||
      (kind == base::ValueKind::kReal && node.is_number()) ||
      (kind == base::ValueKind::kBool && node.is_boolean()) ||
      ((kind == base::ValueKind::kText || kind == base::ValueKind::kChoice) && node.is_string()) ||
      (kind == base::ValueKind::kRealList && node.is_array());
  if (!type_ok) {
    static const char* const expected[] = {"true or false", "an integer", "a number",
                                           "a string",      "a string",   "a list of numbers"};
    std::string shown = FormatToml(toml::table{{"v", node}}).substr(4);
    while (!shown.empty() && shown.back() == '\n') shown.pop_back();
    throw Error("config key '" + path + "' = " + shown + ": expected " +
                expected[static_cast<int>(kind)]);
  }
  // The schema's message names the key and value: "KEY = 'TEXT': not a number".
  try {
    schema.Set(o, path, NodeText(path, node));
  } catch (const Error& e) {
    throw Error("config key " + std::string(e.what()));
  }
}

/// A kind whose keys, besides [experiment] kind and name, all belong to one options schema.
template <typename O>
struct SchemaRun {
  std::string experiment;  ///< [experiment] name
  O options;
  toml::table toml;  ///< the resolved config: kind, name and every field at its value
};

/// Reads such a config: every leaf through SetConfigField (unknown keys and bad values throw
/// naming the key), the name checked, O::IsValid applied ("config: config key 'K' ...").
template <typename O>
SchemaRun<O> ResolveSchemaConfig(const toml::table& cfg, const char* kind,
                                 const base::OptionSchema<O>& schema) {
  SchemaRun<O> run;
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  Flatten(cfg, "", leaves);
  for (const auto& [path, node] : leaves) {
    if (ReadExperimentLeaf(path, *node, kind, run.experiment)) continue;
    SetConfigField(schema, run.options, path, *node);
  }
  CheckExperimentName(run.experiment);
  std::string why;
  if (!run.options.IsValid(&why))
    throw Error("config: " + QuoteConfigKey(schema.Keys(), why));
  run.toml.insert("experiment", toml::table{{"kind", kind}, {"name", run.experiment}});
  for (const auto& [key, text] : schema.Values(run.options)) InsertTyped(run.toml, key, text);
  return run;
}

}  // namespace rkhs::experiments::config
