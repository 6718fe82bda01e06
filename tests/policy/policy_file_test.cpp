// Policy files of the softmax policy (rkhs/rl/policy_file.hpp, kind "rkhs-softmax"): a policy
// trained in each representation, saved and loaded, gives bit-identical logits and greedy
// actions, the same Monte-Carlo evaluation, and trains on identically; corrupt files (truncated,
// padded, wrong magic / version / kind, sizes that disagree or are absurd) are refused with one
// line before any array is allocated.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::policy {
namespace policy_file_test {

RkhsPpo::Options TinyOptions(Representation rep) {
  RkhsPpo::Options o;
  o.max_iterations = 3;
  o.samples.initial = 80;
  o.kernel.bandwidth = 0.7;
  o.standardize =
      rep == Representation::kLandmark ? Standardization::kFirstBatch : Standardization::kPerBatch;
  o.eval_every = 0;
  o.policy.representation = rep;
  o.dictionary_size = 40;
  o.seed = 5;
  return o;
}

SoftmaxPolicy Trained(Representation rep) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo ppo(TinyOptions(rep));
  const Summary s = ppo.Train(*env);
  EXPECT_TRUE(s.usable()) << s.message;
  return ppo.policy();
}

// States around CartPole's start and far from it (where the logits are near 0).
Eigen::MatrixXd ProbeStates(int n, Eigen::Index d) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> g(0.0, 0.5);
  Eigen::MatrixXd s(n, d);
  for (Eigen::Index i = 0; i < s.size(); ++i) s.data()[i] = g(rng);
  s.row(0).setConstant(40.0);
  return s;
}

// Bit-identical: logits of the batch and the single-state paths, greedy actions, the norms.
void ExpectSamePolicy(const SoftmaxPolicy& a, const SoftmaxPolicy& b) {
  Eigen::MatrixXd states = ProbeStates(500, a.state_dim());
  // In 2-D (the delta-kernel test below), also states equal to its centres (cell, 0.1 cell').
  if (a.state_dim() == 2)
    for (int i = 1; i < 100; ++i) states.row(i) << i % 5, 0.1 * ((i / 5) % 5);
  const Eigen::MatrixXd la = a.Logits(states), lb = b.Logits(states);
  ASSERT_EQ(la.rows(), lb.rows());
  ASSERT_EQ(la.cols(), lb.cols());
  EXPECT_EQ(std::memcmp(la.data(), lb.data(), sizeof(double) * la.size()), 0);
  Eigen::VectorXd fa(a.num_actions()), fb(b.num_actions());
  for (Eigen::Index i = 0; i < states.rows(); ++i) {
    a.LogitsAt(states.row(i).transpose(), fa);
    b.LogitsAt(states.row(i).transpose(), fb);
    ASSERT_EQ(std::memcmp(fa.data(), fb.data(), sizeof(double) * fa.size()), 0) << "state " << i;
    EXPECT_EQ(a.GreedyAction(states.row(i).transpose()), b.GreedyAction(states.row(i).transpose()));
  }
  EXPECT_EQ(a.options().representation, b.options().representation);
  EXPECT_EQ(a.num_centers(), b.num_centers());
  EXPECT_EQ(a.num_steps(), b.num_steps());
  EXPECT_EQ(a.num_blocks(), b.num_blocks());
  EXPECT_EQ(a.RkhsNorm(), b.RkhsNorm());
  EXPECT_EQ(a.RkhsNormBound(), b.RkhsNormBound());
  EXPECT_EQ(a.rkhs_norm_exact(), b.rkhs_norm_exact());
  EXPECT_EQ(a.has_dictionary(), b.has_dictionary());
}

class PolicyFileRoundTrip : public ::testing::TestWithParam<Representation> {};

TEST_P(PolicyFileRoundTrip, LoadedPolicyGivesBitIdenticalLogitsAndEvaluation) {
  const SoftmaxPolicy pi = Trained(GetParam());
  ASSERT_GT(pi.num_centers(), 0);
  testing::TempDir dir("policy_file");
  const std::string path = dir.File("policy.bin");
  rl::PolicyProvenance prov;
  prov.env_name = "cartpole";
  prov.env_backend = "analytic";
  prov.config = "[experiment]\nname = \"x\"\n";
  prov.git_commit = "abc";
  pi.Save(path, prov);
  const SoftmaxPolicy back = SoftmaxPolicy::Load(path);
  ExpectSamePolicy(pi, back);
  // The same bytes again (a loaded policy saves what it was loaded from).
  EXPECT_EQ(rl::EncodePolicyFile(back.ToPolicyFile(prov)),
            rl::EncodePolicyFile(pi.ToPolicyFile(prov)));
  const rl::PolicyFile file = rl::LoadPolicyFile(path);
  EXPECT_EQ(file.provenance.env_name, "cartpole");
  EXPECT_EQ(file.provenance.config, prov.config);
  EXPECT_EQ(file.provenance.git_commit, "abc");
  // The same Monte-Carlo evaluation, sampled and greedy.
  const auto env = envs::MakeEnvironment("cartpole");
  for (const bool greedy : {false, true}) {
    rl::EvaluationOptions eo;
    eo.episodes = 4;
    eo.seed = 9;
    eo.greedy = greedy;
    EXPECT_EQ(rl::MonteCarloEvaluate(pi, *env, eo).returns,
              rl::MonteCarloEvaluate(back, *env, eo).returns);
  }
}

INSTANTIATE_TEST_SUITE_P(EveryRepresentation, PolicyFileRoundTrip,
                         ::testing::Values(Representation::kExact, Representation::kDictionary,
                                           Representation::kLandmark, Representation::kPruned),
                         [](const auto& param_info) {
                           return std::string(base::EnumName(param_info.param));
                         });

// A delta-kernel policy (merged centres) and one of several blocks with different kernels
// continue with AddStep exactly as the original.
TEST(PolicyFile, LoadedExactPolicyTakesTheSameFurtherSteps) {
  const int A = 3;
  kernels::KernelParams delta;
  delta.type = kernels::KernelType::kDelta;
  kernels::KernelParams matern;
  matern.type = kernels::KernelType::kMatern32;
  matern.bandwidths = Eigen::Vector2d(0.3, 1.7);
  auto term = [&](const kernels::KernelParams& p, std::uint64_t seed, bool standardize) {
    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<int> cell(0, 4), act(0, A - 1);
    kernels::KernelExpansion e;
    e.kernel = kernels::StateActionKernel(kernels::Kernel(p), A);
    const int n = 30;
    e.centers.resize(n, 2);
    e.center_actions.resize(n);
    e.coefficients.resize(n);
    for (int j = 0; j < n; ++j) {
      e.centers(j, 0) = cell(rng);
      e.centers(j, 1) = 0.1 * cell(rng);
      e.center_actions[j] = act(rng);
      e.coefficients[j] = std::ldexp(static_cast<double>(rng() >> 11), -53) - 0.5;
    }
    if (standardize) {
      e.standardizer = kernels::Standardizer::Fit(e.centers);
      e.centers = e.standardizer.Apply(e.centers);
    }
    return e;
  };
  SoftmaxPolicy pi(A, 2);
  pi.AddStep(term(delta, 1, false), 0.4);
  pi.AddStep(term(delta, 2, false), 0.3);
  pi.AddStep(term(matern, 3, true), 0.2);
  ASSERT_GE(pi.num_blocks(), 2);
  SoftmaxPolicy back = SoftmaxPolicy::FromPolicyFile(
      rl::DecodePolicyFile(rl::EncodePolicyFile(pi.ToPolicyFile()), "<bytes>"));
  ExpectSamePolicy(pi, back);
  const auto q = term(delta, 4, false);
  const PolicyStepReport ra = pi.AddStep(q, 0.25), rb = back.AddStep(q, 0.25);
  EXPECT_EQ(ra.num_centers, rb.num_centers);
  ExpectSamePolicy(pi, back);
}

// A warm start from the uniform policy is the cold start; from a loaded policy it keeps its
// terms and adds the new steps; mismatched policies are refused.
TEST(PolicyFile, TrainWarmStartsFromALoadedPolicy) {
  const auto env = envs::MakeEnvironment("cartpole");
  const RkhsPpo::Options o = TinyOptions(Representation::kExact);
  RkhsPpo cold(o), warm_uniform(o);
  const Summary a = cold.Train(*env);
  const SoftmaxPolicy uniform(2, 4, o.policy);
  const Summary b = warm_uniform.Train(*env, &uniform);
  ASSERT_EQ(a.iterations.size(), b.iterations.size());
  EXPECT_EQ(a.iterations.back().mean_return, b.iterations.back().mean_return);
  ExpectSamePolicy(cold.policy(), warm_uniform.policy());

  testing::TempDir dir("policy_file_warm");
  cold.policy().Save(dir.File("p.bin"));
  const SoftmaxPolicy loaded = SoftmaxPolicy::Load(dir.File("p.bin"));
  RkhsPpo warm(o);
  warm.Train(*env, &loaded);
  EXPECT_EQ(warm.policy().num_steps(), loaded.num_steps() + o.max_iterations);
  EXPECT_EQ(warm.policy().num_centers(),
            loaded.num_centers() + o.max_iterations * o.samples.initial);

  RkhsPpo dict(TinyOptions(Representation::kDictionary));
  EXPECT_THROW(
      try { dict.Train(*env, &loaded); } catch (const Error& e) {
        EXPECT_STREQ(e.what(),
                     "initial policy: representation exact, the options' "
                     "policy.representation is dictionary");
        throw;
      },
      Error);
  // A landmark-span policy warm-starts the landmark learner (landmark_warm_start_test.cpp).
  const SoftmaxPolicy three(3, 4, o.policy);
  EXPECT_THROW(cold.Train(*env, &three), Error);
}

// ---- refusals ----

// The parts of a policy file's bytes, to corrupt one at a time.
struct Parts {
  nlohmann::json header;
  std::string payload;
};
Parts Split(const std::string& bytes) {
  std::uint64_t h = 0;
  for (int b = 0; b < 8; ++b)
    h |= static_cast<std::uint64_t>(static_cast<unsigned char>(bytes[8 + b])) << (8 * b);
  return {nlohmann::json::parse(bytes.substr(16, h)), bytes.substr(16 + h)};
}
std::string Join(const nlohmann::json& header, const std::string& payload) {
  const std::string text = header.dump();
  std::string out = "RKHSPOL\n";
  for (int b = 0; b < 8; ++b) out.push_back(static_cast<char>((text.size() >> (8 * b)) & 0xFF));
  return out + text + payload;
}

std::string LoadError(const std::string& path) {
  try {
    SoftmaxPolicy::Load(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(PolicyFile, CorruptFilesAreRefusedWithOneLine) {
  SoftmaxPolicy pi = Trained(Representation::kDictionary);
  const std::string good = rl::EncodePolicyFile(pi.ToPolicyFile());
  testing::TempDir dir("policy_file_bad");
  const std::string path = dir.File("p.bin");
  auto refuse = [&](const std::string& bytes, const std::string& expected) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
    const std::string why = LoadError(path);
    EXPECT_NE(why.find(expected), std::string::npos) << "got: " << why;
    EXPECT_EQ(why.rfind("policy file '" + path + "': ", 0), 0u) << why;
    EXPECT_EQ(why.find('\n'), std::string::npos) << why;
  };
  // Truncated anywhere: in the prefix, the header, the arrays; and padded.
  for (const std::size_t keep : {std::size_t{0}, std::size_t{5}, std::size_t{12}, std::size_t{40},
                                 good.size() / 2, good.size() - 8, good.size() - 1})
    refuse(good.substr(0, keep), "");
  refuse(good.substr(0, good.size() - 8), "truncated or corrupt");
  refuse(good + std::string(8, '\0'), "truncated or corrupt");
  refuse("XKHSPOL\n" + good.substr(8), "not a policy file");
  refuse("", "truncated (0 bytes");
  refuse(good.substr(0, 12), "truncated (12 bytes");

  // Header edits, each on the good header: a format or kind this build does not read; sizes
  // that disagree (one more row than the bytes hold, an absurd count: no allocation, refused
  // against the file's length; a header that lies about a block's centres); a policy whose
  // parts no longer fit.
  const Parts parts = Split(good);
  const std::vector<std::pair<std::function<void(nlohmann::json&)>, std::string>> edits = {
      {[](nlohmann::json& h) { h["format_version"] = 2; },
       "format_version = 2, this build reads version 1"},
      {[](nlohmann::json& h) { h["kind"] = "ppo-clip-mlp"; },
       "kind = 'ppo-clip-mlp', expected 'rkhs-softmax'"},
      {[](nlohmann::json& h) {
         h["arrays"][2]["rows"] = h["arrays"][2]["rows"].get<std::int64_t>() + 1;
       },
       "truncated or corrupt"},
      {[](nlohmann::json& h) { h["arrays"][2]["rows"] = std::int64_t{1} << 61; }, "exceed the"},
      {[](nlohmann::json& h) { h["arrays"][2]["cols"] = -1; }, "cols = -1 < 0"},
      {[](nlohmann::json& h) { h["policy"]["blocks"][0]["centers"] = 3; },
       "array 'block0.centers' is"},
      {[](nlohmann::json& h) { h["num_actions"] = 3; }, "block0.coefficients"},
      {[](nlohmann::json& h) { h["config"] = "edited"; }, "config_hash does not match"},
      {[](nlohmann::json& h) { h.erase("arrays"); }, "header has no 'arrays'"},
      {[](nlohmann::json& h) { h["policy"]["options"]["representation"] = "fourier"; }, "fourier"},
  };
  for (const auto& [edit, expected] : edits) {
    nlohmann::json h = parts.header;
    edit(h);
    refuse(Join(h, parts.payload), expected);
  }
  // A header length beyond the file.
  std::string long_header = good;
  long_header[15] = '\x7f';
  refuse(long_header, "header length");
  // Non-finite coefficients.
  std::string nan = good;
  const double bad = std::numeric_limits<double>::quiet_NaN();
  std::memcpy(nan.data() + nan.size() - 8, &bad, 8);
  refuse(nan, "not finite");
  // A directory and a missing file.
  EXPECT_NE(LoadError(dir.path().string()).find("is a directory"), std::string::npos);
  EXPECT_NE(LoadError(dir.File("none.bin")).find("no such file"), std::string::npos);
}

// 3000 deterministic mutations of a valid file (bytes overwritten, cut, inserted, in the prefix,
// the header and the arrays): each one loads or is refused with one rkhs::Error line; nothing
// else escapes (no other exception, no crash).
TEST(PolicyFile, MutatedFilesLoadOrAreRefusedInOneLine) {
  static constexpr char kJsonChars[] = "0123456789\"{}[],:-e";  // inserted: JSON's own characters
  for (const Representation rep : {Representation::kExact, Representation::kDictionary}) {
    const std::string good = rl::EncodePolicyFile(Trained(rep).ToPolicyFile());
    std::mt19937_64 rng(static_cast<std::uint64_t>(rep) + 1);
    int refused = 0;
    for (int trial = 0; trial < 1500; ++trial) {
      std::string bytes = good;
      const std::size_t header_end = 16 + Split(good).header.dump().size();
      // Most mutations land in the header, where the structure is.
      auto position = [&] {
        return rng() % 4 == 0 ? rng() % bytes.size() : rng() % std::min(bytes.size(), header_end);
      };
      switch (rng() % 4) {
        case 0:
          for (int k = 0; k < 1 + static_cast<int>(rng() % 4); ++k)
            bytes[position()] = static_cast<char>(rng());
          break;
        case 1:
          bytes.resize(position());
          break;
        case 2:
          bytes.insert(position(), 1, kJsonChars[rng() % (sizeof(kJsonChars) - 1)]);
          break;
        default:
          bytes.erase(position(), 1 + rng() % 3);
          break;
      }
      try {
        SoftmaxPolicy::FromPolicyFile(rl::DecodePolicyFile(bytes, "m.bin"));
      } catch (const Error& e) {
        ++refused;
        const std::string what = e.what();
        ASSERT_EQ(what.find('\n'), std::string::npos) << what;
        ASSERT_EQ(what.rfind("policy file", 0), 0u) << what;
      }
    }
    EXPECT_GT(refused, 1000);
  }
}

}  // namespace policy_file_test
}  // namespace rkhs::policy
