// The experiment kind "fit-q" and the fit on a transitions file that `rkhs fit-q` shares with it
// (rkhs/experiments/fit_q_experiment.hpp).
#include "rkhs/experiments/fit_q_experiment.hpp"

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/eval/solvers.hpp"
#include "rkhs/experiments/option_json.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

using KrrOptions = eval::FixedPointKrr::Options;

eval::NextActionForm ResolveNextAction(NextActionChoice choice, bool file_has_pi_columns) {
  switch (choice) {
    case NextActionChoice::kSampled:
      return eval::NextActionForm::kSampled;
    case NextActionChoice::kExpected:
      return eval::NextActionForm::kExpected;
    case NextActionChoice::kAuto:
      break;
  }
  return file_has_pi_columns ? eval::NextActionForm::kExpected : eval::NextActionForm::kSampled;
}

bool IsDistributable(const KrrOptions& options) {
  return options.solver == eval::SolverType::kNystrom ||
         (options.matrix_free && eval::SolverInfoOf(options.solver).capabilities.matrix_free);
}

FileFit FitOnShard(const base::TransitionsShard& shard, double read_seconds,
                   const kernels::KernelParams& kp, const KrrOptions& options,
                   const base::Comm& comm, bool with_coefficients) {
  const base::Transitions& data = shard.data;
  const kernels::StateActionKernel kernel(kernels::Kernel(kp), data.num_actions);
  eval::FixedPointKrr krr(options);
  FileFit fit;
  fit.report = comm.size() > 1 ? krr.FitDistributed(data, kernel, comm) : krr.Fit(data, kernel);
  const eval::SolveReport& report = fit.report;
  fit.summary = {
      {"solver", report.solver},
      {"kernel", std::string(base::EnumName(kp.type))},
      {"n", shard.total_rows},
      {"lambda", options.lambda},
      {"gamma", options.gamma},
      {"iterations", report.iterations},
      {"relative_residual", NumberOrNull(report.relative_residual)},
      {"seconds", report.seconds},
      {"assembly_seconds", report.assembly_seconds},
      {"read_seconds", read_seconds},
      {"allreduce_seconds", report.allreduce_seconds},
      {"allreduce_wait_seconds", report.allreduce_wait_seconds},
      {"converged", report.converged},
      {"termination", std::string(base::EnumName(report.termination))},
      {"message", report.message},
      {"options",
       {{"kernel", OptionsJson(kernels::KernelParams::Schema(), kp)},
        {"krr", OptionsJson(KrrOptions::Schema(), options)}}},
  };
  if (!with_coefficients) return fit;
  const bool root = comm.rank() == 0;
  nlohmann::json q_hat;  // null: coefficients of a failed solve are not a usable Q_hat
  if (report.converged) {
    // Every rank's Q_hat on its own rows, gathered on the root in the file's order.
    const Eigen::VectorXd q = krr.Predict(data.states, data.actions);
    q_hat = comm.Gatherv(std::vector<double>(q.data(), q.data() + q.size()), 0);
  }
  if (!root) return fit;
  fit.full = fit.summary;
  const kernels::KernelExpansion& q = krr.expansion();
  fit.full["num_centers"] = q.size();
  fit.full["beta"] = std::vector<double>(q.coefficients.data(), q.coefficients.data() + q.size());
  fit.full["q_hat"] = std::move(q_hat);
  return fit;
}

const base::OptionSchema<FitQRunOptions>& FitQRunOptions::Schema() {
  using O = FitQRunOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("data.path", &O::data,
               "transitions CSV (docs/interfaces.md), or a glob of shard files with one header "
               "each ('shards/part-*.csv': their concatenation in name order), relative to the "
               "working directory")
          .Add("data.next_action", &O::next_action,
               "form of C: sampled a' or expected over pi(.|s'); auto: expected if the file has "
               "pi columns, else sampled")
          .Nest("kernel", &O::kernel, kernels::KernelParams::Schema())
          .Nest("krr", &O::krr, KrrOptions::Schema(), {"next_action"})
          .Add("output.unconverged", &O::write_unconverged,
               "write fit.json also when the solve did not converge (q_hat = null); the run "
               "fails either way");
  return schema;
}

bool FitQRunOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  std::string inner;
  if (!kernel.IsValid(&inner)) {
    if (why) *why = "kernel." + inner;
    return false;
  }
  if (!krr.IsValid(&inner)) {
    if (why) *why = "krr." + inner;
    return false;
  }
  return true;
}

namespace fit_q_kind {

using Options = FitQRunOptions;

// data.path is empty in the defaults (`--print-defaults` resolves as a config): a run needs one,
// and an existing file unless it is a glob (matched when it is read).
void CheckDataPath(const std::string& path) {
  if (path.empty())
    throw Error(
        "config key 'data.path' = '': a transitions file (or a glob of shards) is required");
  if (path.find_first_of("*?[") == std::string::npos && !fs::exists(path))
    throw Error("config key 'data.path' = '" + path + "': no such file");
}

// One fit on the ranks of `comm` (one process: a SerialComm). Rank 0 writes fit.json (run_dir is
// empty on the others) and returns the summary fields.
nlohmann::json ExecuteOn(const Run<Options>& run, const fs::path& run_dir, const base::Comm& comm) {
  const Options& o = run.options;
  CheckDataPath(o.data);  // the same on every rank
  const auto t_read = std::chrono::steady_clock::now();
  const base::TransitionsShard shard = base::ReadTransitionsCsvShard(o.data, comm);
  std::int64_t read_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::steady_clock::now() - t_read)
                             .count();
  if (comm.size() > 1) comm.AllreduceMax(&read_ns, 1);
  KrrOptions krr = o.krr;
  krr.next_action = ResolveNextAction(o.next_action, shard.has_next_action_probs);
  std::string why;
  if (!krr.IsValid(&why)) internal::ThrowInvalid(Options::Schema().Keys(), "krr." + why);
  const FileFit fit = FitOnShard(shard, static_cast<double>(read_ns) * 1e-9, o.kernel, krr, comm,
                                 /*with_coefficients=*/true);
  if (comm.rank() != 0) return nlohmann::json::object();
  if (fit.report.converged || o.write_unconverged)
    base::WriteTextAtomically((run_dir / kFitFileName).string(), fit.full.dump() + "\n",
                              kFitFileName);
  if (!fit.report.converged)
    throw Error("the " + fit.report.solver + " solve did not converge (" +
                std::string(base::EnumName(fit.report.termination)) + "): " + fit.report.message);
  nlohmann::json out = fit.summary;
  out.erase("options");  // config.toml holds them
  out["data"] = o.data;
  out["next_action"] = std::string(base::EnumName(krr.next_action));
  out["num_centers"] = fit.full["num_centers"];
  out["final_mean_return"] = nullptr;  // not a return-based experiment
  out["steps_to_threshold"] = nullptr;
  out["env_steps"] = 0;
  return out;
}

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  static const base::SerialComm one;
  return ExecuteOn(run, run_dir, one);
}

void Preflight(const Run<Options>& run) { CheckDataPath(run.options.data); }

void CheckRanks(const Run<Options>& run, int ranks) {
  if (!IsDistributable(run.options.krr))
    throw Error("config key 'krr.solver' = \"" +
                std::string(base::EnumName(run.options.krr.solver)) + "\": under mpirun (" +
                std::to_string(ranks) +
                " ranks) a fit-q run needs krr.solver = \"nystrom\", or krr.matrix_free = true "
                "with krr.solver = \"gmres\", \"bicgstab\" or \"kgd\"");
}

}  // namespace fit_q_kind

ExperimentKind FitQExperimentKind() {
  return MakeKind(KindSpec<fit_q_kind::Options>{
      "fit-q",
      "fixed-point KRR for Q^pi on a transitions file, as `rkhs fit-q` (also under mpirun): "
      "fit.json with beta and q_hat",
      EnvUse::kNone,
      "Every key of a fit-q config at its default, with its meaning: `rkhs fit-q`'s flags as a\n"
      "config (fit.json in the run folder is its --output). A [sweep] table maps keys to lists,\n"
      "e.g. \"krr.lambda\" = [1e-4, 1e-3].",
      fit_q_kind::Execute, nullptr, fit_q_kind::Preflight, fit_q_kind::ExecuteOn,
      fit_q_kind::CheckRanks});
}

}  // namespace rkhs::experiments
