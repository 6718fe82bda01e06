// Policy files of PPO-clip's MLP policy (rkhs/rl/policy_file.hpp, kind "ppo-clip-mlp"): the
// trained actor saved and loaded gives bit-identical logits, actions and evaluation; files of
// another kind or with parameters that disagree with the layer sizes are refused.
#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/search/ppo_clip.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::search {
namespace ppo_clip_policy_file_test {

MlpPolicy TrainedActor() {
  PpoClip::Options o;
  o.total_timesteps = 4 * 64 * 2;  // 2 iterations
  o.num_steps = 64;
  o.seed = 3;
  PpoClip ppo(o);
  ppo.Train(*envs::MakeEnvironment("cartpole"));
  return MlpPolicy(ppo.actor());
}

TEST(MlpPolicyFile, LoadedPolicyGivesBitIdenticalLogitsAndEvaluation) {
  const MlpPolicy pi = TrainedActor();
  testing::TempDir dir("mlp_policy_file");
  const std::string path = dir.File("policy.bin");
  rl::PolicyProvenance prov;
  prov.env_name = "cartpole";
  prov.env_backend = "analytic";
  pi.Save(path, prov);
  const MlpPolicy back = MlpPolicy::Load(path);
  EXPECT_EQ(back.net().sizes(), pi.net().sizes());
  EXPECT_TRUE(back.net().params() == pi.net().params());
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::VectorXd s(4), fa(2), fb(2);
  for (int i = 0; i < 500; ++i) {
    for (int k = 0; k < 4; ++k) s[k] = g(rng);
    pi.LogitsAt(s, fa);
    back.LogitsAt(s, fb);
    ASSERT_EQ(std::memcmp(fa.data(), fb.data(), sizeof(double) * 2), 0) << i;
    EXPECT_EQ(pi.GreedyAction(s), back.GreedyAction(s));
  }
  const auto env = envs::MakeEnvironment("cartpole");
  rl::EvaluationOptions eo;
  eo.episodes = 3;
  eo.seed = 7;
  EXPECT_EQ(rl::MonteCarloEvaluate(pi, *env, eo).returns,
            rl::MonteCarloEvaluate(back, *env, eo).returns);
  EXPECT_EQ(rl::LoadPolicyFile(path).provenance.env_name, "cartpole");
}

TEST(MlpPolicyFile, FilesThatDisagreeWithTheNetworkAreRefused) {
  const MlpPolicy pi = TrainedActor();
  auto why = [](const rl::PolicyFile& f) {
    try {
      MlpPolicy::FromPolicyFile(f);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  rl::PolicyFile f = pi.ToPolicyFile();
  f.kind = "rkhs-softmax";
  EXPECT_EQ(why(f), "policy file: kind = 'rkhs-softmax', expected 'ppo-clip-mlp'");
  f = pi.ToPolicyFile();
  f.policy_json = nlohmann::json{{"sizes", {4, 64, 2}}, {"activation", "tanh"}}.dump();
  EXPECT_NE(why(f).find("array 'params' is"), std::string::npos) << why(f);
  f.policy_json = nlohmann::json{{"sizes", {4, 64, 64, 3}}, {"activation", "tanh"}}.dump();
  EXPECT_NE(why(f).find("disagree with obs_dim = 4, num_actions = 2"), std::string::npos) << why(f);
  f.policy_json = nlohmann::json{{"sizes", {4, 0, 2}}, {"activation", "tanh"}}.dump();
  EXPECT_NE(why(f).find("is not a width"), std::string::npos) << why(f);
  f.policy_json = nlohmann::json{{"sizes", {4, 64, 64, 2}}, {"activation", "relu"}}.dump();
  EXPECT_NE(why(f).find("activation"), std::string::npos) << why(f);
}

}  // namespace ppo_clip_policy_file_test
}  // namespace rkhs::search
