// Benchmarks of the rollout hot path of RKHS-PPO: evaluating pi(. | s) over every stored centre.
//   BM_LogitsAtExact        one state, exact policy of K terms x 1000 centres (per-batch
//                           standardizers, as in training): the cost per rollout step
//   BM_LogitsBatchExact     1000 states at once (the GEMM-shaped batch path)
//   BM_LogitsAtDictionary   one state, dictionary of m states (cost independent of K)
//   BM_TrainCartPole        whole RKHS-PPO iterations on CartPole (prototype setting)
//   BM_LandmarkFitQ         one landmark-span fit (rkhs/policy/landmark_span.hpp) of a replay of
//                           n transitions on m atoms, 2 actions: the per-iteration cost once the
//                           dictionary and the replay are full (args: n, m); counter GFLOP/s of
//                           the pi-dependent product Phi^T G (n m^2 / A multiply-adds)
// Counters: kernel evaluations per second (centres x states / time), env steps per second.
#include <benchmark/benchmark.h>

#include <random>

#include "rkhs/rl/environment.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/landmark_span.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/softmax_policy.hpp"

namespace {

using rkhs::kernels::KernelExpansion;
using rkhs::policy::SoftmaxPolicy;

// n CartPole-like states in 4-d, row by row: positions N(0, 0.05^2), velocities N(0, 0.5^2).
Eigen::MatrixXd States(int n, std::mt19937_64& rng, std::normal_distribution<double>& normal) {
  Eigen::MatrixXd X(n, 4);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 4; ++k) X(i, k) = (k % 2 ? 0.5 : 0.05) * normal(rng);
  return X;
}

// A CartPole-like Q expansion: 1000 centres in 4-d, standardized on their own batch.
rkhs::kernels::KernelExpansion Term(std::uint64_t seed, int n = 1000) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  const Eigen::MatrixXd raw = States(n, rng, normal);
  rkhs::kernels::KernelExpansion e;
  e.kernel = rkhs::kernels::StateActionKernel(rkhs::kernels::Kernel(), 2);
  e.standardizer = rkhs::kernels::Standardizer::Fit(raw);
  e.centers = e.standardizer.Apply(raw);
  e.center_actions.resize(n);
  e.coefficients.resize(n);
  for (int i = 0; i < n; ++i) {
    e.center_actions[i] = static_cast<int>(rng() % 2);
    e.coefficients[i] = normal(rng);
  }
  return e;
}

SoftmaxPolicy ExactPolicy(int terms) {
  SoftmaxPolicy pi(2, 4);
  for (int k = 0; k < terms; ++k) pi.AddStep(Term(100 + k), 0.1);
  return pi;
}

Eigen::MatrixXd Queries(int n) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  return States(n, rng, normal);
}

// The timed loop of the one-state benchmarks: one pi.LogitsAt per iteration, cycling over 256
// query states.
void TimeLogitsAt(benchmark::State& state, const SoftmaxPolicy& pi) {
  const Eigen::MatrixXd X = Queries(256);
  Eigen::VectorXd l(2);
  Eigen::Index i = 0;
  for (auto _ : state) {
    pi.LogitsAt(X.row(i).transpose(), l);
    benchmark::DoNotOptimize(l.data());
    i = (i + 1) % X.rows();
  }
}

void BM_LogitsAtExact(benchmark::State& state) {
  const int terms = static_cast<int>(state.range(0));
  const SoftmaxPolicy pi = ExactPolicy(terms);
  TimeLogitsAt(state, pi);
  state.counters["centres"] = static_cast<double>(pi.num_centers());
  state.counters["kernel_evals/s"] = benchmark::Counter(
      static_cast<double>(pi.num_centers()) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LogitsAtExact)->RangeMultiplier(2)->Range(1, 32);

void BM_LogitsBatchExact(benchmark::State& state) {
  const int terms = static_cast<int>(state.range(0));
  const SoftmaxPolicy pi = ExactPolicy(terms);
  const Eigen::MatrixXd X = Queries(1000);
  for (auto _ : state) {
    Eigen::MatrixXd F = pi.Logits(X);
    benchmark::DoNotOptimize(F.data());
  }
  state.counters["kernel_evals/s"] =
      benchmark::Counter(static_cast<double>(pi.num_centers()) * X.rows() * state.iterations(),
                         benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LogitsBatchExact)->RangeMultiplier(2)->Range(1, 32)->Unit(benchmark::kMillisecond);

void BM_LogitsAtDictionary(benchmark::State& state) {
  const int m = static_cast<int>(state.range(0));
  SoftmaxPolicy::Options o;
  o.representation = rkhs::policy::Representation::kDictionary;
  SoftmaxPolicy pi(2, 4, o);
  const rkhs::kernels::KernelExpansion first = Term(100);
  pi.SetDictionary(first.kernel, first.standardizer, Queries(m));
  for (int k = 0; k < 8; ++k) pi.AddStep(Term(100 + k), 0.1);
  TimeLogitsAt(state, pi);
  state.counters["kernel_evals/s"] =
      benchmark::Counter(static_cast<double>(m) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LogitsAtDictionary)->RangeMultiplier(2)->Range(128, 1024);

void BM_TrainCartPole(benchmark::State& state) {
  const auto env = rkhs::envs::MakeEnvironment("cartpole");
  rkhs::policy::RkhsPpo::Options o;
  o.max_iterations = static_cast<int>(state.range(0));
  o.eval_every = 0;
  o.seed = 1;
  std::int64_t steps = 0;
  for (auto _ : state) {
    rkhs::policy::RkhsPpo ppo(o);
    const auto s = ppo.Train(*env);
    steps += s.env_steps;
    benchmark::DoNotOptimize(s.final_mean_return);
  }
  state.counters["env_steps/s"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_TrainCartPole)->Arg(5)->Arg(8)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_LandmarkFitQ(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), m = static_cast<int>(state.range(1));
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0.0, 1.0);
  rkhs::kernels::KernelParams kp;
  kp.type = rkhs::kernels::KernelType::kGaussian;
  kp.bandwidth = 1.0;
  // Atoms: m states of 4-d N(0, 1), alternating actions (tiny threshold: all independent).
  rkhs::policy::LandmarkDictionary dict(rkhs::kernels::Kernel(kp), 2, 4, 1e-12, m);
  while (dict.size() < m) {
    Eigen::VectorXd s(4);
    for (int k = 0; k < 4; ++k) s[k] = 2.0 * normal(rng);
    dict.Offer(s, static_cast<int>(dict.size() % 2));
  }
  rkhs::policy::LandmarkSpanFit fit(2, rkhs::kernels::Standardizer::Identity(4), 1e-4, 0.99);
  fit.Sync(dict);
  for (int b = 0; b < n / 1000; ++b) {
    rkhs::base::Transitions t;
    t.num_actions = 2;
    t.states = Eigen::MatrixXd(1000, 4);
    t.next_states = Eigen::MatrixXd(1000, 4);
    for (Eigen::Index i = 0; i < t.states.size(); ++i)
      t.states.data()[i] = normal(rng), t.next_states.data()[i] = normal(rng);
    t.actions = Eigen::VectorXi(1000);
    for (int i = 0; i < 1000; ++i) t.actions[i] = i % 2;
    t.rewards = Eigen::VectorXd::Ones(1000);
    t.done = Eigen::VectorXd::Zero(1000);
    fit.AddBatch(dict, t);
  }
  const Eigen::VectorXd theta = Eigen::VectorXd::Constant(m, 0.1);
  Eigen::VectorXd alpha;
  for (auto _ : state) {
    const auto rep = fit.FitQ(dict, theta, Eigen::VectorXd(), alpha);
    benchmark::DoNotOptimize(rep.relative_residual);
  }
  const double flops = 2.0 * n * (m / 2.0) * m;
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_LandmarkFitQ)
    ->Args({4000, 400})
    ->Args({10000, 800})
    ->Args({20000, 1000})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
