// The options schema and enum name tables (rkhs/base/options.hpp, rkhs/base/enum_names.hpp).
#include "rkhs/base/options.hpp"

#include <gtest/gtest.h>

#include "testing/errors.hpp"

#include <cmath>

namespace rkhs::base {
namespace options_test {

enum class Color { kRed, kDarkBlue };
constexpr auto EnumNamesOf(Color) {
  return EnumTable<Color, 2>{"color", {{{Color::kRed, "red"}, {Color::kDarkBlue, "dark-blue"}}}};
}

struct Inner {
  double tolerance = 1e-10;
  int max_iterations = 0;
  static const OptionSchema<Inner>& Schema() {
    static const auto schema =
        OptionSchema<Inner>()
            .Add("tolerance", &Inner::tolerance, "relative residual to stop at", FiniteAbove(0.0))
            .Add("max_iterations", &Inner::max_iterations, "0 = automatic", AtLeast(0))
            .Check([](const Inner& o) {
              return o.max_iterations > 1000 && o.tolerance < 1e-12
                         ? "max_iterations = " + std::to_string(o.max_iterations) +
                               ": more than 1000 with tolerance < 1e-12"
                         : std::string();
            });
    return schema;
  }
};

struct Outer {
  bool flag = true;
  std::uint64_t seed = 7;
  Color color = Color::kDarkBlue;
  std::string name = "x";
  std::vector<double> weights{0.25, 0.75};
  Inner inner{.tolerance = 1e-6};  // the outer default differs from Inner's own
  double low = 0.0, high = 1.0;
  static const OptionSchema<Outer>& Schema() {
    static const auto schema =
        OptionSchema<Outer>()
            .Add("flag", &Outer::flag, "a switch")
            .Add("seed", &Outer::seed, "seed of every stream")
            .Add("color", &Outer::color, "a choice")
            .Add("name", &Outer::name, "a text")
            .Add("weights", &Outer::weights, "a list")
            .Nest("solver", &Outer::inner, Inner::Schema())
            .Add("low", &Outer::low, "lower end", Finite())
            .Add("high", &Outer::high, "upper end", Finite())
            .Check([](const Outer& o) {
              return o.low < o.high ? std::string() : "low, high: need low < high";
            });
    return schema;
  }
};

using testing::ErrorOf;

TEST(EnumNames, ParseAndNameAreInverse) {
  EXPECT_EQ(EnumName(Color::kDarkBlue), "dark-blue");
  EXPECT_EQ(ParseEnum<Color>("red", "color"), Color::kRed);
  EXPECT_EQ(EnumNameList<Color>(), (std::vector<std::string>{"red", "dark-blue"}));
  EXPECT_EQ(ErrorOf([] { ParseEnum<Color>("green", "paint.color"); }),
            "paint.color = 'green': unknown color (expected red or dark-blue)");
}

TEST(OptionSchema, DefaultsComeFromTheStructAndRoundTripThroughText) {
  const auto& schema = Outer::Schema();
  const auto fields = schema.Fields();
  ASSERT_EQ(fields.size(), 9u);
  EXPECT_EQ(fields[2].kind, ValueKind::kChoice);
  EXPECT_EQ(fields[2].choices, (std::vector<std::string>{"red", "dark-blue"}));
  EXPECT_EQ(fields[5].key, "solver.tolerance");
  EXPECT_EQ(fields[5].default_text, "9.9999999999999995e-07");  // the outer default, 1e-6
  Outer o;
  o.inner.tolerance = 0.1 + 0.2;  // not exactly representable in fewer than 17 digits
  o.weights = {1.0 / 3.0, -2.5};
  o.color = Color::kRed;
  Outer back;
  for (const auto& [k, v] : schema.Values(o)) schema.Set(back, k, v);
  EXPECT_EQ(back.inner.tolerance, o.inner.tolerance);
  EXPECT_EQ(back.weights, o.weights);
  EXPECT_EQ(back.color, Color::kRed);
  schema.Set(back, "weights", "[1, 2,3]");
  EXPECT_EQ(back.weights, (std::vector<double>{1, 2, 3}));
  schema.Set(back, "solver.tolerance", "nan");
  EXPECT_TRUE(std::isnan(back.inner.tolerance));
}

struct WithEigen {
  Eigen::VectorXd scales;
  static const OptionSchema<WithEigen>& Schema() {
    static const auto schema =
        OptionSchema<WithEigen>().Add("scales", &WithEigen::scales, "per-dimension scales");
    return schema;
  }
};

TEST(OptionSchema, EigenVectorsHaveTheTextFormOfAListOfReals) {
  const auto& schema = WithEigen::Schema();
  EXPECT_EQ(schema.Fields()[0].kind, ValueKind::kRealList);
  EXPECT_EQ(schema.Fields()[0].default_text, "[]");
  WithEigen o;
  schema.Set(o, "scales", "0.5, 2,1e-3");
  ASSERT_EQ(o.scales.size(), 3);
  EXPECT_TRUE(o.scales == Eigen::Vector3d(0.5, 2.0, 1e-3));
  o.scales[0] = 0.1 + 0.2;
  WithEigen back;
  schema.Set(back, "scales", schema.Get(o, "scales"));
  EXPECT_TRUE(back.scales == o.scales);
  schema.Set(back, "scales", "[]");
  EXPECT_EQ(back.scales.size(), 0);
  EXPECT_EQ(ErrorOf([&] { schema.Set(back, "scales", "[1, x]"); }), "scales = 'x': not a number");
}

TEST(OptionSchema, BadValuesAndUnknownKeysNameTheKey) {
  const auto& schema = Outer::Schema();
  Outer o;
  EXPECT_EQ(ErrorOf([&] { schema.Set(o, "seed", "-1"); }), "seed = '-1': not an integer in range");
  EXPECT_EQ(ErrorOf([&] { schema.Set(o, "flag", "yes"); }), "flag = 'yes': expected true or false");
  EXPECT_EQ(ErrorOf([&] { schema.Set(o, "solver.max_iterations", "1.5"); }),
            "solver.max_iterations = '1.5': not an integer in range");
  EXPECT_NE(ErrorOf([&] { schema.Set(o, "colour", "red"); }).find("unknown option 'colour'"),
            std::string::npos);
}

TEST(OptionSchema, ValidateReportsTheFirstBrokenRuleWithTheFullKey) {
  const auto& schema = Outer::Schema();
  Outer o;
  std::string why;
  EXPECT_TRUE(schema.Validate(o, &why)) << why;
  o.inner.tolerance = -1;
  EXPECT_FALSE(schema.Validate(o, &why));
  EXPECT_EQ(why, "solver.tolerance = -1: must be > 0");
  o.inner.tolerance = std::nan("");
  EXPECT_FALSE(schema.Validate(o, &why));
  EXPECT_EQ(why, "solver.tolerance = nan: must be finite");
  o = Outer{};
  o.inner.max_iterations = 5000;
  o.inner.tolerance = 1e-13;  // the nested cross-field rule, its message prefixed
  EXPECT_FALSE(schema.Validate(o, &why));
  EXPECT_EQ(why, "solver.max_iterations = 5000: more than 1000 with tolerance < 1e-12");
  o = Outer{};
  o.low = 2;
  EXPECT_FALSE(schema.Validate(o, &why));
  EXPECT_EQ(why, "low, high: need low < high");
}

}  // namespace options_test
}  // namespace rkhs::base
