// Issue 33 ("Hardening"): config checks that must happen before any run starts, and configs
// that must agree with `--print-defaults`. Each test fails on the code before the fix.
#include <gtest/gtest.h>

#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/experiments/experiment_kind.hpp"

namespace rkhs::experiments {
namespace {

std::string ResolveError(const std::string& kind, const std::string& text) {
  try {
    FindExperimentKind(kind).driver.resolve(toml::parse(text));
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Item 14: a NUL (which cut the folder name the system saw: "a\0b" made results/a), another
// control character, or a name longer than a folder name may be is refused by the name check.
TEST(HardeningConfig, ExperimentNamesWithNulOrControlCharactersAreRefused) {
  for (const std::string name : {"a\\u0000b", "a\\nb", "tab\\there", std::string(300, 'n')}) {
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
  for (const char* kind : {"ppo", "ppo-clip"}) {
    const ExperimentKind& k = FindExperimentKind(kind);
    EXPECT_NE(k.default_config().find("name = 'cartpole'"), std::string::npos) << kind;
    const toml::table resolved =
        k.driver.resolve(toml::parse("[experiment]\nname = \"x\"\n[env]\nbackend = \"analytic\"\n"));
    EXPECT_EQ(resolved["env"]["name"].value_or(std::string()), "cartpole") << kind;
    const toml::table bare = k.driver.resolve(toml::parse("[experiment]\nname = \"x\"\n"));
    EXPECT_EQ(bare["env"]["name"].value_or(std::string()), "cartpole") << kind;
  }
}

}  // namespace
}  // namespace rkhs::experiments
