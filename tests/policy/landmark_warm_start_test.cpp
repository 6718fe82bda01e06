// Warm-starting RKHS-PPO's landmark learner from a landmark-span policy (RkhsPpo::Train(env,
// initial), policy.initial; docs/design.md "Warm-starting the landmark span"). References: the
// initial policy itself (the trainer's policy before the first step, and after a step too small
// to move any coefficient with the dictionary full, are its logits bit for bit), the ALD
// residual in closed form k(s,s) - k^T K^-1 k by a dense Cholesky solve of the atoms' Gram (an
// atom added by the continued test has a residual > nu against the initial atoms), the step
// schedule's formula at k = 1, 2, the one-process run for two in-process ranks, and a solved
// CartPole policy's own 100-episode evaluation.
#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "policy/cartpole_target.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::policy {
namespace landmark_warm_start_test {

// A short landmark run on CartPole (testing::SmallLandmarkCartPoleOptions) with a power-law step.
RkhsPpo::Options Small(int iterations) {
  RkhsPpo::Options o = testing::SmallLandmarkCartPoleOptions(5, iterations, 150, 400);
  o.step.rule = StepRule::kPower;
  o.step.scale = 0.5;
  o.step.power = 0.5;
  return o;
}

// States to compare policies on: CartPole-sized Gaussian draws (fixed seed), wider than the
// visited states so that far-from-atom logits are compared too.
Eigen::MatrixXd SampledStates(int n) {
  std::mt19937_64 rng = base::MakeGenerator(99);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd S(n, 4);
  for (Eigen::Index i = 0; i < S.size(); ++i) S.data()[i] = g(rng);
  S.col(0) *= 1.0;
  S.col(1) *= 0.5;
  S.col(2) *= 0.1;
  S.col(3) *= 0.5;
  return S;
}

bool BitEqual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.array() == b.array()).all();
}

// The trained policy every test warm-starts from (3 iterations).
const SoftmaxPolicy& Trained() {
  static const SoftmaxPolicy pi = [] {
    const auto env = envs::MakeEnvironment("cartpole");
    RkhsPpo ppo(Small(3));
    const Summary s = ppo.Train(*env);
    EXPECT_TRUE(s.usable()) << s.message;
    return ppo.policy();
  }();
  return pi;
}

// Records the trainer's policy's probabilities at the states when iteration 1's rollout is
// handed to the callbacks (before the first fit and step).
struct BeforeFirstStep : IterationCallback {
  const RkhsPpo* trainer = nullptr;
  Eigen::MatrixXd states, probabilities;
  CallbackAction OnIteration(const IterationSummary&) override { return CallbackAction::kContinue; }
  void OnRollout(int k, const base::Transitions& data) override {
    if (k != 1) return;
    Eigen::MatrixXd S(states.rows() + data.size(), 4);
    S << states, data.states;
    states = S;
    probabilities = trainer->policy().Probabilities(states);
  }
};

TEST(LandmarkWarmStart, BeforeTheFirstStepThePolicyIsTheInitialOneBitForBit) {
  const auto env = envs::MakeEnvironment("cartpole");
  testing::TempDir dir("warm_start");
  Trained().Save(dir.File("p.bin"));
  const SoftmaxPolicy loaded = SoftmaxPolicy::Load(dir.File("p.bin"));
  RkhsPpo warm(Small(1));
  BeforeFirstStep probe;
  probe.trainer = &warm;
  probe.states = SampledStates(500);
  warm.AddCallback(&probe);
  const Summary s = warm.Train(*env, &loaded);
  ASSERT_TRUE(s.usable()) << s.message;
  ASSERT_EQ(probe.probabilities.rows(), 500 + 150);
  EXPECT_TRUE(BitEqual(probe.probabilities, Trained().Probabilities(probe.states)));
  EXPECT_TRUE(BitEqual(probe.probabilities, loaded.Probabilities(probe.states)));
  // The policy did move afterwards (the check above is not of a trainer that never steps).
  EXPECT_FALSE(BitEqual(warm.policy().Logits(probe.states), loaded.Logits(probe.states)));
}

TEST(LandmarkWarmStart, AStepTooSmallToMoveThetaWithTheDictionaryFullGivesThePolicyBack) {
  // Delta_k = c k^-1/2 with c = 1e-300: |Delta alpha_l| < 1e-290 is far below half an ulp of
  // any |theta_l| > 1e-270, so theta + Delta alpha = theta exactly; landmarks.max_size = the
  // atom count freezes the dictionary. The policy after the iterations is then the initial one
  // bit for bit only if Z, the atoms' order and actions, theta, the kernel and the standardizer
  // were all taken over. The records show the schedule restarted at k = 1.
  const auto env = envs::MakeEnvironment("cartpole");
  const SoftmaxPolicy& initial = Trained();
  const SoftmaxPolicy::LandmarkBlock b0 = *initial.landmark_block();
  ASSERT_GT(b0.Z.rows(), 20);
  ASSERT_GT(b0.W.cwiseAbs().maxCoeff(), 1e-3);
  ASSERT_GT((b0.W.array() != 0.0).cast<double>().rowwise().sum().minCoeff(), 0.0);
  ASSERT_GT(b0.W.cwiseAbs().rowwise().maxCoeff().minCoeff(), 1e-270);
  RkhsPpo::Options o = Small(2);
  o.step.scale = 1e-300;
  o.landmarks.max_size = static_cast<int>(b0.Z.rows());
  RkhsPpo warm(o);
  const Summary s = warm.Train(*env, &initial);
  ASSERT_TRUE(s.usable()) << s.message;
  ASSERT_EQ(s.iterations.size(), 2u);
  EXPECT_EQ(s.iterations[0].step_size, 1e-300);
  EXPECT_DOUBLE_EQ(s.iterations[1].step_size, 1e-300 * std::pow(2.0, -0.5));
  EXPECT_EQ(s.iterations[1].num_centers, b0.Z.rows());
  const SoftmaxPolicy::LandmarkBlock b1 = *warm.policy().landmark_block();
  EXPECT_TRUE(BitEqual(b1.Z, b0.Z));
  EXPECT_TRUE(BitEqual(b1.W, b0.W));
  EXPECT_TRUE(BitEqual(b1.standardizer.mean, b0.standardizer.mean));
  EXPECT_TRUE(BitEqual(b1.standardizer.scale, b0.standardizer.scale));
  const Eigen::MatrixXd S = SampledStates(1000);
  EXPECT_TRUE(BitEqual(warm.policy().Logits(S), initial.Logits(S)));
  EXPECT_EQ(warm.policy().num_steps(), initial.num_steps() + 2);
}

// delta(s, a) = k(s, s) - k^T K^-1 k against the atoms of block a (dense Cholesky of their Gram).
double ClosedFormResidual(const SoftmaxPolicy::LandmarkBlock& b, const Eigen::VectorXd& s, int a) {
  std::vector<Eigen::Index> rows;
  for (Eigen::Index l = 0; l < b.W.rows(); ++l)
    if (b.W(l, a) != 0.0) rows.push_back(l);
  const kernels::Kernel& k = b.kernel.state_kernel();
  const Eigen::Index m = static_cast<Eigen::Index>(rows.size());
  Eigen::MatrixXd K(m, m);
  Eigen::VectorXd kv(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    kv[i] = k(b.Z.row(rows[i]).transpose(), s);
    for (Eigen::Index j = 0; j < m; ++j)
      K(i, j) = k(b.Z.row(rows[i]).transpose(), b.Z.row(rows[j]).transpose());
  }
  return k(s, s) - kv.dot(K.llt().solve(kv));
}

TEST(LandmarkWarmStart, TheAldTestContinuesFromTheAtomsAndTheCapCountsThem) {
  const auto env = envs::MakeEnvironment("cartpole");
  const SoftmaxPolicy& initial = Trained();
  const SoftmaxPolicy::LandmarkBlock b0 = *initial.landmark_block();
  const Eigen::Index m0 = b0.Z.rows();
  RkhsPpo::Options o = Small(1);
  o.samples.initial = 400;
  o.landmarks.max_size = static_cast<int>(m0) + 15;
  RkhsPpo warm(o);
  const Summary s = warm.Train(*env, &initial);
  ASSERT_TRUE(s.usable()) << s.message;
  const SoftmaxPolicy::LandmarkBlock b1 = *warm.policy().landmark_block();
  // The cap counts the initial atoms: 15 more at most (the batch offers enough to fill it).
  ASSERT_EQ(b1.Z.rows(), m0 + 15);
  EXPECT_TRUE(BitEqual(b1.Z.topRows(m0), b0.Z));
  // Each added atom passed the ALD test against the initial atoms of its action (and the ones
  // added before it, which can only lower the residual): > nu against the initial ones. The
  // closed form agrees with the incremental factor to ~1e-12 (Gram condition numbers < 1e4 at
  // nu = 0.05), far inside the margin asked.
  for (Eigen::Index l = m0; l < b1.Z.rows(); ++l) {
    int a = 0;
    for (Eigen::Index c = 0; c < b1.W.cols(); ++c)
      if (b1.W(l, c) != 0.0) a = static_cast<int>(c);
    EXPECT_GT(ClosedFormResidual(b0, b1.Z.row(l).transpose(), a), 0.05) << "atom " << l;
  }
}

TEST(LandmarkWarmStart, TwoInProcessRanksGiveTheOneProcessWarmStartBitForBit) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = Small(2);
  o.collectors = 2;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  RkhsPpo one(o);
  const Summary s1 = one.Train(*env, &Trained());
  ASSERT_TRUE(s1.usable()) << s1.message;
  std::vector<Eigen::MatrixXd> W(2);
  base::InProcessGroup group(2);
  group.Run([&](const base::Comm& comm) {
    omp_set_num_threads(1);
    RkhsPpo ppo(o);
    ppo.SetComm(&comm);
    ppo.Train(*env, &Trained());
    W[static_cast<size_t>(comm.rank())] = ppo.policy().landmark_block()->W;
  });
  omp_set_num_threads(saved);
  const Eigen::MatrixXd W1 = one.policy().landmark_block()->W;
  EXPECT_GT(W1.rows(), Trained().landmark_block()->W.rows());
  EXPECT_TRUE(BitEqual(W[0], W1));
  EXPECT_TRUE(BitEqual(W[1], W1));
}

TEST(LandmarkWarmStart, AUniformLandmarkPolicyIsAFreshStart) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo cold(Small(2)), warm(Small(2));
  cold.Train(*env);
  const SoftmaxPolicy uniform(2, 4, Small(2).policy);
  warm.Train(*env, &uniform);
  EXPECT_TRUE(BitEqual(cold.policy().landmark_block()->W, warm.policy().landmark_block()->W));
}

std::string TrainError(RkhsPpo& ppo, const rl::Environment& env, const SoftmaxPolicy* initial) {
  try {
    ppo.Train(env, initial);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(LandmarkWarmStart, WhatDoesNotMatchIsRefusedNamingIt) {
  const auto cartpole = envs::MakeEnvironment("cartpole");
  const auto acrobot = envs::MakeEnvironment("acrobot");
  const SoftmaxPolicy& initial = Trained();
  const Eigen::Index m0 = initial.landmark_block()->Z.rows();
  {
    RkhsPpo ppo(Small(1));
    EXPECT_EQ(TrainError(ppo, *acrobot, &initial),
              "initial policy: 2 actions, states of dimension 4; environment 'acrobot' has 3 "
              "and 6");
  }
  {
    RkhsPpo::Options o = Small(1);
    o.kernel.bandwidth = 0.5;
    RkhsPpo ppo(o);
    EXPECT_EQ(TrainError(ppo, *cartpole, &initial),
              "initial policy: its length scales kernel.bandwidth = 1 differ from the options' "
              "kernel.bandwidth = 0.5 (training.bandwidth_rule = fixed; median keeps the "
              "policy's)");
  }
  {
    RkhsPpo::Options o = Small(1);
    o.kernel.type = kernels::KernelType::kLaplace;
    RkhsPpo ppo(o);
    EXPECT_NE(TrainError(ppo, *cartpole, &initial).find("differs from the options' kernel.*"),
              std::string::npos);
  }
  {
    RkhsPpo::Options o = Small(1);
    o.landmarks.max_size = static_cast<int>(m0) - 1;
    RkhsPpo ppo(o);
    EXPECT_EQ(TrainError(ppo, *cartpole, &initial),
              "initial policy: " + std::to_string(m0) +
                  " atoms, more than landmarks.max_size = " + std::to_string(m0 - 1));
  }
  {
    RkhsPpo::Options o = Small(1);
    o.standardize = Standardization::kNone;
    RkhsPpo ppo(o);
    EXPECT_NE(TrainError(ppo, *cartpole, &initial).find("training.standardize = none"),
              std::string::npos);
  }
}

TEST(LandmarkWarmStart, PolicyInitialReadsTheFileAndRefusesWhatIsNotAnRkhsPpoPolicy) {
  const auto env = envs::MakeEnvironment("cartpole");
  testing::TempDir dir("warm_start_file");
  const std::string path = dir.File("p.bin");
  Trained().Save(path);
  // From the file: the same run as from the policy in memory.
  RkhsPpo::Options o = Small(1);
  RkhsPpo in_memory(o);
  in_memory.Train(*env, &Trained());
  o.initial_policy = path;
  o.initial_policy_hash = rl::Fnv1a64Hex(base::ReadInputFile(path, "test"));
  RkhsPpo from_file(o);
  from_file.Train(*env);
  EXPECT_TRUE(
      BitEqual(from_file.policy().landmark_block()->W, in_memory.policy().landmark_block()->W));
  EXPECT_EQ(TrainError(from_file, *env, &Trained()),
            "policy.initial = '" + path + "': and an initial policy given to Train (one at most)");

  auto error = [&](const std::string& p, const std::string& hash) {
    RkhsPpo::Options q = Small(1);
    q.initial_policy = p;
    q.initial_policy_hash = hash;
    RkhsPpo ppo(q);
    return TrainError(ppo, *env, nullptr);
  };
  EXPECT_EQ(error(dir.File("missing.bin"), ""),
            "policy.initial = '" + dir.File("missing.bin") + "': no such file");
  EXPECT_EQ(error(path, "0123456789abcdef"),
            "policy.initial = '" + path + "': its bytes hash to " + o.initial_policy_hash +
                ", policy.initial_hash = \"0123456789abcdef\" (the file changed)");
  // A file of another kind (a PPO-clip network's header; its arrays do not matter here).
  rl::PolicyFile clip;
  clip.kind = "ppo-clip-mlp";
  clip.num_actions = 2;
  clip.obs_dim = 4;
  rl::SavePolicyFile(dir.File("clip.bin"), clip);
  EXPECT_EQ(error(dir.File("clip.bin"), ""),
            "policy.initial = '" + dir.File("clip.bin") +
                "': a policy file of kind 'ppo-clip-mlp', not an RKHS-PPO policy (kind "
                "'rkhs-softmax'); a PPO-clip network cannot warm-start RKHS-PPO");
  std::string why;
  RkhsPpo::Options bad = Small(1);
  bad.initial_policy_hash = "0123456789abcdef";
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("policy.initial_hash"), std::string::npos) << why;
  bad.initial_policy = path;
  bad.initial_policy_hash = "XYZ";
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("policy.initial_hash"), std::string::npos) << why;
}

// A solved CartPole landmark policy, saved, loaded and warm-started. The reference for "the
// same policy" is the trained run's own last 100-episode evaluation: RkhsPpo::Evaluate of the
// loaded file with the run's seed reproduces it exactly (the evaluation `rkhs eval --policy FILE
// --seed S --episodes 100` makes, tests/experiments/policy_files_test.cpp); the warm start's
// first evaluation (after one mirror step) must stay solved.
// experiments/configs/targets/cartpole_box2d.toml's settings on the analytic CartPole, with the
// replay cut to 5000 transitions and at most 600 atoms so that an iteration takes ~1 s.
RkhsPpo::Options SolvedCartPole() {
  RkhsPpo::Options o = testing::CartPoleTargetOptions();
  o.max_iterations = 25;  // solved at iteration 6 (~1 s in all)
  o.replay_max_transitions = 5000;
  o.landmarks.max_size = 600;
  return o;
}

// Stops once an evaluation's mean is 500 (every episode ran to the time limit).
struct StopAt500 : IterationCallback {
  CallbackAction OnIteration(const IterationSummary& r) override {
    return r.eval_return >= 500.0 ? CallbackAction::kStop : CallbackAction::kContinue;
  }
};

TEST(LandmarkWarmStart, ASolvedCartPolePolicyWarmStartsSolved) {
  const auto env = envs::MakeEnvironment("cartpole");
  const RkhsPpo::Options o = SolvedCartPole();
  RkhsPpo first(o);
  StopAt500 stop;
  first.AddCallback(&stop);
  const Summary s = first.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  const double trained = s.iterations.back().eval_return;
  ASSERT_EQ(trained, 500.0) << "not solved in " << s.iterations.size() << " iterations";
  testing::TempDir dir("warm_start_solved");
  first.policy().Save(dir.File("policy.bin"));
  const SoftmaxPolicy loaded = SoftmaxPolicy::Load(dir.File("policy.bin"));
  // The same policy: the run's own evaluation, bit for bit.
  EXPECT_EQ(RkhsPpo::Evaluate(loaded, *env, 100, o.seed, false), trained);
  RkhsPpo::Options w = o;
  w.max_iterations = 1;
  RkhsPpo warm(w);
  const Summary ws = warm.Train(*env, &loaded);
  ASSERT_TRUE(ws.usable()) << ws.message;
  ASSERT_EQ(ws.iterations.size(), 1u);
  // Solved (>= 475, CartPole-v1's threshold) after the warm start's first step (a KL-targeted
  // step of eps_1 = 0.05 nats on the batch's states).
  EXPECT_GE(ws.iterations[0].eval_return, 475.0);
  std::printf(
      "trained to %.1f in %zu iterations (%lld atoms); warm start's first evaluation %.2f\n",
      trained, s.iterations.size(), static_cast<long long>(s.iterations.back().num_centers),
      ws.iterations[0].eval_return);
}

}  // namespace landmark_warm_start_test
}  // namespace rkhs::policy
