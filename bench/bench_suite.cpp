// The performance suite: the machine's own peaks, then every kernel of the toolkit
// measured against them, in one process.
//
//   ./build/bench/bench_suite --benchmark_out=suite.json --benchmark_out_format=json
//   ./build/bench/bench_suite --benchmark_filter=-Scale      # skip the n >= 10^4 solver rows
//   /usr/bin/python3 bench/report.py suite.json --markdown docs/perf/table.md
//       --plot docs/figures/perf_solvers.png      # (one line with the one above)
//
// Before any benchmark runs, main() measures the peaks (Eigen DGEMM at n = 4000 and a STREAM
// triad, on 1 and 2 threads) and keeps them in statics; every row then reports the fraction of
// the peak that bounds it:
//   bound = flop   GFLOP/s / DGEMM peak of the same thread count (GEMM, LU, Nystrom normal eq.)
//   bound = bw     bytes/s / triad peak of the same thread count (Gram writes, matrix-vector
//                  products: both stream n^2 doubles through memory once)
// Counters (per row, rates per second of wall time):
//   GFLOP/s, GB/s, kernel_evals/s, pct_peak (of the bound above), rss_MiB (peak resident set of
//   the process during the row, after resetting the high-water mark), added_MiB (that peak minus
//   the resident set when the row started).
// Data sets are built outside the timed loops; n x n buffers are allocated and touched once.
// Names are Family/what/key:value/...; rows with n >= 10^4 start with "Scale/" so that
// --benchmark_filter=-Scale leaves them out and --benchmark_filter=Scale/Nystrom picks one.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"
#include "rkhs/policy/softmax_policy.hpp"

#ifdef EIGEN_USE_BLAS
extern "C" void openblas_set_num_threads(int);
#endif

namespace {

using Clock = std::chrono::steady_clock;
using rkhs::kernels::KernelType;

// ---- machine peaks -------------------------------------------------------------------------

constexpr Eigen::Index kPeakGemmN = 4000;
// Triad arrays: 3 x 128 MiB, far beyond the last-level cache.
constexpr Eigen::Index kTriadLength = Eigen::Index{1} << 24;

struct Peaks {
  double gemm_gflops[3] = {0.0, 0.0, 0.0};  // by thread count 1, 2
  double triad_gbs[3] = {0.0, 0.0, 0.0};
};
Peaks g_peaks;  // filled by MeasurePeaks() in main() before any benchmark

void SetThreads(int threads) {
  omp_set_num_threads(threads);
  Eigen::setNbThreads(threads);
#ifdef EIGEN_USE_BLAS
  openblas_set_num_threads(threads);
#endif
}

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

using rkhs::bench::NormalMatrix;

// a = b + s c over fixed static chunks.
void Triad(std::vector<double>& a, const std::vector<double>& b, const std::vector<double>& c,
           double s) {
  const Eigen::Index n = static_cast<Eigen::Index>(a.size());
  double* pa = a.data();
  const double* pb = b.data();
  const double* pc = c.data();
#pragma omp parallel for schedule(static)
  for (Eigen::Index i = 0; i < n; ++i) pa[i] = pb[i] + s * pc[i];
}

// Buffers of the triad, allocated and touched once (first writes to fresh pages are slow here).
struct TriadBuffers {
  std::vector<double> a, b, c;
  TriadBuffers() : a(kTriadLength, 0.0), b(kTriadLength, 1.0), c(kTriadLength, 2.0) {}
};

double TriadBytes() { return 3.0 * 8.0 * static_cast<double>(kTriadLength); }

void MeasurePeaks() {
  const Eigen::MatrixXd A = NormalMatrix(kPeakGemmN, kPeakGemmN, 11);
  const Eigen::MatrixXd B = NormalMatrix(kPeakGemmN, kPeakGemmN, 12);
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(kPeakGemmN, kPeakGemmN);
  const double flops = 2.0 * std::pow(static_cast<double>(kPeakGemmN), 3);
  {
    TriadBuffers t;
    for (int threads : {1, 2}) {
      SetThreads(threads);
      double best = 1e300;
      for (int rep = 0; rep < 10; ++rep) {
        const auto t0 = Clock::now();
        Triad(t.a, t.b, t.c, 3.0);
        best = std::min(best, Seconds(t0));
      }
      g_peaks.triad_gbs[threads] = TriadBytes() / best * 1e-9;
    }
  }  // triad buffers freed: they must not inflate the resident set of later rows
  for (int threads : {1, 2}) {
    SetThreads(threads);
    double best = 1e300;
    for (int rep = 0; rep < 2; ++rep) {
      const auto t0 = Clock::now();
      C.noalias() = A * B;
      benchmark::DoNotOptimize(C.data());
      best = std::min(best, Seconds(t0));
    }
    g_peaks.gemm_gflops[threads] = flops / best * 1e-9;
  }
  std::fprintf(stderr,
               "peaks: DGEMM n=%ld %.1f GFLOP/s (1 thread) %.1f GFLOP/s (2 threads); triad %.1f "
               "GB/s (1 thread) %.1f GB/s (2 threads)\n",
               static_cast<long>(kPeakGemmN), g_peaks.gemm_gflops[1], g_peaks.gemm_gflops[2],
               g_peaks.triad_gbs[1], g_peaks.triad_gbs[2]);
}

// ---- resident memory ----------------------------------------------------------------------

// A field of /proc/self/status in KiB (VmRSS, VmHWM); -1 if unreadable.
double ProcStatusKiB(const std::string& field) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(field + ":", 0) == 0) return std::atof(line.c_str() + field.size() + 1);
  return -1.0;
}

// Resets the peak-RSS high-water mark to the current resident set (Linux: clear_refs 5), so
// that VmHWM afterwards is the peak of the row alone.
void ResetPeakRss() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
}

// Records the resident-memory counters of a row: call MemoryProbe at the start (before the data
// are built) and Finish at the end.
class MemoryProbe {
 public:
  MemoryProbe() {
    ResetPeakRss();
    start_kib_ = ProcStatusKiB("VmRSS");
  }
  void Finish(benchmark::State& state) const {
    const double hwm = ProcStatusKiB("VmHWM");
    state.counters["rss_MiB"] = hwm / 1024.0;
    state.counters["added_MiB"] = (hwm - start_kib_) / 1024.0;
  }

 private:
  double start_kib_ = 0.0;
};

// ---- counters ------------------------------------------------------------------------------

constexpr auto kRate = benchmark::Counter::kIsIterationInvariantRate;
// The integer parameters of a row (its name carries them as key:value).
using Args = std::vector<int64_t>;

void SetFlopCounters(benchmark::State& state, double flops_per_iteration, int threads) {
  state.counters["GFLOP/s"] = benchmark::Counter(flops_per_iteration * 1e-9, kRate);
  // pct_peak = 100 * achieved / peak, as an iteration-invariant rate scaled by 100 / peak.
  state.counters["pct_peak"] =
      benchmark::Counter(flops_per_iteration * 1e-9 * 100.0 / g_peaks.gemm_gflops[threads], kRate);
}

void SetBandwidthCounters(benchmark::State& state, double bytes_per_iteration, int threads) {
  state.counters["GB/s"] = benchmark::Counter(bytes_per_iteration * 1e-9, kRate);
  state.counters["pct_peak"] =
      benchmark::Counter(bytes_per_iteration * 1e-9 * 100.0 / g_peaks.triad_gbs[threads], kRate);
}

void SetEvaluationCounter(benchmark::State& state, double evaluations_per_iteration) {
  state.counters["kernel_evals/s"] = benchmark::Counter(evaluations_per_iteration, kRate);
}

// ---- 1. peaks as rows ----------------------------------------------------------------------

void BM_PeakDgemm(benchmark::State& state, const Args& arg) {
  const int threads = static_cast<int>(arg[0]);
  const Eigen::Index n = kPeakGemmN;
  MemoryProbe memory;
  const Eigen::MatrixXd A = NormalMatrix(n, n, 11), B = NormalMatrix(n, n, 12);
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(n, n);
  SetThreads(threads);
  for (auto _ : state) {
    C.noalias() = A * B;
    benchmark::DoNotOptimize(C.data());
    benchmark::ClobberMemory();
  }
  SetFlopCounters(state, 2.0 * std::pow(static_cast<double>(n), 3), threads);
  memory.Finish(state);
  state.SetLabel("bound=flop");
}

void BM_PeakTriad(benchmark::State& state, const Args& arg) {
  const int threads = static_cast<int>(arg[0]);
  MemoryProbe memory;
  TriadBuffers t;
  SetThreads(threads);
  for (auto _ : state) {
    Triad(t.a, t.b, t.c, 3.0);
    benchmark::DoNotOptimize(t.a.data());
    benchmark::ClobberMemory();
  }
  SetBandwidthCounters(state, TriadBytes(), threads);
  memory.Finish(state);
  state.SetLabel("bound=bw");
}

// Eigen's partial-pivot LU alone (the backend decision: Eigen's kernels vs OpenBLAS under
// EIGEN_USE_BLAS), on a Gaussian Gram plus a ridge; the factor storage is reused across
// iterations as FixedPointKrr does. Arguments: n, threads, and (third, optional) 1 for a matrix
// of standard normal entries instead: the Gram plus ridge is diagonally dominant at this ridge
// (diagonal 1 + 1e-3 n against entries <= 1), so partial pivoting swaps no rows there, while
// the normal matrix swaps at almost every column, as the fixed-point system K + lambda n I -
// gamma C (not symmetric) does in part: the two bracket the bare LU of a fit's own system.
void BM_LuFactor(benchmark::State& state, const Args& arg) {
  const Eigen::Index n = arg[0];
  const int threads = static_cast<int>(arg[1]);
  const bool pivoting = arg.size() > 2 && arg[2] == 1;
  MemoryProbe memory;
  Eigen::MatrixXd A(n, n);
  if (pivoting) {
    A = NormalMatrix(n, n, 4);
  } else {
    const Eigen::MatrixXd X = NormalMatrix(n, 4, 3);
    rkhs::kernels::Kernel().Gram(X, X, A);
    A.diagonal().array() += 1e-3 * static_cast<double>(n);
  }
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(A);  // allocates and touches the factor storage
  SetThreads(threads);
  for (auto _ : state) {
    lu.compute(A);
    benchmark::DoNotOptimize(lu.matrixLU().data());
  }
  SetFlopCounters(state, 2.0 / 3.0 * std::pow(static_cast<double>(n), 3), threads);
  memory.Finish(state);
  state.SetLabel("bound=flop");
}

// ---- 2. Gram assembly ----------------------------------------------------------------------

rkhs::kernels::Kernel MakeKernel(KernelType type) {
  rkhs::kernels::KernelParams p;
  p.type = type;
  p.bandwidth = 1.5;
  return rkhs::kernels::Kernel(p);
}

// Arguments: kernel type, d, actions, n, threads. Square Gram of n points; with 2 actions the
// samples are grouped by action, so the state-action Gram evaluates the two diagonal blocks
// (n^2 / 2 kernel values) and zero-fills the rest. Every row writes n^2 doubles once.
void BM_Gram(benchmark::State& state, const Args& arg) {
  const auto type = static_cast<KernelType>(arg[0]);
  const Eigen::Index d = arg[1];
  const int actions = static_cast<int>(arg[2]);
  const Eigen::Index n = arg[3];
  const int threads = static_cast<int>(arg[4]);
  MemoryProbe memory;
  const rkhs::kernels::StateActionKernel k(MakeKernel(type), actions);
  const Eigen::MatrixXd X = NormalMatrix(n, d, 1);
  Eigen::VectorXi a(n);
  for (Eigen::Index i = 0; i < n; ++i) a[i] = static_cast<int>(i * actions / n);
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(n, n);  // pages touched outside the timed loop
  SetThreads(threads);
  for (auto _ : state) {
    if (actions == 1)
      k.state_kernel().Gram(X, X, G);
    else
      k.Gram(X, a, X, a, G);
    benchmark::DoNotOptimize(G.data());
    benchmark::ClobberMemory();
  }
  const double entries = static_cast<double>(n) * static_cast<double>(n);
  SetEvaluationCounter(state, entries / actions);
  SetBandwidthCounters(state, 8.0 * entries, threads);
  // GEMM part of the assembly only (2 d flops per evaluated entry); the bound is the write.
  state.counters["GFLOP/s"] = benchmark::Counter(2.0 * d * entries / actions * 1e-9, kRate);
  memory.Finish(state);
  state.SetLabel("bound=bw");
}

// The Gram's output alone: n x n doubles written into the same reused buffer as BM_Gram's (the
// columns split over the threads as the Gram's tiles are), nothing computed: with vector stores
// of a constant (third argument 0), or glibc's memset of each thread's column range (1; it
// switches to non-temporal stores for large sizes). Its time is what a Gram that wrote at the
// machine's speed would take: the write bound measured as a write (no reads), beside the
// triad's 8 n^2 / GB/s estimate. Arguments: n, threads, variant.
void BM_GramWriteOnly(benchmark::State& state, const Args& arg) {
  const Eigen::Index n = arg[0];
  const int threads = static_cast<int>(arg[1]);
  const bool use_memset = arg.size() > 2 && arg[2] == 1;
  MemoryProbe memory;
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(n, n);  // pages touched outside the timed loop
  SetThreads(threads);
  double value = 0.0;
  for (auto _ : state) {
    value += 1.0;
    if (use_memset) {
#pragma omp parallel
      {
        const int t = omp_get_thread_num(), T = omp_get_num_threads();
        const Eigen::Index first = n * t / T, last = n * (t + 1) / T;
        if (last > first)
          std::memset(G.col(first).data(), static_cast<int>(value) & 0x7f,
                      sizeof(double) * static_cast<std::size_t>(n * (last - first)));
      }
    } else {
#pragma omp parallel for schedule(static)
      for (Eigen::Index j = 0; j < n; ++j) G.col(j).setConstant(value);
    }
    benchmark::DoNotOptimize(G.data());
    benchmark::ClobberMemory();
  }
  SetBandwidthCounters(state, 8.0 * static_cast<double>(n) * static_cast<double>(n), threads);
  memory.Finish(state);
  state.SetLabel("bound=bw");
}

// The same square Gram (one action) into a FRESH n x n matrix every call (the returning
// overload, as a caller without a buffer gets it): the first writes to new pages are part of the
// time. Beside BM_Gram's reused buffer, the difference is the cost of fresh memory.
void BM_GramFresh(benchmark::State& state, const Args& arg) {
  const auto type = static_cast<KernelType>(arg[0]);
  const Eigen::Index d = arg[1];
  const Eigen::Index n = arg[3];
  const int threads = static_cast<int>(arg[4]);
  MemoryProbe memory;
  const rkhs::kernels::Kernel k = MakeKernel(type);
  const Eigen::MatrixXd X = NormalMatrix(n, d, 1);
  SetThreads(threads);
  for (auto _ : state) {
    Eigen::MatrixXd G = k.Gram(X, X);
    benchmark::DoNotOptimize(G.data());
    benchmark::ClobberMemory();
  }
  const double entries = static_cast<double>(n) * static_cast<double>(n);
  SetEvaluationCounter(state, entries);
  SetBandwidthCounters(state, 8.0 * entries, threads);
  memory.Finish(state);
  state.SetLabel("bound=bw");
}

std::string GramName(const std::vector<int64_t>& args) {
  return "Gram/" + std::string(rkhs::base::EnumName(static_cast<KernelType>(args[0]))) +
         "/d:" + std::to_string(args[1]) + "/actions:" + std::to_string(args[2]) +
         "/n:" + std::to_string(args[3]) + "/threads:" + std::to_string(args[4]);
}

// ---- 3. fixed-point solves -----------------------------------------------------------------

// The shared data set: CartPole-like transitions (d = 4, 2 actions, expected next action),
// generated once per n and kept (a solver row and the next one reuse it).
const rkhs::base::Transitions& CartPoleData(int n) {
  static int cached_n = -1;
  static rkhs::base::Transitions data;
  if (cached_n != n) {
    data = rkhs::base::Transitions{};  // free the previous set before building the next one
    data = rkhs::envs::MakeCartPoleLikeTransitions(n, 2024);
    cached_n = n;
  }
  return data;
}

rkhs::kernels::StateActionKernel SolverKernel(KernelType type, double bandwidth) {
  rkhs::kernels::KernelParams p;
  p.type = type;
  p.bandwidth = bandwidth;
  return rkhs::kernels::StateActionKernel(rkhs::kernels::Kernel(p), 2);
}

// The common problem of the solver rows: Gaussian kernel, bandwidth 1 on standardized states,
// gamma 0.99, lambda 1e-3 (lambda n = n / 1000), expected next action.
rkhs::eval::FixedPointKrr::Options BaseOptions(rkhs::eval::SolverType solver) {
  rkhs::eval::FixedPointKrr::Options o;
  o.solver = solver;
  o.standardize = true;
  o.lambda = 1e-3;
  o.gamma = 0.99;
  o.tolerance = 1e-6;
  return o;
}

// Runs Fit in the timed loop (after an untimed warm-up Fit when `warm_up`: the dense solvers,
// whose n x n workspace a refit reuses) and turns the last report into counters: time split into
// assembly and solve, iterations, residual, converged. `solve_flops` (per Fit, solve phase only)
// gives GFLOP/s and pct_peak against DGEMM; `solve_bytes` gives GB/s and pct_peak against the
// triad (for matrix-vector-bound solves). Exactly one of the two is used for pct_peak.
void RunFit(benchmark::State& state, const rkhs::base::Transitions& data,
            const rkhs::kernels::StateActionKernel& kernel,
            const rkhs::eval::FixedPointKrr::Options& options, int threads, MemoryProbe& memory,
            double solve_flops, double solve_bytes, bool warm_up = false) {
  rkhs::eval::FixedPointKrr krr(options);
  SetThreads(threads);
  rkhs::eval::SolveReport rep;
  if (warm_up) {
    // One untimed Fit: the n x n buffers of the workspace get their pages (first writes to
    // fresh memory run at ~0.4 GB/s here), as in a refit loop; its time is reported apart.
    rep = krr.Fit(data, kernel);
    state.counters["first_fit_s"] = rep.seconds;
  }
  double assembly = 0.0, total = 0.0, evaluations = 0.0;
  for (auto _ : state) {
    rep = krr.Fit(data, kernel);
    assembly += rep.assembly_seconds;
    total += rep.seconds;
    evaluations += rep.kernel_evaluations;
    benchmark::DoNotOptimize(krr.expansion().coefficients.data());
  }
  const double iters = static_cast<double>(state.iterations());
  const double solve = (total - assembly) / iters;
  state.counters["assembly_s"] = assembly / iters;
  state.counters["solve_s"] = solve;
  state.counters["iterations"] = rep.iterations;
  state.counters["rel_residual"] = rep.relative_residual;
  if (std::isfinite(rep.single_precision_residual))
    state.counters["single_residual"] = rep.single_precision_residual;
  state.counters["converged"] = rep.converged ? 1.0 : 0.0;
  if (rep.nonzeros > 0) state.counters["nonzeros"] = static_cast<double>(rep.nonzeros);
  if (rep.preconditioner_applies > 0) {
    state.counters["preconditioner_s"] = rep.preconditioner_seconds;
    state.counters["preconditioner_applies"] = rep.preconditioner_applies;
  }
  state.counters["kernel_evals/s"] = evaluations / std::max(total, 1e-300);
  if (solve_flops > 0.0) {
    state.counters["GFLOP/s"] = solve_flops / solve * 1e-9;
    state.counters["pct_peak"] = 100.0 * solve_flops / solve * 1e-9 / g_peaks.gemm_gflops[threads];
    state.SetLabel("bound=flop (solve phase)" + std::string(rep.converged ? "" : " NOT CONVERGED"));
  } else if (solve_bytes > 0.0) {
    state.counters["GB/s"] = solve_bytes / solve * 1e-9;
    state.counters["pct_peak"] = 100.0 * solve_bytes / solve * 1e-9 / g_peaks.triad_gbs[threads];
    state.SetLabel("bound=bw (solve phase)" + std::string(rep.converged ? "" : " NOT CONVERGED"));
  } else {
    state.SetLabel(rep.converged ? "" : "NOT CONVERGED");
  }
  memory.Finish(state);
  if (!rep.converged && options.max_iterations == 0)
    state.SkipWithError(("not converged: " + rep.message).c_str());
}

// Arguments: n, threads.
void BM_DenseLu(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  const double nd = n;
  RunFit(state, data, SolverKernel(KernelType::kGaussian, 1.0),
         BaseOptions(rkhs::eval::SolverType::kDenseLu), static_cast<int>(arg[1]), memory,
         2.0 / 3.0 * nd * nd * nd, 0.0, /*warm_up=*/true);
}

// Arguments: n, threads, max_iterations (0: to the tolerance 1e-6). eta = 5 / n (inside the
// stable range eta n < ~7 of docs/design.md §3; 1/n would need ~14000 steps at lambda = 1e-3).
// Bytes per Fit's solve phase: one n x n matrix read per product (the Arnoldi estimate's included).
void BM_KernelGd(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  const int threads = static_cast<int>(arg[1]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  auto o = BaseOptions(rkhs::eval::SolverType::kKernelGd);
  o.eta = 5.0 / n;
  o.max_iterations = static_cast<int>(arg[2]);
  const double matvecs = (o.max_iterations > 0 ? o.max_iterations : 0) + o.kgd_arnoldi_steps;
  RunFit(state, data, SolverKernel(KernelType::kGaussian, 1.0), o, threads, memory, 0.0,
         o.max_iterations > 0 ? matvecs * 8.0 * n * static_cast<double>(n) : 0.0,
         /*warm_up=*/o.max_iterations > 0);
}

// Arguments: n, threads. Dense GMRES / BiCGSTAB to 1e-6.
template <rkhs::eval::SolverType kSolver>
void BM_Krylov(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  RunFit(state, data, SolverKernel(KernelType::kGaussian, 1.0), BaseOptions(kSolver),
         static_cast<int>(arg[1]), memory, 0.0, 0.0, /*warm_up=*/true);
}

// Arguments: n, threads, single (0/1)[, landmarks m]. Matrix-free GMRES to 1e-6: kernel tiles
// recomputed in every product; single = 1: float products refined against the double operator
// (the counters then carry the reported double and single residuals); m > 0: right-
// preconditioned by the Nystrom preconditioner with m k-means++ landmarks (counters
// preconditioner_s, its setup, and preconditioner_applies).
void BM_GmresMatrixFree(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  auto o = BaseOptions(rkhs::eval::SolverType::kGmres);
  o.matrix_free = true;
  if (arg.size() > 2 && arg[2] != 0)
    o.matrix_free_precision = rkhs::eval::MatrixFreePrecision::kSingle;
  if (arg.size() > 3 && arg[3] > 0) {
    o.preconditioner = rkhs::eval::Preconditioner::kNystrom;
    o.landmarks = static_cast<int>(arg[3]);
  }
  RunFit(state, data, SolverKernel(KernelType::kGaussian, 1.0), o, static_cast<int>(arg[1]), memory,
         0.0, 0.0);
}

// Arguments: n, threads. UMFPACK on the Wendland system; the support radius shrinks with n as
// n^(-1/4) (d = 4) so that the non-zeros per row stay near constant (~30; the row counter
// `nonzeros` reports the actual number).
void BM_SparseLu(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  const double radius = 0.65 * std::pow(1e4 / n, 0.25);
  RunFit(state, data, SolverKernel(KernelType::kWendland, radius),
         BaseOptions(rkhs::eval::SolverType::kSparseLu), static_cast<int>(arg[1]), memory, 0.0,
         0.0);
}

// Arguments: n, landmarks m, threads. Flops of the normal equations: M += Phi^T D with Phi
// (n x m/2 per action block) and D (n x m): about n m^2 multiply-adds = 2 n m^2 / 2 flops.
void BM_Nystrom(benchmark::State& state, const Args& arg) {
  const int n = static_cast<int>(arg[0]);
  const int m = static_cast<int>(arg[1]);
  MemoryProbe memory;
  const auto& data = CartPoleData(n);
  auto o = BaseOptions(rkhs::eval::SolverType::kNystrom);
  o.landmarks = m;
  const double nd = n, md = m;
  RunFit(state, data, SolverKernel(KernelType::kGaussian, 1.0), o, static_cast<int>(arg[2]), memory,
         0.0, 0.0);
  // Whole-fit GEMM rate (assembly is the GEMM-bound phase here).
  const double flops = nd * md * md;
  state.counters["GFLOP/s"] =
      flops * 1e-9 / (state.counters["assembly_s"].value + state.counters["solve_s"].value);
  state.counters["pct_peak"] =
      state.counters["GFLOP/s"].value * 100.0 / g_peaks.gemm_gflops[static_cast<int>(arg[2])];
  state.SetLabel("bound=flop (normal equations)");
}

// ---- 4. Q_hat at new points, pi(a|s) for a batch -------------------------------------------

rkhs::kernels::KernelExpansion MakeExpansion(int centers, std::uint64_t seed) {
  const auto data = rkhs::envs::MakeCartPoleLikeTransitions(centers, seed);
  rkhs::kernels::KernelExpansion e;
  e.kernel = SolverKernel(KernelType::kGaussian, 1.0);
  e.standardizer = rkhs::kernels::Standardizer::Fit(data.states);
  e.centers = e.standardizer.Apply(data.states);
  e.center_actions = data.actions;
  e.coefficients = NormalMatrix(centers, 1, seed + 1).col(0);
  return e;
}

// Arguments: centres m, query points q, threads. Q_hat(s, a) for all actions at q new states.
void BM_QhatEval(benchmark::State& state, const Args& arg) {
  const int m = static_cast<int>(arg[0]);
  const int q = static_cast<int>(arg[1]);
  const int threads = static_cast<int>(arg[2]);
  MemoryProbe memory;
  const rkhs::kernels::KernelExpansion e = MakeExpansion(m, 7);
  const Eigen::MatrixXd queries = rkhs::envs::MakeCartPoleLikeTransitions(q, 8).next_states;
  SetThreads(threads);
  for (auto _ : state) {
    Eigen::MatrixXd F = e.EvaluateAllActions(queries);
    benchmark::DoNotOptimize(F.data());
  }
  const double evaluations = static_cast<double>(m) * q;
  SetEvaluationCounter(state, evaluations);
  // GEMM flops: inner products (2 d) and the product with the coefficients (2 A) per entry.
  SetFlopCounters(state, evaluations * 2.0 * (4 + 2), threads);
  memory.Finish(state);
  state.SetLabel("bound=flop");
}

// Arguments: policy steps, centres per step, batch size, threads. pi(a|s) of a softmax policy
// f = sum_k Delta_k Q_k (exact representation) for a batch of states.
void BM_PolicyProbabilities(benchmark::State& state, const Args& arg) {
  const int steps = static_cast<int>(arg[0]);
  const int m = static_cast<int>(arg[1]);
  const int batch = static_cast<int>(arg[2]);
  const int threads = static_cast<int>(arg[3]);
  MemoryProbe memory;
  rkhs::policy::SoftmaxPolicy pi(2, 4);
  for (int k = 0; k < steps; ++k) pi.AddStep(MakeExpansion(m, 100 + k), 0.5);
  const Eigen::MatrixXd states = rkhs::envs::MakeCartPoleLikeTransitions(batch, 9).states;
  SetThreads(threads);
  for (auto _ : state) {
    Eigen::MatrixXd P = pi.Probabilities(states);
    benchmark::DoNotOptimize(P.data());
  }
  const double evaluations = static_cast<double>(pi.num_centers()) * batch;
  SetEvaluationCounter(state, evaluations);
  SetFlopCounters(state, evaluations * 2.0 * (4 + 2), threads);
  state.counters["centers"] = static_cast<double>(pi.num_centers());
  memory.Finish(state);
  state.SetLabel("bound=flop");
}

// Single-state path of the rollout (allocation-free ProbabilitiesAt), batch states in a loop.
void BM_PolicyProbabilitiesAt(benchmark::State& state, const Args& arg) {
  const int steps = static_cast<int>(arg[0]);
  const int m = static_cast<int>(arg[1]);
  const int batch = static_cast<int>(arg[2]);
  MemoryProbe memory;
  rkhs::policy::SoftmaxPolicy pi(2, 4);
  for (int k = 0; k < steps; ++k) pi.AddStep(MakeExpansion(m, 100 + k), 0.5);
  const Eigen::MatrixXd states = rkhs::envs::MakeCartPoleLikeTransitions(batch, 9).states;
  SetThreads(1);
  Eigen::VectorXd probs(2), s(4);
  for (auto _ : state) {
    for (int i = 0; i < batch; ++i) {
      s = states.row(i).transpose();
      pi.ProbabilitiesAt(s, probs);
      benchmark::DoNotOptimize(probs.data());
    }
  }
  const double evaluations = static_cast<double>(pi.num_centers()) * batch;
  SetEvaluationCounter(state, evaluations);
  SetFlopCounters(state, evaluations * 2.0 * (4 + 2), 1);
  state.counters["centers"] = static_cast<double>(pi.num_centers());
  memory.Finish(state);
  state.SetLabel("bound=flop");
}

// ---- registration ----------------------------------------------------------------------------

// Rows are timed by wall clock (UseRealTime); the CPU column is the process's CPU time, so a
// CPU/real ratio well below the thread count shows a busy machine.
benchmark::internal::Benchmark* Register(const std::string& name,
                                         void (*fn)(benchmark::State&, const Args&),
                                         const Args& arg) {
  return benchmark::RegisterBenchmark(name.c_str(), fn, arg)
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime()
      ->MeasureProcessCPUTime();
}

void RegisterAll() {
  using rkhs::eval::SolverType;
  for (int t : {1, 2}) {
    Register("Peak/DGEMM/n:4000/threads:" + std::to_string(t), BM_PeakDgemm, {t});
    Register("Peak/Triad/threads:" + std::to_string(t), BM_PeakTriad, {t});
  }
  for (int t : {1, 2})
    for (int n : {4000, 8000})
      Register("LinAlg/LU/n:" + std::to_string(n) + "/threads:" + std::to_string(t), BM_LuFactor,
               {n, t})
          ->Iterations(n >= 8000 ? 1 : 2);
  Register("LinAlg/LU/pivoting/n:4000/threads:2", BM_LuFactor, {4000, 2, 1})->Iterations(2);
  for (int t : {1, 2})
    for (int variant : {0, 1})
      Register(std::string(variant ? "GramWriteOnly/memset" : "GramWriteOnly/stores") +
                   "/n:8000/threads:" + std::to_string(t),
               BM_GramWriteOnly, {8000, t, variant});
  for (auto type : {KernelType::kGaussian, KernelType::kMatern32, KernelType::kWendland})
    for (int d : {4, 6})
      for (int actions : {1, 2})
        for (int n : {1000, 2000, 4000, 8000}) {
          const std::vector<int64_t> a{static_cast<int>(type), d, actions, n, 2};
          Register(GramName(a), BM_Gram, a);
        }
  for (int n : {1000, 2000, 4000, 8000}) {
    const std::vector<int64_t> a{static_cast<int>(KernelType::kGaussian), 4, 1, n, 1};
    Register(GramName(a), BM_Gram, a);
  }
  for (int t : {1, 2}) {
    const std::vector<int64_t> a{static_cast<int>(KernelType::kGaussian), 5, 1, 8000, t};
    Register(GramName(a), BM_Gram, a);
  }
  for (int n : {4000, 8000})
    for (int t : {1, 2}) {
      const std::vector<int64_t> a{static_cast<int>(KernelType::kGaussian), 4, 1, n, t};
      Register("Fresh" + GramName(a), BM_GramFresh, a);
    }

  const std::vector<int> dense_n{1000, 2000, 4000, 8000};
  for (int t : {2, 1})
    for (int n : dense_n) {
      if (t == 1 && n < 4000) continue;
      Register("Solve/DenseLU/n:" + std::to_string(n) + "/threads:" + std::to_string(t), BM_DenseLu,
               {n, t})
          ->Iterations(n >= 8000 ? 1 : 2);
    }
  for (int n : dense_n) {
    Register("Solve/KernelGD/n:" + std::to_string(n) + "/threads:2", BM_KernelGd, {n, 2, 0})
        ->Iterations(1);
    Register("Solve/GMRES/n:" + std::to_string(n) + "/threads:2", BM_Krylov<SolverType::kGmres>,
             {n, 2});
    Register("Solve/BiCGSTAB/n:" + std::to_string(n) + "/threads:2",
             BM_Krylov<SolverType::kBicgstab>, {n, 2});
  }
  // The Kernel-GD target: 100 iterations at n = 8000 (plus the 40-step Arnoldi estimate).
  Register("Solve/KernelGD100/n:8000/threads:2", BM_KernelGd, {8000, 2, 100})->Iterations(2);
  for (int n : {2000, 8000})
    Register("Solve/GMRESMatrixFree/n:" + std::to_string(n) + "/threads:2", BM_GmresMatrixFree,
             {n, 2})
        ->Iterations(1);
  for (int n : {10000, 30000, 100000})
    Register("Scale/GMRESMatrixFree/n:" + std::to_string(n) + "/threads:2", BM_GmresMatrixFree,
             {n, 2})
        ->Iterations(1);
  for (int n : {2000, 8000})
    Register("Solve/GMRESMatrixFreeSingle/n:" + std::to_string(n) + "/threads:2",
             BM_GmresMatrixFree, {n, 2, 1})
        ->Iterations(1);
  for (int n : {10000, 30000, 100000})
    Register("Scale/GMRESMatrixFreeSingle/n:" + std::to_string(n) + "/threads:2",
             BM_GmresMatrixFree, {n, 2, 1})
        ->Iterations(1);
  // The Nystrom-preconditioned rows: the same problems, m k-means++ landmarks.
  for (int m : {500, 1000, 2000})
    for (int n : {10000, 100000}) {
      Register("Scale/GMRESMatrixFreeNystrom/m:" + std::to_string(m) + "/n:" + std::to_string(n) +
                   "/threads:2",
               BM_GmresMatrixFree, {n, 2, 0, m})
          ->Iterations(1);
      Register("Scale/GMRESMatrixFreeSingleNystrom/m:" + std::to_string(m) +
                   "/n:" + std::to_string(n) + "/threads:2",
               BM_GmresMatrixFree, {n, 2, 1, m})
          ->Iterations(1);
    }
  // The n = 10^6 run: float products refined in double, 2000 landmarks (~30-40 min here).
  Register("Scale/GMRESMatrixFreeSingleNystrom/m:2000/n:1000000/threads:2", BM_GmresMatrixFree,
           {1000000, 2, 1, 2000})
      ->Iterations(1);
  for (int n : {1000, 4000, 8000})
    Register("Solve/SparseLU/n:" + std::to_string(n) + "/threads:2", BM_SparseLu, {n, 2})
        ->Iterations(1);
  for (int n : {10000, 30000, 100000})
    Register("Scale/SparseLU/n:" + std::to_string(n) + "/threads:2", BM_SparseLu, {n, 2})
        ->Iterations(1);
  for (int n : {1000, 4000, 8000})
    Register("Solve/Nystrom/m:1000/n:" + std::to_string(n) + "/threads:2", BM_Nystrom, {n, 1000, 2})
        ->Iterations(1);
  for (int n : {10000, 100000, 1000000})
    Register("Scale/Nystrom/m:1000/n:" + std::to_string(n) + "/threads:2", BM_Nystrom, {n, 1000, 2})
        ->Iterations(1);

  for (int m : {1000, 8000})
    for (int q : {10000, 100000})
      Register(
          "Eval/Qhat/centers:" + std::to_string(m) + "/queries:" + std::to_string(q) + "/threads:2",
          BM_QhatEval, {m, q, 2});
  Register("Eval/Policy/steps:5/centers:5000/batch:10000/threads:2", BM_PolicyProbabilities,
           {5, 1000, 10000, 2});
  Register("Eval/Policy/steps:5/centers:5000/batch:10000/threads:1", BM_PolicyProbabilities,
           {5, 1000, 10000, 1});
  Register("Eval/PolicyAt/steps:5/centers:5000/batch:10000/threads:1", BM_PolicyProbabilitiesAt,
           {5, 1000, 10000});
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  {
    std::ifstream loadavg("/proc/loadavg");
    std::string one, five, fifteen;
    loadavg >> one >> five >> fifteen;
    benchmark::AddCustomContext("loadavg_at_start", one + " " + five + " " + fifteen);
  }
  MeasurePeaks();
  benchmark::AddCustomContext("peak_dgemm_gflops_1t", std::to_string(g_peaks.gemm_gflops[1]));
  benchmark::AddCustomContext("peak_dgemm_gflops_2t", std::to_string(g_peaks.gemm_gflops[2]));
  benchmark::AddCustomContext("peak_triad_gbs_1t", std::to_string(g_peaks.triad_gbs[1]));
  benchmark::AddCustomContext("peak_triad_gbs_2t", std::to_string(g_peaks.triad_gbs[2]));
#ifdef EIGEN_USE_BLAS
  benchmark::AddCustomContext("linear_algebra", "Eigen over OpenBLAS (EIGEN_USE_BLAS)");
#else
  benchmark::AddCustomContext("linear_algebra", "Eigen's own kernels");
#endif
  RegisterAll();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
