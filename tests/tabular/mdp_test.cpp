// Tabular MDPs: instances, exact policy evaluation against closed forms and Bellman fixed
// points, occupancy flow, value iteration, JSON round trip and validation messages.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"

namespace rkhs::envs {
namespace mdp_test {

Eigen::MatrixXd Uniform(const rkhs::tabular::TabularMdp& mdp) {
  return Eigen::MatrixXd::Constant(mdp.num_states, mdp.num_actions, 1.0 / mdp.num_actions);
}

TEST(TabularOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(rkhs::tabular::GarnetOptions{}.IsValid(&why)) << why;
  EXPECT_TRUE(rkhs::tabular::GridworldOptions{}.IsValid(&why)) << why;
}

TEST(TabularMdp, KakadeValuesMatchClosedForms) {
  // gamma = 0.9. "Always stay": V(0) = 1 / (1 - gamma) = 10, V(1) = 2 / (1 - gamma) = 20.
  // Optimal (move from 0, stay in 1): V*(1) = 20, V*(0) = 0 + gamma V*(1) = 18 > 10.
  // Uniform policy: V = r_pi + gamma P_pi V with r_pi = (0.5, 1) and P_pi = all 1/2, so
  // V(0) - V(1) = -0.5 and mean m = (V0 + V1) / 2 solves m = 0.75 + 0.9 m: m = 7.5,
  // V = (7.25, 7.75). Tolerance 1e-12: a 2x2 LU of a well-conditioned system.
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::KakadeTwoStateMdp(0.9);
  Eigen::MatrixXd stay(2, 2);
  stay << 1, 0, 1, 0;
  const rkhs::tabular::PolicyValues vs = rkhs::tabular::EvaluatePolicy(mdp, stay);
  EXPECT_NEAR(vs.v(0), 10.0, 1e-12);
  EXPECT_NEAR(vs.v(1), 20.0, 1e-12);
  const rkhs::tabular::PolicyValues vu = rkhs::tabular::EvaluatePolicy(mdp, Uniform(mdp));
  EXPECT_NEAR(vu.v(0), 7.25, 1e-12);
  EXPECT_NEAR(vu.v(1), 7.75, 1e-12);
  // Q(0, move) = 0 + 0.9 V(1) = 6.975; Q(1, stay) = 2 + 0.9 V(1) = 8.975.
  EXPECT_NEAR(vu.q(0, 1), 6.975, 1e-12);
  EXPECT_NEAR(vu.q(1, 0), 8.975, 1e-12);
  EXPECT_NEAR(vu.expected_return, 0.5 * 7.25 + 0.5 * 7.75, 1e-12);
  const rkhs::tabular::OptimalValues opt = rkhs::tabular::ValueIteration(mdp);
  EXPECT_TRUE(opt.converged);
  EXPECT_NEAR(opt.v(0), 18.0, 1e-9);
  EXPECT_NEAR(opt.v(1), 20.0, 1e-9);
  EXPECT_EQ(opt.policy(0, 1), 1.0);  // move from 0
  EXPECT_EQ(opt.policy(1, 0), 1.0);  // stay in 1
}

TEST(TabularMdp, GarnetIsValidSparseAndSeeded) {
  const rkhs::tabular::TabularMdp a = rkhs::tabular::Garnet(50, 3, 4, 7);
  const rkhs::tabular::TabularMdp b = rkhs::tabular::Garnet(50, 3, 4, 7);
  const rkhs::tabular::TabularMdp c = rkhs::tabular::Garnet(50, 3, 4, 8);
  EXPECT_NO_THROW(a.Validate());
  EXPECT_EQ(a.transitions.nonZeros(), 50 * 3 * 4);  // b distinct next states per (s, a)
  EXPECT_TRUE(a.transitions.isApprox(b.transitions));
  EXPECT_EQ(a.theta, b.theta);
  EXPECT_FALSE(a.transitions.isApprox(c.transitions));
  EXPECT_THROW(rkhs::tabular::Garnet(5, 2, 6, 0), Error);  // branching > S
}

TEST(TabularMdp, EvaluationSatisfiesTheBellmanEquationAndSolversAgree) {
  // Q = r + gamma P V and V(s) = sum_a pi(a|s) Q(s, a) to 1e-10 (values ~ 1 / (1 - gamma) = 10);
  // BiCGSTAB at tolerance 1e-12 agrees with LU to 1e-9.
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(200, 4, 5, 3);
  Eigen::MatrixXd pi = Eigen::MatrixXd::Random(200, 4).cwiseAbs();
  pi = (pi.array().colwise() / pi.rowwise().sum().array()).matrix();
  const rkhs::tabular::PolicyValues lu = rkhs::tabular::EvaluatePolicy(mdp, pi);
  const Eigen::MatrixXd r = mdp.Rewards();
  for (int s = 0; s < 200; ++s) {
    EXPECT_NEAR(lu.v(s), pi.row(s).dot(lu.q.row(s)), 1e-10);
    for (int a = 0; a < 4; ++a) {
      double next = 0.0;
      for (rkhs::tabular::TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions,
                                                                     mdp.Row(s, a));
           it; ++it) {
        next += it.value() * lu.v(it.col());
      }
      EXPECT_NEAR(lu.q(s, a), r(s, a) + mdp.gamma * next, 1e-10);
    }
  }
  EXPECT_LT(lu.relative_residual, 1e-13);
  rkhs::tabular::PolicyEvaluationOptions o;
  o.method = rkhs::tabular::PolicyEvaluationOptions::Method::kBiCgStab;
  const rkhs::tabular::PolicyValues it = rkhs::tabular::EvaluatePolicy(mdp, pi, o);
  EXPECT_LT((it.v - lu.v).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT(it.iterations, 0);
}

TEST(TabularMdp, OccupancySumsToOneAndSatisfiesTheFlowEquation) {
  // rho(s') = (1 - gamma) mu0(s') + gamma sum_{s,a} rho(s, a) P(s'|s,a); and
  // sum rho r / (1 - gamma) = mu0 . V (both to 1e-10).
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(30, 2, 3, 11);
  const Eigen::MatrixXd pi = Uniform(mdp);
  const Eigen::MatrixXd rho = rkhs::tabular::DiscountedOccupancy(mdp, pi);
  EXPECT_NEAR(rho.sum(), 1.0, 1e-12);
  EXPECT_GE(rho.minCoeff(), 0.0);
  Eigen::VectorXd inflow = (1.0 - mdp.gamma) * mdp.initial;
  for (int s = 0; s < 30; ++s) {
    for (int a = 0; a < 2; ++a) {
      for (rkhs::tabular::TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions,
                                                                     mdp.Row(s, a));
           it; ++it) {
        inflow(it.col()) += mdp.gamma * rho(s, a) * it.value();
      }
    }
  }
  EXPECT_LT((inflow - rho.rowwise().sum()).cwiseAbs().maxCoeff(), 1e-12);
  const rkhs::tabular::PolicyValues v = rkhs::tabular::EvaluatePolicy(mdp, pi);
  EXPECT_NEAR(rho.cwiseProduct(mdp.Rewards()).sum() / (1.0 - mdp.gamma), v.expected_return, 1e-10);
}

// Dense LU, Eigen's SparseLU and UMFPACK solve the same M-matrix system (cond_1 <= (1 + gamma) /
// (1 - gamma) = 39 at gamma 0.95), so they agree to ~cond * 1e-16; each one also satisfies the
// flow equation and sums to 1 (each checked, so three equal failures cannot pass).
TEST(TabularMdp, DenseSparseAndUmfpackOccupanciesAgree) {
  rkhs::tabular::GridworldOptions g;
  g.width = 12;
  g.height = 9;
  const rkhs::tabular::TabularMdp grid = rkhs::tabular::Gridworld(g);
  const rkhs::tabular::TabularMdp garnet = rkhs::tabular::Garnet(150, 3, 4, 2, 0.95);
  using rkhs::tabular::OccupancyMethod;
  for (const auto* mdp : {&grid, &garnet}) {
    Eigen::MatrixXd pi = Uniform(*mdp);
    pi.col(0) *= 1.5;
    pi.col(1) *= 0.5;  // rows still sum to 1
    Eigen::MatrixXd reference;
    for (OccupancyMethod m : {OccupancyMethod::kDenseLu, OccupancyMethod::kSparseLu,
                              OccupancyMethod::kUmfpack, OccupancyMethod::kAuto}) {
      rkhs::tabular::OccupancyOptions o;
      o.method = m;
      const Eigen::MatrixXd rho = rkhs::tabular::DiscountedOccupancy(*mdp, pi, o);
      EXPECT_NEAR(rho.sum(), 1.0, 1e-12);
      // Flow: rho(s') - gamma sum rho(s, a) P(s'|s, a) = (1 - gamma) mu0(s').
      const Eigen::VectorXd flat = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 1>>(
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>(rho).data(),
          rho.size());
      const Eigen::VectorXd inflow = mdp->transitions.transpose() * flat;
      EXPECT_LT((rho.rowwise().sum() - mdp->gamma * inflow - (1.0 - mdp->gamma) * mdp->initial)
                    .cwiseAbs()
                    .maxCoeff(),
                1e-14)
          << rkhs::base::EnumName(m);
      if (reference.size() == 0) {
        reference = rho;
      } else {
        EXPECT_LT((rho - reference).cwiseAbs().maxCoeff(), 1e-13) << rkhs::base::EnumName(m);
      }
    }
  }
  rkhs::tabular::OccupancyOptions bad;
  bad.dense_max_states = 0;
  EXPECT_THROW(rkhs::tabular::DiscountedOccupancy(grid, Uniform(grid), bad), Error);
}

// The reusable solver (one symbolic analysis, a numeric factorization per policy) gives the
// dense answer for policies with different zero patterns (a zero pi(a|s) keeps its explicit
// zero in the fixed pattern).
TEST(TabularMdp, OccupancySolverReusesItsAnalysisAndMatchesTheDenseSolve) {
  rkhs::tabular::GridworldOptions g;
  g.width = 9;
  g.height = 7;
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Gridworld(g);
  rkhs::tabular::OccupancySolver solver(mdp);
  rkhs::tabular::OccupancyOptions dense;
  dense.method = rkhs::tabular::OccupancyMethod::kDenseLu;
  for (int k = 0; k < 3; ++k) {
    Eigen::MatrixXd pi = Uniform(mdp);
    if (k == 1) {
      pi.setZero();
      pi.col(1).setOnes();  // always right: many (s, a) with pi = 0
    }
    if (k == 2) pi.col(0) *= 1.8, pi.col(2) *= 0.2;
    const Eigen::VectorXd rho = solver.SolveState(pi);
    const Eigen::VectorXd ref = rkhs::tabular::DiscountedStateOccupancy(mdp, pi, dense);
    EXPECT_NEAR(rho.sum(), 1.0, 1e-12);
    EXPECT_LT((rho - ref).cwiseAbs().maxCoeff(), 1e-13) << "policy " << k;
  }
  EXPECT_EQ(solver.factorizations(), 3);
}

// NaN in a transition (JSON cannot carry one; a programmatic model can) and in the expert
// occupancy are refused with the state and action named.
TEST(TabularMdp, NonFiniteEntriesAreRefusedNamingStateAndAction) {
  rkhs::tabular::TabularMdp mdp = rkhs::tabular::KakadeTwoStateMdp();
  mdp.transitions.coeffRef(mdp.Row(1, 1), 0) = std::nan("");
  try {
    mdp.Validate();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("(state 1, action 1)"), std::string::npos) << e.what();
  }
  mdp = rkhs::tabular::KakadeTwoStateMdp();
  mdp.expert_occupancy = Eigen::MatrixXd::Constant(2, 2, 0.25);
  mdp.expert_occupancy(0, 1) = std::nan("");
  try {
    mdp.Validate();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expert_occupancy (state 0, action 1)"), std::string::npos)
        << e.what();
  }
  mdp.expert_occupancy(0, 1) = -0.25;
  mdp.expert_occupancy(0, 0) = 0.75;
  EXPECT_THROW(mdp.Validate(), Error);
}

TEST(TabularMdp, GridworldReachesAMillionStatesSparsely) {
  rkhs::tabular::GridworldOptions o;
  o.width = 1000;
  o.height = 1000;
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::Gridworld(o);  // validated inside
  EXPECT_EQ(mdp.num_states, 1000000);
  EXPECT_LE(mdp.transitions.nonZeros(), 5LL * 4 * 1000000);
  EXPECT_TRUE(mdp.one_hot_features());
  // A small grid with values checked by hand: 2 x 1, goal = cell 1, no slip, gamma 0.5:
  // the goal pays 1 forever: V(1) = 2; from cell 0 "right" reaches it: Q(0, right) = 0 + 0.5 * 2.
  rkhs::tabular::GridworldOptions small;
  small.width = 2;
  small.height = 1;
  small.slip = 0.0;
  small.gamma = 0.5;
  const rkhs::tabular::TabularMdp g = rkhs::tabular::Gridworld(small);
  const rkhs::tabular::OptimalValues opt = rkhs::tabular::ValueIteration(g, 1e-12);
  EXPECT_NEAR(opt.v(1), 2.0, 1e-10);
  EXPECT_NEAR(opt.q(0, 1), 1.0, 1e-10);
  EXPECT_EQ(opt.policy(0, 1), 1.0);
  // Slip 0.4 from cell 0 moving right: the 4 moves each get 0.1 and right another 0.6; up,
  // down and left hit walls (stay). P(1 | 0, right) = 0.7, P(0 | 0, right) = 0.3.
  small.slip = 0.4;
  const rkhs::tabular::TabularMdp s = rkhs::tabular::Gridworld(small);
  EXPECT_NEAR(s.transitions.coeff(s.Row(0, 1), 1), 0.7, 1e-15);
  EXPECT_NEAR(s.transitions.coeff(s.Row(0, 1), 0), 0.3, 1e-15);
}

TEST(TabularMdpJson, RoundTripsExactly) {
  rkhs::tabular::TabularMdp mdp = rkhs::tabular::Garnet(6, 2, 3, 5);
  mdp.features = Eigen::MatrixXd::Random(12, 3);
  mdp.theta = Eigen::Vector3d(0.5, -1.25, 2.0);
  mdp.beta = 0.7;
  mdp.expert_occupancy = Eigen::MatrixXd::Constant(6, 2, 1.0 / 12);
  const std::string path = std::string(RKHS_BINARY_DIR) + "/envs_tabular_roundtrip.json";
  rkhs::tabular::SaveTabularMdpJson(path, mdp);
  const rkhs::tabular::TabularMdp back = rkhs::tabular::LoadTabularMdpJson(path);
  EXPECT_EQ(back.num_states, 6);
  EXPECT_EQ(back.gamma, mdp.gamma);
  EXPECT_EQ(Eigen::MatrixXd(back.transitions), Eigen::MatrixXd(mdp.transitions));
  EXPECT_EQ(back.initial, mdp.initial);
  EXPECT_EQ(back.features, mdp.features);
  EXPECT_EQ(back.theta, mdp.theta);
  EXPECT_EQ(back.beta, 0.7);
  EXPECT_EQ(back.expert_occupancy, mdp.expert_occupancy);
  // One-hot features are omitted and come back one-hot.
  const rkhs::tabular::TabularMdp k = rkhs::tabular::ParseTabularMdpJson(
      rkhs::tabular::TabularMdpToJson(rkhs::tabular::KakadeTwoStateMdp()));
  EXPECT_TRUE(k.one_hot_features());
  EXPECT_EQ(k.Rewards(), rkhs::tabular::KakadeTwoStateMdp().Rewards());
}

// Parses `text` and returns the error message ("" if it parsed).
std::string ErrorOf(const std::string& text) {
  try {
    rkhs::tabular::ParseTabularMdpJson(text, "case.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(TabularMdpJson, MalformedInputNamesTheOffendingStateAndAction) {
  const std::string head = R"({"num_states": 2, "num_actions": 2, "gamma": 0.9, )";
  const std::string tail = R"(, "initial": [0.5, 0.5], "theta": [1, 0, 2, 0]})";
  const std::string good = R"("transitions": [[[1, 0], [0, 1]], [[0, 1], [1, 0]]])";
  EXPECT_EQ(ErrorOf(head + good + tail), "");
  // A row that does not sum to 1: state 1, action 0.
  std::string m = ErrorOf(head + R"("transitions": [[[1, 0], [0, 1]], [[0, 0.9], [1, 0]]])" + tail);
  EXPECT_NE(m.find("case.json"), std::string::npos) << m;
  EXPECT_NE(m.find("(state 1, action 0)"), std::string::npos) << m;
  EXPECT_NE(m.find("sum to 0.9"), std::string::npos) << m;
  // A negative probability: state 0, action 1, next state 0.
  m = ErrorOf(head + R"("transitions": [[[1, 0], [-0.5, 1.5]], [[0, 1], [1, 0]]])" + tail);
  EXPECT_NE(m.find("(state 0, action 1), next state 0"), std::string::npos) << m;
  EXPECT_NE(m.find("negative"), std::string::npos) << m;
  // Wrong shapes: too few actions for state 1; too few next states for (0, 0).
  m = ErrorOf(head + R"("transitions": [[[1, 0], [0, 1]], [[0, 1]]])" + tail);
  EXPECT_NE(m.find("transitions[1] has 1 entries: must have num_actions = 2"), std::string::npos)
      << m;
  m = ErrorOf(head + R"("transitions": [[[1], [0, 1]], [[0, 1], [1, 0]]])" + tail);
  EXPECT_NE(m.find("transitions[0][0] (state 0, action 0) has 1 entries"), std::string::npos) << m;
  // initial not summing to 1, theta of the wrong length, a typo'd field, broken JSON.
  m = ErrorOf(head + good + R"(, "initial": [0.5, 0.6], "theta": [1, 0, 2, 0]})");
  EXPECT_NE(m.find("initial sums to 1.1"), std::string::npos) << m;
  m = ErrorOf(head + good + R"(, "initial": [0.5, 0.5], "theta": [1, 0]})");
  EXPECT_NE(m.find("theta has 2 entries"), std::string::npos) << m;
  m = ErrorOf(head + good + tail.substr(0, tail.size() - 1) + R"(, "gama": 0.9})");
  EXPECT_NE(m.find("unknown field \"gama\""), std::string::npos) << m;
  m = ErrorOf("{\"num_states\": 2,");
  EXPECT_NE(m.find("not valid JSON"), std::string::npos) << m;
  // A number beyond double (found by the fuzz corpus: nlohmann's out_of_range escaped).
  m = ErrorOf(R"({"num_states": 2, "num_actions": 2, "gamma": 1e309})");
  EXPECT_NE(m.find("not valid JSON"), std::string::npos) << m;
  EXPECT_NE(m.find("number overflow"), std::string::npos) << m;
  m = ErrorOf(R"({"num_states": 0, "num_actions": 2})");
  EXPECT_NE(m.find("num_states = 0"), std::string::npos) << m;
  EXPECT_THROW(rkhs::tabular::LoadTabularMdpJson("/nonexistent/case.json"), Error);
}

TEST(TabularMdp, BadPoliciesAreRejectedNamingTheState) {
  const rkhs::tabular::TabularMdp mdp = rkhs::tabular::KakadeTwoStateMdp();
  Eigen::MatrixXd pi(2, 2);
  pi << 0.5, 0.5, 0.6, 0.6;
  try {
    rkhs::tabular::EvaluatePolicy(mdp, pi);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("policy (state 1) sums to 1.2"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(rkhs::tabular::EvaluatePolicy(mdp, Eigen::MatrixXd::Constant(3, 2, 0.5)), Error);
}

}  // namespace mdp_test
}  // namespace rkhs::envs
