// rkhs/base/columns.hpp — the one way a record type becomes CSV columns: a table of columns
// (name, integer or real, whether it measures time, the value in a record), and a CSV file that
// writes a header and one row per record with every write checked.
//
// Every metrics.csv of the toolkit (RKHS-PPO's iterations, PPO-clip's, the episodic searches',
// the tabular and continuous IRL kinds', ...) is a ColumnTable of its record type; the Python
// bindings read the same tables for their record dicts. A new column is one line in its table.
#pragma once

#include <cstdint>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::base {

/// One CSV column of records of type R. Integers are exact in a double (every count of the
/// toolkit is far below 2^53) and are written without a decimal point; reals with 17
/// significant digits (round-trip exact), NaN as "nan" (pandas and numpy read it as NaN).
template <typename R>
struct Column {
  std::string name;
  bool integer = false;
  bool timing = false;  ///< measures wall time: differs between otherwise identical runs
  std::function<double(const R&)> value;
  /// A text column (a name, an enumeration value) instead of a number: its text in a record, or
  /// empty for a numeric column. The text must hold no comma, quote or newline.
  std::function<std::string(const R&)> text;
};

/// A real column.
template <typename R>
Column<R> Real(std::string name, std::function<double(const R&)> value) {
  return {std::move(name), false, false, std::move(value), nullptr};
}
/// An integer column (counts, flags as 0/1).
template <typename R>
Column<R> Integer(std::string name, std::function<double(const R&)> value) {
  return {std::move(name), true, false, std::move(value), nullptr};
}
/// A real column that measures time [s].
template <typename R>
Column<R> Seconds(std::string name, std::function<double(const R&)> value) {
  return {std::move(name), false, true, std::move(value), nullptr};
}

/// A text column.
template <typename R>
Column<R> Text(std::string name, std::function<std::string(const R&)> text) {
  return {std::move(name), false, false, nullptr, std::move(text)};
}

/// One cell's text: integers as integers, reals through FormatReal.
inline std::string FormatCell(double v, bool integer) {
  return integer ? std::to_string(static_cast<std::int64_t>(v)) : FormatReal(v);
}

/// The columns of a record type, in order.
template <typename R>
class ColumnTable {
 public:
  ColumnTable() = default;
  explicit ColumnTable(std::vector<Column<R>> columns) : columns_(std::move(columns)) {}

  const std::vector<Column<R>>& columns() const { return columns_; }
  /// Appends the columns of `more` (a table extended by a kind's own columns).
  ColumnTable& Append(const std::vector<Column<R>>& more) {
    columns_.insert(columns_.end(), more.begin(), more.end());
    return *this;
  }

  /// The column names (without the timing ones unless `include_timings`).
  std::vector<std::string> Names(bool include_timings = true) const {
    std::vector<std::string> names;
    for (const Column<R>& c : columns_)
      if (include_timings || !c.timing) names.push_back(c.name);
    return names;
  }
  /// The names of the timing columns.
  std::vector<std::string> TimingNames() const {
    std::vector<std::string> names;
    for (const Column<R>& c : columns_)
      if (c.timing) names.push_back(c.name);
    return names;
  }
  /// The header line (no newline).
  std::string Header(bool include_timings = true) const {
    std::string h;
    for (const std::string& n : Names(include_timings)) h += (h.empty() ? "" : ",") + n;
    return h;
  }
  /// One row (no newline).
  std::string Row(const R& record, bool include_timings = true) const {
    std::string row;
    bool first = true;
    for (const Column<R>& c : columns_) {
      if (c.timing && !include_timings) continue;
      if (!first) row.push_back(',');
      first = false;
      row += c.text ? c.text(record) : FormatCell(c.value(record), c.integer);
    }
    return row;
  }

 private:
  std::vector<Column<R>> columns_;
};

/// A CSV file of records written as they come (a killed run leaves the rows it finished): the
/// header at construction, one flushed row per Append. Every write is checked: a failure (a full
/// disk, a file-size limit) throws rkhs::Error naming the path, so a run whose metrics did not
/// fully write fails instead of being published.
template <typename R>
class RecordCsv {
 public:
  /// Opens (truncates) `path`; throws rkhs::Error naming it if it cannot be opened or written.
  RecordCsv(std::string path, ColumnTable<R> table, bool include_timings = true)
      : path_(std::move(path)), table_(std::move(table)), include_timings_(include_timings) {
    out_.open(path_, std::ios::binary | std::ios::trunc);
    if (!out_) throw Error("cannot write " + path_);
    out_ << table_.Header(include_timings_) << '\n';
    Check();
  }
  void Append(const R& record) {
    out_ << table_.Row(record, include_timings_) << '\n';
    Check();
  }
  /// Closes the file, checking the close; throws rkhs::Error naming the path on failure.
  void Close() {
    if (!out_.is_open()) return;
    out_.close();
    if (out_.fail()) throw Error("cannot write " + path_ + " (close failed)");
  }
  const std::string& path() const { return path_; }

 private:
  void Check() {
    out_.flush();
    if (!out_) throw Error("cannot write " + path_ + " (write failed: disk full or file too large?)");
  }
  std::string path_;
  ColumnTable<R> table_;
  bool include_timings_;
  std::ofstream out_;
};

/// Writes `records` as a CSV file in one go, atomically (base::WriteFileAtomically: a partly
/// written file is never left under `path`).
template <typename R>
void WriteRecordsCsv(const std::string& path, const ColumnTable<R>& table,
                     const std::vector<R>& records, bool include_timings = true) {
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << table.Header(include_timings) << '\n';
        for (const R& r : records) out << table.Row(r, include_timings) << '\n';
      },
      "metrics csv");
}

}  // namespace rkhs::base
