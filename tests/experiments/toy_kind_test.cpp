// Adding an experiment kind: this file is the whole addition. A toy kind (geometric decay
// x_{k+1} = rate x_k) defines its Options (fields published once in Schema()), its record's
// column table and an Execute; ONE line registers it (RegisterExperimentKind below). Nothing
// else in the project changes: `rkhs run` / `rkhs sweep` would find it by [experiment] kind,
// the one config reader refuses its bad keys naming them, the one defaults writer documents it,
// and the runner writes summary.json with the kind recorded.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments {
namespace toy_kind_test {

namespace fs = std::filesystem;

struct ToyOptions {
  double start = 1.0;
  double rate = 0.5;
  int iterations = 4;

  static const base::OptionSchema<ToyOptions>& Schema() {
    static const auto schema =
        base::OptionSchema<ToyOptions>()
            .Add("toy.start", &ToyOptions::start, "x_1", base::Finite())
            .Add("toy.rate", &ToyOptions::rate, "x_{k+1} = rate x_k", base::InRange(0.0, 1.0))
            .Add("toy.iterations", &ToyOptions::iterations, "iterations K", base::InRange(1, 1000));
    return schema;
  }
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

struct ToyRecord {
  int iteration = 0;
  double x = 0.0;
};

nlohmann::json ExecuteToy(const Run<ToyOptions>& run, const fs::path& run_dir) {
  const base::ColumnTable<ToyRecord> columns(
      {base::Integer<ToyRecord>("iteration", [](const ToyRecord& r) { return r.iteration; }),
       base::Real<ToyRecord>("x", [](const ToyRecord& r) { return r.x; })});
  std::vector<ToyRecord> records;
  double x = run.options.start;
  for (int k = 1; k <= run.options.iterations; ++k, x *= run.options.rate)
    records.push_back({k, x});
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), columns, records);
  return {{"final_x", records.back().x}};
}

// The one registration line.
const bool kRegistered = RegisterExperimentKind(MakeKind(KindSpec<ToyOptions>{
    "toy", "geometric decay (a test kind)", EnvUse::kNone, "A toy kind.", ExecuteToy, nullptr}));

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::path(RKHS_BINARY_DIR) / "test_tmp" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(ToyKind, OneRegistrationLineMakesARunnableKind) {
  ASSERT_TRUE(kRegistered);
  EXPECT_EQ(FindExperimentKind("toy").name, "toy");
  const toml::table config = ParseConfig(
      "[experiment]\nkind = \"toy\"\nname = \"toy_run\"\n[toy]\nrate = 0.25\n"
      "[sweep]\n\"toy.iterations\" = [2, 3]\n",
      "<toy>");
  const ExperimentDriver& driver = KindOfConfig(config).driver;
  const std::vector<RunSpec> runs = ExpandRuns(config, driver);
  ASSERT_EQ(runs.size(), 2u);
  SweepOptions options;
  options.results = FreshDir("toy_kind");
  options.progress = false;
  const SweepResult result = RunSweep(runs, driver, options);
  EXPECT_EQ(result.completed, 2);
  const fs::path run_dir = options.results / "toy_run" / runs[1].run_id;
  // x_k = 0.25^(k-1): exact in binary, so the text is exact.
  EXPECT_EQ(ReadFile(run_dir / "metrics.csv"), "iteration,x\n1,1\n2,0.25\n3,0.0625\n");
  const nlohmann::json summary = nlohmann::json::parse(ReadFile(run_dir / "summary.json"));
  EXPECT_EQ(summary.at("kind"), "toy");
  EXPECT_EQ(summary.at("status"), "complete");
  EXPECT_EQ(summary.at("final_x").get<double>(), 0.0625);
  // The resolved config holds every key at its value.
  const std::string resolved = ReadFile(run_dir / "config.toml");
  EXPECT_NE(resolved.find("rate = 0.25"), std::string::npos) << resolved;
  EXPECT_NE(resolved.find("start = 1"), std::string::npos) << resolved;
}

TEST(ToyKind, TheOneReaderAndDefaultsWriterCoverIt) {
  ASSERT_TRUE(kRegistered);
  const ExperimentKind& kind = FindExperimentKind("toy");
  auto error_of = [&](const std::string& text) {
    try {
      kind.driver.resolve(ParseConfig(text, "<toy>"));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string head = "[experiment]\nkind = \"toy\"\nname = \"t\"\n";
  EXPECT_NE(error_of(head + "[toy]\nrat = 0.5\n").find("toy.rat"), std::string::npos);
  EXPECT_NE(error_of(head + "[toy]\nrate = 2.0\n").find("toy.rate"), std::string::npos);
  EXPECT_NE(error_of(head + "[toy]\niterations = \"4\"\n").find("toy.iterations"),
            std::string::npos);
  EXPECT_NE(error_of("[experiment]\nkind = \"toy\"\n").find("[experiment] name"),
            std::string::npos);
  EXPECT_NE(error_of(head + "[env]\nname = \"cartpole\"\n").find("env.name"), std::string::npos);
  // --print-defaults: every field with its description, and the text reads back as a config.
  const std::string defaults = kind.default_config();
  EXPECT_NE(defaults.find("# x_{k+1} = rate x_k"), std::string::npos) << defaults;
  EXPECT_NO_THROW(kind.driver.resolve(ParseConfig(defaults, "<defaults>"))) << defaults;
}

}  // namespace toy_kind_test
}  // namespace rkhs::experiments
