// Hardening: config checks that must happen before any run starts, and configs
// that must agree with `--print-defaults`. Each test fails on the code before the fix.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace hardening_config_test {

std::string ResolveError(const std::string& kind, const std::string& text) {
  try {
    FindExperimentKind(kind).driver.resolve(toml::parse(text));
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Sweeps `config` into `results` and returns the error it was refused with ("" if none).
std::string SweepError(const std::string& config, const std::filesystem::path& results) {
  SweepOptions options;
  options.results = results;
  options.progress = false;
  try {
    RunConfigFile(config, {}, options, true);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Item 14: a NUL (which cut the folder name the system saw: "a\0b" made results/a), another
// control character, or a name longer than a folder name may be is refused by the name check.
TEST(HardeningConfig, ExperimentNamesWithNulOrControlCharactersAreRefused) {
  for (const std::string& name :
       std::vector<std::string>{"a\\u0000b", "a\\nb", "tab\\there", std::string(300, 'n')}) {
    const std::string why =
        ResolveError("ppo", "[experiment]\nname = \"" + name + "\"\n[env]\nname = \"cartpole\"\n");
    EXPECT_NE(why.find("config key 'experiment.name'"), std::string::npos) << name << ": " << why;
    EXPECT_NE(why.find("must be one folder name"), std::string::npos) << name << ": " << why;
    EXPECT_LT(why.size(), 220u) << why;
  }
  EXPECT_EQ(ResolveError("ppo", "[experiment]\nname = \"it's fine\"\n"), "");
}

// Item 17: a kind that requires an environment and gets no [env] name runs the default that
// `--print-defaults` shows (it said "missing [env] name").
TEST(HardeningConfig, AMissingEnvNameIsTheDefaultThePrintedDefaultsShow) {
  for (const char* kind : {"ppo", "ppo-clip", "irl-continuous"}) {
    const ExperimentKind& k = FindExperimentKind(kind);
    EXPECT_NE(k.default_config().find("name = 'cartpole'"), std::string::npos) << kind;
    const toml::table resolved = k.driver.resolve(
        toml::parse("[experiment]\nname = \"x\"\n[env]\nbackend = \"analytic\"\n"));
    EXPECT_EQ(resolved["env"]["name"].value_or(std::string()), "cartpole") << kind;
    const toml::table bare = k.driver.resolve(toml::parse("[experiment]\nname = \"x\"\n"));
    EXPECT_EQ(bare["env"]["name"].value_or(std::string()), "cartpole") << kind;
  }
}

// Item 15: a check that needs the file system (a missing demos.path, a missing iTRPO offline
// data set) refuses the sweep before any run starts; it left one failed run folder per run.
TEST(HardeningConfig, AMissingInputFileIsRefusedBeforeAnyRunStarts) {
  testing::TempDir dir("hardening_config");
  struct Case {
    const char *kind, *section, *field, *key;
  };
  for (const Case& c : {Case{"irl-continuous", "demos", "path", "demos.path"},
                        Case{"itrpo", "itrpo", "offline_dataset", "itrpo.offline_dataset"}}) {
    const std::string config = dir.File(std::string(c.kind) + ".toml");
    std::ofstream(config) << "[experiment]\nkind = \"" << c.kind << "\"\nname = \"ic\"\n["
                          << c.section << "]\n" << c.field << " = \"" << dir.File("none.csv")
                          << "\"\n[sweep]\nseed = [0, 1]\n";
    const std::filesystem::path results = dir.path() / "results";
    const std::string why = SweepError(config, results);
    EXPECT_NE(why.find("config key '" + std::string(c.key) + "' = '" + dir.File("none.csv") +
                       "': no such file"),
              std::string::npos)
        << why;
    int entries = 0;
    if (std::filesystem::exists(results / "ic"))
      for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(results / "ic"))
        ++entries;
    EXPECT_EQ(entries, 0) << c.kind << ": a run folder was left";
  }
}

// Item 15: a Garnet whose branching exceeds its states (50 > 5) is refused by the sweep before
// any run starts, naming the key and the bound (it failed only inside each run).
TEST(HardeningConfig, AGarnetWithMoreBranchesThanStatesIsRefusedBeforeAnyRunStarts) {
  testing::TempDir dir("hardening_config");
  const std::string config = dir.File("garnet.toml");
  std::ofstream(config) << "[experiment]\nkind = \"improvement-bounds\"\nname = \"g\"\n[mdp]\n"
                           "states = 5\nactions = 2\nbranching = 50\n[sweep]\nseed = [0, 1]\n";
  const std::filesystem::path results = dir.path() / "results";
  const std::string why = SweepError(config, results);
  EXPECT_NE(why.find("config key 'mdp.branching' = 50: must be <= states = 5"), std::string::npos)
      << why;
  EXPECT_FALSE(std::filesystem::exists(results / "g")) << "a results folder was made";
}

}  // namespace hardening_config_test
}  // namespace rkhs::experiments
