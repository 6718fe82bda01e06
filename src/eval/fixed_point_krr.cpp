// Fixed-point KRR (DESIGN.md section 3): validation, assembly and the six solvers.
#include "rkhs/eval/fixed_point_krr.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <new>
#include <sstream>

#include "solvers/krylov.hpp"
#include "solvers/nystrom.hpp"
#include "operator.hpp"
#include "problem.hpp"
#include "solvers/sparse_lu.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::eval {

using internal::KrrProblem;

struct FixedPointKrr::Workspace {
  Eigen::MatrixXd system;  // n x n: K + lambda n I - gamma C (dense paths)
  // Its n x n LU factors, kept so that a refit of the same n reuses the storage (a copy of
  // `system`: Eigen's in-place LU on a Ref measured ~6x slower).
  Eigen::PartialPivLU<Eigen::MatrixXd> lu;
  Eigen::MatrixXd c_rows;                        // kDenseCRows x n: a row chunk of C
  Eigen::MatrixXd krylov_basis;                  // n x (restart + 1)
  Eigen::SparseMatrix<double> sparse;            // the last sparse system (UMFPACK refers to it)
  std::unique_ptr<internal::UmfPackLu> umfpack;  // keeps the symbolic analysis
};

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string Sci(double v) {
  std::ostringstream os;
  os.precision(3);
  os << v;
  return os.str();
}

// Kernel evaluations of AssembleDense: K's diagonal blocks plus C (StateActionKernel::Gram
// evaluates the matching-action blocks only, WeightedGram the full n x n state Gram).
double DenseAssemblyEvaluations(const KrrProblem& p, NextActionForm form) {
  double e = internal::KernelEvaluationsOfK(p);
  if (form == NextActionForm::kExpected) return e + static_cast<double>(p.n) * p.n;
  for (Eigen::Index i = 0; i < p.n; ++i) e += static_cast<double>(p.BlockSize(p.next_actions[i]));
  return e;
}

// Resizes only on a change of shape: the pages of a reused buffer are already mapped, and first
// writes to fresh memory are slow on these machines (DESIGN.md section 3).
void EnsureSize(Eigen::MatrixXd& m, Eigen::Index rows, Eigen::Index cols) {
  if (m.rows() == rows && m.cols() == cols) return;
  try {
    m.resize(rows, cols);
  } catch (const std::bad_alloc&) {
    throw Error("fixed-point KRR: cannot allocate a " + std::to_string(rows) + " x " +
                std::to_string(cols) + " dense matrix (" +
                Sci(8.0 * static_cast<double>(rows) * static_cast<double>(cols)) +
                " bytes); use matrix_free, sparse-lu or nystrom for this n");
  }
}

// Rows of C formed per StateActionKernel::Gram / WeightedGram call: a 256 x n chunk instead of
// a second n x n matrix.
constexpr Eigen::Index kDenseCRows = 256;

// A = K + lambda n I - gamma C in the sorted order: K's diagonal action blocks by Kernel::Gram
// (the off-diagonal blocks are zero), C by StateActionKernel::Gram (sampled) or WeightedGram
// (expected) in row chunks, subtracted as they come.
void AssembleDense(const KrrProblem& p, const kernels::StateActionKernel& kernel, double lambda_n,
                   double gamma, NextActionForm form, Eigen::MatrixXd& system,
                   Eigen::MatrixXd& c_rows) {
  const Eigen::Index n = p.n;
  EnsureSize(system, n, n);
  EnsureSize(c_rows, std::min(kDenseCRows, n), n);
  const int A = p.num_actions;
  for (int b = 0; b < A; ++b)
    for (int a = 0; a < A; ++a)
      if (a != b)
        system.block(p.BlockBegin(a), p.BlockBegin(b), p.BlockSize(a), p.BlockSize(b)).setZero();
  for (int a = 0; a < A; ++a)
    kernel.state_kernel().Gram(
        p.Block(a), p.Block(a),
        system.block(p.BlockBegin(a), p.BlockBegin(a), p.BlockSize(a), p.BlockSize(a)));
  // (1 - done_i) as a row mask (the expected form's weights carry it already).
  const Eigen::VectorXd live = (p.next_weights.rowwise().sum().array() != 0.0).cast<double>();
  for (Eigen::Index r0 = 0; r0 < n; r0 += kDenseCRows) {
    const Eigen::Index len = std::min(kDenseCRows, n - r0);
    auto G = c_rows.topRows(len);
    if (form == NextActionForm::kSampled)
      kernel.Gram(p.next_states.middleRows(r0, len), p.next_actions.segment(r0, len), p.states,
                  p.actions, G);
    else
      kernel.WeightedGram(p.next_states.middleRows(r0, len), p.next_weights.middleRows(r0, len),
                          p.states, p.actions, G);
    const auto mask = live.segment(r0, len);
#pragma omp parallel for schedule(static) if (n >= 2048)
    for (Eigen::Index j = 0; j < n; ++j)
      system.col(j).segment(r0, len) -= gamma * G.col(j).cwiseProduct(mask);
  }
  system.diagonal().array() += lambda_n;
}

double RelativeResidual(const internal::LinearOperator& A, const Eigen::VectorXd& b,
                        const Eigen::VectorXd& x) {
  const double bnorm = b.norm();
  if (bnorm == 0.0) return x.norm() == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
  Eigen::VectorXd ax(b.size());
  A.Apply(x, ax);
  return (b - ax).norm() / bnorm;
}

// Converged verdict of a direct solve from its condition estimate and the coefficients.
void JudgeDirectSolve(const Eigen::VectorXd& x, double max_condition, SolveReport& rep) {
  const bool finite = x.allFinite() && std::isfinite(rep.relative_residual);
  if (!finite) {
    rep.converged = false;
    rep.message =
        "singular system: the solve produced non-finite coefficients (condition "
        "estimate " +
        Sci(rep.condition_estimate) + "); increase lambda";
  } else if (!(rep.condition_estimate <= max_condition)) {
    rep.converged = false;
    rep.message = "ill-conditioned system: condition estimate " + Sci(rep.condition_estimate) +
                  " > max_condition " + Sci(max_condition) + "; increase lambda";
  } else {
    rep.converged = true;
    rep.message = "solved: condition estimate " + Sci(rep.condition_estimate) +
                  ", relative residual " + Sci(rep.relative_residual);
  }
}

}  // namespace

NextActionForm ParseNextActionForm(std::string_view name, std::string_view field) {
  if (name == "sampled") return NextActionForm::kSampled;
  if (name == "expected") return NextActionForm::kExpected;
  throw Error(std::string(field) + " = '" + std::string(name) +
              "': expected 'sampled' or 'expected'");
}

SolverType ParseSolverType(std::string_view name, std::string_view field) {
  if (name == "lu") return SolverType::kDenseLu;
  if (name == "kgd") return SolverType::kKernelGd;
  if (name == "gmres") return SolverType::kGmres;
  if (name == "bicgstab") return SolverType::kBicgstab;
  if (name == "sparse-lu") return SolverType::kSparseLu;
  if (name == "nystrom") return SolverType::kNystrom;
  throw Error(std::string(field) + " = '" + std::string(name) +
              "': unknown solver (expected lu, kgd, gmres, bicgstab, sparse-lu or nystrom)");
}

std::string_view SolverTypeName(SolverType type) {
  switch (type) {
    case SolverType::kDenseLu:
      return "lu";
    case SolverType::kKernelGd:
      return "kgd";
    case SolverType::kGmres:
      return "gmres";
    case SolverType::kBicgstab:
      return "bicgstab";
    case SolverType::kSparseLu:
      return "sparse-lu";
    case SolverType::kNystrom:
      return "nystrom";
  }
  return "unknown";
}

LandmarkSelection ParseLandmarkSelection(std::string_view name, std::string_view field) {
  if (name == "uniform") return LandmarkSelection::kUniform;
  if (name == "kmeans++") return LandmarkSelection::kKMeansPlusPlus;
  throw Error(std::string(field) + " = '" + std::string(name) +
              "': expected 'uniform' or 'kmeans++'");
}

std::string SolveReport::BriefReport() const {
  std::ostringstream os;
  os.precision(3);
  os << solver << ": " << (converged ? "converged" : "NOT converged") << ", " << iterations
     << " iterations, relative residual " << relative_residual << ", " << seconds << " s (assembly "
     << assembly_seconds << " s)";
  if (condition_estimate > 0.0) os << ", cond ~ " << condition_estimate;
  if (spectral_radius > 0.0) os << ", spectral radius ~ " << spectral_radius;
  if (!message.empty()) os << ": " << message;
  return os.str();
}

bool FixedPointKrr::Options::IsValid(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!std::isfinite(lambda) || lambda < 0.0)
    return fail(FieldValue("lambda", lambda) + ": must be a finite number >= 0");
  if (!std::isfinite(gamma) || gamma < 0.0 || gamma >= 1.0)
    return fail(FieldValue("gamma", gamma) + ": must be in [0, 1)");
  if (next_action != NextActionForm::kSampled && next_action != NextActionForm::kExpected)
    return fail(FieldValue("next_action", static_cast<int>(next_action)) + ": unknown form");
  if (static_cast<int>(solver) < 0 ||
      static_cast<int>(solver) > static_cast<int>(SolverType::kNystrom))
    return fail(FieldValue("solver", static_cast<int>(solver)) + ": unknown solver");
  if (!(tolerance > 0.0) || !std::isfinite(tolerance) || tolerance >= 1.0)
    return fail(FieldValue("tolerance", tolerance) + ": must be in (0, 1)");
  if (max_iterations < 0)
    return fail(FieldValue("max_iterations", max_iterations) + ": must be >= 0 (0: default)");
  if (!std::isfinite(eta) || eta < 0.0)
    return fail(FieldValue("eta", eta) + ": must be a finite number >= 0 (0: 1/n)");
  if (kgd_power_iterations < 2)
    return fail(FieldValue("kgd_power_iterations", kgd_power_iterations) + ": must be >= 2");
  if (gmres_restart < 1) return fail(FieldValue("gmres_restart", gmres_restart) + ": must be >= 1");
  if (sparse_neighbors < 0)
    return fail(FieldValue("sparse_neighbors", sparse_neighbors) + ": must be >= 0");
  if (landmarks < 1) return fail(FieldValue("landmarks", landmarks) + ": must be >= 1");
  if (landmark_selection != LandmarkSelection::kUniform &&
      landmark_selection != LandmarkSelection::kKMeansPlusPlus)
    return fail(FieldValue("landmark_selection", static_cast<int>(landmark_selection)) +
                ": unknown selection");
  if (!(max_condition >= 1.0))
    return fail(FieldValue("max_condition", max_condition) + ": must be >= 1");
  return true;
}

FixedPointKrr::FixedPointKrr() : workspace_(std::make_unique<Workspace>()) {}

FixedPointKrr::FixedPointKrr(Options options)
    : options_(std::move(options)), workspace_(std::make_unique<Workspace>()) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("fixed-point KRR options: " + why);
}

FixedPointKrr::~FixedPointKrr() = default;
FixedPointKrr::FixedPointKrr(FixedPointKrr&&) noexcept = default;
FixedPointKrr& FixedPointKrr::operator=(FixedPointKrr&&) noexcept = default;

SolveReport FixedPointKrr::Fit(const base::Transitions& data, const kernels::StateActionKernel& kernel) {
  const auto t_start = Clock::now();
  const Options& o = options_;
  report_ = SolveReport{};
  report_.solver = std::string(SolverTypeName(o.solver));
  report_.message = "no fit: the last Fit threw on invalid input";
  expansion_ = kernels::KernelExpansion{};
  if (!workspace_) workspace_ = std::make_unique<Workspace>();
  Workspace& ws = *workspace_;

  const kernels::Kernel& state_kernel = kernel.state_kernel();
  if (o.solver == SolverType::kSparseLu && o.sparse_neighbors == 0 &&
      !state_kernel.HasCompactSupport())
    throw Error("solver = sparse-lu: kernel = " +
                std::string(kernels::KernelTypeName(state_kernel.type())) +
                " has no compact support; use kernel = wendland or set sparse_neighbors > 0 "
                "(k-nearest-neighbour sparsification)");
  const KrrProblem p = internal::BuildProblem(data, kernel, o.next_action, o.standardize);
  const double n = static_cast<double>(p.n);
  const double lambda_n = o.lambda * n;
  SolveReport rep;
  rep.solver = report_.solver;
  Eigen::VectorXd beta;  // sorted order (all solvers but nystrom)

  switch (o.solver) {
    case SolverType::kDenseLu: {
      AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system, ws.c_rows);
      rep.kernel_evaluations = DenseAssemblyEvaluations(p, o.next_action);
      rep.assembly_seconds = SecondsSince(t_start);
      auto& lu = ws.lu;
      lu.compute(ws.system);  // reuses the factor storage of a previous Fit of the same n
      const double rcond = lu.rcond();
      rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
      beta = lu.solve(p.rewards);
      rep.relative_residual = RelativeResidual(internal::DenseOperator(ws.system), p.rewards, beta);
      JudgeDirectSolve(beta, o.max_condition, rep);
      break;
    }
    case SolverType::kKernelGd:
    case SolverType::kGmres:
    case SolverType::kBicgstab: {
      std::unique_ptr<internal::LinearOperator> op;
      if (o.matrix_free) {
        op = std::make_unique<internal::MatrixFreeOperator>(p, state_kernel, lambda_n, o.gamma);
      } else {
        AssembleDense(p, kernel, lambda_n, o.gamma, o.next_action, ws.system, ws.c_rows);
        rep.kernel_evaluations = DenseAssemblyEvaluations(p, o.next_action);
        op = std::make_unique<internal::DenseOperator>(ws.system);
      }
      rep.assembly_seconds = SecondsSince(t_start);
      int matvecs = 0;
      internal::IterativeOptions it;
      it.tolerance = o.tolerance;
      it.restart = o.gmres_restart;
      it.max_matvecs = o.max_iterations > 0 ? o.max_iterations : 1000;
      internal::IterativeOutcome out;
      if (o.solver == SolverType::kKernelGd) {
        double eta = o.eta > 0.0 ? o.eta : 1.0 / n;
        double rho =
            internal::EstimateSpectralRadius(*op, eta, o.kgd_power_iterations, o.seed, &matvecs);
        std::string note;
        if (!(rho < 1.0)) {
          // |mu|_max(A) by power iteration; eta = 1 / |mu|_max keeps |1 - eta mu| < 1 for every
          // eigenvalue in the right half-plane of modulus <= |mu|_max with |Im mu| moderate.
          const double mu_max = internal::EstimateLargestEigenvalueModulus(
              *op, o.kgd_power_iterations, o.seed, &matvecs);
          const double safe_eta = 1.0 / mu_max;
          const double safe_rho = internal::EstimateSpectralRadius(
              *op, safe_eta, o.kgd_power_iterations, o.seed, &matvecs);
          if (o.kgd_auto_eta && safe_rho < 1.0) {
            note = "; kgd_auto_eta: eta = " + Sci(eta) + " had spectral radius ~ " + Sci(rho) +
                   ", using eta = 1/|mu|_max = " + Sci(safe_eta);
            eta = safe_eta;
            rho = safe_rho;
          } else {
            rep.spectral_radius = rho;
            rep.eta = eta;
            rep.iterations = 0;
            beta = Eigen::VectorXd::Zero(p.n);
            rep.relative_residual = 1.0;
            rep.converged = false;
            if (safe_rho < 1.0)
              rep.message = "kgd refused: the estimated spectral radius of I - eta A is " +
                            Sci(rho) + " >= 1 for eta = " + Sci(eta) + " (eta n = " + Sci(eta * n) +
                            "), so the iteration diverges; a safe step is eta ~ 1/|mu|_max = " +
                            Sci(safe_eta) + " (spectral radius ~ " + Sci(safe_rho) +
                            "): set eta or kgd_auto_eta = true";
            else
              rep.message = "kgd refused: the estimated spectral radius of I - eta A is " +
                            Sci(rho) + " >= 1 for eta = " + Sci(eta) + " and still " +
                            Sci(safe_rho) + " for eta = 1/|mu|_max = " + Sci(safe_eta) +
                            ": A = K + lambda n I - gamma C seems to have eigenvalues with "
                            "non-positive real part, no step size converges; increase lambda";
            break;
          }
        }
        const double alpha = eta * lambda_n;
        int cap = o.max_iterations;
        std::string cap_note;
        if (cap == 0) {
          const double log_n = std::log(std::max(n, 2.0));
          const double c = alpha > 0.0
                               ? 2.0 / alpha * std::max(3.0, std::log(1.0 / o.tolerance) / log_n)
                               : std::numeric_limits<double>::infinity();
          const double t = std::ceil(c * log_n);
          cap = static_cast<int>(std::clamp(std::isfinite(t) ? t : 1e5, 1000.0, 1e5));
          cap_note = ", T = " + std::to_string(cap) +
                     " (c log n, c = (2/alpha) max(3, log(1/tol)/log n) = " + Sci(c) +
                     ", clamped to [1000, 100000])";
        }
        it.max_matvecs = cap;
        out = internal::Richardson(*op, p.rewards, eta, it, beta);
        rep.spectral_radius = rho;
        rep.eta = eta;
        rep.iterations = out.iterations;
        out.message += "; eta = " + Sci(eta) + ", spectral radius ~ " + Sci(rho) +
                       " (power iteration, " + std::to_string(o.kgd_power_iterations) + " steps)" +
                       cap_note + note;
      } else if (o.solver == SolverType::kGmres) {
        out = internal::Gmres(*op, p.rewards, it, beta, ws.krylov_basis);
        rep.iterations = out.matvecs;
      } else {
        out = internal::Bicgstab(*op, p.rewards, it, beta);
        rep.iterations = out.matvecs;
      }
      matvecs += out.matvecs;
      rep.kernel_evaluations += op->KernelEvaluationsPerApply() * matvecs;
      rep.relative_residual = out.relative_residual;
      rep.converged = out.converged;
      rep.message = out.message + (o.matrix_free ? " (matrix-free)" : "");
      break;
    }
    case SolverType::kSparseLu: {
      Eigen::SparseMatrix<double> A;
      internal::AssembleSparseSystem(p, state_kernel, lambda_n, o.gamma, o.sparse_neighbors, A,
                                     &rep.kernel_evaluations);
      rep.assembly_seconds = SecondsSince(t_start);
      rep.nonzeros = A.nonZeros();
      // The symbolic analysis is reused when the pattern equals the previous system's.
      const bool same_pattern = ws.umfpack && ws.sparse.rows() == A.rows() &&
                                ws.sparse.nonZeros() == A.nonZeros() &&
                                std::equal(A.outerIndexPtr(), A.outerIndexPtr() + A.outerSize() + 1,
                                           ws.sparse.outerIndexPtr()) &&
                                std::equal(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros(),
                                           ws.sparse.innerIndexPtr());
      ws.sparse.swap(A);
      if (!same_pattern) {
        ws.umfpack = std::make_unique<internal::UmfPackLu>();
        ws.umfpack->analyzePattern(ws.sparse);
        if (ws.umfpack->info() != Eigen::Success) {
          ws.umfpack.reset();
          beta = Eigen::VectorXd::Zero(p.n);
          rep.converged = false;
          rep.message = "UMFPACK symbolic analysis failed";
          break;
        }
      }
      rep.symbolic_reused = same_pattern;
      ws.umfpack->factorize(ws.sparse);
      const std::string symbolic =
          same_pattern ? "symbolic analysis reused" : "symbolic analysis computed";
      if (ws.umfpack->info() != Eigen::Success) {
        beta = Eigen::VectorXd::Zero(p.n);
        rep.converged = false;
        rep.condition_estimate = std::numeric_limits<double>::infinity();
        rep.message = "singular system: UMFPACK's numeric factorization failed (status " +
                      std::to_string(ws.umfpack->umfpackFactorizeReturncode()) +
                      "); increase lambda (" + symbolic + ")";
        break;
      }
      beta = ws.umfpack->solve(p.rewards);
      rep.condition_estimate = internal::EstimateConditionNumber1(ws.sparse, *ws.umfpack);
      const double bnorm = p.rewards.norm();
      rep.relative_residual =
          bnorm > 0.0 ? (p.rewards - ws.sparse * beta).norm() / bnorm : beta.norm();
      JudgeDirectSolve(beta, o.max_condition, rep);
      rep.message +=
          ", " + std::to_string(rep.nonzeros) + " non-zeros (" +
          Sci(static_cast<double>(rep.nonzeros) / n) + " per row), " + symbolic +
          (o.sparse_neighbors > 0
               ? ", k-nearest-neighbour sparsified (k = " + std::to_string(o.sparse_neighbors) + ")"
               : "");
      break;
    }
    case SolverType::kNystrom: {
      const Eigen::Index m = std::min<Eigen::Index>(o.landmarks, p.n);
      const std::vector<Eigen::Index> landmarks =
          internal::SelectLandmarks(p, state_kernel, m, o.landmark_selection, o.seed);
      Eigen::MatrixXd M;
      Eigen::VectorXd rhs;
      internal::AssembleNystromSystem(p, state_kernel, landmarks, lambda_n, o.gamma, M, rhs,
                                      &rep.kernel_evaluations);
      rep.assembly_seconds = SecondsSince(t_start);
      rep.landmarks = m;
      Eigen::PartialPivLU<Eigen::MatrixXd> lu(M);
      const double rcond = lu.rcond();
      rep.condition_estimate = rcond > 0.0 ? 1.0 / rcond : std::numeric_limits<double>::infinity();
      Eigen::VectorXd alpha = lu.solve(rhs);
      const double rnorm = rhs.norm();
      rep.relative_residual = rnorm > 0.0 ? (rhs - M * alpha).norm() / rnorm : alpha.norm();
      JudgeDirectSolve(alpha, o.max_condition, rep);
      rep.message +=
          " (projected " + std::to_string(m) + " x " + std::to_string(m) +
          " system, landmarks by " +
          (o.landmark_selection == LandmarkSelection::kUniform ? "uniform" : "kmeans++") +
          " sampling, seed " + std::to_string(o.seed) + ")";
      if (!alpha.allFinite()) {
        alpha.setZero();
        rep.message += "; non-finite coefficients replaced by 0";
      }
      expansion_.kernel = kernel;
      expansion_.standardizer = p.standardizer;
      expansion_.centers.resize(m, p.d);
      expansion_.center_actions.resize(m);
      for (Eigen::Index l = 0; l < m; ++l) {
        expansion_.centers.row(l) = p.states.row(landmarks[l]);
        expansion_.center_actions[l] = p.actions[landmarks[l]];
      }
      expansion_.coefficients = alpha;
      break;
    }
  }

  if (o.solver != SolverType::kNystrom) {
    if (!beta.allFinite()) {
      rep.converged = false;
      beta = Eigen::VectorXd::Zero(p.n);
      rep.message += "; non-finite coefficients replaced by 0";
    }
    expansion_.kernel = kernel;
    expansion_.standardizer = p.standardizer;
    expansion_.centers = p.standardizer.Apply(data.states);
    expansion_.center_actions = data.actions;
    expansion_.coefficients = p.ToOriginalOrder(beta);
  }
  rep.seconds = SecondsSince(t_start);
  report_ = rep;
  return report_;
}

Eigen::VectorXd FixedPointKrr::Predict(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                       const Eigen::Ref<const Eigen::VectorXi>& actions) const {
  if (!report_.converged)
    throw Error("fixed-point KRR Predict: no converged fit (" + report_.message + ")");
  return expansion_.Evaluate(states, actions);
}

Eigen::MatrixXd FixedPointKrr::PredictAllActions(
    const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (!report_.converged)
    throw Error("fixed-point KRR PredictAllActions: no converged fit (" + report_.message + ")");
  return expansion_.EvaluateAllActions(states);
}

}  // namespace rkhs::eval
