// Every numeric option of every schema states its accepted values, and every integer option
// (seeds aside) has an upper bound: a typo such as substeps = 1000000000 is refused by the
// schema, naming the key, instead of running for days or ending in std::bad_alloc.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/policy/step_schedule.hpp"

namespace rkhs {
namespace option_bounds_test {

bool IsSeed(const std::string& key) {
  return key.size() >= 4 && key.compare(key.size() - 4, 4, "seed") == 0;
}

template <typename O>
int ExpectBounded(const base::OptionSchema<O>& schema, const std::string& name) {
  int integers = 0;
  for (const base::FieldInfo& f : schema.Fields()) {
    const bool numeric = f.kind == base::ValueKind::kInteger || f.kind == base::ValueKind::kReal ||
                         f.kind == base::ValueKind::kRealList;
    if (!numeric || IsSeed(f.key)) continue;
    EXPECT_FALSE(f.bounds.empty()) << name << ": " << f.key << " states no accepted values";
    if (f.kind != base::ValueKind::kInteger) continue;
    ++integers;
    // The largest value of the field's type (int64, else int).
    std::string huge = std::to_string(std::numeric_limits<std::int64_t>::max());
    O o{};
    try {
      schema.Set(o, f.key, huge);
    } catch (const Error&) {
      huge = std::to_string(std::numeric_limits<int>::max());
      schema.Set(o, f.key, huge);
    }
    std::string why;
    EXPECT_FALSE(schema.Validate(o, &why)) << name << ": " << f.key << " = " << huge << " accepted";
    EXPECT_EQ(why.rfind(f.key + " = " + huge + ": must be in [", 0), 0u) << name << ": " << why;
    // The default is within the bounds.
    EXPECT_TRUE(schema.Validate(O{}, &why)) << name << ": " << why;
  }
  return integers;
}

TEST(OptionBounds, EveryNumericFieldIsBounded) {
  int integers = 0;
  integers += ExpectBounded(kernels::KernelParams::Schema(), "kernel");
  integers += ExpectBounded(eval::FixedPointKrr::Options::Schema(), "krr");
  integers += ExpectBounded(policy::StepSchedule::Options::Schema(), "schedule");
  integers += ExpectBounded(policy::SampleSchedule::Options::Schema(), "samples");
  integers += ExpectBounded(policy::SoftmaxPolicy::Options::Schema(), "policy");
  integers += ExpectBounded(policy::RkhsPpo::Options::Schema(), "ppo");
  integers += ExpectBounded(envs::EnvOptions::Schema(), "env");
  EXPECT_GE(integers, 20);  // the test reaches the integer fields it is about
}

// The same end to end over the registries (no hand list: a new kind or environment is covered):
// every numeric field of every experiment kind states its accepted values, and every integer
// field (seeds aside) set to a huge value in its kind's defaults is refused by the config reader
// naming the key; every integer parameter of every environment likewise by EnvOptions::IsValid.
TEST(OptionBounds, EveryKindsAndEveryEnvironmentsIntegersAreBounded) {
  const std::string huge = std::to_string(std::numeric_limits<int>::max());
  int integers = 0;
  for (const experiments::ExperimentKind& kind : experiments::ExperimentKinds()) {
    const toml::table defaults = experiments::ParseConfig(kind.default_config(), kind.name);
    for (const base::FieldInfo& f : kind.fields()) {
      const bool numeric = f.kind == base::ValueKind::kInteger ||
                           f.kind == base::ValueKind::kReal || f.kind == base::ValueKind::kRealList;
      if (!numeric || IsSeed(f.key)) continue;
      EXPECT_FALSE(f.bounds.empty()) << kind.name << ": " << f.key << " states no accepted values";
      if (f.kind != base::ValueKind::kInteger) continue;
      ++integers;
      // The largest value of the field's type: int64, else int (which the reader then refuses
      // as out of its type's range before the rule is reached).
      std::string error = "accepted", value;
      for (const std::string& v :
           {std::to_string(std::numeric_limits<std::int64_t>::max()), huge}) {
        value = v;
        error = "accepted";
        try {
          experiments::ExpandRuns(defaults, kind.driver, {f.key + "=" + v});
        } catch (const Error& e) {
          error = e.what();
        }
        if (error.find(": must be in [") != std::string::npos) break;
      }
      EXPECT_NE(error.find("'" + f.key + "' = " + value + ": must be in ["), std::string::npos)
          << kind.name << ": " << f.key << ": " << error;
    }
  }
  for (const envs::EnvironmentEntry& entry : envs::Environments()) {
    for (const envs::EnvBackend& backend : entry.backends)
      for (const base::FieldInfo& f : envs::EnvironmentParameters(entry.name, backend.name)) {
        if (f.kind != base::ValueKind::kInteger || IsSeed(f.key) || f.key == "max_episode_steps")
          continue;
        ++integers;
        envs::EnvOptions o;
        o.backend = backend.name;
        o.Set(f.key, huge);
        std::string why;
        EXPECT_FALSE(o.IsValid(entry.name, &why)) << entry.name << ": " << f.key << " accepted";
        EXPECT_NE(why.find(f.key + " = " + huge + ": must be in ["), std::string::npos)
            << entry.name << ": " << why;
      }
  }
  EXPECT_GE(integers, 60);  // every kind's integers and the environments'
}

TEST(OptionBounds, BoundsAreStatedInTheRuleText) {
  EXPECT_EQ(base::InRange(1, 10).text, "[1, 10]");
  EXPECT_EQ(base::InOpen(0.0, 1.0).text, "(0, 1)");
  EXPECT_EQ(base::FiniteAtLeast(0.0).text, "finite, >= 0");
  EXPECT_EQ(base::InRange(1, 10)(11), "must be in [1, 10]");
  EXPECT_EQ(base::InOpen(0.0, 1.0)(1.0), "must be in (0, 1)");
  EXPECT_EQ(base::InOpen(0.0, 1.0)(0.5), "");
}

}  // namespace option_bounds_test
}  // namespace rkhs
