// Transitions: validation and the CSV format of docs/interfaces.md.
#include "rkhs/base/transitions.hpp"

#include <glob.h>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"

namespace rkhs::base {
namespace {

constexpr double kProbabilityTolerance = 1e-9;

std::string At(const char* field, Eigen::Index i) {
  return std::string(field) + "[" + std::to_string(i) + "]";
}

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream is(line);
  while (std::getline(is, field, ',')) out.push_back(Trim(field));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

// Parses the columns named prefix0, prefix1, ... (contiguous from 0); returns their positions.
std::vector<int> IndexedColumns(const std::map<std::string, int>& columns,
                                const std::string& prefix) {
  std::vector<int> pos;
  for (int k = 0;; ++k) {
    auto it = columns.find(prefix + std::to_string(k));
    if (it == columns.end()) break;
    pos.push_back(it->second);
  }
  return pos;
}

}  // namespace

void Transitions::Resize(Eigen::Index n, Eigen::Index state_dim, int action_count) {
  num_actions = action_count;
  states.resize(n, state_dim);
  next_states.resize(n, state_dim);
  actions.resize(n);
  rewards.resize(n);
  done.resize(n);
}

Transitions Concatenate(const std::vector<const Transitions*>& batches) {
  Transitions out;
  if (batches.empty()) return out;
  const Transitions& first = *batches.front();
  Eigen::Index n = 0;
  for (std::size_t b = 0; b < batches.size(); ++b) {
    const Transitions& t = *batches[b];
    if (t.dim() != first.dim() || t.num_actions != first.num_actions ||
        t.has_next_actions() != first.has_next_actions() ||
        t.has_next_action_probs() != first.has_next_action_probs())
      throw Error("Concatenate: batch " + std::to_string(b) +
                  " differs from batch 0 in dimension, action count or optional columns");
    n += t.size();
  }
  const Eigen::Index d = first.dim();
  const int A = first.num_actions;
  out.Resize(n, d, A);
  if (first.has_next_actions()) out.next_actions.resize(n);
  if (first.has_next_action_probs()) out.next_action_probs.resize(n, A);
  Eigen::Index row = 0;
  for (const Transitions* t : batches) {
    const Eigen::Index m = t->size();
    out.states.middleRows(row, m) = t->states;
    out.next_states.middleRows(row, m) = t->next_states;
    out.actions.segment(row, m) = t->actions;
    out.rewards.segment(row, m) = t->rewards;
    out.done.segment(row, m) = t->done;
    if (first.has_next_actions()) out.next_actions.segment(row, m) = t->next_actions;
    if (first.has_next_action_probs())
      out.next_action_probs.middleRows(row, m) = t->next_action_probs;
    row += m;
  }
  return out;
}

void Transitions::Validate() const {
  const Eigen::Index n = size();
  if (n == 0) throw Error("transitions: empty data set (0 transitions)");
  if (dim() == 0) throw Error("transitions: states have dimension 0");
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
  auto check_size = [&](const char* field, Eigen::Index got) {
    if (got != n)
      throw Error(std::string(field) + ": has " + std::to_string(got) +
                  " entries, expected n = " + std::to_string(n));
  };
  check_size("actions", actions.size());
  check_size("rewards", rewards.size());
  check_size("next_states rows", next_states.rows());
  check_size("done", done.size());
  if (next_states.cols() != dim())
    throw Error("next_states: dimension " + std::to_string(next_states.cols()) +
                " differs from the states' dimension " + std::to_string(dim()));
  if (has_next_actions()) check_size("next_actions", next_actions.size());
  if (has_next_action_probs()) {
    check_size("next_action_probs rows", next_action_probs.rows());
    if (next_action_probs.cols() != num_actions)
      throw Error("next_action_probs: " + std::to_string(next_action_probs.cols()) +
                  " columns, expected num_actions = " + std::to_string(num_actions));
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index k = 0; k < dim(); ++k) {
      if (!std::isfinite(states(i, k)))
        throw Error(FieldValue("states[" + std::to_string(i) + "][" + std::to_string(k) + "]",
                               states(i, k)) +
                    ": not finite");
      if (!std::isfinite(next_states(i, k)))
        throw Error(FieldValue("next_states[" + std::to_string(i) + "][" + std::to_string(k) + "]",
                               next_states(i, k)) +
                    ": not finite");
    }
    if (!std::isfinite(rewards[i]))
      throw Error(FieldValue(At("rewards", i), rewards[i]) + ": not finite");
    if (actions[i] < 0 || actions[i] >= num_actions)
      throw Error(FieldValue(At("actions", i), actions[i]) + ": out of range [0, " +
                  std::to_string(num_actions) + ")");
    if (done[i] != 0.0 && done[i] != 1.0)
      throw Error(FieldValue(At("done", i), done[i]) + ": must be 0 or 1");
    if (has_next_actions() && (next_actions[i] < 0 || next_actions[i] >= num_actions))
      throw Error(FieldValue(At("next_actions", i), next_actions[i]) + ": out of range [0, " +
                  std::to_string(num_actions) + ")");
    if (has_next_action_probs()) {
      double sum = 0.0;
      for (int a = 0; a < num_actions; ++a) {
        const double p = next_action_probs(i, a);
        if (!std::isfinite(p) || p < 0.0)
          throw Error(
              FieldValue("next_action_probs[" + std::to_string(i) + "][" + std::to_string(a) + "]",
                         p) +
              ": must be a finite number >= 0");
        sum += p;
      }
      if (std::abs(sum - 1.0) > kProbabilityTolerance)
        throw Error(FieldValue("next_action_probs[" + std::to_string(i) + "] sum", sum) +
                    ": probabilities must sum to 1 (within 1e-9)");
    }
  }
}

Transitions ReadTransitionsCsv(const std::string& path) {
  CheckInputFile(path, "transitions file", kMaxCsvFileBytes);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("transitions file '" + path + "': cannot open");
  return ParseTransitionsCsv(in, path);
}

namespace {

// The columns of a transitions CSV, from its header row, and the parser of one data row.
struct CsvLayout {
  std::string path;
  std::vector<std::string> header;
  std::vector<int> s_cols, ns_cols, pi_cols;
  int a_col = -1, r_col = -1, done_col = -1, na_col = -1;
  int action_bound = kMaxActions;
};

// The parsed rows so far (row-major state blocks).
struct CsvRows {
  std::vector<double> s, ns, r, done, pi;
  std::vector<int> a, na;
};

CsvLayout ParseHeader(std::vector<std::string> header, int header_line, const std::string& path) {
  CsvLayout L;
  L.path = path;
  L.header = std::move(header);
  const std::vector<std::string>& h = L.header;
  std::map<std::string, int> columns;
  for (int c = 0; c < static_cast<int>(h.size()); ++c) {
    if (h[c].empty())
      throw Error(path + ":" + std::to_string(header_line) + ": empty column name in the header");
    if (!columns.emplace(h[c], c).second)
      throw Error(path + ":" + std::to_string(header_line) + ": duplicate column '" +
                  Excerpt(h[c]) + "'");
  }
  L.s_cols = IndexedColumns(columns, "s");
  L.ns_cols = IndexedColumns(columns, "ns");
  L.pi_cols = IndexedColumns(columns, "pi");
  if (L.pi_cols.size() > static_cast<std::size_t>(kMaxActions))
    throw Error(path + ":" + std::to_string(header_line) + ": " + std::to_string(L.pi_cols.size()) +
                " probability columns, more than kMaxActions = " + std::to_string(kMaxActions));
  auto required = [&](const std::string& name) {
    auto it = columns.find(name);
    if (it == columns.end())
      throw Error(path + ":" + std::to_string(header_line) + ": missing column '" + name + "'");
    return it->second;
  };
  if (L.s_cols.empty())
    throw Error(path + ":" + std::to_string(header_line) + ": missing state columns s0, s1, ...");
  if (L.ns_cols.size() != L.s_cols.size())
    throw Error(path + ":" + std::to_string(header_line) + ": " + std::to_string(L.s_cols.size()) +
                " state columns but " + std::to_string(L.ns_cols.size()) + " next-state columns");
  L.a_col = required("a");
  L.r_col = required("r");
  L.done_col = required("done");
  L.na_col = columns.count("na") ? columns.at("na") : -1;
  const std::size_t known =
      L.s_cols.size() + L.ns_cols.size() + L.pi_cols.size() + 3 + (L.na_col >= 0);
  if (known != h.size()) {
    for (const auto& [name, pos] : columns) {
      (void)pos;
      bool ok = name == "a" || name == "r" || name == "done" || name == "na";
      for (const char* prefix : {"s", "ns", "pi"}) {
        const std::string p(prefix);
        if (name.rfind(p, 0) == 0) {
          const std::string rest = name.substr(p.size());
          if (!rest.empty() && rest.find_first_not_of("0123456789") == std::string::npos)
            ok = ok || (rest.size() < 10 &&  // std::stoul would overflow beyond (found by fuzzing)
                        std::stoul(rest) < (p == "pi" ? L.pi_cols.size() : L.s_cols.size()));
        }
      }
      if (!ok)
        throw Error(path + ":" + std::to_string(header_line) + ": unknown column '" +
                    Excerpt(name) +
                    "' (indexed columns must run s0..s{d-1}, ns0.., pi0.. without gaps)");
    }
  }
  // Actions lie in [0, A): A is the number of pi columns if there are any, else at most
  // kMaxActions (the action count is then 1 + the largest action).
  L.action_bound = L.pi_cols.empty() ? kMaxActions : static_cast<int>(L.pi_cols.size());
  return L;
}

// Parses one data row (trimmed, not blank, not a comment) of line `line_no` into `rows`.
void ParseRow(const CsvLayout& L, const std::string& t, int line_no, CsvRows& rows) {
  const std::string& path = L.path;
  const std::vector<std::string>& header = L.header;
  auto parse_number = [&](const std::string& field, const std::string& name) {
    double v = 0.0;
    const char* begin = field.data();
    const char* end = begin + field.size();
    auto [ptr, ec] = std::from_chars(begin, end, v);
    if (field.empty() || ec != std::errc() || ptr != end)
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name + "': '" +
                  Excerpt(field) + "' is not a number");
    if (!std::isfinite(v))
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name +
                  "': " + Excerpt(field) + " is not finite");
    return v;
  };
  auto parse_action = [&](const std::string& field, const std::string& name) {
    const double v = parse_number(field, name);
    if (v < 0 || v != std::floor(v))
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name +
                  "': " + Excerpt(field) + " is not a non-negative integer action");
    if (v >= L.action_bound)
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name + "': action " +
                  Excerpt(field) + " is out of range: " +
                  (L.pi_cols.empty() ? "without pi columns actions must be below kMaxActions = " +
                                           std::to_string(kMaxActions)
                                     : "the file has " + std::to_string(L.pi_cols.size()) +
                                           " probability columns pi0..pi" +
                                           std::to_string(L.pi_cols.size() - 1)));
    return static_cast<int>(v);
  };
  const std::size_t d = L.s_cols.size();
  const auto f = SplitFields(t);
  if (f.size() != header.size())
    throw Error(path + ":" + std::to_string(line_no) + ": " + std::to_string(f.size()) +
                " fields, the header has " + std::to_string(header.size()));
  for (std::size_t k = 0; k < d; ++k)
    rows.s.push_back(parse_number(f[L.s_cols[k]], header[L.s_cols[k]]));
  for (std::size_t k = 0; k < d; ++k)
    rows.ns.push_back(parse_number(f[L.ns_cols[k]], header[L.ns_cols[k]]));
  rows.a.push_back(parse_action(f[L.a_col], "a"));
  rows.r.push_back(parse_number(f[L.r_col], "r"));
  const double dn = parse_number(f[L.done_col], "done");
  if (dn != 0.0 && dn != 1.0)
    throw Error(path + ":" + std::to_string(line_no) +
                ": column 'done': " + Excerpt(f[L.done_col]) + " must be 0 or 1");
  rows.done.push_back(dn);
  if (L.na_col >= 0) rows.na.push_back(parse_action(f[L.na_col], "na"));
  if (!L.pi_cols.empty()) {
    double sum = 0.0;
    for (int c : L.pi_cols) {
      const double p = parse_number(f[c], header[c]);
      if (p < 0.0)
        throw Error(path + ":" + std::to_string(line_no) + ": column '" + header[c] +
                    "': " + Excerpt(f[c]) + " is a negative probability");
      rows.pi.push_back(p);
      sum += p;
    }
    if (std::abs(sum - 1.0) > kProbabilityTolerance) {
      std::ostringstream os;
      os.precision(17);
      os << path << ":" << line_no << ": probabilities pi0.. sum to " << sum
         << ", not 1 (within 1e-9)";
      throw Error(os.str());
    }
  }
}

// The rows as Transitions (any n >= 0), without num_actions and validation.
Transitions ToTransitions(const CsvLayout& L, const CsvRows& rows) {
  const Eigen::Index n = static_cast<Eigen::Index>(rows.r.size());
  const Eigen::Index di = static_cast<Eigen::Index>(L.s_cols.size());
  Transitions data;
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  data.states = Eigen::Map<const RowMajor>(rows.s.data(), n, di);
  data.next_states = Eigen::Map<const RowMajor>(rows.ns.data(), n, di);
  data.actions = Eigen::Map<const Eigen::VectorXi>(rows.a.data(), n);
  data.rewards = Eigen::Map<const Eigen::VectorXd>(rows.r.data(), n);
  data.done = Eigen::Map<const Eigen::VectorXd>(rows.done.data(), n);
  if (L.na_col >= 0) data.next_actions = Eigen::Map<const Eigen::VectorXi>(rows.na.data(), n);
  if (!L.pi_cols.empty()) {
    const Eigen::Index A = static_cast<Eigen::Index>(L.pi_cols.size());
    data.next_action_probs = Eigen::Map<const RowMajor>(rows.pi.data(), n, A);
  }
  return data;
}

// The largest action (or next action) of `data`; -1 if it has no rows.
int MaxAction(const Transitions& data) {
  if (data.size() == 0) return -1;
  int max_action = data.actions.maxCoeff();
  if (data.has_next_actions()) max_action = std::max(max_action, data.next_actions.maxCoeff());
  return max_action;
}

// Sets num_actions (the pi columns, else 1 + max_action) and validates.
void FinishTransitions(const CsvLayout& L, int max_action, Transitions& data) {
  if (!L.pi_cols.empty()) {
    const int A = static_cast<int>(L.pi_cols.size());
    data.num_actions = A;
    if (max_action >= data.num_actions)
      throw Error(L.path + ": action " + std::to_string(max_action) +
                  " appears but there are only " + std::to_string(A) +
                  " probability columns pi0..pi" + std::to_string(A - 1));
  } else {
    data.num_actions = max_action + 1;
  }
}

// Parses the stream's header and rows, appending the rows to `rows`; returns the layout.
// `budget` bounds the bytes read (a device such as /dev/zero, a pipe: refused as soon as seen);
// the bytes read are subtracted from it, so several files can share one budget.
CsvLayout ParseCsvStream(std::istream& in, const std::string& path, CsvRows& rows,
                         std::uintmax_t& budget) {
  std::string line;
  int line_no = 0;
  std::vector<std::string> header;
  // Bounded reads: a line longer than kMaxCsvLineBytes, or more than the budget in all, is
  // refused as soon as it is seen.
  const std::uintmax_t limit = budget;
  auto next_line = [&]() {
    if (!ReadLineBounded(in, line, path, line_no + 1)) return false;
    ++line_no;
    const std::uintmax_t bytes = line.size() + 1;
    if (bytes > budget)
      throw Error(path + ":" + std::to_string(line_no) + ": more than the limit of " +
                  std::to_string(std::max<std::uintmax_t>(limit >> 30, 1)) + " GiB of CSV");
    budget -= bytes;
    return true;
  };
  while (next_line()) {
    if (line_no == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);  // UTF-8 BOM
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    header = SplitFields(t);
    break;
  }
  if (header.empty()) throw Error(path + ": no header row");
  CsvLayout layout = ParseHeader(std::move(header), line_no, path);
  while (next_line()) {
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    ParseRow(layout, t, line_no, rows);
  }
  return layout;
}

// True when PATH names several files by a glob pattern (*, ? or [ in it, and no file of that
// literal name exists).
bool IsFilePattern(const std::string& path) {
  if (path.find_first_of("*?[") == std::string::npos) return false;
  std::error_code ec;
  return !std::filesystem::exists(path, ec);
}

// The files a pattern matches, in byte order of their names (glob(3)); at least one.
std::vector<std::string> ExpandFilePattern(const std::string& pattern) {
  glob_t g{};
  const int rc = glob(pattern.c_str(), GLOB_ERR, nullptr, &g);
  std::vector<std::string> files;
  if (rc == 0)
    for (std::size_t i = 0; i < g.gl_pathc; ++i) files.emplace_back(g.gl_pathv[i]);
  globfree(&g);
  if (rc == GLOB_NOMATCH || (rc == 0 && files.empty()))
    throw Error("transitions files '" + pattern + "': the pattern matches no file");
  if (rc != 0) throw Error("transitions files '" + pattern + "': cannot expand the pattern");
  if (files.size() > kMaxShardFiles)
    throw Error("transitions files '" + pattern + "': " + std::to_string(files.size()) +
                " files, more than the limit of " + std::to_string(kMaxShardFiles));
  std::sort(files.begin(), files.end());
  return files;
}

// The header of `next` must be that of `first` (the same columns in the same order).
void RequireSameColumns(const CsvLayout& first, const CsvLayout& next) {
  if (next.header != first.header)
    throw Error(next.path + ": its header differs from that of " + first.path +
                " (the files of one pattern must have the same columns in the same order)");
}

// Parses `files` (each bounded by kMaxCsvFileBytes, all together by `budget`) into `rows`;
// returns the first file's layout (the others' are checked against it); files is not empty.
CsvLayout ParseCsvFiles(const std::vector<std::string>& files, CsvRows& rows,
                        std::uintmax_t budget) {
  CsvLayout first;
  for (std::size_t f = 0; f < files.size(); ++f) {
    CheckInputFile(files[f], "transitions file", kMaxCsvFileBytes);
    std::ifstream in(files[f], std::ios::binary);
    if (!in) throw Error("transitions file '" + files[f] + "': cannot open");
    CsvLayout layout = ParseCsvStream(in, files[f], rows, budget);
    if (f == 0)
      first = std::move(layout);
    else
      RequireSameColumns(first, layout);
  }
  return first;
}

// The header row of one file (its rows are not read).
CsvLayout ReadCsvLayout(const std::string& path) {
  CheckInputFile(path, "transitions file", kMaxCsvFileBytes);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("transitions file '" + path + "': cannot open");
  std::string line;
  int line_no = 0;
  while (ReadLineBounded(in, line, path, line_no + 1)) {
    ++line_no;
    if (line_no == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);  // UTF-8 BOM
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    return ParseHeader(SplitFields(t), line_no, path);
  }
  throw Error(path + ": no header row");
}

// The global row count, the optional columns, num_actions and validation: the end of every
// distributed read (every rank, collectively).
TransitionsShard FinishShard(const CsvLayout& layout, const CsvRows& rows, const Comm& comm,
                             const std::string& path) {
  TransitionsShard shard;
  const int R = comm.size(), rank = comm.rank();
  const std::vector<std::int64_t> counts = comm.Allgather(static_cast<std::int64_t>(rows.r.size()));
  for (int r = 0; r < R; ++r) {
    if (r < rank) shard.first_row += counts[static_cast<std::size_t>(r)];
    shard.total_rows += counts[static_cast<std::size_t>(r)];
  }
  if (shard.total_rows == 0) throw Error(path + ": no transitions after the header");
  shard.has_next_actions = layout.na_col >= 0;
  shard.has_next_action_probs = !layout.pi_cols.empty();
  shard.data = ToTransitions(layout, rows);
  std::int64_t max_action = MaxAction(shard.data);
  comm.AllreduceMax(&max_action, 1);
  Collectively(comm, [&] {
    FinishTransitions(layout, static_cast<int>(max_action), shard.data);
    if (shard.data.size() > 0) shard.data.Validate();
  });
  return shard;
}

// ReadTransitionsCsvShard for a pattern: whole files per rank, contiguous in name order, cut
// where the files' cumulative size crosses r / R of the total.
TransitionsShard ReadTransitionsCsvFilesShard(const std::string& pattern, const Comm& comm) {
  const int R = comm.size(), rank = comm.rank();
  std::vector<std::string> files;
  CsvLayout reference;
  std::vector<std::string> mine;
  Collectively(comm, [&] {
    files = ExpandFilePattern(pattern);
    std::vector<std::uintmax_t> start(files.size() + 1, 0);
    for (std::size_t f = 0; f < files.size(); ++f) {
      CheckInputFile(files[f], "transitions file", kMaxCsvFileBytes);
      std::error_code ec;
      const std::uintmax_t size = std::filesystem::file_size(files[f], ec);
      if (ec) throw Error("transitions file '" + files[f] + "': cannot read its size");
      start[f + 1] = start[f] + size;
    }
    const std::uintmax_t total = start.back();
    // File f goes to the rank r with r / R <= start[f] / total < (r + 1) / R.
    for (std::size_t f = 0; f < files.size(); ++f) {
      const int owner =
          total == 0 ? 0
                     : static_cast<int>((__extension__ static_cast<unsigned __int128>(start[f]) *
                                         static_cast<unsigned>(R)) /
                                        total);
      if (owner == rank) mine.push_back(files[f]);
    }
    // Every rank knows the columns, also one without files; a rank's files match them.
    reference = ReadCsvLayout(files.front());
  });
  CsvRows rows;
  Collectively(comm, [&] {
    if (!mine.empty()) RequireSameColumns(reference, ParseCsvFiles(mine, rows, kMaxCsvFileBytes));
  });
  return FinishShard(reference, rows, comm, pattern);
}

}  // namespace

Transitions ParseTransitionsCsv(std::istream& in, const std::string& path) {
  CsvRows rows;
  std::uintmax_t budget = kMaxCsvFileBytes;
  const CsvLayout layout = ParseCsvStream(in, path, rows, budget);
  if (rows.r.empty()) throw Error(path + ": no transitions after the header");
  Transitions data = ToTransitions(layout, rows);
  FinishTransitions(layout, MaxAction(data), data);
  data.Validate();
  return data;
}

TransitionsShard ReadTransitionsCsvShard(const std::string& path, const Comm& comm) {
  if (IsFilePattern(path)) return ReadTransitionsCsvFilesShard(path, comm);
  TransitionsShard shard;
  if (comm.size() == 1) {
    shard.data = ReadTransitionsCsv(path);
    shard.total_rows = shard.data.size();
    shard.has_next_actions = shard.data.has_next_actions();
    shard.has_next_action_probs = shard.data.has_next_action_probs();
    return shard;
  }
  const int R = comm.size(), rank = comm.rank();
  CsvLayout layout;
  std::uintmax_t lo = 0, hi = 0;
  int header_line = 0;
  std::int64_t lines_here = 0;
  // 1. Every rank: the header (the same for all), its byte range cut at line boundaries, and the
  // number of lines in it (for the line numbers of messages).
  Collectively(comm, [&] {
    // Each rank parses about 1/R of the file: the bound on what one process reads is per rank.
    CheckInputFile(path, "transitions file", kMaxCsvFileBytes * static_cast<unsigned>(R));
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec))
      throw Error("transitions file '" + path +
                  "': not a regular file; ranks read a file in byte ranges (it cannot be a pipe "
                  "or a device)");
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (ec) throw Error("transitions file '" + path + "': cannot read its size");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("transitions file '" + path + "': cannot open");
    std::string line;
    std::vector<std::string> header;
    std::uintmax_t pos = 0;
    while (ReadLineBounded(in, line, path, header_line + 1)) {
      ++header_line;
      pos += line.size() + 1;
      if (header_line == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);  // UTF-8 BOM
      const std::string t = Trim(line);
      if (t.empty() || t[0] == '#') continue;
      header = SplitFields(t);
      break;
    }
    if (header.empty()) throw Error(path + ": no header row");
    layout = ParseHeader(std::move(header), header_line, path);
    const std::uintmax_t begin = std::min(pos, size);
    // Rank r's lines are those that start in [begin + r span / R, begin + (r + 1) span / R).
    auto line_start_at_or_after = [&](std::uintmax_t x) -> std::uintmax_t {
      if (x <= begin) return begin;
      if (x >= size) return size;
      in.clear();
      in.seekg(static_cast<std::streamoff>(x - 1));
      char c = 0;
      while (in.get(c)) {
        if (c == '\n') return static_cast<std::uintmax_t>(in.tellg());
      }
      return size;
    };
    const std::uintmax_t span = size - begin;
    const auto nominal = [&](int r) {
      return begin +
             static_cast<std::uintmax_t>(
                 (__extension__ static_cast<unsigned __int128>(span) * static_cast<unsigned>(r)) /
                 static_cast<unsigned>(R));
    };
    lo = line_start_at_or_after(nominal(rank));
    hi = line_start_at_or_after(nominal(rank + 1));
    // Lines in [lo, hi): its newlines, and a last line without one at the end of the file.
    in.clear();
    in.seekg(static_cast<std::streamoff>(lo));
    std::vector<char> buf(std::size_t{1} << 20);
    std::uintmax_t left = hi - lo;
    char last = '\n';
    while (left > 0) {
      const std::size_t want = static_cast<std::size_t>(std::min<std::uintmax_t>(left, buf.size()));
      in.read(buf.data(), static_cast<std::streamsize>(want));
      if (static_cast<std::size_t>(in.gcount()) != want)
        throw Error("transitions file '" + path + "': read failed (changed while read?)");
      lines_here += std::count(buf.data(), buf.data() + want, '\n');
      last = buf[want - 1];
      left -= want;
    }
    if (hi > lo && last != '\n') ++lines_here;
  });
  const std::vector<std::int64_t> lines = comm.Allgather(lines_here);
  int line_no = header_line;
  for (int r = 0; r < rank; ++r) line_no += static_cast<int>(lines[static_cast<std::size_t>(r)]);
  // 2. Every rank parses its own lines.
  CsvRows rows;
  Collectively(comm, [&] {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error("transitions file '" + path + "': cannot open");
    in.seekg(static_cast<std::streamoff>(lo));
    std::string line;
    std::uintmax_t pos = lo;
    while (pos < hi && ReadLineBounded(in, line, path, line_no + 1)) {
      ++line_no;
      pos += line.size() + 1;
      const std::string t = Trim(line);
      if (t.empty() || t[0] == '#') continue;
      ParseRow(layout, t, line_no, rows);
    }
  });
  // 3. The global row count and action count.
  return FinishShard(layout, rows, comm, path);
}

void WriteTransitionsCsv(const std::string& path, const Transitions& data,
                         const std::string& comment) {
  data.Validate();
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out.precision(17);
        if (!comment.empty()) {
          std::istringstream lines(comment);
          for (std::string line; std::getline(lines, line);) out << "# " << line << "\n";
        }
        const Eigen::Index d = data.dim();
        for (Eigen::Index k = 0; k < d; ++k) out << "s" << k << ",";
        out << "a,r,";
        for (Eigen::Index k = 0; k < d; ++k) out << "ns" << k << ",";
        out << "done";
        if (data.has_next_actions()) out << ",na";
        if (data.has_next_action_probs())
          for (int a = 0; a < data.num_actions; ++a) out << ",pi" << a;
        out << "\n";
        for (Eigen::Index i = 0; i < data.size(); ++i) {
          for (Eigen::Index k = 0; k < d; ++k) out << data.states(i, k) << ",";
          out << data.actions[i] << "," << data.rewards[i] << ",";
          for (Eigen::Index k = 0; k < d; ++k) out << data.next_states(i, k) << ",";
          out << static_cast<int>(data.done[i]);
          if (data.has_next_actions()) out << "," << data.next_actions[i];
          if (data.has_next_action_probs())
            for (int a = 0; a < data.num_actions; ++a) out << "," << data.next_action_probs(i, a);
          out << "\n";
        }
      },
      "transitions file");
}

}  // namespace rkhs::base
