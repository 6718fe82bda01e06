// Fixed-point KRR (docs/design.md §3): the options schema, validation, assembly and dispatch to
// the solvers of src/eval/solvers/ (one file each).
#include "rkhs/eval/fixed_point_krr.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <new>
#include <vector>

#include "problem.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval {

using internal::Clock;
using internal::KrrProblem;
using internal::SecondsSince;

// The buffers kept across refits (solvers/solver_table.hpp).
struct FixedPointKrr::Workspace : internal::Workspace {};

namespace {

// A rule for an enumeration field: its value must be one of the table's (a value outside it can
// only come from a cast; it has no name, so the message shows the number).
template <typename E>
std::function<std::string(const FixedPointKrr::Options&)> KnownValue(
    const char* key, E FixedPointKrr::Options::*member) {
  return [key, member](const FixedPointKrr::Options& o) {
    for (const auto& entry : EnumNamesOf(E{}).entries)
      if (entry.first == o.*member) return std::string();
    return FieldValue(key, static_cast<int>(o.*member)) + ": unknown " +
           std::string(EnumNamesOf(E{}).what);
  };
}

// "gmres or bicgstab": the solvers with a capability, from the table.
std::string SolversWith(bool SolverCapabilities::*capability) {
  std::vector<std::string> names;
  for (const SolverInfo& s : Solvers())
    if (s.capabilities.*capability) names.emplace_back(s.name);
  return base::JoinAlternatives(names);
}

}  // namespace

const base::OptionSchema<FixedPointKrr::Options>& FixedPointKrr::Options::Schema() {
  using O = FixedPointKrr::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("lambda", &O::lambda, "ridge lambda: the system is K + lambda n I - gamma C",
               base::FiniteAtLeast(0.0))
          .Add("gamma", &O::gamma, "discount gamma", base::InHalfOpen(0.0, 1.0))
          .Add("next_action", &O::next_action,
               "next-action form of C: sampled a' or expected over pi(.|s')")
          .Add("solver", &O::solver, "linear solver")
          .Add("standardize", &O::standardize,
               "standardize states per dimension (fitted on the training states)")
          .Add("tolerance", &O::tolerance,
               "iterative solvers: stop at ||r - A beta|| <= tolerance ||r||",
               base::InOpen(0.0, 1.0), {"tol"})
          .Add("max_iterations", &O::max_iterations,
               "iteration cap (0: krylov 1000 products, kgd T = c log n)",
               base::InRange(0, limits::kIterations), {"max-iter"})
          .Add("eta", &O::eta, "kgd step size (0: 1/n)", base::FiniteAtLeast(0.0))
          .Add("kgd_auto_eta", &O::kgd_auto_eta,
               "kgd: use the eta minimizing the estimated spectral radius instead of refusing a "
               "diverging one")
          .Add("kgd_arnoldi_steps", &O::kgd_arnoldi_steps,
               "kgd: Arnoldi steps of the spectrum estimate (Ritz values of A from r)",
               base::InRange(2, limits::kArnoldiSteps))
          .Add("max_condition", &O::max_condition,
               "direct solvers and nystrom: refuse a system whose condition estimate exceeds this",
               base::AtLeast(1.0))
          .Add("matrix_free", &O::matrix_free,
               "kgd/gmres/bicgstab: compute kernel rows on the fly, no n x n matrix")
          .Add("matrix_free_precision", &O::matrix_free_precision,
               "gmres/bicgstab with matrix_free: kernel products in double, or in single with "
               "double accumulation and refinement against the double operator")
          .Add("preconditioner", &O::preconditioner,
               "gmres/bicgstab: right preconditioner; nystrom: Woodbury inverse of lambda n I + "
               "U V^T from `landmarks` Nystrom features (U = Psi - gamma Psi', V = Psi)")
          .Add("gmres_restart", &O::gmres_restart, "GMRES restart length",
               base::InRange(1, limits::kGmresRestart))
          .Add("sparse_neighbors", &O::sparse_neighbors,
               "sparse-lu with a non-compact kernel: k nearest neighbours per row (0: none)",
               base::InRange(0, limits::kNeighbors), {"neighbors"})
          .Add("landmarks", &O::landmarks,
               "nystrom and preconditioner = nystrom: landmarks m (capped at n)",
               base::InRange(1, limits::kLandmarks))
          .Add("landmark_selection", &O::landmark_selection,
               "nystrom and preconditioner = nystrom: landmark sampling")
          .Add("nystrom_krylov_above", &O::nystrom_krylov_above,
               "nystrom: solve the whitened m x m system by GMRES above this many landmarks "
               "(0: always), else by LU",
               base::InRange(0, limits::kLandmarks))
          .Add("seed", &O::seed, "seed of nystrom's landmark selection")
          .Check(KnownValue("next_action", &O::next_action))
          .Check(KnownValue("solver", &O::solver))
          .Check(KnownValue("landmark_selection", &O::landmark_selection))
          .Check(KnownValue("preconditioner", &O::preconditioner))
          .Check([](const O& o) -> std::string {
            if (o.preconditioner == Preconditioner::kNone ||
                SolverInfoOf(o.solver).capabilities.preconditioner)
              return "";
            return "preconditioner = " + std::string(base::EnumName(o.preconditioner)) +
                   ": needs solver = " + SolversWith(&SolverCapabilities::preconditioner) +
                   " (solver = " + std::string(base::EnumName(o.solver)) +
                   " takes no preconditioner)";
          })
          .Check([](const O& o) -> std::string {
            if (o.matrix_free_precision != MatrixFreePrecision::kSingle) return "";
            if (!o.matrix_free || !SolverInfoOf(o.solver).capabilities.single_precision)
              return "matrix_free_precision = single: needs solver = " +
                     SolversWith(&SolverCapabilities::single_precision) +
                     " with matrix_free = true (solver = " + std::string(base::EnumName(o.solver)) +
                     ", matrix_free = " + (o.matrix_free ? "true" : "false") + ")";
            return "";
          });
  return schema;
}

bool FixedPointKrr::Options::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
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

SolveReport FixedPointKrr::Fit(const base::Transitions& data,
                               const kernels::StateActionKernel& kernel) {
  return FitOn(data, kernel, nullptr);
}

SolveReport FixedPointKrr::FitOn(const base::Transitions& data,
                                 const kernels::StateActionKernel& kernel,
                                 const base::Comm* comm) {
  const auto t_start = Clock::now();
  const Options& o = options_;
  report_ = internal::FreshReport(o.solver);
  expansion_ = kernels::KernelExpansion{};
  if (!workspace_) workspace_ = std::make_unique<Workspace>();
  Workspace& ws = *workspace_;

  // Validation (BuildProblem throws rkhs::Error naming the field).
  const internal::SolverEntry& solver = internal::SolverEntryOf(o.solver);
  const kernels::Kernel& state_kernel = kernel.state_kernel();
  if (solver.info.capabilities.needs_compact_kernel && o.sparse_neighbors == 0 &&
      !state_kernel.HasCompactSupport())
    throw Error("solver = " + std::string(solver.info.name) +
                ": kernel = " + std::string(base::EnumName(state_kernel.type())) +
                " has no compact support; use kernel = wendland or set sparse_neighbors > 0 "
                "(k-nearest-neighbour sparsification)");
  const KrrProblem p = internal::BuildProblem(data, kernel, o.next_action, o.standardize);
  // Values that overflow inside the system are refused by name.
  internal::RequireFiniteShift(o.lambda, p.n);
  internal::RequireFiniteDistances(state_kernel, internal::ScaledReach(state_kernel, p), p.d);
  const internal::Problem problem{p,       kernel, o, o.lambda * static_cast<double>(p.n),
                                  t_start, comm};

  // Assembly and solve: the solver's row of the table (its own file under solvers/).
  internal::Solution solution;
  SolveReport rep = solver.solve(problem, ws, &solution);
  rep.solver = report_.solver;

  // Q_hat as a kernel expansion, never non-finite: over the training pairs in the input order,
  // or over the landmarks the solver chose.
  Eigen::VectorXd& beta = solution.coefficients;
  if (!beta.allFinite()) {
    rep.SetTermination(Termination::kNumericalFailure);
    beta = Eigen::VectorXd::Zero(beta.size());
    rep.message += "; non-finite coefficients replaced by 0";
  }
  expansion_.kernel = kernel;
  expansion_.standardizer = p.standardizer;
  if (solution.landmarks.empty()) {
    expansion_.centers = p.standardizer.Apply(data.states);
    expansion_.center_actions = data.actions;
    expansion_.coefficients = p.ToOriginalOrder(beta);
  } else {
    const Eigen::Index kept = static_cast<Eigen::Index>(solution.landmarks.size());
    expansion_.centers.resize(kept, p.d);
    expansion_.center_actions.resize(kept);
    for (Eigen::Index l = 0; l < kept; ++l) {
      expansion_.centers.row(l) = p.states.row(solution.landmarks[l]);
      expansion_.center_actions[l] = p.actions[solution.landmarks[l]];
    }
    expansion_.coefficients = beta;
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
