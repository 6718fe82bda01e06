// rkhs::rl::Environment throughput: steps/s per environment and backend, single-threaded (concrete
// type and through the virtual interface) and a batch of environments on 2 threads.
//
//   build-envs/bench/bench_envs --benchmark_counters_tabular=true
//
// Actions come from a precomputed random table (the generator is not timed); an episode that
// ends is reset inside the timed loop, as a training loop would.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <memory>
#include <random>
#include <vector>

#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {
namespace {

constexpr int kTable = 4096;  // power of two

std::vector<int> ActionTable(int num_actions, std::uint64_t seed) {
  std::mt19937_64 rng = rkhs::base::MakeGenerator(seed);
  std::vector<int> table(kTable);
  for (int& a : table) a = rkhs::base::UniformInt(rng, num_actions);
  return table;
}

// Random actions: CartPole's episodes end after ~20 steps, so resets are part of the measured
// cost; the concrete types' Advance skips the observation copy.
template <typename Env>
void StepConcrete(benchmark::State& state, Env env) {
  const std::vector<int> actions = ActionTable(env.spec().num_actions, 1);
  env.Reset(1);
  std::size_t i = 0;
  for (auto _ : state) {
    const rkhs::rl::StepOutcome out = env.Advance(actions[i++ & (kTable - 1)]);
    if (out.terminated) env.Reset();
    benchmark::DoNotOptimize(out);
  }
  state.counters["steps/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void StepVirtual(benchmark::State& state, std::unique_ptr<rkhs::rl::Environment> env) {
  const std::vector<int> actions = ActionTable(env->spec().num_actions, 1);
  Eigen::VectorXd obs(env->spec().obs_dim);
  env->Reset(1);
  std::size_t i = 0;
  for (auto _ : state) {
    const rkhs::rl::StepOutcome out = env->StepInto(actions[i++ & (kTable - 1)], obs);
    if (out.terminated || out.truncated) env->Reset();
    benchmark::DoNotOptimize(obs.data());
  }
  state.counters["steps/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

// A batch of 64 environments (made by name, rkhs::rl::TimeLimit included), stepped on 2 OpenMP
// threads with a static schedule: 32 environments per thread, `steps` steps each per iteration.
void StepBatch(benchmark::State& state, const std::string& name, EnvOptions options) {
  constexpr int kEnvs = 64;
  const int steps = static_cast<int>(state.range(0));
  std::vector<std::unique_ptr<rkhs::rl::Environment>> envs;
  for (int e = 0; e < kEnvs; ++e) {
    envs.push_back(MakeEnvironment(name, options));
    envs.back()->Reset(static_cast<std::uint64_t>(e));
  }
  const std::vector<int> actions = ActionTable(envs[0]->spec().num_actions, 2);
  const int obs_dim = envs[0]->spec().obs_dim;
  for (auto _ : state) {
#pragma omp parallel for num_threads(2) schedule(static)
    for (int e = 0; e < kEnvs; ++e) {
      Eigen::VectorXd obs(obs_dim);
      rkhs::rl::Environment& env = *envs[static_cast<std::size_t>(e)];
      for (int t = 0; t < steps; ++t) {
        const rkhs::rl::StepOutcome out =
            env.StepInto(actions[static_cast<std::size_t>(e * 131 + t) & (kTable - 1)], obs);
        if (out.terminated || out.truncated) env.Reset();
      }
      benchmark::DoNotOptimize(obs.data());
    }
  }
  state.counters["steps/s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * kEnvs * steps, benchmark::Counter::kIsRate);
}

EnvOptions Backend(const std::string& backend, int substeps = 0) {
  EnvOptions o;
  o.backend = backend;
  if (substeps != 0) o.Set("substeps", substeps);
  return o;
}

void BM_CartPoleAnalytic(benchmark::State& s) { StepConcrete(s, CartPole()); }
void BM_CartPoleAnalyticSemiImplicit(benchmark::State& s) {
  CartPole::Options o;
  o.integrator = EulerScheme::kSemiImplicit;
  StepConcrete(s, CartPole(o));
}
void BM_CartPoleBox2d(benchmark::State& s) {
  CartPoleBox2d::Options o;
  o.substeps = static_cast<int>(s.range(0));
  StepConcrete(s, CartPoleBox2d(o));
}
void BM_AcrobotAnalytic(benchmark::State& s) {
  Acrobot::Options o;
  o.substeps = static_cast<int>(s.range(0));
  StepConcrete(s, Acrobot(o));
}
void BM_AcrobotBox2d(benchmark::State& s) {
  AcrobotBox2d::Options o;
  o.substeps = static_cast<int>(s.range(0));
  StepConcrete(s, AcrobotBox2d(o));
}
void BM_Bandit(benchmark::State& s) {
  auto env = MakeEnvironment("bandit");
  StepVirtual(s, std::move(env));
}
void BM_VirtualCartPoleAnalytic(benchmark::State& s) {
  StepVirtual(s, MakeEnvironment("cartpole", Backend("analytic")));
}
void BM_VirtualCartPoleBox2d(benchmark::State& s) {
  StepVirtual(s, MakeEnvironment("cartpole", Backend("box2d")));
}
void BM_VirtualAcrobotAnalytic(benchmark::State& s) {
  StepVirtual(s, MakeEnvironment("acrobot", Backend("analytic")));
}
void BM_VirtualAcrobotBox2d(benchmark::State& s) {
  StepVirtual(s, MakeEnvironment("acrobot", Backend("box2d")));
}
void BM_Batch2ThreadsCartPoleAnalytic(benchmark::State& s) {
  StepBatch(s, "cartpole", Backend("analytic"));
}
void BM_Batch2ThreadsCartPoleBox2d(benchmark::State& s) {
  StepBatch(s, "cartpole", Backend("box2d"));
}
void BM_Batch2ThreadsAcrobotAnalytic(benchmark::State& s) {
  StepBatch(s, "acrobot", Backend("analytic"));
}
void BM_Batch2ThreadsAcrobotBox2d(benchmark::State& s) {
  StepBatch(s, "acrobot", Backend("box2d"));
}
void BM_Batch2ThreadsBandit(benchmark::State& s) { StepBatch(s, "bandit", EnvOptions{}); }

BENCHMARK(BM_CartPoleAnalytic);
BENCHMARK(BM_CartPoleAnalyticSemiImplicit);
BENCHMARK(BM_CartPoleBox2d)->Arg(1)->Arg(2);
BENCHMARK(BM_AcrobotAnalytic)->Arg(1)->Arg(10);
BENCHMARK(BM_AcrobotBox2d)->Arg(6)->Arg(10)->Arg(20);
BENCHMARK(BM_Bandit);
BENCHMARK(BM_VirtualCartPoleAnalytic);
BENCHMARK(BM_VirtualCartPoleBox2d);
BENCHMARK(BM_VirtualAcrobotAnalytic);
BENCHMARK(BM_VirtualAcrobotBox2d);
BENCHMARK(BM_Batch2ThreadsCartPoleAnalytic)->Arg(2000)->UseRealTime();
BENCHMARK(BM_Batch2ThreadsCartPoleBox2d)->Arg(200)->UseRealTime();
BENCHMARK(BM_Batch2ThreadsAcrobotAnalytic)->Arg(500)->UseRealTime();
BENCHMARK(BM_Batch2ThreadsAcrobotBox2d)->Arg(20)->UseRealTime();
BENCHMARK(BM_Batch2ThreadsBandit)->Arg(2000)->UseRealTime();

}  // namespace
}  // namespace rkhs::envs

BENCHMARK_MAIN();
