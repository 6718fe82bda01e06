// rkhs/eval/fixed_point_krr.hpp — policy evaluation by fixed-point kernel ridge regression
// (docs/design.md §3; seed 004, "Representer theorem for the Bellman equation").
//
// Data: n transitions (s_i, a_i, r_i, s'_i, done_i[, a'_i][, pi(.|s'_i)]), w_i = (s_i, a_i).
//   K_ij = k(w_i, w_j)
//   C_ij = (1 - done_i) k((s'_i, a'_i), w_j)                        sampled next action
//   C_ij = (1 - done_i) sum_a pi(a|s'_i) k((s'_i, a), w_j)           expected next action
//   beta* = (K + lambda n I - gamma C)^{-1} r,   Q_hat(w) = sum_j beta_j k(w, w_j)
// The system matrix is not symmetric. Solvers:
//   lu         Eigen partial-pivot LU of the dense system (the reference)
//   kgd        kernel gradient descent / batch kernel TD:
//              beta_{t+1} = (1 - alpha) beta_t - eta (K beta_t - gamma C beta_t - r),
//              alpha = lambda n eta (so its fixed point is beta*), eta = 1/n by default
//              (the seed's "+ eta" is a sign typo; docs/design.md §3). Refuses to iterate when the
//              estimated spectral radius of I - eta A (A = K + lambda n I - gamma C) is >= 1.
//              Estimate: kgd_arnoldi_steps Arnoldi steps on A from r (the Krylov space the
//              iterates live in); its Ritz values theta approximate A's extreme eigenvalues,
//              both the largest and those nearest the origin. min Re theta <= 0: refused
//              ("increase lambda"); rho = max |1 - eta theta| >= 1: refused, or with
//              kgd_auto_eta the eta minimizing rho; otherwise the steps needed,
//              log(tolerance) / log(rho), are predicted and a fit that would need more than
//              the automatic cap (max_iterations = 0) is refused before iterating
//              (kMaxIterations, 0 iterations); an explicit cap is run as asked. With the
//              automatic cap the residual's rate is also watched while iterating: every
//              cap / 10 steps the rate over the last window is extrapolated to the tolerance
//              and a count above the cap stops the fit there (kMaxIterations, "stopped early";
//              the Ritz values can miss the slowest modes). The
//              iteration also stops ("diverged") when its residual exceeds 1e4 ||r||.
//   gmres      restarted GMRES; dense or matrix-free (kernel rows computed on the fly)
//   bicgstab   BiCGSTAB; dense or matrix-free
//              (both optionally right-preconditioned: preconditioner = nystrom, the Woodbury
//              inverse of lambda n I + U V^T from nystrom's landmark features; see below)
//   sparse-lu  SuiteSparse UMFPACK on the sparse system of a compactly supported (Wendland)
//              kernel, or of a k-nearest-neighbour sparsified Gram; the symbolic analysis is
//              reused across refits with the same sparsity pattern
//   nystrom    m landmarks z_l; Q restricted to their span (the kernel-LSTD form):
//              (Phi^T (Phi - gamma Phi') + lambda n K_zz) alpha = Phi^T r,
//              Phi = k(w_i, z_l), Phi' = next-state features; equals lu when m = n.
//              Landmarks are training pairs, m_a per action in proportion to the action counts
//              (uniform without replacement, or k-means++ in the kernel's scaled coordinates).
//              Phi and Phi' are formed in row chunks and reduced by GEMM, never stored whole.
//
// Internally the transitions are sorted by action, so K is block-diagonal and only its diagonal
// blocks are computed; coefficients are reported in the input order. Memory: lu holds one n x n
// matrix (the system, factored in place), kgd/gmres/bicgstab one, all reused across refits
// of the same n; matrix-free and sparse-lu O(n (d + A)) plus their own storage (1 MiB per thread
// of kernel tiles; the sparse matrix and its factors); nystrom O(n (d + A) + 16 m^2);
// preconditioner = nystrom adds its assembly's 16 m^2 (released) and the LU's m^2.
// Results do not depend on the number of OpenMP threads (fixed chunks for every reduction),
// up to Eigen's dense LU, whose blocking may depend on the thread count (round-off level).
// Every solve returns a SolveReport (rkhs/eval/solve_report.hpp) whose Termination says how it
// ended; the code of each solver is in src/eval/solvers/<solver>.cpp, and the solvers' table
// (names, descriptions, the options each reads, capabilities) is rkhs/eval/solvers.hpp's
// Solvers(): Fit dispatches through it.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/solve_report.hpp"
#include "rkhs/eval/solvers.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::base {
class Comm;  // rkhs/base/comm.hpp
}  // namespace rkhs::base

namespace rkhs::eval {

/// The largest values of FixedPointKrr::Options' integer fields (the bounds its schema states):
/// generous for research use, small enough that a typo is refused instead of running for days.
namespace limits {
inline constexpr int kIterations = 10'000'000;  ///< max_iterations
inline constexpr int kArnoldiSteps = 1'000;     ///< kgd_arnoldi_steps
inline constexpr int kGmresRestart = 10'000;    ///< gmres_restart
inline constexpr int kNeighbors = 100'000;      ///< sparse_neighbors
inline constexpr int kLandmarks = 1'000'000;    ///< landmarks
}  // namespace limits

/// The next-action form of C (see above).
enum class NextActionForm { kSampled, kExpected };
/// How nystrom picks its landmarks among the training pairs.
enum class LandmarkSelection { kUniform, kKMeansPlusPlus };
/// The arithmetic of matrix-free kernel products (gmres / bicgstab with matrix_free).
enum class MatrixFreePrecision { kDouble, kSingle };
/// The preconditioner of gmres / bicgstab (see Options::preconditioner).
enum class Preconditioner { kNone, kNystrom };

// The names every parser and printer reads (base::ParseEnum, base::EnumName).
constexpr auto EnumNamesOf(NextActionForm) {
  return base::EnumTable<NextActionForm, 2>{
      "next-action form",
      {{{NextActionForm::kSampled, "sampled"}, {NextActionForm::kExpected, "expected"}}}};
}
constexpr auto EnumNamesOf(MatrixFreePrecision) {
  return base::EnumTable<MatrixFreePrecision, 2>{
      "matrix-free precision",
      {{{MatrixFreePrecision::kDouble, "double"}, {MatrixFreePrecision::kSingle, "single"}}}};
}
constexpr auto EnumNamesOf(Preconditioner) {
  return base::EnumTable<Preconditioner, 2>{
      "preconditioner",
      {{{Preconditioner::kNone, "none"}, {Preconditioner::kNystrom, "nystrom"}}}};
}
constexpr auto EnumNamesOf(LandmarkSelection) {
  return base::EnumTable<LandmarkSelection, 2>{
      "landmark selection",
      {{{LandmarkSelection::kUniform, "uniform"},
        {LandmarkSelection::kKMeansPlusPlus, "kmeans++"}}}};
}

class FixedPointKrr {
 public:
  /// The solver's settings. Every field is published once by Schema() under the key named in
  /// its comment ([krr] in configs; `rkhs fit-q` flags are generated from the same list).
  struct Options {
    /// Ridge lambda >= 0; the system is K + lambda n I - gamma C. Default 1e-3: with unit-scale
    /// rewards it keeps cond(system) moderate (docs/design.md §3: 1e8 at lambda n = 1e-3).
    double lambda = 1e-3;
    /// Discount gamma in [0, 1). Default 0.99, the usual control setting.
    double gamma = 0.99;
    /// Next-action form of C. Default expected (lower variance); needs next_action_probs.
    NextActionForm next_action = NextActionForm::kExpected;
    /// The linear solver. Default lu: the exact reference, fast up to n of a few thousand.
    SolverType solver = SolverType::kDenseLu;
    /// Standardize states (fit on the training states, applied to s, s' and query points).
    bool standardize = false;
    /// Iterative solvers: stop when ||r - A beta|| <= tolerance ||r||. Default 1e-10 (well below
    /// the statistical error, and reachable in double precision for cond up to ~1e5).
    double tolerance = 1e-10;
    /// Iteration cap; 0 picks a solver default. krylov: 1000 matrix-vector products. kgd:
    /// T = ceil(c log n) with c = (2 / alpha) max(3, log(1/tolerance) / log n), alpha =
    /// lambda n eta: the ridge-regularized modes contract by (1 - alpha) per step, so T steps
    /// shrink them below both n^-3 (under the O(1/n) statistical error) and the tolerance, with
    /// a factor 2 for the slower modes that gamma C adds. Clamped to [1000, 100000]; 100000 when
    /// lambda = 0.
    int max_iterations = 0;
    /// kgd step eta > 0; 0 means 1/n (the theory's choice).
    double eta = 0.0;
    /// kgd: when the requested eta diverges, use the eta that minimizes the estimated spectral
    /// radius max |1 - eta theta| over the Ritz values instead of refusing. Default false: fail
    /// loudly with the estimated spectral radius and the suggested eta.
    bool kgd_auto_eta = false;
    /// kgd: Arnoldi steps of the spectrum estimate (each one product with A). Default 40: the
    /// extreme Ritz values (largest, nearest the origin) settle within a few dozen steps.
    int kgd_arnoldi_steps = 40;
    /// Direct solvers (lu, sparse-lu, nystrom): report converged = false
    /// (kRefusedIllConditioned) when the estimated condition number exceeds this (nystrom's
    /// GMRES path: a lower bound on it, from GMRES's Hessenberg matrices). Default 1e12: beyond
    /// it the coefficients carry relative errors up to cond * 2.2e-16 ~ 1e-4 and are not
    /// trustworthy.
    double max_condition = 1e12;
    /// Krylov: apply the system matrix without storing it (O(n d) memory).
    bool matrix_free = false;
    /// gmres / bicgstab with matrix_free: the arithmetic of the kernel products. single
    /// evaluates kernel tiles in float (distances, an exp of ~1e-7 relative error, products),
    /// summing chunks of 64 columns in double (Kernel::AccumulateProductSingle), and refines the
    /// solution against the double-precision operator (mixed-precision iterative refinement:
    /// x += the Krylov solution of A_single d = b - A_double x, at most 10 times), so the
    /// residual reported is the double one (the single one is reported beside it). Exp-based
    /// kernels only (gaussian, laplace, matern12/32/52). Default double.
    MatrixFreePrecision matrix_free_precision = MatrixFreePrecision::kDouble;
    /// gmres / bicgstab (dense or matrix-free, double or single precision): right
    /// preconditioner. nystrom: from `landmarks` landmarks drawn by `landmark_selection`
    /// (seed `seed`), K ~ Psi Psi^T and C ~ Psi' Psi^T (the whitened features of solver =
    /// nystrom), so A ~ P = lambda n I + U V^T with U = Psi - gamma Psi', V = Psi, and by
    /// Woodbury P^-1 = (1 / lambda n) [I - U (lambda n I + V^T U)^-1 V^T], where
    /// lambda n I + V^T U is the Nystrom system's matrix (factored once by LU). One application
    /// recomputes the landmark features: (2 m / A + m) n kernel evaluations (A actions), O(n m)
    /// flops, no n x m storage. Right preconditioning (A P^-1 u = r, beta = P^-1 u) keeps the
    /// residual GMRES minimizes and the tolerance tests the true one, ||r - A beta||. Products
    /// with A are what it saves (each costs n^2-ish kernel evaluations matrix-free): with m
    /// landmarks its error is ~ the (m+1)-th eigenvalue of K over lambda n. Default none.
    Preconditioner preconditioner = Preconditioner::kNone;
    /// GMRES restart length. Default 50.
    int gmres_restart = 50;
    /// sparse-lu with a non-compact kernel: keep the k nearest neighbours per row (0: the kernel
    /// must have compact support).
    int sparse_neighbors = 0;
    /// nystrom, and preconditioner = nystrom: number of landmarks m >= 1 (capped at n).
    /// Default 1000.
    int landmarks = 1000;
    /// nystrom and preconditioner = nystrom: how landmarks are drawn. Default kmeans++: spreads them over the data, which
    /// needs fewer landmarks than uniform sampling for the same error.
    LandmarkSelection landmark_selection = LandmarkSelection::kKMeansPlusPlus;
    /// nystrom: above this many landmarks the m x m whitened system is solved by GMRES
    /// (gmres_restart, tolerance, max_iterations as for solver = gmres) instead of a dense LU:
    /// O(m^2) per product and no second m x m matrix, against the LU's m^3 / 3 and its copy.
    /// Whitening makes the system as well conditioned as the fixed-point system itself, so
    /// GMRES needs few products: it is GMRES on the landmark-coefficient system split-
    /// preconditioned by L (Falkon's Cholesky preconditioner), with no further preconditioner.
    /// 0: always GMRES. Default 4000.
    int nystrom_krylov_above = 4000;
    /// Seed of nystrom's landmark selection (kgd's Arnoldi estimate starts from r: no seed).
    std::uint64_t seed = 0;

    /// Every field: key, member, one-line description, validity rule. Keys: lambda, gamma,
    /// next_action, solver, standardize, tolerance, max_iterations, eta, kgd_auto_eta,
    /// kgd_arnoldi_steps, max_condition, matrix_free, matrix_free_precision, preconditioner,
    /// gmres_restart,
    /// sparse_neighbors, landmarks, landmark_selection, nystrom_krylov_above, seed (the field
    /// names). Command-line aliases: tol, max-iter, neighbors (the `rkhs fit-q` flags of
    /// docs/interfaces.md and before).
    static const base::OptionSchema<Options>& Schema();

    /// Schema().Validate: true if every field is in range; otherwise false with
    /// "key = value: must be ..." in *why.
    bool IsValid(std::string* why) const;
  };

  FixedPointKrr();
  /// Throws rkhs::Error if the options are invalid.
  explicit FixedPointKrr(Options options);
  ~FixedPointKrr();
  FixedPointKrr(FixedPointKrr&&) noexcept;
  FixedPointKrr& operator=(FixedPointKrr&&) noexcept;

  const Options& options() const { return options_; }

  /// Fits Q_hat on `data`. Throws rkhs::Error on invalid input (empty data, NaN, dimension or
  /// action-count mismatch, missing next_actions / next_action_probs for the chosen form).
  /// Numerical failure (divergence, singular system, no convergence) is reported with
  /// converged = false and a message; the coefficients are then not usable.
  SolveReport Fit(const base::Transitions& data, const kernels::StateActionKernel& kernel);

  /// Fit with solver = nystrom on data spread over the ranks of `comm` (docs/design.md §9), a
  /// collective: every rank calls it with the same options and kernel and its own rows `shard`
  /// (rank r's rows following rank r - 1's in the data set's order, as
  /// base::ReadTransitionsCsvShard reads them; a rank may have none; num_actions the whole
  /// set's). The landmarks are those Fit picks on the whole data set (uniform: from the global
  /// action counts and the seed; kmeans++ and standardize gather the states, O(n d) per rank
  /// while selecting); each rank accumulates Psi^T (Psi - gamma Psi') and Psi^T r over its own
  /// rows in chunks, one sum over the ranks gives the m x m system, every rank solves it and
  /// takes rank 0's solution. Afterwards expansion() and Predict() are Fit's on every rank.
  /// Equals Fit on the whole data set up to the order of the sums (docs/design.md §9: relative
  /// differences of about cond * 1e-16). Memory per rank: O(n_rank (d + A)) for its rows plus
  /// Fit's O(16 m^2), never n x m. Errors are Fit's, thrown on every rank (an error in one
  /// rank's rows as base::CollectiveError naming the rank).
  /// With matrix_free = true and solver = gmres, bicgstab or kgd instead: every rank gathers the
  /// whole data set (each product needs every centre: O(n (d + A)) per rank, as Fit) and the
  /// ranks share each matrix-free product, each computing about 1/R of its kernel rows, which
  /// one allgather gives to every rank; the Krylov iteration and the preconditioner run on every
  /// rank on the same numbers, so the result is Fit's bit for bit. Throws rkhs::Error for other
  /// solvers.
  SolveReport FitDistributed(const base::Transitions& shard,
                             const kernels::StateActionKernel& kernel, const base::Comm& comm);

  /// Q_hat(s_i, a_i) at raw states. Requires a converged Fit.
  Eigen::VectorXd Predict(const Eigen::Ref<const Eigen::MatrixXd>& states,
                          const Eigen::Ref<const Eigen::VectorXi>& actions) const;
  /// Q_hat(s_i, a) for every action: n x A.
  Eigen::MatrixXd PredictAllActions(const Eigen::Ref<const Eigen::MatrixXd>& states) const;

  /// Q_hat as a kernel expansion (centres = training pairs, or the landmarks for nystrom).
  const kernels::KernelExpansion& expansion() const { return expansion_; }
  const SolveReport& report() const { return report_; }

 private:
  // Fit's body; `comm`: the ranks that share the matrix-free products (FitDistributed), or
  // nullptr (one process).
  SolveReport FitOn(const base::Transitions& data, const kernels::StateActionKernel& kernel,
                    const base::Comm* comm);
  struct Workspace;  // n x n buffers reused across refits, UMFPACK symbolic analysis
  Options options_;
  kernels::KernelExpansion expansion_;
  SolveReport report_;
  std::unique_ptr<Workspace> workspace_;
};

}  // namespace rkhs::eval
