// Fixed-point KRR solvers on the generated CartPole-like data set
// (rkhs/envs/synthetic_transitions.hpp, seed 1): lambda n = 10, gamma = 0.99, Gaussian kernel of
// bandwidth 1 on standardized states, expected next action — the reference setting of
// docs/design.md §3. sparse-lu uses a Wendland kernel (support radius 1). Each benchmark refits one
// FixedPointKrr (its workspace is allocated by a warm-up fit outside the timed loop, as in repeated
// policy evaluation).
//   ./build/bench/bench_solvers --benchmark_filter=-Large --benchmark_counters_tabular=true
//   ./build/bench/bench_solvers --benchmark_filter=Large    # n = 1e5 and 1e6: slow (see below)
// Counters: kernel_evals/s = kernel evaluations / assembly time (matrix-free: / the whole fit,
// whose products evaluate the kernel); LU GFLOP/s =
// (2/3) n^3 / (fit time - assembly time); iterations as in SolveReport (products with A for
// Krylov); converged = 1 only if every timed fit converged. "CPU" is the CPU time of all
// threads (MeasureProcessCPUTime): on a shared machine, CPU / threads estimates the wall time
// the fit would take on idle cores.
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>
#include <string>

#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"

namespace {

using rkhs::base::Transitions;
using rkhs::eval::FixedPointKrr;
using rkhs::eval::SolverType;
using rkhs::kernels::KernelType;

const rkhs::base::Transitions& Data(int n) {
  static std::map<int, std::unique_ptr<rkhs::base::Transitions>> cache;
  auto& slot = cache[n];
  if (!slot)
    slot = std::make_unique<rkhs::base::Transitions>(rkhs::envs::MakeCartPoleLikeTransitions(n, 1));
  return *slot;
}

rkhs::kernels::StateActionKernel MakeKernel(KernelType type) {
  rkhs::kernels::KernelParams p;
  p.type = type;
  p.bandwidth = 1.0;
  return rkhs::kernels::StateActionKernel(rkhs::kernels::Kernel(p), 2);
}

FixedPointKrr::Options ReferenceOptions(SolverType solver, int n) {
  FixedPointKrr::Options o;
  o.solver = solver;
  o.lambda = 10.0 / n;
  o.gamma = 0.99;
  o.standardize = true;
  return o;
}

struct Totals {
  double seconds = 0.0, assembly = 0.0, evaluations = 0.0, iterations = 0.0;
  double worst_residual = 0.0, nonzeros = 0.0;
  int fits = 0;
  bool converged = true, reused = true;
};

// Times Fit; warm_up = false for the large runs (one fit only).
Totals FitLoop(benchmark::State& state, const FixedPointKrr::Options& options,
               const rkhs::base::Transitions& data, const rkhs::kernels::StateActionKernel& kernel,
               bool warm_up = true, bool fresh_object = false) {
  const bool evaluations_in_assembly = !options.matrix_free;
  auto krr = std::make_unique<FixedPointKrr>(options);
  if (warm_up) krr->Fit(data, kernel);
  Totals t;
  for (auto _ : state) {
    if (fresh_object) krr = std::make_unique<FixedPointKrr>(options);
    const rkhs::eval::SolveReport r = krr->Fit(data, kernel);
    benchmark::DoNotOptimize(krr->expansion().coefficients.data());
    t.seconds += r.seconds;
    t.assembly += r.assembly_seconds;
    t.evaluations += r.kernel_evaluations;
    t.iterations += r.iterations;
    t.worst_residual = std::max(t.worst_residual, r.relative_residual);
    t.nonzeros = static_cast<double>(r.nonzeros);
    t.converged = t.converged && r.converged;
    t.reused = t.reused && r.symbolic_reused;
    ++t.fits;
  }
  state.counters["kernel_evals/s"] =
      t.evaluations / (evaluations_in_assembly ? t.assembly : t.seconds);
  state.counters["assembly_s"] = t.assembly / t.fits;
  state.counters["iterations"] = t.iterations / t.fits;
  state.counters["rel_residual"] = t.worst_residual;
  state.counters["converged"] = t.converged ? 1.0 : 0.0;
  return t;
}

void BM_DenseLu(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Totals t = FitLoop(state, ReferenceOptions(SolverType::kDenseLu, n), Data(n),
                           MakeKernel(KernelType::kGaussian));
  const double flops = 2.0 / 3.0 * n * static_cast<double>(n) * n;
  state.counters["LU_GFLOP/s"] = flops * t.fits / (t.seconds - t.assembly) * 1e-9;
}

// KGD at eta = 1/n for a fixed 200 steps: the cost per step (one dense product with A).
// Reaching 1e-10 takes ~4700 steps at n = 2000 (BM_KernelGdToTolerance).
void BM_KernelGd200Steps(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  FixedPointKrr::Options o = ReferenceOptions(SolverType::kKernelGd, n);
  o.max_iterations = 200;
  const Totals t = FitLoop(state, o, Data(n), MakeKernel(KernelType::kGaussian));
  state.counters["ms/step"] = 1e3 * (t.seconds - t.assembly) / t.iterations;
  state.SetLabel("200 steps, not to tolerance");
}

void BM_KernelGdToTolerance(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  FitLoop(state, ReferenceOptions(SolverType::kKernelGd, n), Data(n),
          MakeKernel(KernelType::kGaussian), /*warm_up=*/false);
}

void Krylov(benchmark::State& state, SolverType solver, bool matrix_free, bool warm_up = true) {
  const int n = static_cast<int>(state.range(0));
  FixedPointKrr::Options o = ReferenceOptions(solver, n);
  o.matrix_free = matrix_free;
  FitLoop(state, o, Data(n), MakeKernel(KernelType::kGaussian), warm_up);
}
void BM_Gmres(benchmark::State& state) { Krylov(state, SolverType::kGmres, false); }
void BM_Bicgstab(benchmark::State& state) { Krylov(state, SolverType::kBicgstab, false); }
void BM_GmresMatrixFree(benchmark::State& state) { Krylov(state, SolverType::kGmres, true); }
void BM_BicgstabMatrixFree(benchmark::State& state) { Krylov(state, SolverType::kBicgstab, true); }
void BM_Large_GmresMatrixFree(benchmark::State& state) {
  Krylov(state, SolverType::kGmres, true, /*warm_up=*/false);
}

// Refits with the symbolic analysis reused (the warm-up fit computed it) ...
void BM_SparseLu(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Totals t = FitLoop(state, ReferenceOptions(SolverType::kSparseLu, n), Data(n),
                           MakeKernel(KernelType::kWendland));
  state.counters["nnz/row"] = t.nonzeros / n;
  state.counters["symbolic_reused"] = t.reused ? 1.0 : 0.0;
}
// ... and first fits, analysis included.
void BM_SparseLuFirstFit(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Totals t = FitLoop(state, ReferenceOptions(SolverType::kSparseLu, n), Data(n),
                           MakeKernel(KernelType::kWendland), false, /*fresh_object=*/true);
  state.counters["nnz/row"] = t.nonzeros / n;
}

// Support radius shrunk as n^(-1/4) (d = 4) so that rows keep ~27 non-zeros at every n: the
// regime where a sparse factorization pays (a fixed radius makes rows denser as n grows).
void SparseLuFixedDensity(benchmark::State& state, bool warm_up) {
  const int n = static_cast<int>(state.range(0));
  rkhs::kernels::KernelParams p;
  p.type = KernelType::kWendland;
  p.bandwidth = std::pow(1000.0 / n, 0.25);
  const rkhs::kernels::StateActionKernel kernel(rkhs::kernels::Kernel(p), 2);
  const Totals t =
      FitLoop(state, ReferenceOptions(SolverType::kSparseLu, n), Data(n), kernel, warm_up);
  state.counters["nnz/row"] = t.nonzeros / n;
}
void BM_SparseLuFixedDensity(benchmark::State& state) { SparseLuFixedDensity(state, true); }
void BM_Large_SparseLuFixedDensity(benchmark::State& state) { SparseLuFixedDensity(state, false); }

void Nystrom(benchmark::State& state, bool warm_up) {
  const int n = static_cast<int>(state.range(0));
  FixedPointKrr::Options o = ReferenceOptions(SolverType::kNystrom, n);
  o.landmarks = static_cast<int>(state.range(1));
  const Totals t = FitLoop(state, o, Data(n), MakeKernel(KernelType::kGaussian), warm_up);
  // Flops of the projected-system GEMMs: Phi^T [Phi - gamma Phi'] with Phi's rows on their own
  // action's m_a = m/2 landmarks and the expected form's Phi' on all m: 2 n (m/2) m.
  const double m = static_cast<double>(std::min(o.landmarks, n));
  state.counters["gemm_GFLOP/s"] = 2.0 * n * (m / 2.0) * m * t.fits / t.assembly * 1e-9;
}
void BM_Nystrom(benchmark::State& state) { Nystrom(state, true); }
void BM_Large_Nystrom(benchmark::State& state) { Nystrom(state, false); }

// Milliseconds of wall time, and the CPU time of the whole process (the solvers' OpenMP threads).
void Timed(benchmark::internal::Benchmark* b) {
  b->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
}
// As Timed, one iteration a row (each takes seconds or more).
void TimedOnce(benchmark::internal::Benchmark* b) { Timed(b->Iterations(1)); }
void DenseSizes(benchmark::internal::Benchmark* b) {
  for (int n : {1000, 2000, 4000, 8000}) b->Arg(n);
  Timed(b);
}
BENCHMARK(BM_DenseLu)->Apply(DenseSizes);
BENCHMARK(BM_KernelGd200Steps)->Apply(DenseSizes);
BENCHMARK(BM_KernelGdToTolerance)->Arg(1000)->Arg(2000)->Apply(TimedOnce);
BENCHMARK(BM_Gmres)->Apply(DenseSizes);
BENCHMARK(BM_Bicgstab)->Apply(DenseSizes);
BENCHMARK(BM_GmresMatrixFree)->Apply(DenseSizes);
BENCHMARK(BM_BicgstabMatrixFree)->Apply(DenseSizes);
BENCHMARK(BM_SparseLu)->Apply(DenseSizes);
BENCHMARK(BM_SparseLuFirstFit)->Apply(DenseSizes);
BENCHMARK(BM_SparseLuFixedDensity)->Apply(DenseSizes);
BENCHMARK(BM_Nystrom)
    ->Args({1000, 1000})
    ->Args({2000, 1000})
    ->Args({4000, 1000})
    ->Args({8000, 1000})
    ->Apply(Timed);
// n = 1e5 and 1e6. Matrix-free GMRES costs O(n^2) kernel evaluations per product (1.5e10 at
// n = 1e5, 1.5e12 at n = 1e6): minutes at 1e5, far beyond a benchmark run at 1e6 on two cores.
BENCHMARK(BM_Large_GmresMatrixFree)->Arg(100000)->Arg(1000000)->Apply(TimedOnce);
BENCHMARK(BM_Large_SparseLuFixedDensity)->Arg(100000)->Arg(1000000)->Apply(TimedOnce);
BENCHMARK(BM_Large_Nystrom)->Args({100000, 1000})->Args({1000000, 1000})->Apply(TimedOnce);

}  // namespace

BENCHMARK_MAIN();
