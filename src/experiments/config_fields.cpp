// TOML config leaves <-> option schema fields (config_fields.hpp).
#include "config_fields.hpp"

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>

#include "env_config.hpp"

namespace rkhs::experiments::config {

std::string NodeText(const std::string& path, const toml::node& node) {
  if (auto a = node.as_array()) {
    // A list of numbers, in the schema's text form "[a, b, ...]".
    std::string out = "[";
    for (std::size_t i = 0; i < a->size(); ++i) {
      const toml::node& e = *a->get(i);
      if (!e.is_number()) throw Error("config key '" + path + "': expected a list of numbers");
      out += (i ? ", " : "") + NodeText(path, e);
    }
    return out + "]";
  }
  if (auto v = node.as_string()) return v->get();
  if (auto v = node.as_integer()) return std::to_string(v->get());
  if (auto v = node.as_boolean()) return v->get() ? "true" : "false";
  if (auto v = node.as_floating_point()) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v->get());
    return buf;
  }
  throw Error("config key '" + path + "': expected a number, boolean or string");
}

// Flattens nested tables into dotted paths (arrays stay leaves).
void Flatten(const toml::table& t, const std::string& prefix,
             std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (const auto& [k, v] : t) {
    const std::string path =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table()) {
      Flatten(*sub, path, out);
    } else {
      out.emplace_back(path, &v);
    }
  }
}

// A value in the schema's text form (OptionSchema::Values), back as a typed TOML value.
void InsertTyped(toml::table& t, const std::string& path, const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream ss(path);
  for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);
  toml::table* cur = &t;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    if (!cur->contains(parts[i])) cur->insert(parts[i], toml::table{});
    cur = (*cur)[parts[i]].as_table();
  }
  try {
    toml::table parsed = toml::parse("v = " + text);
    parsed["v"].visit([&](auto&& v) { cur->insert_or_assign(parts.back(), v); });
  } catch (const toml::parse_error&) {
    cur->insert_or_assign(parts.back(), text);
  }
}

bool ReadExperimentLeaf(const std::string& path, const toml::node& node, const std::string& kind,
                        std::string& name) {
  if (path == "experiment.kind") {
    if (NodeText(path, node) != kind)
      throw Error("config key 'experiment.kind' = '" + NodeText(path, node) +
                  "': this config is resolved as kind " + kind);
    return true;
  }
  if (path == "experiment.name") {
    name = NodeText(path, node);
    return true;
  }
  return false;
}

void CheckExperimentName(const std::string& name) {
  // A NUL would cut the path the system sees ("a\0b" creates results/a); control characters
  // make unreadable folder names; NAME_MAX is 255 bytes (the run folders add a suffix).
  const bool control = std::any_of(name.begin(), name.end(), [](char c) {
    return static_cast<unsigned char>(c) < 0x20 || c == 0x7f;
  });
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == ".." ||
      control || name.size() > 200)
    throw Error("config key 'experiment.name' = '" + Excerpt(name) +
                "': must be one folder name (non-empty, at most 200 bytes, no '/', no NUL or "
                "other control characters, not . or ..)");
}

std::string QuoteConfigKey(const std::vector<std::string>& keys, std::string why) {
  // IsValid names the config key ("schedule.c = -1: must be > 0"); quote it.
  std::string best;
  for (const std::string& key : keys)
    if (why.rfind(key, 0) == 0 && key.size() > best.size() &&
        (why.size() == key.size() || why[key.size()] == ' ' || why[key.size()] == ':'))
      best = key;
  if (!best.empty()) why = "config key '" + best + "'" + why.substr(best.size());
  return why;
}

void SetConfigLeaf(const std::vector<base::FieldInfo>& fields, const std::string& path,
                   const toml::node& node,
                   const std::function<void(const std::string&, const std::string&)>& set) {
  const base::FieldInfo* field = nullptr;
  for (const base::FieldInfo& f : fields)
    if (f.key == path) field = &f;
  if (field == nullptr) {
    throw Error("config key '" + path +
                "': unknown key (`rkhs run --print-defaults` lists "
                "every key with its default)");
  }
  const base::ValueKind kind = field->kind;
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
    set(path, NodeText(path, node));
  } catch (const Error& e) {
    throw Error("config key " + std::string(e.what()));
  }
}

namespace {
// One `key = value` line of a field at its default (value in TOML syntax).
std::string DefaultLine(const std::string& key, const std::string& default_text) {
  toml::table one;
  InsertTyped(one, "v", default_text);
  std::string value = FormatToml(one).substr(4);
  while (!value.empty() && value.back() == '\n') value.pop_back();
  return key + " = " + value + "\n";
}
}  // namespace

std::string CommentedDefaults(const std::string& header, const std::vector<base::FieldInfo>& fields) {
  std::vector<std::string> sections;
  std::map<std::string, std::vector<base::FieldInfo>> by_section;
  for (const base::FieldInfo& f : fields) {
    const std::string section = f.key.substr(0, f.key.find('.'));
    if (!by_section.count(section)) sections.push_back(section);
    by_section[section].push_back(f);
  }
  std::ostringstream os;
  os << header;
  for (const std::string& section : sections) {
    os << "\n[" << section << "]\n";
    for (const base::FieldInfo& f : by_section[section]) {
      os << "# " << f.description;
      if (!f.choices.empty()) os << " (" << base::JoinAlternatives(f.choices) << ")";
      if (!f.bounds.empty()) os << "; accepted: " << f.bounds;
      os << "\n" << DefaultLine(f.key.substr(section.size() + 1), f.default_text);
    }
  }
  return os.str();
}

namespace {
base::FieldInfo Info(std::string key, std::string description, std::string default_text) {
  base::FieldInfo f;
  f.key = std::move(key);
  f.description = std::move(description);
  f.default_text = std::move(default_text);
  return f;
}
}  // namespace

std::vector<base::FieldInfo> ExperimentFields(const std::string& kind) {
  return {Info("experiment.kind", "the experiment kind", kind),
          Info("experiment.name", "results/<name>/ holds the runs", "my_experiment")};
}

std::vector<base::FieldInfo> EnvFields() {
  return {Info("env.name", "environment; `rkhs env info` lists them and their [env] keys",
               env_config::kDefaultEnvName),
          Info("env.backend", "analytic or box2d", "analytic"),
          Info("env.max_episode_steps", "time limit: -1 the environment's default, 0 none", "-1")};
}

}  // namespace rkhs::experiments::config
