// The state archive (rkhs/base/state_archive.hpp).
#include "rkhs/base/state_archive.hpp"

#include <cstring>
#include <limits>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/transitions.hpp"

namespace rkhs::base {
namespace {
constexpr std::string_view kMagic = "RKHSSTA\n";
const char* TagName(int tag) {
  switch (tag) {
    case 1:
      return "integer";
    case 2:
      return "real";
    case 3:
      return "bytes";
    case 4:
      return "matrix";
    case 5:
      return "integer list";
    default:
      return "unknown";
  }
}
}  // namespace

StateArchive StateArchive::ForSaving() {
  StateArchive a;
  a.saving_ = true;
  a.out_.assign(kMagic);
  return a;
}

StateArchive StateArchive::ForLoading(std::string_view bytes, std::string source) {
  StateArchive a;
  a.saving_ = false;
  a.in_ = bytes;
  a.source_ = std::move(source);
  if (bytes.substr(0, kMagic.size()) != kMagic) a.Fail("not a state archive (no magic)");
  a.at_ = kMagic.size();
  return a;
}

void StateArchive::Fail(const std::string& what) const { throw Error(source_ + ": " + what); }

void StateArchive::Get(void* p, std::size_t n) {
  if (in_.size() - at_ < n) Fail("truncated at byte " + std::to_string(at_));
  // An empty matrix has no storage (p may be null, which memcpy may not be given even for 0
  // bytes: UBSan's nonnull-attribute check).
  if (n == 0) return;
  std::memcpy(p, in_.data() + at_, n);
  at_ += n;
}

void StateArchive::Header(std::string_view name, Tag tag) {
  if (saving_) {
    const auto len = static_cast<std::uint16_t>(name.size());
    Put(&len, sizeof len);
    Put(name.data(), name.size());
    Put(&tag, 1);
    return;
  }
  std::uint16_t len = 0;
  Get(&len, sizeof len);
  if (in_.size() - at_ < len) Fail("truncated at byte " + std::to_string(at_));
  const std::string_view found = in_.substr(at_, len);
  at_ += len;
  std::uint8_t t = 0;
  Get(&t, 1);
  if (found != name)
    Fail("expected entry '" + std::string(name) + "', found '" + std::string(found) + "'");
  if (t != tag)
    Fail("entry '" + std::string(name) + "': a " + TagName(t) + ", expected a " + TagName(tag));
}

std::int64_t StateArchive::I64(std::string_view name, std::int64_t v) {
  Header(name, kI64);
  if (saving_) {
    Put(&v, sizeof v);
    return v;
  }
  Get(&v, sizeof v);
  return v;
}

void StateArchive::Field(std::string_view name, bool& v) {
  const std::int64_t x = I64(name, v ? 1 : 0);
  if (x != 0 && x != 1)
    Fail("entry '" + std::string(name) + "': " + std::to_string(x) + " is not a boolean");
  v = x == 1;
}
void StateArchive::Field(std::string_view name, int& v) {
  const std::int64_t x = I64(name, v);
  if (x < std::numeric_limits<int>::min() || x > std::numeric_limits<int>::max())
    Fail("entry '" + std::string(name) + "': " + std::to_string(x) + " is out of range");
  v = static_cast<int>(x);
}
void StateArchive::Field(std::string_view name, std::int64_t& v) { v = I64(name, v); }
void StateArchive::Field(std::string_view name, std::uint64_t& v) {
  v = static_cast<std::uint64_t>(I64(name, static_cast<std::int64_t>(v)));
}
void StateArchive::Field(std::string_view name, double& v) {
  Header(name, kF64);
  if (saving_)
    Put(&v, sizeof v);
  else
    Get(&v, sizeof v);
}
void StateArchive::Field(std::string_view name, std::string& v) {
  Header(name, kBytes);
  std::uint64_t n = v.size();
  if (saving_) {
    Put(&n, sizeof n);
    Put(v.data(), v.size());
    return;
  }
  Get(&n, sizeof n);
  if (in_.size() - at_ < n) Fail("entry '" + std::string(name) + "': truncated");
  v.assign(in_.data() + at_, n);
  at_ += n;
}

template <typename M>
void StateArchive::Dense(std::string_view name, M& m) {
  Header(name, kMatrix);
  std::int64_t rows = m.rows(), cols = m.cols();
  if (saving_) {
    Put(&rows, sizeof rows);
    Put(&cols, sizeof cols);
    Put(m.data(), sizeof(double) * static_cast<std::size_t>(m.size()));
    return;
  }
  Get(&rows, sizeof rows);
  Get(&cols, sizeof cols);
  if (rows < 0 || cols < 0 || (M::RowsAtCompileTime == 1 && rows != 1) ||
      (M::ColsAtCompileTime == 1 && cols != 1))
    Fail("entry '" + std::string(name) + "': shape " + std::to_string(rows) + " x " +
         std::to_string(cols) + " does not fit");
  const std::uint64_t count = static_cast<std::uint64_t>(rows) * static_cast<std::uint64_t>(cols);
  if (cols != 0 && count / static_cast<std::uint64_t>(cols) != static_cast<std::uint64_t>(rows))
    Fail("entry '" + std::string(name) + "': shape overflows");
  if ((in_.size() - at_) / sizeof(double) < count)
    Fail("entry '" + std::string(name) + "': truncated");
  m.resize(rows, cols);
  Get(m.data(), sizeof(double) * count);
}

template <typename V>
void StateArchive::List(std::string_view name, V& v) {
  Header(name, kList);
  std::uint64_t n = static_cast<std::uint64_t>(v.size());
  if (saving_) {
    Put(&n, sizeof n);
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::int64_t x = v[static_cast<Eigen::Index>(i)];
      Put(&x, sizeof x);
    }
    return;
  }
  Get(&n, sizeof n);
  if ((in_.size() - at_) / sizeof(std::int64_t) < n)
    Fail("entry '" + std::string(name) + "': truncated");
  v.resize(static_cast<Eigen::Index>(n));
  for (std::uint64_t i = 0; i < n; ++i) {
    std::int64_t x = 0;
    Get(&x, sizeof x);
    using T = std::decay_t<decltype(v[0])>;
    if (x < std::numeric_limits<T>::min() || x > std::numeric_limits<T>::max())
      Fail("entry '" + std::string(name) + "': " + std::to_string(x) + " is out of range");
    v[static_cast<Eigen::Index>(i)] = static_cast<T>(x);
  }
}

void StateArchive::Field(std::string_view name, Eigen::MatrixXd& v) { Dense(name, v); }
void StateArchive::Field(std::string_view name, Eigen::VectorXd& v) { Dense(name, v); }
void StateArchive::Field(std::string_view name, Eigen::RowVectorXd& v) { Dense(name, v); }
void StateArchive::Field(std::string_view name, Eigen::VectorXi& v) { List(name, v); }
void StateArchive::Field(std::string_view name, std::vector<int>& v) { List(name, v); }
void StateArchive::Field(std::string_view name, std::vector<std::int64_t>& v) { List(name, v); }
void StateArchive::Field(std::string_view name, std::vector<double>& v) {
  Eigen::VectorXd x =
      Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
  Dense(name, x);
  if (loading()) v.assign(x.data(), x.data() + x.size());
}
void StateArchive::Field(std::string_view name, std::mt19937_64& v) {
  std::string text;
  if (saving_) {
    std::ostringstream os;
    os << v;
    text = os.str();
  }
  Field(name, text);
  if (loading()) {
    std::istringstream is(text);
    is >> v;
    if (!is) Fail("entry '" + std::string(name) + "': not a generator state");
  }
}
void StateArchive::Field(std::string_view name, std::optional<int>& v) {
  bool has = v.has_value();
  int x = v.value_or(0);
  Field(std::string(name) + ".has", has);
  Field(name, x);
  v = has ? std::optional<int>(x) : std::nullopt;
}
void StateArchive::Field(std::string_view name, std::optional<std::int64_t>& v) {
  bool has = v.has_value();
  std::int64_t x = v.value_or(0);
  Field(std::string(name) + ".has", has);
  Field(name, x);
  v = has ? std::optional<std::int64_t>(x) : std::nullopt;
}

void StateArchive::Field(std::string_view name, Transitions& v) {
  const std::string n(name);
  Field(n + ".states", v.states);
  Field(n + ".actions", v.actions);
  Field(n + ".rewards", v.rewards);
  Field(n + ".next_states", v.next_states);
  Field(n + ".done", v.done);
  Field(n + ".next_actions", v.next_actions);
  Field(n + ".next_action_probs", v.next_action_probs);
  Field(n + ".num_actions", v.num_actions);
}

void StateArchive::ExpectEnd() const {
  if (!saving_ && at_ != in_.size())
    Fail(std::to_string(in_.size() - at_) + " bytes after the last entry");
}

}  // namespace rkhs::base
