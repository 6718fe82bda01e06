// testing/metrics_csv.hpp — the columns docs/interfaces.md fixes at the start of the metrics.csv
// of a PPO-style training run (RKHS-PPO's CsvLogger, the ppo and ppo-clip kinds), and the one
// CSV line splitter of the tests that read metrics files.
#pragma once

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace rkhs::testing {

/// The comma-separated cells of one CSV line (no quoting: the metrics files have none).
inline std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream in(line);
  for (std::string cell; std::getline(in, cell, ',');) cells.push_back(cell);
  return cells;
}

/// The index of column `name` among a header's cells `names`; a test failure naming the header
/// (and names.size()) when it is missing.
inline std::size_t ColumnIndex(const std::vector<std::string>& names, const std::string& name,
                               const std::string& header) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return i;
  ADD_FAILURE() << "no column " << name << " in " << header;
  return names.size();
}

/// The first columns of a PPO-style metrics.csv header, in order.
inline constexpr const char* kPpoMetricsColumns =
    "iteration,env_steps,wall_seconds,step_size,mean_return,eval_return,kl,"
    "policy_rkhs_norm,q_solver_iterations,q_relative_residual,";

/// Expects `header` to begin with kPpoMetricsColumns.
inline void ExpectPpoMetricsColumns(const std::string& header) {
  EXPECT_EQ(header.rfind(kPpoMetricsColumns, 0), 0u) << header;
}

/// A metrics.csv read whole: the header line, its cells, and every row's cells.
struct MetricsCsv {
  std::string header;
  std::vector<std::string> names;
  std::vector<std::vector<std::string>> rows;
  /// The index of column `name` (ColumnIndex: a test failure when it is missing).
  std::size_t Column(const std::string& name) const { return ColumnIndex(names, name, header); }
};

/// The metrics.csv at `path` of a PPO-style run: expects its header to begin with
/// kPpoMetricsColumns and every row to have as many cells as the header.
inline MetricsCsv ReadPpoMetricsCsv(const std::string& path) {
  MetricsCsv m;
  std::ifstream csv(path);
  EXPECT_TRUE(std::getline(csv, m.header)) << path << " has no header";
  ExpectPpoMetricsColumns(m.header);
  m.names = SplitCsvLine(m.header);
  for (std::string row; std::getline(csv, row);) {
    m.rows.push_back(SplitCsvLine(row));
    EXPECT_EQ(m.rows.back().size(), m.names.size()) << path << " row " << m.rows.size();
  }
  return m;
}

}  // namespace rkhs::testing
