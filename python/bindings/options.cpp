// Options from Python values and back; `rkhs.option_fields` / `rkhs.defaults`.
#include "options.hpp"

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cmath>

#include <deque>
#include <functional>
#include <map>
#include <random>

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

// A Python float or a NumPy value of a floating dtype (np.float32(1.0), np.array(1.0)).
bool IsReal(const py::handle& v) {
  if (PyFloat_Check(v.ptr())) return true;
  return py::hasattr(v, "dtype") && std::string(py::str(v.attr("dtype").attr("kind"))) == "f";
}

// Reals::kRefuse's message for the value shown as `text` ("1.0", "0.7").
base::Error RealRefused(const std::string& label, const std::string& text) {
  return base::Error(label + " = " + base::Excerpt(text) +
                     ": a float is not an integer (whole or not)");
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

void CheckValueKind(const std::string& key, const py::handle& handle,
                    const std::vector<base::FieldInfo>& fields) {
  const base::FieldInfo* field = nullptr;
  for (const base::FieldInfo& f : fields)
    if (f.key == key) field = &f;
  if (field == nullptr) return;
  const auto value = py::reinterpret_borrow<py::object>(handle);
  PyObject* p = value.ptr();
  const bool is_bool = PyBool_Check(p) || IsNumpyBool(value);
  const bool is_str = PyUnicode_Check(p);
  const bool is_int = !is_bool && PyIndex_Check(p);
  const bool is_real = !is_bool && !is_str && !is_int && py::hasattr(value, "__float__") &&
                       !py::hasattr(value, "__len__");
  auto refuse = [&](const char* expected) {
    throw base::Error(key + " = '" + base::Excerpt(std::string(py::str(value))) + "': expected " +
                      expected + " (got " +
                      std::string(py::str(py::type::handle_of(value).attr("__name__"))) + ")");
  };
  switch (field->kind) {
    case base::ValueKind::kBool:
      if (!is_bool) refuse("true or false");
      break;
    case base::ValueKind::kInteger:
      if (!is_int) refuse("an integer");
      break;
    case base::ValueKind::kReal:
      if (!is_int && !is_real) refuse("a number");
      break;
    case base::ValueKind::kText:
    case base::ValueKind::kChoice:
      if (!is_str) refuse("a string");
      break;
    case base::ValueKind::kRealList:
      if (is_str || is_bool) refuse("a list of numbers");
      break;
  }
}

namespace {
// The integers of the 1-D array `a`, element i named label(i) in errors (see IntegerArray).
std::vector<std::int64_t> IntegersOf(const py::array& a, const std::string& name,
                                     const std::function<std::string(std::size_t)>& label,
                                     std::int64_t low, std::int64_t end, Reals reals) {
  const auto n = static_cast<std::size_t>(a.shape(0));
  std::vector<std::int64_t> out(n);
  const std::string range = "must be in [" + std::to_string(low) + ", " + std::to_string(end) + ")";
  auto at = [&](std::size_t i) { return label(i) + " = "; };
  const char kind = a.dtype().kind();
  if (kind == 'u') {
    const auto u = py::array_t<std::uint64_t, py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint64_t v = u.at(static_cast<py::ssize_t>(i));
      if (v >= static_cast<std::uint64_t>(end) || static_cast<std::int64_t>(v) < low)
        throw base::Error(at(i) + std::to_string(v) + ": " + range);
      out[i] = static_cast<std::int64_t>(v);
    }
  } else if (kind == 'i') {
    const auto s = py::array_t<std::int64_t, py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < n; ++i) {
      const std::int64_t v = s.at(static_cast<py::ssize_t>(i));
      if (v < low || v >= end) throw base::Error(at(i) + std::to_string(v) + ": " + range);
      out[i] = v;
    }
  } else if (kind == 'f' && reals == Reals::kRefuse) {
    // The element as Python shows it (1.0, 0.7 for a float32 0.7), not as 17 digits.
    throw RealRefused(label(0), py::repr(a[py::int_(0)]));
  } else if (kind == 'f') {
    const auto f = py::array_t<double, py::array::forcecast>::ensure(a);
    for (std::size_t i = 0; i < n; ++i) {
      const double x = f.at(static_cast<py::ssize_t>(i));
      if (!std::isfinite(x) || x != std::floor(x))
        throw base::Error(at(i) + base::FormatReal(x) + ": not an integer");
      if (x < static_cast<double>(low) || x >= static_cast<double>(end))
        throw base::Error(at(i) + base::FormatReal(x) + ": " + range);
      out[i] = static_cast<std::int64_t>(x);
    }
  } else if (kind == 'b') {
    throw base::Error(name + ": booleans are not integers (dtype bool)");
  } else {
    throw base::Error(name + ": expected integers, got an array of dtype " +
                      std::string(py::str(a.dtype())));
  }
  return out;
}
}  // namespace

void RefuseBool(const py::handle& value, const std::string& name) {
  if (PyBool_Check(value.ptr()) || IsNumpyBool(value))
    throw base::Error(name + " = " + std::string(py::str(value)) + ": a bool is not an integer");
}

std::vector<std::int64_t> IntegerArray(const py::handle& value, const std::string& name,
                                       std::int64_t low, std::int64_t end, Reals reals) {
  RefuseBool(value, name);
  // A list's True / False would become 1 / 0 in an integer array: refused one by one.
  if (PyList_Check(value.ptr()) || PyTuple_Check(value.ptr())) {
    std::size_t i = 0;
    for (const py::handle item : value) {
      const std::string label = name + "[" + std::to_string(i++) + "]";
      RefuseBool(item, label);
      // The first float named as given ([1, 0.0]: element 1), before the array makes all reals.
      if (reals == Reals::kRefuse && IsReal(item)) throw RealRefused(label, py::repr(item));
    }
  }
  py::array a = py::array::ensure(value);
  if (!a) throw base::Error(name + ": expected an array of integers");
  if (a.ndim() != 1)
    throw base::Error(name + ": expected a 1-D array, got " + std::to_string(a.ndim()) +
                      " dimensions");
  return IntegersOf(
      a, name, [&](std::size_t i) { return name + "[" + std::to_string(i) + "]"; }, low, end,
      reals);
}

std::int64_t IntegerValue(const py::handle& value, const std::string& name, std::int64_t low,
                          std::int64_t end, Reals reals) {
  RefuseBool(value, name);
  py::array a = py::array::ensure(value);
  if (!a || a.ndim() != 0 || PyUnicode_Check(value.ptr()))
    throw base::Error(name + " = " + base::Excerpt(std::string(py::repr(value))) +
                      ": expected an integer");
  return IntegersOf(
      a.reshape({1}), name, [&](std::size_t) { return name; }, low, end, reals)[0];
}

std::uint64_t EntropySeed() {
  std::random_device device;
  return (std::uint64_t{device()} << 32) ^ std::uint64_t{device()};
}

std::uint64_t SeedValue(const py::handle& value, const std::string& name) {
  PyObject* p = value.ptr();
  const std::string range = ": must be an integer in [0, 18446744073709551615]";
  if (PyBool_Check(p) || IsNumpyBool(value) || !PyIndex_Check(p))
    throw base::Error(name + " = " + base::Excerpt(std::string(py::str(value))) + range);
  const auto index = py::reinterpret_steal<py::object>(PyNumber_Index(p));
  if (!index) throw py::error_already_set();
  const unsigned long long u = PyLong_AsUnsignedLongLong(index.ptr());
  if (u == static_cast<unsigned long long>(-1) && PyErr_Occurred()) {
    PyErr_Clear();
    throw base::Error(name + " = " + base::Excerpt(std::string(py::str(index))) + range);
  }
  return static_cast<std::uint64_t>(u);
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
