// Gram assembly: kernel evaluations/s and the write bandwidth of the n x m result.
//   ./build/bench/bench_kernels --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <omp.h>

#include "bench_common.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace {

using rkhs::bench::NormalMatrix;

// Arguments: n, d, kernel type, threads.
void BM_Gram(benchmark::State& state) {
  const Eigen::Index n = state.range(0), d = state.range(1);
  rkhs::kernels::KernelParams p;
  p.type = static_cast<rkhs::kernels::KernelType>(state.range(2));
  p.bandwidth = 1.5;
  const int threads = static_cast<int>(state.range(3));
  omp_set_num_threads(threads);
  const rkhs::kernels::Kernel k(p);
  const Eigen::MatrixXd X = NormalMatrix(n, d, 1);
  Eigen::MatrixXd G(n, n);
  G.setZero();  // touch the pages once outside the timed loop (first writes are slow here)
  for (auto _ : state) {
    k.Gram(X, X, G);
    benchmark::DoNotOptimize(G.data());
    benchmark::ClobberMemory();
  }
  const double entries = static_cast<double>(n) * static_cast<double>(n);
  state.counters["kernel_evals/s"] =
      benchmark::Counter(entries, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["write_GB/s"] =
      benchmark::Counter(entries * 8e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["gemm_GFLOP/s"] =
      benchmark::Counter(2.0 * entries * d * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(std::string(rkhs::base::EnumName(p.type)) + " threads=" + std::to_string(threads));
}

void GramArgs(benchmark::internal::Benchmark* b) {
  using rkhs::kernels::KernelType;
  for (int threads : {1, 2})
    for (auto type : {KernelType::kGaussian, KernelType::kMatern32, KernelType::kWendland})
      for (int d : {4, 6})
        for (int n : {1000, 2000, 4000, 8000}) b->Args({n, d, static_cast<int>(type), threads});
}
BENCHMARK(BM_Gram)->Apply(GramArgs)->Unit(benchmark::kMillisecond)->UseRealTime();

// State-action Gram with A actions (samples grouped by action): only the A diagonal blocks.
void BM_StateActionGram(benchmark::State& state) {
  const Eigen::Index n = state.range(0);
  const int A = static_cast<int>(state.range(1));
  omp_set_num_threads(static_cast<int>(state.range(2)));
  const rkhs::kernels::StateActionKernel k(rkhs::kernels::Kernel{}, A);
  const Eigen::MatrixXd X = NormalMatrix(n, 4, 2);
  Eigen::VectorXi a(n);
  for (Eigen::Index i = 0; i < n; ++i) a[i] = static_cast<int>(i * A / n);  // grouped
  Eigen::MatrixXd G(n, n);
  G.setZero();
  for (auto _ : state) {
    k.Gram(X, a, X, a, G);
    benchmark::DoNotOptimize(G.data());
  }
  state.counters["kernel_evals/s"] = benchmark::Counter(
      static_cast<double>(n) * n / A, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["write_GB/s"] = benchmark::Counter(static_cast<double>(n) * n * 8e-9,
                                                    benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_StateActionGram)
    ->ArgsProduct({{2000, 8000}, {1, 2}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
