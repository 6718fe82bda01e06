// Options from Python values and back; `rkhs.option_fields` / `rkhs.defaults`.
#include "options.hpp"

#include <pybind11/stl.h>

#include <deque>
#include <functional>
#include <map>

#include "rkhs/envs/registry.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace rkhs::python {

namespace {
bool IsNumpyBool(const py::handle& v) {
  const std::string type = py::str(py::type::handle_of(v).attr("__name__"));
  return type == "bool_" || type == "bool";
}
}  // namespace

std::string ValueText(const std::string& key, const py::handle& handle) {
  const auto value = py::reinterpret_borrow<py::object>(handle);
  PyObject* p = value.ptr();
  if (PyBool_Check(p) || IsNumpyBool(value))
    return py::cast<bool>(py::bool_(value)) ? "true" : "false";
  if (PyFloat_Check(p)) return base::FormatReal(PyFloat_AsDouble(p));
  if (PyIndex_Check(p)) return py::str(py::int_(value));
  if (PyUnicode_Check(p)) return py::cast<std::string>(value);
  if (py::hasattr(value, "__float__") && !py::hasattr(value, "__len__"))
    return base::FormatReal(py::cast<double>(py::float_(value)));  // numpy.float32 and the like
  if (py::isinstance<py::sequence>(value) || py::hasattr(value, "__array__")) {
    std::string out = "[";
    bool first = true;
    for (const py::handle h : py::iter(value)) {
      const auto item = py::reinterpret_borrow<py::object>(h);
      if (PyBool_Check(item.ptr()) || PyUnicode_Check(item.ptr()) ||
          !py::hasattr(item, "__float__"))
        throw base::Error(key + ": expected a list of numbers, got an item of type " +
                          std::string(py::str(py::type::handle_of(item).attr("__name__"))));
      if (!first) out += ", ";
      out += base::FormatReal(py::cast<double>(py::float_(item)));
      first = false;
    }
    return out + "]";
  }
  throw base::Error(key + ": unsupported value of type " +
                    std::string(py::str(py::type::handle_of(value).attr("__name__"))) +
                    " (expected bool, int, float, str or a list of numbers)");
}

py::object TypedValue(base::ValueKind kind, const std::string& key, const std::string& text) {
  switch (kind) {
    case base::ValueKind::kBool:
      return py::bool_(text == "true");
    case base::ValueKind::kInteger:
      return py::int_(py::str(text));
    case base::ValueKind::kReal:
      return py::float_(base::internal::ParseRealText(key, text));
    case base::ValueKind::kRealList: {
      py::list list;
      for (double x : base::internal::ValueCodec<std::vector<double>>::Parse(key, text))
        list.append(x);
      return list;
    }
    case base::ValueKind::kText:
    case base::ValueKind::kChoice:
      break;
  }
  return py::str(text);
}

std::string KeyOfKeyword(std::string keyword) {
  if (!keyword.empty() && keyword.back() == '_') keyword.pop_back();
  std::string key;
  for (std::size_t i = 0; i < keyword.size(); ++i) {
    if (keyword[i] == '_' && i + 1 < keyword.size() && keyword[i + 1] == '_') {
      key.push_back('.');
      ++i;
    } else {
      key.push_back(keyword[i]);
    }
  }
  return key;
}

void FlattenOptions(const py::dict& d, const std::string& prefix,
                    std::vector<std::pair<std::string, py::object>>& out) {
  for (const auto& [k, v] : d) {
    if (!py::isinstance<py::str>(k))
      throw base::Error("options: keys must be strings, got " +
                        std::string(py::str(py::type::handle_of(k).attr("__name__"))));
    const std::string key = prefix + std::string(py::str(k));
    if (py::isinstance<py::dict>(v)) {
      FlattenOptions(py::reinterpret_borrow<py::dict>(v), key + ".", out);
    } else {
      out.emplace_back(key, py::reinterpret_borrow<py::object>(v));
    }
  }
}

std::string FieldsDoc(const std::vector<base::FieldInfo>& fields, const std::string& prefix) {
  std::string doc;
  for (const base::FieldInfo& f : fields) {
    doc += "    " + prefix + f.key + " (" + std::string(base::EnumName(f.kind));
    if (f.kind == base::ValueKind::kChoice) {
      std::string names;
      for (const auto& c : f.choices) names += (names.empty() ? "" : " | ") + c;
      doc += ": " + names;
    }
    doc += ", default " + (f.default_text.empty() ? std::string("''") : f.default_text);
    if (!f.bounds.empty()) doc += "; accepted " + f.bounds;
    doc += "): " + f.description + "\n";
  }
  return doc;
}

py::list FieldsList(const std::vector<base::FieldInfo>& fields) {
  py::list out;
  for (const base::FieldInfo& f : fields) {
    py::dict d;
    d["key"] = f.key;
    d["kind"] = std::string(base::EnumName(f.kind));
    d["default"] = TypedValue(f.kind, f.key, f.default_text);
    d["description"] = f.description;
    d["choices"] = f.choices;
    d["bounds"] = f.bounds;
    out.append(d);
  }
  return out;
}

const char* KeepDoc(std::string text) {
  static std::deque<std::string> docs;  // deque: pointers stay valid as it grows
  docs.push_back(std::move(text));
  return docs.back().c_str();
}

namespace {
// The option groups the bindings accept, by the name Python code uses for them.
const std::map<std::string, std::function<std::vector<base::FieldInfo>()>>& Groups() {
  static const std::map<std::string, std::function<std::vector<base::FieldInfo>()>> groups = {
      {"kernel", [] { return kernels::KernelParams::Schema().Fields(); }},
      {"krr", [] { return eval::FixedPointKrr::Options::Schema().Fields(); }},
      {"ppo", [] { return policy::RkhsPpo::Options::Schema().Fields(); }},
      {"env", [] { return envs::EnvOptionFields(); }},
      {"reward_update", [] { return irl::RewardUpdateOptions::Schema().Fields(); }},
      {"soft_values", [] { return tabular::SoftValueOptions::Schema().Fields(); }},
      {"dual", [] { return irl::DualOptions::Schema().Fields(); }},
  };
  return groups;
}
const std::vector<base::FieldInfo> GroupFields(const std::string& name) {
  const auto it = Groups().find(name);
  if (it == Groups().end()) {
    std::string known;
    for (const auto& [k, _] : Groups()) known += (known.empty() ? "" : ", ") + k;
    throw base::Error("options group '" + name + "': unknown (known: " + known + ")");
  }
  return it->second();
}
}  // namespace

void BindOptionsRegistry(py::module_& m) {
  m.def(
      "option_fields", [](const std::string& group) { return FieldsList(GroupFields(group)); },
      py::arg("group"),
      "The fields of an options group (kernel, krr, ppo, env, reward_update, soft_values, dual) "
      "as a list of dicts: key, kind, default, description, choices, bounds. The same schema "
      "the C++ code, configs and `rkhs fit-q` flags read.");
  m.def(
      "defaults",
      [](const std::string& group) {
        py::dict d;
        for (const base::FieldInfo& f : GroupFields(group))
          d[py::str(f.key)] = TypedValue(f.kind, f.key, f.default_text);
        return d;
      },
      py::arg("group"), "Every key of an options group with its default value.");
}

}  // namespace rkhs::python
