// TOML config leaves <-> option schema fields (config_fields.hpp).
#include "config_fields.hpp"

#include <map>

#include <cstdio>
#include <sstream>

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
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == "..")
    throw Error("config key 'experiment.name' = '" + name +
                "': must be one folder name (non-empty, no '/', not . or ..)");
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

std::string G17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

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
      toml::table one;
      InsertTyped(one, f.key.substr(section.size() + 1), f.default_text);
      os << "# " << f.description;
      if (!f.choices.empty()) os << " (" << base::JoinAlternatives(f.choices) << ")";
      if (!f.bounds.empty()) os << "; accepted: " << f.bounds;
      os << "\n" << FormatToml(one);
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

std::vector<base::FieldInfo> ExperimentAndEnvFields(const std::string& kind) {
  std::vector<base::FieldInfo> f = {
      Info("experiment.kind", "the experiment kind", kind),
      Info("experiment.name", "results/<name>/ holds the runs", "my_experiment")};
  f.push_back(Info("env.name", "environment; `rkhs env info` lists them and their [env] keys",
                   "cartpole"));
  f.push_back(Info("env.backend", "analytic or box2d", "analytic"));
  f.push_back(Info("env.max_episode_steps", "time limit: -1 the environment's default, 0 none",
                   "-1"));
  return f;
}

std::string DefaultConfigText(const std::string& kind, const std::string& intro,
                              const std::vector<base::FieldInfo>& fields) {
  // One [table] per key prefix up to the last dot (CommentedDefaults groups by the first segment,
  // which would print a nested prefix such as dual.newton as a second header of [dual]).
  std::ostringstream os;
  os << "# " << intro << "\n";
  os << "\n[experiment]\n# the experiment kind\nkind = \"" << kind
     << "\"\n# results/<name>/ holds the runs\nname = \"my_experiment\"\n";
  std::string section = "experiment";
  for (const base::FieldInfo& f : fields) {
    const std::string s = f.key.substr(0, f.key.rfind('.'));
    if (s != section) {
      os << "\n[" << s << "]\n";
      section = s;
    }
    toml::table one;
    InsertTyped(one, f.key.substr(s.size() + 1), f.default_text);
    os << "# " << f.description;
    if (!f.choices.empty()) os << " (" << base::JoinAlternatives(f.choices) << ")";
    if (!f.bounds.empty()) os << "; accepted: " << f.bounds;
    os << "\n" << FormatToml(one);
  }
  return os.str();
}

}  // namespace rkhs::experiments::config
