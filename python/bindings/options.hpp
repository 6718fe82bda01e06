// python/bindings/options.hpp — Options structs from Python values and back, through their one
// schema (rkhs/base/options.hpp): every key the schema publishes is accepted as a keyword
// argument or a dict entry, converted to the schema's text form and set by OptionSchema::Set, so
// the checks and error messages are the C++ ones; docstrings list the schema's fields.
#pragma once

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::python {
namespace py = pybind11;

/// What every call that runs C++ work holds: the GIL released, and the calling thread's OpenMP
/// count (Eigen's threaded products read it) set to the toolkit's process-wide count, so that a
/// call from any Python thread follows rkhs.set_num_threads (base::CallerThreads).
struct ReleasedGil {
  base::CallerThreads threads;
  py::gil_scoped_release gil;
};

/// The schema text form of a Python value (bool, int, float, str, or a sequence of reals).
/// Throws rkhs::Error naming `key` for any other type.
std::string ValueText(const std::string& key, const py::handle& value);

/// Refuses a Python value whose type is not the field's, as a config's TOML types are refused
/// (one rule on both paths): a str for a number or a bool (`max_iterations="4"`), a bool or a
/// float for an integer, a bool for a real. rkhs::Error "KEY = 'VALUE': expected an integer".
/// Keys not in `fields` pass (Set refuses them, listing the known keys).
void CheckValueKind(const std::string& key, const py::handle& value,
                    const std::vector<base::FieldInfo>& fields);

/// What IntegerArray / IntegerValue make of a real (a float or an array of a float dtype):
/// kWhole takes one that is a whole number (1.0 as 1; data such as Transitions' actions read
/// from a float array) and refuses a fractional one; kRefuse refuses every real, "NAME = 1.0: a
/// float is not an integer", as Discrete.contains does (an environment's actions: Gymnasium's
/// Discrete holds Python ints and integer NumPy scalars / 0-d arrays only).
enum class Reals { kWhole, kRefuse };

/// The integers of a 1-D array-like (a NumPy array of any integer or real dtype, a list), each in
/// [low, end). A real that is not a whole number (1.5, -0.5, nan) or, with Reals::kRefuse, any
/// real, an integer out of range (2**40 for an int) or a bool (True, an array of dtype bool) is
/// refused, naming the element: rkhs::Error "NAME[i] = V: ...". No element is ever truncated,
/// wrapped or taken for 0 / 1.
std::vector<std::int64_t> IntegerArray(const py::handle& value, const std::string& name,
                                       std::int64_t low, std::int64_t end,
                                       Reals reals = Reals::kWhole);
/// One integer in [low, end) by IntegerArray's rule (an int, a NumPy integer, a 0-d integer
/// array, a whole real with Reals::kWhole; not a bool): rkhs::Error "NAME = V: ..." otherwise.
std::int64_t IntegerValue(const py::handle& value, const std::string& name, std::int64_t low,
                          std::int64_t end, Reals reals = Reals::kWhole);
/// rkhs::Error "NAME = True: a bool is not an integer" for a Python or NumPy bool.
void RefuseBool(const py::handle& value, const std::string& name);

/// A seed: a Python integer in [0, 2^64) (NumPy integers too). Anything else (-1, 2**64, 1.5,
/// "3", True) is refused naming `name`: rkhs::Error "NAME = V: must be an integer in
/// [0, 18446744073709551615]" (not pybind11's cast error).
std::uint64_t SeedValue(const py::handle& value, const std::string& name);

/// A fresh seed from the OS's entropy (two 32-bit std::random_device draws): what an unseeded
/// reset or predict uses, as Gymnasium seeds from entropy.
std::uint64_t EntropySeed();

/// A Python value from a schema text of `kind` (bool, int, float, str, list of floats).
py::object TypedValue(base::ValueKind kind, const std::string& key, const std::string& text);

/// The schema key of a Python keyword: a trailing '_' is dropped (`lambda_` -> `lambda`, since
/// `lambda` is a Python keyword) and "__" stands for "." (`schedule__power` ->
/// `schedule.power`).
std::string KeyOfKeyword(std::string keyword);

/// (key, value) pairs of a dict whose keys are schema keys or tables of them ({"schedule":
/// {"power": 0.5}} is "schedule.power"), in the dict's order.
void FlattenOptions(const py::dict& d, const std::string& prefix,
                    std::vector<std::pair<std::string, py::object>>& out);

/// One docstring block listing every field of a schema: "key (kind, default D; accepted B):
/// description", one per line, each prefixed by `prefix` (e.g. "kernel.").
std::string FieldsDoc(const std::vector<base::FieldInfo>& fields, const std::string& prefix = "");

/// Sets the fields of `o` named by `options` (a dict, possibly nested) and by `kwargs` (keywords
/// through KeyOfKeyword), then validates; rkhs::Error names the key for an unknown key, a
/// malformed value or a value out of range.
template <typename O>
void SetOptions(const base::OptionSchema<O>& schema, O& o, const py::dict& options,
                const py::dict& kwargs = py::dict()) {
  std::vector<std::pair<std::string, py::object>> items;
  FlattenOptions(options, "", items);
  for (const auto& [k, v] : kwargs) {
    items.emplace_back(KeyOfKeyword(py::str(k)), py::reinterpret_borrow<py::object>(v));
  }
  const std::vector<base::FieldInfo> fields = schema.Fields();
  for (const auto& [key, value] : items) {
    CheckValueKind(key, value, fields);
    schema.Set(o, key, ValueText(key, value));
  }
  std::string why;
  if (!schema.Validate(o, &why)) throw base::Error(why);
}

/// py::init of a class built from an Options struct: T(options=None, **options), the fields set
/// by SetOptions, then make(o) builds the instance. Bind with py::arg("options") = py::none().
template <typename O, typename Make>
auto InitFromOptions(const base::OptionSchema<O>& schema, Make make) {
  return py::init([&schema, make](const std::optional<py::dict>& options, const py::kwargs& kw) {
    O o;
    SetOptions(schema, o, options.value_or(py::dict()), kw);
    return make(o);
  });
}

/// Every field of `o` as {key: value} (Python types), in schema order.
template <typename O>
py::dict OptionsDict(const base::OptionSchema<O>& schema, const O& o) {
  const std::vector<base::FieldInfo> fields = schema.Fields();
  const auto values = schema.Values(o);
  py::dict d;
  for (std::size_t i = 0; i < fields.size(); ++i)
    d[py::str(fields[i].key)] = TypedValue(fields[i].kind, fields[i].key, values[i].second);
  return d;
}

/// The fields of a schema as a list of dicts (key, kind, default, description, choices, bounds).
py::list FieldsList(const std::vector<base::FieldInfo>& fields);

/// A docstring that outlives the module's definitions (pybind11 keeps the char pointer).
const char* KeepDoc(std::string text);

// The binding groups, one per source file (module.cpp calls them in order).
void BindOptionsRegistry(py::module_& m);
void BindKernelsAndEval(py::module_& m);
void BindEnvs(py::module_& m);
void BindPolicy(py::module_& m);
void BindIrl(py::module_& m);
void BindExperiments(py::module_& m);

}  // namespace rkhs::python
