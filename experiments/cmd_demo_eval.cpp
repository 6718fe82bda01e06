// `rkhs demo-eval`: fits Q with every solver on one generated CartPole-like data set and prints
// their reports side by side, with each solution's distance from the DenseLU reference.
#include <omp.h>

#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "command.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/envs/synthetic_transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/eval/solvers.hpp"

namespace rkhs::cli {
namespace {

struct DemoArgs {
  int n = 2000;
  double lambda = 5e-3, gamma = 0.99, bandwidth = 1.0;  // lambda n = 10 at n = 2000
  std::uint64_t seed = 0;
  int threads = 0, landmarks = 500;
  std::string write_data;  // also write the generated transitions as CSV
};

void RunDemo(const DemoArgs& args) {
  // Every solver runs, dense LU included: n = 20000 is a 3.2 GB matrix.
  if (args.n < 10 || args.n > 20000)
    throw Error(FieldValue("--n", args.n) + ": must be in [10, 20000]");
  if (args.landmarks < 1 || args.landmarks > eval::limits::kLandmarks)
    throw Error(FieldValue("--landmarks", args.landmarks) + ": must be in [1, " +
                std::to_string(eval::limits::kLandmarks) + "]");
  CheckThreads("--threads", args.threads);
  if (args.threads > 0) base::SetThreads(args.threads);  // process-wide (base/threads.hpp)
  const base::Transitions data = rkhs::envs::MakeCartPoleLikeTransitions(args.n, args.seed);
  if (!args.write_data.empty()) {
    base::WriteTransitionsCsv(args.write_data, data);
    std::printf("wrote %s\n", args.write_data.c_str());
  }
  std::printf(
      "policy evaluation demo: %d CartPole-like transitions (d = 4, 2 actions), "
      "gaussian kernel h = %g on standardized states, lambda = %g, gamma = %g, "
      "expected next action\n\n",
      args.n, args.bandwidth, args.lambda, args.gamma);

  kernels::KernelParams kp;
  kp.bandwidth = args.bandwidth;
  const kernels::StateActionKernel gaussian(kernels::Kernel(kp), data.num_actions);
  kp.type = kernels::KernelType::kWendland;
  kp.bandwidth = args.bandwidth;  // support radius in standardized units: the sparse regime
  const kernels::StateActionKernel wendland(kernels::Kernel(kp), data.num_actions);

  // The rows, from the solver table (rkhs/eval/solvers.hpp): every solver that takes the
  // gaussian kernel, the reference lu first (row 0 of the table), with one matrix-free variant
  // (kMatrixFreeShown, after its solver); then, on the compact wendland kernel, the exact direct
  // solvers (lu again as that kernel's reference, and sparse-lu, which needs compact support).
  struct Row {
    std::string label;
    eval::SolverType solver;
    bool matrix_free;
    bool use_wendland;
  };
  constexpr eval::SolverType kMatrixFreeShown = eval::SolverType::kGmres;
  RKHS_CHECK(eval::Solvers().front().capabilities.direct &&
                 !eval::Solvers().front().capabilities.approximate,
             "demo-eval: the first solver of the table must be the exact reference");
  std::vector<Row> rows;
  for (const eval::SolverInfo& s : eval::Solvers()) {
    if (s.capabilities.needs_compact_kernel) continue;
    rows.push_back({std::string(s.name), s.type, false, false});
    if (s.type == kMatrixFreeShown && s.capabilities.matrix_free)
      rows.push_back({std::string(s.name) + " --matrix-free", s.type, true, false});
  }
  for (const eval::SolverInfo& s : eval::Solvers())
    if (s.capabilities.direct && !s.capabilities.approximate)
      rows.push_back({std::string(s.name) + " (wendland)", s.type, false, true});
  std::printf("%-22s %-9s %6s %11s %9s %12s  %s\n", "solver", "converged", "iters", "rel.resid",
              "seconds", "|Q-Q_lu|/|Q|", "message");
  Eigen::VectorXd q_ref, q_ref_wendland;
  for (const Row& row : rows) {
    eval::FixedPointKrr::Options o;
    o.lambda = args.lambda;
    o.gamma = args.gamma;
    o.solver = row.solver;
    o.standardize = true;
    o.matrix_free = row.matrix_free;
    o.landmarks = args.landmarks;
    o.seed = args.seed;
    o.tolerance = 1e-10;
    o.kgd_auto_eta = true;  // the demo shows KGD converging; `fit-q --solver kgd` refuses instead
    o.max_iterations = row.solver == eval::SolverType::kKernelGd ? 20000 : 0;
    eval::FixedPointKrr krr(o);
    const eval::SolveReport r = krr.Fit(data, row.use_wendland ? wendland : gaussian);
    double diff = std::numeric_limits<double>::quiet_NaN();
    if (r.converged) {
      const Eigen::VectorXd q = krr.Predict(data.states, data.actions);
      Eigen::VectorXd& ref = row.use_wendland ? q_ref_wendland : q_ref;
      if (ref.size() == 0) ref = q;
      diff = (q - ref).norm() / ref.norm();
    }
    std::printf("%-22s %-9s %6d %11.3e %9.4f %12.3e  %s\n", row.label.c_str(),
                r.converged ? "yes" : "NO", r.iterations, r.relative_residual, r.seconds, diff,
                r.message.c_str());
  }
  std::printf(
      "\n|Q-Q_lu|/|Q| compares Q_hat at the training pairs with the dense LU solution "
      "of the same kernel (nystrom: m = %d landmarks, an approximation).\n",
      args.landmarks);
}

void InstallDemo(CLI::App& app) {
  const auto [cmd, args] =
      AddCommand(&app, "demo-eval", RunDemo,
                 "Fit Q with every solver on a generated CartPole-like data set and compare");
  cmd->add_option("--n", args->n, "number of transitions")->capture_default_str();
  cmd->add_option("--lambda", args->lambda, "ridge lambda")->capture_default_str();
  cmd->add_option("--gamma", args->gamma, "discount")->capture_default_str();
  cmd->add_option("--bandwidth", args->bandwidth, "gaussian length scale")->capture_default_str();
  cmd->add_option("--landmarks", args->landmarks, "Nystrom landmarks")->capture_default_str();
  cmd->add_option("--seed", args->seed, "data seed")->capture_default_str();
  cmd->add_option("--threads", args->threads, "OpenMP threads (0: all)")->capture_default_str();
  cmd->add_option("--write-data", args->write_data,
                  "also write the generated transitions to this CSV (input for fit-q)");
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallDemo);

}  // namespace rkhs::cli
