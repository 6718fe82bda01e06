// rkhs/rl/policy_file.hpp — the one container of a saved policy (docs/cli.md "Policy files"):
// `policy.bin` of every ppo / ppo-clip run, `rkhs eval --policy`, Python's save / load / pickle.
//
//   bytes 0-7     magic "RKHSPOL\n"
//   bytes 8-15    H: the header's length in bytes (unsigned 64-bit, little-endian)
//   H bytes       the header: one JSON object (UTF-8)
//   the rest      the arrays the header lists, in its order, each rows x cols little-endian
//                 IEEE-754 doubles in column-major order, nothing between them
//
// The header holds format ("rkhs-policy"), format_version (kPolicyFileVersion), kind (which
// policy class reads the file: "rkhs-softmax", "ppo-clip-mlp"), num_actions, obs_dim,
// byte_order ("little-endian"), layout ("column-major"), policy (the kind's own fields: its
// representation, kernels, sizes), env (name, backend, max_episode_steps, parameters; null when
// unknown), config (the resolved config text, "" when none), config_hash (FNV-1a 64 of config,
// hex), git_commit and arrays ([{name, rows, cols}]). Reading checks, before any array is
// allocated, the magic, the version, every field's type and that the listed sizes add up to
// exactly the file's length: a truncated, padded or corrupt file is refused with one line
// naming the file and what is wrong.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rkhs/base/options.hpp"

namespace rkhs::rl {

/// The version this build writes and the only one it reads.
inline constexpr int kPolicyFileVersion = 1;
/// The largest policy file read: 4 GiB (arrays of ~5 * 10^8 doubles).
inline constexpr std::uintmax_t kMaxPolicyFileBytes = std::uintmax_t{4} << 30;

/// Where a saved policy came from: recorded in the header, not needed to evaluate it. Every
/// field may be empty (a policy saved from Python without an environment).
struct PolicyProvenance {
  std::string env_name;            ///< the registry's name ("" = unknown)
  std::string env_backend;         ///< "analytic", "box2d"
  int env_max_episode_steps = -1;  ///< envs::EnvOptions::max_episode_steps
  /// Every parameter the backend reads, key -> base/options.hpp text form (EnvOptions::Set's).
  std::vector<std::pair<std::string, std::string>> env_parameters;
  std::string config;      ///< the resolved config (TOML text of config.toml)
  std::string git_commit;  ///< the source tree's commit ("" = unknown)
};

struct PolicyArray {
  std::string name;
  Eigen::MatrixXd values;
};

/// A policy file in memory.
struct PolicyFile {
  std::string kind;     ///< "rkhs-softmax", "ppo-clip-mlp"
  int num_actions = 1;  ///< >= 1
  int obs_dim = 1;      ///< >= 1
  /// The kind's own header fields: a JSON object as compact text.
  std::string policy_json = "{}";
  PolicyProvenance provenance;
  std::vector<PolicyArray> arrays;

  /// The array called `name`; throws rkhs::Error "policy file: no array 'NAME'" (or, with
  /// rows / cols >= 0, one of another shape) so that a reader never indexes out of range.
  const Eigen::MatrixXd& Array(const std::string& name, Eigen::Index rows = -1,
                               Eigen::Index cols = -1) const;
};

/// FNV-1a 64 of `text` as 16 hex digits (the header's config_hash).
std::string Fnv1a64Hex(std::string_view text);

/// The file's bytes. Throws rkhs::Error for an invalid policy_json or non-finite array values.
std::string EncodePolicyFile(const PolicyFile& file);
/// Parses the bytes of a policy file; `source` names it in messages. Throws rkhs::Error
/// "policy file 'SOURCE': ..." on anything the format above does not allow.
PolicyFile DecodePolicyFile(std::string_view bytes, const std::string& source);
/// EncodePolicyFile written through base::WriteFileAtomically (no half file on failure).
void SavePolicyFile(const std::string& path, const PolicyFile& file);
/// Reads PATH (a regular file of at most kMaxPolicyFileBytes) and decodes it.
PolicyFile LoadPolicyFile(const std::string& path);
/// A policy class's "policy file: ..." message about the file read from PATH as
/// "policy file 'PATH': ..." (the one line a reader reports).
std::string NamingPolicyFile(const std::string& path, const std::string& message);

/// The policy file a warm start reads (RKHS-PPO's policy.initial, PPO-clip's initial), every
/// message opening with `key` ("policy.initial = 'PATH'"): refused with one rkhs::Error line when
/// missing, not a policy file, of bytes whose Fnv1a64Hex is not `hash` (when `hash` is not empty;
/// `hash_key` names that option) or of a kind other than `kind` ("KEY: a policy file of kind
/// 'K', not WHAT (kind 'KIND')NOTE", `what` and `note` from the caller).
PolicyFile LoadWarmStartFile(const std::string& path, const std::string& key,
                             const std::string& hash, const std::string& hash_key,
                             const std::string& kind, const std::string& what,
                             const std::string& note);
/// The rule of a warm start's hash option (policy.initial_hash, initial_hash): "" or 16
/// lower-case hex digits, Fnv1a64Hex's form.
base::Rule<std::string> PolicyHashRule();

}  // namespace rkhs::rl
