// src/experiments/config_fields.hpp (private) — TOML config leaves <-> option schema fields, shared
// by every experiment kind: dotted paths of a config, a TOML value in the schema's text form and
// back, and setting a schema field from a config leaf with its TOML type checked.
#pragma once

#include <toml++/toml.h>

#include <functional>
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
/// [section] per first key segment in order of first appearance, each key (deeper segments as
/// dotted keys) preceded by its description (choices, accepted range) as a comment.
std::string CommentedDefaults(const std::string& header, const std::vector<base::FieldInfo>& fields);


/// "config key 'KEY' = VALUE: must ..." from a schema validity message that starts with a key.
std::string QuoteConfigKey(const std::vector<std::string>& keys, std::string why);


/// Sets field `path` (one of `fields`) from a config leaf through `set(path, text)`: an unknown
/// key, a TOML type that is not the field's ("4", a string, for an integer) or a value `set`
/// refuses throws rkhs::Error naming the key and value.
void SetConfigLeaf(const std::vector<base::FieldInfo>& fields, const std::string& path,
                   const toml::node& node,
                   const std::function<void(const std::string&, const std::string&)>& set);

/// The [experiment] kind and name entries of a kind's `--print-defaults`.
std::vector<base::FieldInfo> ExperimentFields(const std::string& kind);
/// The [env] entries (name, backend, max_episode_steps) of an environment-based kind's.
std::vector<base::FieldInfo> EnvFields();

}  // namespace rkhs::experiments::config
