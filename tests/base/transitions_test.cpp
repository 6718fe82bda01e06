// rkhs::base::Transitions: validation and the CSV format (round trip, malformed lines with line
// numbers).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/transitions.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs {
namespace transitions_test {

class TransitionsCsv : public ::testing::Test {
 protected:
  std::string Write(const std::string& text) {
    const std::string path = (dir_ / "data.csv").string();
    std::ofstream(path) << text;
    return path;
  }
  // The message of the rkhs::Error thrown by reading `text`, or "" if none.
  std::string ErrorOf(const std::string& text) {
    try {
      rkhs::base::ReadTransitionsCsv(Write(text));
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  }
  testing::TempDir tmp_{"transitions"};
  const std::filesystem::path& dir_ = tmp_.path();
};

rkhs::base::Transitions Example() {
  rkhs::base::Transitions t;
  t.states.resize(3, 2);
  t.states << 0.1, -0.2, 1.0 / 3.0, 2.5, -1e-300, 7.0;
  t.actions = (Eigen::VectorXi(3) << 0, 1, 1).finished();
  t.rewards = (Eigen::VectorXd(3) << 1.0, 0.5, -2.0).finished();
  t.next_states = t.states.array() + 0.125;
  t.done = (Eigen::VectorXd(3) << 0, 0, 1).finished();
  t.next_actions = (Eigen::VectorXi(3) << 1, 0, 1).finished();
  t.next_action_probs.resize(3, 2);
  t.next_action_probs << 0.25, 0.75, 1.0, 0.0, 0.5, 0.5;
  t.num_actions = 2;
  return t;
}

TEST_F(TransitionsCsv, RoundTripIsExact) {
  const rkhs::base::Transitions t = Example();
  const std::string path = (dir_ / "rt.csv").string();
  rkhs::base::WriteTransitionsCsv(path, t);
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  const rkhs::base::Transitions u = rkhs::base::ReadTransitionsCsv(path);
  EXPECT_EQ(u.states, t.states);  // 17 significant digits round-trip doubles exactly
  EXPECT_EQ(u.next_states, t.next_states);
  EXPECT_EQ(u.actions, t.actions);
  EXPECT_EQ(u.rewards, t.rewards);
  EXPECT_EQ(u.done, t.done);
  EXPECT_EQ(u.next_actions, t.next_actions);
  EXPECT_EQ(u.next_action_probs, t.next_action_probs);
  EXPECT_EQ(u.num_actions, 2);
}

TEST_F(TransitionsCsv, ColumnsInAnyOrderCommentsAndBlankLines) {
  const rkhs::base::Transitions t = rkhs::base::ReadTransitionsCsv(
      Write("# a comment\n\ndone,ns0,r,a,s0\n0,1.5,2,1,1.0\n\n# another\n1,0.5,-1,0,0.25\n"));
  ASSERT_EQ(t.size(), 2);
  EXPECT_EQ(t.dim(), 1);
  EXPECT_EQ(t.states(1, 0), 0.25);
  EXPECT_EQ(t.next_states(0, 0), 1.5);
  EXPECT_EQ(t.rewards[1], -1.0);
  EXPECT_EQ(t.actions[0], 1);
  EXPECT_EQ(t.done[1], 1.0);
  EXPECT_EQ(t.num_actions, 2);  // 1 + largest action, no pi columns
  EXPECT_FALSE(t.has_next_actions());
}

TEST_F(TransitionsCsv, MalformedLinesAreReportedWithTheirLineNumber) {
  const std::string header = "s0,a,r,ns0,done\n";
  EXPECT_NE(ErrorOf(header + "0,0,1,0,0\n0,0,1,0\n").find(":3:"), std::string::npos);
  EXPECT_NE(ErrorOf(header + "0,0,1,0,0\n# c\n0,0,x,0,0\n").find(":4: column 'r': 'x'"),
            std::string::npos);
  EXPECT_NE(ErrorOf(header + "nan,0,1,0,0\n").find(":2:"), std::string::npos);
  EXPECT_NE(ErrorOf(header + "0,inf,1,0,0\n").find(":2:"), std::string::npos);
  EXPECT_NE(ErrorOf(header + "0,-1,1,0,0\n").find(":2: column 'a'"), std::string::npos);
  EXPECT_NE(ErrorOf(header + "0,1.5,1,0,0\n").find("non-negative integer"), std::string::npos);
  EXPECT_NE(ErrorOf(header + "0,0,1,0,2\n").find("column 'done'"), std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,pi0,pi1\n0,0,1,0,0,0.5,0.5\n0,0,1,0,0,0.5,0.6\n")
                .find(":3: probabilities"),
            std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,pi0,pi1\n0,0,1,0,0,-0.5,1.5\n").find("negative"),
            std::string::npos);
}

TEST_F(TransitionsCsv, HeaderProblemsNameTheColumn) {
  EXPECT_NE(ErrorOf("s0,a,r,done\n0,0,1,0\n").find("next-state"), std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,ns0,done\n0,0,1,0\n").find("missing column 'r'"), std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,bogus\n0,0,1,0,0,3\n").find("unknown column 'bogus'"),
            std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done\n").find("no transitions"), std::string::npos);
  // An index beyond unsigned long (found by the libFuzzer target: std::out_of_range escaped).
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,pi0,pi11111111111111111111111\n0,0,1,0,0,1,0\n")
                .find("unknown column 'pi11111111111111111111111'"),
            std::string::npos);
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,pi0\n0,1,1,0,0,1\n").find("action 1"), std::string::npos);
  EXPECT_THROW(rkhs::base::ReadTransitionsCsv((dir_ / "missing.csv").string()), Error);
}

// Actions are bounded by the pi columns the file declares, else by kMaxActions, and the line of
// the offending action is named (before: action 1e9 without pi columns was accepted as
// num_actions = 1e9 + 1, and the fit ended in std::bad_alloc).
TEST_F(TransitionsCsv, ActionsAreBoundedAndTheLineIsNamed) {
  const std::string header = "s0,a,r,ns0,done\n";
  const std::string huge = ErrorOf(header + "0,0,1,0,0\n0,1e9,1,0,0\n");
  EXPECT_NE(huge.find(":3: column 'a': action 1e9 is out of range: without pi columns actions "
                      "must be below kMaxActions = 65536"),
            std::string::npos)
      << huge;
  EXPECT_NE(ErrorOf("s0,a,r,ns0,done,na\n0,0,1,0,0,70000\n").find(":2: column 'na': action 70000"),
            std::string::npos);
  const std::string declared =
      ErrorOf("s0,a,r,ns0,done,pi0,pi1\n0,1,1,0,0,0.5,0.5\n0,2,1,0,0,1,0\n");
  EXPECT_NE(declared.find(":3: column 'a': action 2 is out of range: the file has 2 probability "
                          "columns pi0..pi1"),
            std::string::npos)
      << declared;
  EXPECT_EQ(rkhs::base::ReadTransitionsCsv(Write(header + "0,65535,1,0,0\n")).num_actions, 65536);
}

// A 2 MB cell is not echoed whole: values in messages are cut to about 40 characters.
TEST_F(TransitionsCsv, LongValuesAreCutInMessages) {
  const std::string cell(2'000'000, '7');
  const std::pair<std::string, std::size_t> cases[] = {
      {"s0,a,r,ns0,done\n0,0,x" + cell + ",0,0\n", cell.size() + 1},  // a cell
      {"s0,a,r,ns0,done," + cell + "\n0,0,1,0,0,1\n", cell.size()},   // a column name
  };
  for (const auto& [text, length] : cases) {
    const std::string e = ErrorOf(text);
    EXPECT_FALSE(e.empty());
    // The file name, the column, a 40-character excerpt and the explanation.
    EXPECT_LT(e.size(), (dir_ / "data.csv").string().size() + 150) << e.substr(0, 300);
    EXPECT_NE(e.find("... (" + std::to_string(length) + " chars)"), std::string::npos)
        << e.substr(0, 300);
  }
  EXPECT_EQ(rkhs::base::Excerpt("short"), "short");
  EXPECT_EQ(rkhs::base::Excerpt(std::string(41, 'a')), std::string(32, 'a') + "... (41 chars)");
  EXPECT_EQ(rkhs::base::Excerpt("two\nlines"), "two?lines");
  EXPECT_EQ(rkhs::base::FieldValue("x", std::string(100, 'b')),
            "x = " + std::string(32, 'b') + "... (100 chars)");
}

// A UTF-8 byte-order mark (as written by spreadsheet programs) is skipped, not read as part of
// the first column's name (before: "missing state columns").
TEST_F(TransitionsCsv, AByteOrderMarkIsSkipped) {
  const rkhs::base::Transitions t =
      rkhs::base::ReadTransitionsCsv(Write("\xEF\xBB\xBFs0,a,r,ns0,done\n0.5,1,2,0.25,0\n"));
  EXPECT_EQ(t.size(), 1);
  EXPECT_EQ(t.states(0, 0), 0.5);
  EXPECT_EQ(t.num_actions, 2);
}

TEST(Transitions, ValidateNamesTheFieldAndIndex) {
  rkhs::base::Transitions t = Example();
  EXPECT_NO_THROW(t.Validate());
  t.rewards[2] = std::numeric_limits<double>::quiet_NaN();
  try {
    t.Validate();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rewards[2]"), std::string::npos) << e.what();
  }
  t = Example();
  t.actions[1] = 2;
  EXPECT_THROW(t.Validate(), Error);
  t = Example();
  t.next_states.resize(3, 3);
  t.next_states.setZero();
  EXPECT_THROW(t.Validate(), Error);
  t = Example();
  t.next_action_probs(0, 0) = 0.3;
  EXPECT_THROW(t.Validate(), Error);
  EXPECT_THROW(rkhs::base::Transitions{}.Validate(), Error);  // empty
}

}  // namespace transitions_test
}  // namespace rkhs
