#include "rkhs/rl/policy_file.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"

namespace rkhs::rl {
namespace {

using nlohmann::json;

constexpr char kMagic[8] = {'R', 'K', 'H', 'S', 'P', 'O', 'L', '\n'};
constexpr std::size_t kPrefixBytes = 16;
/// The largest header read: 64 MiB (a resolved config is ~20 KB).
constexpr std::uint64_t kMaxHeaderBytes = std::uint64_t{64} << 20;
/// The most arrays one file lists.
constexpr std::size_t kMaxArrays = 1 << 16;

void PutU64(std::string& out, std::uint64_t v) {
  for (int b = 0; b < 8; ++b) out.push_back(static_cast<char>((v >> (8 * b)) & 0xFF));
}
std::uint64_t GetU64(const char* p) {
  std::uint64_t v = 0;
  for (int b = 0; b < 8; ++b)
    v |= static_cast<std::uint64_t>(static_cast<unsigned char>(p[b])) << (8 * b);
  return v;
}

// A field of the header that must be there with type `is`: its value, or one line naming it.
// `where` names the object ("header", "header env", "array 'x'").
template <typename Check>
const json& Field(const json& h, const char* key, Check is, const char* expected,
                  const std::string& name, const std::string& where = "header") {
  const auto it = h.find(key);
  if (it == h.end()) throw Error(name + ": " + where + " has no '" + key + "'");
  if (!is(*it)) throw Error(name + ": " + where + " '" + key + "' is not " + expected);
  return *it;
}

bool IsString(const json& j) { return j.is_string(); }
bool IsInteger(const json& j) { return j.is_number_integer(); }

}  // namespace

const Eigen::MatrixXd& PolicyFile::Array(const std::string& name, Eigen::Index rows,
                                         Eigen::Index cols) const {
  for (const PolicyArray& a : arrays) {
    if (a.name != name) continue;
    if ((rows >= 0 && a.values.rows() != rows) || (cols >= 0 && a.values.cols() != cols))
      throw Error("policy file: array '" + name + "' is " + std::to_string(a.values.rows()) +
                  " x " + std::to_string(a.values.cols()) + ", expected " +
                  (rows >= 0 ? std::to_string(rows) : std::string("any")) + " x " +
                  (cols >= 0 ? std::to_string(cols) : std::string("any")));
    return a.values;
  }
  throw Error("policy file: no array '" + name + "'");
}

std::string Fnv1a64Hex(std::string_view text) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string EncodePolicyFile(const PolicyFile& file) {
  if (file.num_actions < 1 || file.obs_dim < 1)
    throw Error("policy file: num_actions = " + std::to_string(file.num_actions) +
                ", obs_dim = " + std::to_string(file.obs_dim) + " (both must be >= 1)");
  // Ordered: the identifying keys first, for a reader of `head -c 300 policy.bin`.
  nlohmann::ordered_json h = nlohmann::ordered_json::object();
  h["format"] = "rkhs-policy";
  h["format_version"] = kPolicyFileVersion;
  h["kind"] = file.kind;
  h["num_actions"] = file.num_actions;
  h["obs_dim"] = file.obs_dim;
  h["byte_order"] = "little-endian";
  h["layout"] = "column-major";
  try {
    h["policy"] = nlohmann::ordered_json::parse(file.policy_json);
  } catch (const nlohmann::json::exception& e) {
    RKHS_CHECK(false, std::string("policy file: the kind's fields are not JSON: ") + e.what());
  }
  const PolicyProvenance& p = file.provenance;
  if (p.env_name.empty()) {
    h["env"] = nullptr;
  } else {
    nlohmann::ordered_json params = nlohmann::ordered_json::object();
    for (const auto& [key, text] : p.env_parameters) params[key] = text;
    h["env"] = {{"name", p.env_name},
                {"backend", p.env_backend},
                {"max_episode_steps", p.env_max_episode_steps},
                {"parameters", params}};
  }
  h["config"] = p.config;
  h["config_hash"] = Fnv1a64Hex(p.config);
  h["git_commit"] = p.git_commit;
  nlohmann::ordered_json arrays = nlohmann::ordered_json::array();
  std::size_t doubles = 0;
  for (const PolicyArray& a : file.arrays) {
    if (!a.values.allFinite())
      throw Error("policy file: array '" + a.name + "' holds values that are not finite");
    arrays.push_back({{"name", a.name}, {"rows", a.values.rows()}, {"cols", a.values.cols()}});
    doubles += static_cast<std::size_t>(a.values.size());
  }
  h["arrays"] = arrays;
  const std::string header = h.dump();

  std::string out;
  out.reserve(kPrefixBytes + header.size() + 8 * doubles);
  out.append(kMagic, sizeof kMagic);
  PutU64(out, header.size());
  out += header;
  for (const PolicyArray& a : file.arrays)
    for (Eigen::Index i = 0; i < a.values.size(); ++i)
      PutU64(out, std::bit_cast<std::uint64_t>(a.values.data()[i]));
  return out;
}

PolicyFile DecodePolicyFile(std::string_view bytes, const std::string& source) {
  const std::string name = "policy file '" + Excerpt(source, 200) + "'";
  const std::string_view magic(kMagic, sizeof kMagic);
  if (bytes.substr(0, magic.size()) != magic.substr(0, std::min(bytes.size(), magic.size())))
    throw Error(name + ": not a policy file (no 'RKHSPOL' magic at its start)");
  if (bytes.size() < kPrefixBytes)
    throw Error(name + ": truncated (" + std::to_string(bytes.size()) +
                " bytes, shorter than the 16-byte prefix)");
  const std::uint64_t header_bytes = GetU64(bytes.data() + 8);
  const std::uint64_t rest = bytes.size() - kPrefixBytes;
  if (header_bytes > rest || header_bytes > kMaxHeaderBytes)
    throw Error(name + ": header length " + std::to_string(header_bytes) + " exceeds the " +
                std::to_string(rest) + " bytes after the prefix (truncated or corrupt)");
  const std::string_view header = bytes.substr(kPrefixBytes, header_bytes);
  base::CheckJsonDepth(header, name);
  json h;
  try {
    h = json::parse(header);
  } catch (const json::exception&) {
    throw Error(name + ": header is not valid JSON (truncated or corrupt)");
  }
  if (!h.is_object()) throw Error(name + ": header is not a JSON object");
  if (h.value("format", json()) != "rkhs-policy")
    throw Error(name + ": header format is not 'rkhs-policy'");
  const json& version = Field(h, "format_version", IsInteger, "an integer", name);
  if (version.get<std::int64_t>() != kPolicyFileVersion)
    throw Error(name + ": format_version = " + version.dump() + ", this build reads version " +
                std::to_string(kPolicyFileVersion));
  if (h.value("byte_order", json()) != "little-endian" ||
      h.value("layout", json()) != "column-major")
    throw Error(name + ": byte_order / layout are not 'little-endian' / 'column-major'");

  PolicyFile file;
  file.kind = Field(h, "kind", IsString, "a string", name).get<std::string>();
  auto count = [&](const char* key) {
    const std::int64_t v = Field(h, key, IsInteger, "an integer", name).get<std::int64_t>();
    if (v < 1 || v > (1 << 24))
      throw Error(name + ": " + key + " = " + std::to_string(v) + ": must be in [1, 2^24]");
    return static_cast<int>(v);
  };
  file.num_actions = count("num_actions");
  file.obs_dim = count("obs_dim");
  const json& pol = Field(
      h, "policy", [](const json& j) { return j.is_object(); }, "an object", name);
  file.policy_json = pol.dump();

  PolicyProvenance& p = file.provenance;
  const auto env = h.find("env");
  if (env != h.end() && !env->is_null()) {
    if (!env->is_object()) throw Error(name + ": header 'env' is not an object");
    const std::string where = "header env";
    p.env_name = Field(*env, "name", IsString, "a string", name, where).get<std::string>();
    p.env_backend = Field(*env, "backend", IsString, "a string", name, where).get<std::string>();
    const json& steps = Field(*env, "max_episode_steps", IsInteger, "an integer", name, where);
    if (steps.get<std::int64_t>() < -1 || steps.get<std::int64_t>() > (std::int64_t{1} << 31) - 1)
      throw Error(name + ": env max_episode_steps = " + steps.dump() + ": out of range");
    p.env_max_episode_steps = steps.get<int>();
    const json& params = Field(
        *env, "parameters", [](const json& j) { return j.is_object(); }, "an object", name, where);
    for (const auto& [key, value] : params.items()) {
      if (!value.is_string())
        throw Error(name + ": env parameter '" + Excerpt(key) + "' is not a string");
      p.env_parameters.emplace_back(key, value.get<std::string>());
    }
  }
  p.config = Field(h, "config", IsString, "a string", name).get<std::string>();
  p.git_commit = Field(h, "git_commit", IsString, "a string", name).get<std::string>();
  const json& hash = Field(h, "config_hash", IsString, "a string", name);
  if (hash.get<std::string>() != Fnv1a64Hex(p.config))
    throw Error(name + ": config_hash does not match the recorded config (corrupt header)");

  // The arrays: every size checked, and their sum against the bytes present, before allocating.
  const json& arrays = Field(
      h, "arrays", [](const json& j) { return j.is_array(); }, "a list", name);
  if (arrays.size() > kMaxArrays)
    throw Error(name + ": lists " + std::to_string(arrays.size()) + " arrays (at most " +
                std::to_string(kMaxArrays) + ")");
  const std::uint64_t payload = rest - header_bytes;
  const std::uint64_t max_doubles = payload / 8;
  std::uint64_t total = 0;
  struct Shape {
    std::string name;
    std::uint64_t rows, cols;
  };
  std::vector<Shape> shapes;
  for (const json& a : arrays) {
    if (!a.is_object()) throw Error(name + ": an entry of 'arrays' is not an object");
    Shape s;
    s.name = Field(a, "name", IsString, "a string", name, "an array").get<std::string>();
    const std::string array = "array '" + Excerpt(s.name) + "'";
    const std::string what = name + ": " + array;
    for (const char* key : {"rows", "cols"}) {
      const json& v = Field(a, key, IsInteger, "an integer", name, array);
      if (v.get<std::int64_t>() < 0) throw Error(what + ": " + key + " = " + v.dump() + " < 0");
    }
    s.rows = a["rows"].get<std::uint64_t>();
    s.cols = a["cols"].get<std::uint64_t>();
    // rows * cols and the running total stay below the doubles present (no overflow).
    if (s.rows > max_doubles || (s.rows > 0 && s.cols > (max_doubles - total) / s.rows))
      throw Error(what + ": " + std::to_string(s.rows) + " x " + std::to_string(s.cols) +
                  " doubles exceed the " + std::to_string(payload) +
                  " bytes after the header (truncated or corrupt)");
    total += s.rows * s.cols;
    shapes.push_back(std::move(s));
  }
  if (total * 8 != payload)
    throw Error(name + ": the arrays hold " + std::to_string(total * 8) + " bytes, the file " +
                std::to_string(payload) + " after the header (truncated or corrupt)");
  const char* data = bytes.data() + kPrefixBytes + header_bytes;
  for (const Shape& s : shapes) {
    PolicyArray a;
    a.name = s.name;
    a.values.resize(static_cast<Eigen::Index>(s.rows), static_cast<Eigen::Index>(s.cols));
    for (Eigen::Index i = 0; i < a.values.size(); ++i, data += 8)
      a.values.data()[i] = std::bit_cast<double>(GetU64(data));
    if (!a.values.allFinite())
      throw Error(name + ": array '" + Excerpt(s.name) + "' holds values that are not finite");
    file.arrays.push_back(std::move(a));
  }
  return file;
}

void SavePolicyFile(const std::string& path, const PolicyFile& file) {
  const std::string bytes = EncodePolicyFile(file);
  base::WriteTextAtomically(path, bytes, "policy file");
}

std::string NamingPolicyFile(const std::string& path, const std::string& message) {
  const std::string name = "policy file '" + Excerpt(path, 200) + "'";
  if (message.rfind("policy file '", 0) == 0) return message;
  if (message.rfind("policy file", 0) == 0) return name + message.substr(11);
  return name + ": " + message;
}

PolicyFile LoadPolicyFile(const std::string& path) {
  return DecodePolicyFile(base::ReadInputFile(path, "policy file", kMaxPolicyFileBytes), path);
}

PolicyFile LoadWarmStartFile(const std::string& path, const std::string& key,
                             const std::string& hash, const std::string& hash_key,
                             const std::string& kind, const std::string& what,
                             const std::string& note) {
  if (!std::filesystem::exists(path)) throw Error(key + ": no such file");
  const std::string bytes = base::ReadInputFile(path, key, kMaxPolicyFileBytes);
  if (!hash.empty() && Fnv1a64Hex(bytes) != hash)
    throw Error(key + ": its bytes hash to " + Fnv1a64Hex(bytes) + ", " + hash_key + " = \"" +
                hash + "\" (the file changed)");
  PolicyFile file;
  try {
    file = DecodePolicyFile(bytes, path);
  } catch (const Error& e) {
    throw Error(key + ": " + e.what());
  }
  if (file.kind != kind)
    throw Error(key + ": a policy file of kind '" + Excerpt(file.kind) + "', not " + what +
                " (kind '" + kind + "')" + note);
  return file;
}

base::Rule<std::string> PolicyHashRule() {
  return base::Rule<std::string>(
      [](const std::string& v) {
        const bool hex =
            v.size() == 16 && v.find_first_not_of("0123456789abcdef") == std::string::npos;
        return v.empty() || hex ? std::string() : std::string("must be \"\" or 16 hex digits");
      },
      "\"\" or 16 lower-case hex digits");
}

}  // namespace rkhs::rl
