// The registry of experiment kinds: configs name their kind, "ppo" is the default, unknown kinds
// are refused naming the known ones, and every kind's --print-defaults text resolves as a config.
#include "rkhs/experiments/experiment_kind.hpp"

#include <gtest/gtest.h>

#include "testing/errors.hpp"

#include "rkhs/base/error.hpp"

namespace rkhs::experiments {
namespace {

using testing::ErrorOf;

TEST(ExperimentKind, AConfigWithoutAKindIsPpo) {
  const toml::table config =
      toml::parse("[experiment]\nname = \"x\"\n[env]\nname = \"cartpole\"\n");
  EXPECT_EQ(KindOfConfig(config).name, "ppo");
  EXPECT_EQ(kDefaultExperimentKind, "ppo");
  // The resolved config records the kind, so a resolved config names it explicitly.
  const toml::table resolved = KindOfConfig(config).driver.resolve(config);
  ASSERT_NE(resolved.at_path("experiment.kind").as_string(), nullptr);
  EXPECT_EQ(resolved.at_path("experiment.kind").as_string()->get(), "ppo");
  EXPECT_EQ(KindOfConfig(resolved).name, "ppo");
}

TEST(ExperimentKind, UnknownAndMalformedKindsAreRefusedNamingTheKey) {
  EXPECT_EQ(ErrorOf([] { FindExperimentKind("irl-magic"); }),
            "experiment.kind = 'irl-magic': unknown experiment kind (known: ppo)");
  EXPECT_EQ(ErrorOf([] { KindOfConfig(toml::parse("[experiment]\nkind = 3\n")); }),
            "config key 'experiment.kind': expected a string");
  // The ppo driver refuses a config of another kind handed to it directly.
  const toml::table other =
      toml::parse("[experiment]\nkind = \"reps\"\nname = \"x\"\n[env]\nname = \"cartpole\"\n");
  EXPECT_NE(
      ErrorOf([&] { FindExperimentKind("ppo").driver.resolve(other); }).find("experiment.kind"),
      std::string::npos);
}

TEST(ExperimentKind, EveryKindsDefaultsResolveAsAConfig) {
  ASSERT_FALSE(ExperimentKinds().empty());
  for (const ExperimentKind& kind : ExperimentKinds()) {
    SCOPED_TRACE(kind.name);
    EXPECT_FALSE(kind.description.empty());
    ASSERT_TRUE(kind.default_config);
    const toml::table defaults = toml::parse(kind.default_config());
    EXPECT_EQ(KindOfConfig(defaults).name, kind.name);
    EXPECT_NO_THROW(kind.driver.resolve(defaults));
  }
}

}  // namespace
}  // namespace rkhs::experiments
