// A deterministic fuzz corpus for the readers of untrusted bytes (fuzz/readers.hpp): valid seed
// inputs (generated transitions, tabular MDPs, every shipped config) and a few hundred mutations
// of each (bit flips, special bytes and tokens, deleted, duplicated and spliced ranges,
// truncation), all from one seed. Every input must be accepted or refused with rkhs::Error; any
// other exception fails the test and the input is saved under the build folder for replay with
// the libFuzzer target (-DRKHS_FUZZ=ON). Under -DRKHS_SANITIZE=address;undefined the same
// inputs also check memory and undefined behaviour.
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "readers.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::fuzz {
namespace fuzz_corpus_test {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> CsvSeeds() {
  testing::TempDir dir("fuzz");
  base::WriteTransitionsCsv(dir.File("a.csv"), rkhs::envs::MakeCartPoleLikeTransitions(12, 1));
  return {Slurp(dir.File("a.csv")),
          "\xEF\xBB\xBF# comment\ns0,s1,a,r,ns0,ns1,done,na,pi0,pi1,pi2\n"
          "0.5,-1,2,1.5,0.25,0,0,1,0.25,0.25,0.5\n\n1e-3,2,0,0,1,1,1,0,1,0,0\n",
          "done,ns0,r,a,s0\n0,1.5,2,1,1.0\n1,0.5,-1,0,0.25\n"};
}

std::vector<std::string> JsonSeeds() {
  return {tabular::TabularMdpToJson(tabular::KakadeTwoStateMdp()),
          tabular::TabularMdpToJson(tabular::Garnet(4, 2, 2, 7))};
}

std::vector<std::string> TomlSeeds() {
  std::vector<std::string> seeds;
  for (const auto& e : fs::directory_iterator(fs::path(RKHS_SOURCE_DIR) / "experiments/configs"))
    if (e.path().extension() == ".toml") seeds.push_back(Slurp(e.path()));
  std::sort(seeds.begin(), seeds.end());  // directory order is not deterministic
  return seeds;
}

// One mutation of `s` (which may be any of the seeds: splicing takes a range of `other`).
void Mutate(std::string& s, const std::string& other, std::mt19937_64& rng) {
  static const std::array<const char*, 24> kTokens = {"1e9",
                                                      "-1",
                                                      "nan",
                                                      "inf",
                                                      "1e308",
                                                      "99999999999999999999",
                                                      "\"\"",
                                                      "[",
                                                      "]",
                                                      "true",
                                                      "0x10",
                                                      "#",
                                                      "\xEF\xBB\xBF",
                                                      "\r\n",
                                                      "pi0",
                                                      "na",
                                                      "ns0",
                                                      "[sweep]\nseed = [1, 2]\n",
                                                      ",",
                                                      "=",
                                                      "{",
                                                      "}",
                                                      std::string(1, '\0').c_str(),
                                                      "\"x\" = [[]]"};
  static const std::string kBytes = std::string(",\n\"[]={}#.-+e0123456789 \t\r") + '\0' + "\xff";
  auto pos = [&](std::size_t n) {
    return n == 0 ? std::size_t{0}
                  : static_cast<std::size_t>(base::UniformInt(rng, static_cast<int>(n)));
  };
  switch (base::UniformInt(rng, 7)) {
    case 0:  // flip a bit
      if (!s.empty()) s[pos(s.size())] ^= static_cast<char>(1 << base::UniformInt(rng, 8));
      break;
    case 1:  // a special byte
      if (!s.empty()) s[pos(s.size())] = kBytes[pos(kBytes.size())];
      break;
    case 2: {  // delete a range
      const std::size_t at = pos(s.size());
      s.erase(at, pos(std::min<std::size_t>(s.size() - at, 64) + 1));
      break;
    }
    case 3: {  // duplicate a range
      const std::size_t at = pos(s.size());
      const std::string piece = s.substr(at, pos(std::min<std::size_t>(s.size() - at, 64) + 1));
      s.insert(pos(s.size() + 1), piece);
      break;
    }
    case 4:  // a token
      s.insert(pos(s.size() + 1), kTokens[pos(kTokens.size())]);
      break;
    case 5:  // truncate
      s.resize(pos(s.size() + 1));
      break;
    default: {  // splice in a range of another seed
      const std::size_t at = pos(other.size());
      s.insert(pos(s.size() + 1),
               other.substr(at, pos(std::min<std::size_t>(other.size() - at, 128) + 1)));
      break;
    }
  }
}

void RunCorpus(Reader reader, const char* name, const std::vector<std::string>& seeds, int count) {
  ASSERT_FALSE(seeds.empty());
  for (const std::string& seed : seeds)
    EXPECT_EQ(Feed(reader, seed), "") << name << " seed refused";
  std::mt19937_64 rng = base::MakeGenerator(2026, static_cast<std::uint64_t>(reader) + 1);
  int accepted = 0, refused = 0;
  for (int i = 0; i < count; ++i) {
    std::string input = seeds[static_cast<std::size_t>(i) % seeds.size()];
    const int mutations = 1 + base::UniformInt(rng, 4);
    for (int m = 0; m < mutations; ++m)
      Mutate(input,
             seeds[static_cast<std::size_t>(base::UniformInt(rng, static_cast<int>(seeds.size())))],
             rng);
    try {
      (Feed(reader, input).empty() ? accepted : refused) += 1;
    } catch (const std::exception& e) {
      const fs::path saved = fs::path(RKHS_BINARY_DIR) / ("fuzz_failure_" + std::string(name) +
                                                          "_" + std::to_string(i) + ".bin");
      std::ofstream(saved, std::ios::binary) << input;
      ADD_FAILURE() << name << " input " << i << ": " << typeid(e).name() << ": " << e.what()
                    << " (input saved to " << saved.string() << ")";
    }
  }
  // The corpus reaches both outcomes: not every mutation is refused at the first byte.
  EXPECT_GT(accepted, 0) << name;
  EXPECT_GT(refused, count / 4) << name;
}

// The hostile inputs of issue 33's battery, one per reader: each refused with one short
// rkhs::Error (values cut), none crashing, allocating without bound or taking long.
TEST(FuzzCorpus, HostileInputsOfIssue33AreRefusedInOneShortLine) {
  struct Case {
    Reader reader;
    std::string input, fragment;
  };
  const std::string big_sweep = [] {
    std::string a, b;
    for (int i = 0; i < 1000; ++i) {
      a += (i ? ", " : "") + std::to_string(i);
      b += (i ? ", " : "") + std::to_string(0.001 * (i + 1));
    }
    return "[experiment]\nname = \"big\"\n[env]\nname = \"cartpole\"\n[sweep]\nseed = [" + a +
           "]\n\"schedule.power\" = [" + b + "]\n";
  }();
  const std::vector<Case> cases = {
      {Reader::kJson, std::string(60000, '[') + std::string(60000, ']'), "nested deeper than 64"},
      {Reader::kJson, "{\"num_states\": \"" + std::string(1'000'000, 'x') + "\"}", "num_states"},
      {Reader::kJson, "{\"a\": " + std::string(100, '{'), "nested deeper than 64"},
      {Reader::kCsv, std::string(5 << 20, '0'), "line longer than 4 MiB"},
      {Reader::kCsv, "s0,a,r,ns0,done\n0,1.5,0,0,0\n", "not a non-negative integer action"},
      {Reader::kToml, "[experiment]\nname = \"a\\u0000b\"\n[env]\nname = \"cartpole\"\n",
       "must be one folder name"},
      {Reader::kToml, big_sweep, "--shard i/50 or more"},
  };
  for (const Case& c : cases) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::string why = Feed(c.reader, c.input);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    SCOPED_TRACE(c.fragment);
    EXPECT_NE(why.find(c.fragment), std::string::npos) << why.substr(0, 300);
    EXPECT_LT(why.size(), 400u) << why.substr(0, 400);
    EXPECT_LT(seconds, 10.0);
  }
}

TEST(FuzzCorpus, TransitionsCsv) { RunCorpus(Reader::kCsv, "csv", CsvSeeds(), 600); }
TEST(FuzzCorpus, TabularMdpJson) { RunCorpus(Reader::kJson, "json", JsonSeeds(), 600); }
TEST(FuzzCorpus, ExperimentConfigToml) { RunCorpus(Reader::kToml, "toml", TomlSeeds(), 600); }

}  // namespace fuzz_corpus_test
}  // namespace rkhs::fuzz
