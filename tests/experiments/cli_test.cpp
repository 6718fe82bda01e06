// The rkhs program's usage errors: one format ("rkhs: error: ...") and exit code 2 for every
// usage error, whether CLI11 or the toolkit finds it; help and version still exit 0.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "testing/temp_dir.hpp"

namespace {

struct Result {
  int code = -1;
  std::string output;  // stdout and stderr
};

Result RunRkhs(const std::string& args) {
  const std::string cmd = std::string(RKHS_BINARY_DIR) + "/rkhs " + args + " 2>&1";
  Result r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), pipe) != nullptr) r.output += buf.data();
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(Cli, UsageErrorsHaveOneFormatAndExitCodeTwo) {
  const Result unknown = RunRkhs("bogus");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_EQ(unknown.output.rfind("rkhs: error: unknown subcommand 'bogus' (known: ", 0), 0u)
      << unknown.output;
  for (const char* args : {"", "fit-q", "fit-q --data", "run --threads x",
                           "env trace --env cartpole --state=1 --actions 0"}) {
    const Result r = RunRkhs(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(r.output.rfind("rkhs: error: ", 0), 0u) << args << ": " << r.output;
  }
  EXPECT_EQ(RunRkhs("--help").code, 0);
  EXPECT_EQ(RunRkhs("fit-q --help").code, 0);
  const Result version = RunRkhs("--version");
  EXPECT_EQ(version.code, 0);
  EXPECT_FALSE(version.output.empty());
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// fit-q's --output never replaces its input, a directory or a link, says so in one line before
// solving, and leaves nothing behind.
TEST(Cli, FitQOutputRefusesItsInputADirectoryAndALink) {
  rkhs::testing::TempDir dir("cli");
  const std::string data = dir.File("d.csv");
  ASSERT_EQ(RunRkhs("demo-eval --n 60 --write-data " + data).code, 0);
  const std::string before = Slurp(data);
  for (const std::string& out : {data, dir.path().string() + "/./d.csv"}) {
    const Result r = RunRkhs("fit-q --data " + data + " --output " + out);
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_EQ(r.output, "rkhs: error: --output '" + out +
                            "' is the --data file; refusing to overwrite the input\n");
  }
  EXPECT_EQ(Slurp(data), before);
  std::filesystem::create_directory(dir.path() / "sub");
  const Result d = RunRkhs("fit-q --data " + data + " --output " + dir.File("sub"));
  EXPECT_EQ(d.code, 2);
  EXPECT_EQ(d.output,
            "rkhs: error: --output '" + dir.File("sub") + "' is a directory; give a file name\n");
  std::filesystem::create_symlink("d.csv", dir.path() / "link.json");
  const Result l = RunRkhs("fit-q --data " + data + " --output " + dir.File("link.json"));
  EXPECT_EQ(l.code, 2);
  EXPECT_TRUE(std::filesystem::is_symlink(dir.path() / "link.json"));
  EXPECT_EQ(Slurp(data), before);
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++entries;
  EXPECT_EQ(entries, 3);  // d.csv, sub, link.json: no temporary left
}

// The output JSON carries every option that determines the fit, in its JSON type; fitting again
// with exactly those options as flags gives the same coefficients.
TEST(Cli, FitQOutputRecordsEveryOptionAndReproduces) {
  rkhs::testing::TempDir dir("cli");
  const std::string data = dir.File("d.csv");
  ASSERT_EQ(RunRkhs("demo-eval --n 80 --write-data " + data).code, 0);
  ASSERT_EQ(RunRkhs("fit-q --data " + data +
                    " --kernel matern32 --bandwidth 0.7 --standardize "
                    "--next-action sampled --solver gmres --tol 1e-12 --output " +
                    dir.File("a.json"))
                .code,
            0);
  const auto a = nlohmann::json::parse(Slurp(dir.File("a.json")));
  const auto& kernel = a.at("options").at("kernel");
  const auto& krr = a.at("options").at("krr");
  EXPECT_EQ(kernel.at("type"), "matern32");
  EXPECT_EQ(kernel.at("bandwidth"), 0.7);
  EXPECT_EQ(krr.at("standardize"), true);
  EXPECT_EQ(krr.at("next_action"), "sampled");
  EXPECT_EQ(krr.at("solver"), "gmres");
  EXPECT_EQ(krr.at("tolerance"), 1e-12);
  EXPECT_EQ(krr.at("lambda"), a.at("lambda"));
  // Every option back as a flag --key (kernel keys as --kernel-key).
  std::string flags;
  auto add = [&](const std::string& prefix, const nlohmann::json& options) {
    for (const auto& [key, value] : options.items()) {
      std::string flag = prefix + key;
      for (char& c : flag) c = c == '_' ? '-' : c;
      std::string text;  // empty: the flag is left out
      if (value.is_array()) {
        for (const auto& x : value) text.append(text.empty() ? "" : ",").append(x.dump());
      } else if (value.is_string()) {
        text = value.get<std::string>();
      } else if (!value.is_boolean()) {
        text = value.dump();
      }
      if (value.is_boolean() ? !value.get<bool>() : text.empty()) continue;
      flags.append(" --").append(flag);
      if (!value.is_boolean()) flags.append(" ").append(text);
    }
  };
  add("kernel-", kernel);
  add("", krr);
  ASSERT_EQ(RunRkhs("fit-q --data " + data + flags + " --output " + dir.File("b.json")).code, 0)
      << flags;
  const auto b = nlohmann::json::parse(Slurp(dir.File("b.json")));
  EXPECT_EQ(b.at("options"), a.at("options"));
  EXPECT_EQ(b.at("beta"), a.at("beta"));
}

}  // namespace
