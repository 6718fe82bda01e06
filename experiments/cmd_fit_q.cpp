// `rkhs fit-q`: fixed-point KRR on a transitions CSV (INTERFACES.md).
#include <omp.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/base/transitions.hpp"

namespace rkhs::cli {
namespace {

struct FitQArgs {
  std::string data, kernel = "gaussian", next_action = "auto", solver = "lu", output;
  std::string landmark_selection = "kmeans++";
  double bandwidth = 1.0, lambda = 1e-3, gamma = 0.99, tol = 1e-10, eta = 0.0;
  bool standardize = false, matrix_free = false;
  int landmarks = 1000, max_iter = 0, threads = 0, neighbors = 0;
  std::uint64_t seed = 0;
};

nlohmann::json NumberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

void WriteJsonAtomically(const std::string& path, const nlohmann::json& j) {
  base::WriteTextAtomically(path, j.dump() + "\n", "--output");
}

int RunFitQ(const FitQArgs& args) {
  if (args.threads < 0) throw Error(FieldValue("--threads", args.threads) + ": must be >= 0");
  if (args.threads > 0) omp_set_num_threads(args.threads);
  const base::Transitions data = base::ReadTransitionsCsv(args.data);

  eval::FixedPointKrr::Options options;
  options.lambda = args.lambda;
  options.gamma = args.gamma;
  options.solver = eval::ParseSolverType(args.solver, "--solver");
  options.standardize = args.standardize;
  options.tolerance = args.tol;
  options.max_iterations = args.max_iter;
  options.eta = args.eta;
  options.matrix_free = args.matrix_free;
  options.landmarks = args.landmarks;
  options.landmark_selection = eval::ParseLandmarkSelection(args.landmark_selection, "--landmark-selection");
  options.sparse_neighbors = args.neighbors;
  options.seed = args.seed;
  if (args.next_action == "auto") {
    // The expected form when the file carries pi(.|s'), else the sampled form.
    options.next_action = data.has_next_action_probs() ? eval::NextActionForm::kExpected
                                                       : eval::NextActionForm::kSampled;
  } else {
    options.next_action = eval::ParseNextActionForm(args.next_action, "--next-action");
  }
  std::string why;
  if (!options.IsValid(&why)) throw Error(why);

  kernels::KernelParams kp;
  kp.type = kernels::ParseKernelType(args.kernel, "--kernel");
  kp.bandwidth = args.bandwidth;
  if (!kp.IsValid(&why)) throw Error("--" + why);
  const kernels::StateActionKernel kernel(kernels::Kernel(kp), data.num_actions);

  eval::FixedPointKrr krr(options);
  const eval::SolveReport report = krr.Fit(data, kernel);

  nlohmann::json summary = {
      {"solver", report.solver},
      {"kernel", args.kernel},
      {"n", data.size()},
      {"lambda", args.lambda},
      {"gamma", args.gamma},
      {"iterations", report.iterations},
      {"relative_residual", NumberOrNull(report.relative_residual)},
      {"seconds", report.seconds},
      {"converged", report.converged},
      {"message", report.message},
  };
  std::cout << summary.dump() << std::endl;
  if (!args.output.empty()) {
    nlohmann::json full = summary;
    const kernels::KernelExpansion& q = krr.expansion();
    full["num_centers"] = q.size();
    full["beta"] = std::vector<double>(q.coefficients.data(), q.coefficients.data() + q.size());
    if (report.converged) {
      const Eigen::VectorXd q_hat = krr.Predict(data.states, data.actions);
      full["q_hat"] = std::vector<double>(q_hat.data(), q_hat.data() + q_hat.size());
    } else {
      full["q_hat"] = nullptr;  // coefficients of a failed solve are not a usable Q_hat
    }
    WriteJsonAtomically(args.output, full);
  }
  return report.converged ? 0 : 1;
}

void InstallFitQ(CLI::App& app) {
  auto args = std::make_shared<FitQArgs>();
  CLI::App* cmd = app.add_subcommand(
      "fit-q", "Fixed-point kernel ridge regression for Q^pi on a transitions CSV "
               "(solves K + lambda n I - gamma C).");
  cmd->add_option("--data", args->data, "transitions CSV (INTERFACES.md)")->required();
  cmd->add_option("--kernel", args->kernel,
                  "state kernel: gaussian|laplace|matern12|matern32|matern52|wendland|ntk|delta")
      ->capture_default_str();
  cmd->add_option("--bandwidth", args->bandwidth, "length scale H")->capture_default_str();
  cmd->add_flag("--standardize", args->standardize, "standardize states per dimension");
  cmd->add_option("--lambda", args->lambda, "ridge lambda (system K + lambda n I - gamma C)")
      ->capture_default_str();
  cmd->add_option("--gamma", args->gamma, "discount in [0, 1)")->capture_default_str();
  cmd->add_option("--next-action", args->next_action,
                  "sampled|expected (auto: expected if the file has pi columns)")
      ->capture_default_str();
  cmd->add_option("--solver", args->solver, "lu|kgd|gmres|bicgstab|sparse-lu|nystrom")
      ->capture_default_str();
  cmd->add_option("--landmarks", args->landmarks, "Nystrom landmarks m")->capture_default_str();
  cmd->add_option("--landmark-selection", args->landmark_selection, "uniform|kmeans++")
      ->capture_default_str();
  cmd->add_option("--neighbors", args->neighbors,
                  "sparse-lu with a non-compact kernel: k nearest neighbours per row")
      ->capture_default_str();
  cmd->add_flag("--matrix-free", args->matrix_free, "Krylov without storing the n x n matrix");
  cmd->add_option("--tol", args->tol, "relative residual tolerance (iterative solvers)")
      ->capture_default_str();
  cmd->add_option("--max-iter", args->max_iter, "iteration cap (0: solver default)")
      ->capture_default_str();
  cmd->add_option("--eta", args->eta, "kgd step size (0: 1/n)")->capture_default_str();
  cmd->add_option("--seed", args->seed, "seed of the landmark selection")->capture_default_str();
  cmd->add_option("--threads", args->threads, "OpenMP threads (0: all cores)")
      ->capture_default_str();
  cmd->add_option("--output", args->output, "write the full result (beta, q_hat) as JSON");
  cmd->callback([args] {
    const int rc = RunFitQ(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallFitQ);

}  // namespace rkhs::cli
