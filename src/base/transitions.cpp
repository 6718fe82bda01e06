// Transitions: validation and the CSV format of docs/interfaces.md.
#include "rkhs/base/transitions.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "rkhs/base/atomic_file.hpp"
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
  out.num_actions = A;
  out.states.resize(n, d);
  out.next_states.resize(n, d);
  out.actions.resize(n);
  out.rewards.resize(n);
  out.done.resize(n);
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

Transitions ParseTransitionsCsv(std::istream& in, const std::string& path) {
  std::string line;
  int line_no = 0;
  std::vector<std::string> header;
  // Bounded reads: a line longer than kMaxCsvLineBytes, or more than kMaxCsvFileBytes in all (a
  // device such as /dev/zero, a pipe), is refused as soon as it is seen.
  std::uintmax_t bytes = 0;
  auto next_line = [&]() {
    if (!ReadLineBounded(in, line, path, line_no + 1)) return false;
    ++line_no;
    bytes += line.size() + 1;
    if (bytes > kMaxCsvFileBytes)
      throw Error(path + ":" + std::to_string(line_no) + ": more than the limit of " +
                  std::to_string(kMaxCsvFileBytes >> 30) + " GiB of CSV");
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
  const int header_line = line_no;
  std::map<std::string, int> columns;
  for (int c = 0; c < static_cast<int>(header.size()); ++c) {
    if (header[c].empty())
      throw Error(path + ":" + std::to_string(header_line) + ": empty column name in the header");
    if (!columns.emplace(header[c], c).second)
      throw Error(path + ":" + std::to_string(header_line) + ": duplicate column '" +
                  Excerpt(header[c]) + "'");
  }
  const std::vector<int> s_cols = IndexedColumns(columns, "s");
  const std::vector<int> ns_cols = IndexedColumns(columns, "ns");
  const std::vector<int> pi_cols = IndexedColumns(columns, "pi");
  if (pi_cols.size() > static_cast<std::size_t>(kMaxActions))
    throw Error(path + ":" + std::to_string(header_line) + ": " + std::to_string(pi_cols.size()) +
                " probability columns, more than kMaxActions = " + std::to_string(kMaxActions));
  auto required = [&](const std::string& name) {
    auto it = columns.find(name);
    if (it == columns.end())
      throw Error(path + ":" + std::to_string(header_line) + ": missing column '" + name + "'");
    return it->second;
  };
  if (s_cols.empty())
    throw Error(path + ":" + std::to_string(header_line) + ": missing state columns s0, s1, ...");
  if (ns_cols.size() != s_cols.size())
    throw Error(path + ":" + std::to_string(header_line) + ": " + std::to_string(s_cols.size()) +
                " state columns but " + std::to_string(ns_cols.size()) + " next-state columns");
  const int a_col = required("a"), r_col = required("r"), done_col = required("done");
  const int na_col = columns.count("na") ? columns.at("na") : -1;
  const std::size_t known = s_cols.size() + ns_cols.size() + pi_cols.size() + 3 + (na_col >= 0);
  if (known != header.size()) {
    for (const auto& [name, pos] : columns) {
      (void)pos;
      bool ok = name == "a" || name == "r" || name == "done" || name == "na";
      for (const char* prefix : {"s", "ns", "pi"}) {
        const std::string p(prefix);
        if (name.rfind(p, 0) == 0) {
          const std::string rest = name.substr(p.size());
          if (!rest.empty() && rest.find_first_not_of("0123456789") == std::string::npos)
            ok = ok || (rest.size() < 10 &&  // std::stoul would overflow beyond (found by fuzzing)
                        std::stoul(rest) < (p == "pi" ? pi_cols.size() : s_cols.size()));
        }
      }
      if (!ok)
        throw Error(path + ":" + std::to_string(header_line) + ": unknown column '" +
                    Excerpt(name) +
                    "' (indexed columns must run s0..s{d-1}, ns0.., pi0.. without gaps)");
    }
  }

  const std::size_t d = s_cols.size();
  std::vector<double> s, ns, r, done, pi;
  std::vector<int> a, na;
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
  // Actions lie in [0, A): A is the number of pi columns if there are any, else at most
  // kMaxActions (the action count is then 1 + the largest action).
  const int action_bound = pi_cols.empty() ? kMaxActions : static_cast<int>(pi_cols.size());
  auto parse_action = [&](const std::string& field, const std::string& name) {
    const double v = parse_number(field, name);
    if (v < 0 || v != std::floor(v))
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name +
                  "': " + Excerpt(field) + " is not a non-negative integer action");
    if (v >= action_bound)
      throw Error(path + ":" + std::to_string(line_no) + ": column '" + name + "': action " +
                  Excerpt(field) + " is out of range: " +
                  (pi_cols.empty()
                       ? "without pi columns actions must be below kMaxActions = " +
                             std::to_string(kMaxActions)
                       : "the file has " + std::to_string(pi_cols.size()) +
                             " probability columns pi0..pi" + std::to_string(pi_cols.size() - 1)));
    return static_cast<int>(v);
  };
  while (next_line()) {
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto f = SplitFields(t);
    if (f.size() != header.size())
      throw Error(path + ":" + std::to_string(line_no) + ": " + std::to_string(f.size()) +
                  " fields, the header has " + std::to_string(header.size()));
    for (std::size_t k = 0; k < d; ++k) s.push_back(parse_number(f[s_cols[k]], header[s_cols[k]]));
    for (std::size_t k = 0; k < d; ++k)
      ns.push_back(parse_number(f[ns_cols[k]], header[ns_cols[k]]));
    a.push_back(parse_action(f[a_col], "a"));
    r.push_back(parse_number(f[r_col], "r"));
    const double dn = parse_number(f[done_col], "done");
    if (dn != 0.0 && dn != 1.0)
      throw Error(path + ":" + std::to_string(line_no) +
                  ": column 'done': " + Excerpt(f[done_col]) + " must be 0 or 1");
    done.push_back(dn);
    if (na_col >= 0) na.push_back(parse_action(f[na_col], "na"));
    if (!pi_cols.empty()) {
      double sum = 0.0;
      for (int c : pi_cols) {
        const double p = parse_number(f[c], header[c]);
        if (p < 0.0)
          throw Error(path + ":" + std::to_string(line_no) + ": column '" + header[c] +
                      "': " + Excerpt(f[c]) + " is a negative probability");
        pi.push_back(p);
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
  const Eigen::Index n = static_cast<Eigen::Index>(r.size());
  if (n == 0) throw Error(path + ": no transitions after the header");

  Transitions data;
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Index di = static_cast<Eigen::Index>(d);
  data.states = Eigen::Map<const RowMajor>(s.data(), n, di);
  data.next_states = Eigen::Map<const RowMajor>(ns.data(), n, di);
  data.actions = Eigen::Map<const Eigen::VectorXi>(a.data(), n);
  data.rewards = Eigen::Map<const Eigen::VectorXd>(r.data(), n);
  data.done = Eigen::Map<const Eigen::VectorXd>(done.data(), n);
  if (na_col >= 0) data.next_actions = Eigen::Map<const Eigen::VectorXi>(na.data(), n);
  int max_action = data.actions.maxCoeff();
  if (data.has_next_actions()) max_action = std::max(max_action, data.next_actions.maxCoeff());
  if (!pi_cols.empty()) {
    const Eigen::Index A = static_cast<Eigen::Index>(pi_cols.size());
    data.next_action_probs = Eigen::Map<const RowMajor>(pi.data(), n, A);
    data.num_actions = static_cast<int>(A);
    if (max_action >= data.num_actions)
      throw Error(path + ": action " + std::to_string(max_action) + " appears but there are only " +
                  std::to_string(A) + " probability columns pi0..pi" + std::to_string(A - 1));
  } else {
    data.num_actions = max_action + 1;
  }
  data.Validate();
  return data;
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
