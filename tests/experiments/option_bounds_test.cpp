// Every numeric option of every schema states its accepted values, and every integer option
// (seeds aside) has an upper bound: a typo such as substeps = 1000000000 is refused by the
// schema, naming the key, instead of running for days or ending in std::bad_alloc.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/policy/step_schedule.hpp"

namespace rkhs {
namespace {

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
  integers += ExpectBounded(envs::CartPoleParams::Schema(), "cartpole");
  integers += ExpectBounded(envs::AcrobotParams::Schema(), "acrobot");
  integers +=
      ExpectBounded(envs::EulerDynamics<envs::CartPoleTask>::Options::Schema(), "cartpole euler");
  integers +=
      ExpectBounded(envs::Box2dDynamics<envs::CartPoleTask>::Options::Schema(), "cartpole box2d");
  integers += ExpectBounded(envs::Rk4Dynamics<envs::AcrobotTask>::Options::Schema(), "acrobot rk4");
  EXPECT_GE(integers, 25);  // the test reaches the integer fields it is about
}

TEST(OptionBounds, BoundsAreStatedInTheRuleText) {
  EXPECT_EQ(base::InRange(1, 10).text, "[1, 10]");
  EXPECT_EQ(base::InOpen(0.0, 1.0).text, "(0, 1)");
  EXPECT_EQ(base::FiniteAtLeast(0.0).text, "finite, >= 0");
  EXPECT_EQ(base::InRange(1, 10)(11), "must be in [1, 10]");
  EXPECT_EQ(base::InOpen(0.0, 1.0)(1.0), "must be in (0, 1)");
  EXPECT_EQ(base::InOpen(0.0, 1.0)(0.5), "");
}

}  // namespace
}  // namespace rkhs
