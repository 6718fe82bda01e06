// rkhs/base/state_archive.hpp — a trainer's state as bytes and back, bit for bit: the body of a
// run's checkpoint (docs/interfaces.md "Checkpoints and --resume").
//
// One function per state describes its fields once, for both directions:
//
//   void Transfer(base::StateArchive& ar) { ar.Field("theta", theta_); ar.Field("rng", rng_); }
//
// A saving archive appends each field; a loading archive reads the next entry into it, checking
// its name and type (so a reader never reinterprets bytes: a mismatch is one rkhs::Error naming
// the entry). The bytes:
//
//   magic "RKHSSTA\n", then entries: u16 name length, the name, u8 type, the payload
//     i64 (1): 8 bytes; f64 (2): the IEEE-754 double's 8 bytes (NaN payloads kept);
//     bytes (3): u64 length, the bytes; f64 matrix (4): i64 rows, i64 cols, rows x cols doubles
//     column-major; i64 list (5): u64 count, the integers
//
// all little-endian (the machine's order on x86-64 and aarch64; a big-endian build refuses to
// compile). Random generators are stored in the standard's text form (operator<< of
// std::mt19937_64), which restores the exact stream position.
#pragma once

#include <Eigen/Dense>
#include <bit>
#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace rkhs::base {

struct Transitions;  // rkhs/base/transitions.hpp

static_assert(std::endian::native == std::endian::little,
              "state archives are written little-endian");

class StateArchive {
 public:
  /// A saving archive (starts with the magic).
  static StateArchive ForSaving();
  /// A loading archive over `bytes` (not copied: they must outlive it); `source` names them in
  /// messages. Throws rkhs::Error "SOURCE: not a state archive" without the magic.
  static StateArchive ForLoading(std::string_view bytes, std::string source);

  bool saving() const { return saving_; }
  bool loading() const { return !saving_; }

  void Field(std::string_view name, bool& v);
  void Field(std::string_view name, int& v);
  void Field(std::string_view name, std::int64_t& v);
  void Field(std::string_view name, std::uint64_t& v);
  void Field(std::string_view name, double& v);
  void Field(std::string_view name, std::string& v);
  void Field(std::string_view name, Eigen::MatrixXd& v);
  void Field(std::string_view name, Eigen::VectorXd& v);
  void Field(std::string_view name, Eigen::RowVectorXd& v);
  void Field(std::string_view name, Eigen::VectorXi& v);
  void Field(std::string_view name, std::vector<int>& v);
  void Field(std::string_view name, std::vector<std::int64_t>& v);
  void Field(std::string_view name, std::vector<double>& v);
  void Field(std::string_view name, std::mt19937_64& v);
  void Field(std::string_view name, std::optional<int>& v);
  void Field(std::string_view name, std::optional<std::int64_t>& v);
  /// Every column of a transitions set (entries NAME.states, NAME.actions, ...).
  void Field(std::string_view name, Transitions& v);

  /// The saved bytes (saving archives).
  const std::string& bytes() const { return out_; }
  /// Loading: throws rkhs::Error unless every entry was read (a longer archive than the reader
  /// expects is another version's).
  void ExpectEnd() const;
  const std::string& source() const { return source_; }

 private:
  enum Tag : std::uint8_t { kI64 = 1, kF64 = 2, kBytes = 3, kMatrix = 4, kList = 5 };
  StateArchive() = default;
  void Put(const void* p, std::size_t n) { out_.append(static_cast<const char*>(p), n); }
  void Get(void* p, std::size_t n);
  void Header(std::string_view name, Tag tag);
  std::int64_t I64(std::string_view name, std::int64_t v);
  template <typename M>
  void Dense(std::string_view name, M& m);
  template <typename V>
  void List(std::string_view name, V& v);
  [[noreturn]] void Fail(const std::string& what) const;

  bool saving_ = true;
  std::string out_;
  std::string_view in_;
  std::size_t at_ = 0;
  std::string source_;
};

}  // namespace rkhs::base

// RKHS_ARCHIVE_MEMBERS(ar, "record.", r, iteration, env_steps) is
//   ar.Field("record.iteration", r.iteration); ar.Field("record.env_steps", r.env_steps);
// — a record's checkpoint fields written once, each key the prefix and the member's own name
// (so a key cannot drift from its member). The trainers' TransferRecord functions use it.
#define RKHS_ARCHIVE_MEMBERS(archive, prefix, object, ...)    \
  do {                                                        \
    ::rkhs::base::StateArchive& rkhs_archive_ = (archive);    \
    auto& rkhs_archive_object_ = (object);                    \
    const std::string rkhs_archive_prefix_(prefix);           \
    RKHS_ARCHIVE_FOR_EACH_(RKHS_ARCHIVE_MEMBER_, __VA_ARGS__) \
  } while (false)

#define RKHS_ARCHIVE_MEMBER_(m) \
  rkhs_archive_.Field(rkhs_archive_prefix_ + #m, rkhs_archive_object_.m);
// A for-each over the variadic arguments (C++20 __VA_OPT__; up to 256 of them).
#define RKHS_ARCHIVE_PARENS_ ()
#define RKHS_ARCHIVE_EXPAND_(...) \
  RKHS_ARCHIVE_EXPAND3_(          \
      RKHS_ARCHIVE_EXPAND3_(RKHS_ARCHIVE_EXPAND3_(RKHS_ARCHIVE_EXPAND3_(__VA_ARGS__))))
#define RKHS_ARCHIVE_EXPAND3_(...) \
  RKHS_ARCHIVE_EXPAND2_(           \
      RKHS_ARCHIVE_EXPAND2_(RKHS_ARCHIVE_EXPAND2_(RKHS_ARCHIVE_EXPAND2_(__VA_ARGS__))))
#define RKHS_ARCHIVE_EXPAND2_(...) \
  RKHS_ARCHIVE_EXPAND1_(           \
      RKHS_ARCHIVE_EXPAND1_(RKHS_ARCHIVE_EXPAND1_(RKHS_ARCHIVE_EXPAND1_(__VA_ARGS__))))
#define RKHS_ARCHIVE_EXPAND1_(...) __VA_ARGS__
#define RKHS_ARCHIVE_FOR_EACH_(macro, ...) \
  __VA_OPT__(RKHS_ARCHIVE_EXPAND_(RKHS_ARCHIVE_FOR_EACH_HELPER_(macro, __VA_ARGS__)))
#define RKHS_ARCHIVE_FOR_EACH_HELPER_(macro, a1, ...) \
  macro(a1) __VA_OPT__(RKHS_ARCHIVE_FOR_EACH_AGAIN_ RKHS_ARCHIVE_PARENS_(macro, __VA_ARGS__))
#define RKHS_ARCHIVE_FOR_EACH_AGAIN_() RKHS_ARCHIVE_FOR_EACH_HELPER_
