// rkhs/experiments/fit_q_experiment.hpp — fixed-point KRR on a transitions file: the one fit
// behind the command `rkhs fit-q` and the experiment kind "fit-q" (`rkhs run CONFIG`, also
// `mpirun -np R rkhs run CONFIG`, docs/design.md §9).
//
// A fit-q config has [experiment] (kind = "fit-q", name), [data] (path: one transitions CSV or a
// quoted glob of shard files, as fit-q's --data; next_action: auto, sampled or expected), [kernel]
// (the keys of fit-q's --kernel-KEY flags), [krr] (the keys of its solver flags but next_action)
// and [output] (unconverged: write fit.json also for a solve that did not converge). A run writes
// fit.json — fit-q's --output JSON: the summary, num_centers, beta and q_hat — into its folder and
// returns the summary as summary.json's fields. Under mpirun the ranks read the file in byte
// ranges (or the shard files whole) and fit it together exactly as `mpirun -np R rkhs fit-q`
// does; rank 0 writes. A [sweep] over krr.lambda, kernel.bandwidth or krr.seed fits the same file
// once per value.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/kernels/kernels.hpp"

namespace rkhs::experiments {

/// The form of C: fit-q's `auto` (expected when the file has pi columns, else sampled) or one of
/// eval::NextActionForm's.
enum class NextActionChoice { kAuto, kSampled, kExpected };
constexpr auto EnumNamesOf(NextActionChoice) {
  return base::EnumTable<NextActionChoice, 3>{"next-action form",
                                              {{{NextActionChoice::kAuto, "auto"},
                                                {NextActionChoice::kSampled, "sampled"},
                                                {NextActionChoice::kExpected, "expected"}}}};
}

/// The form `choice` stands for on a file that has (or lacks) the pi(.|s') columns.
eval::NextActionForm ResolveNextAction(NextActionChoice choice, bool file_has_pi_columns);

/// True when several ranks can fit `options` together: the Nystrom solver, or a matrix-free
/// solve by a solver that has one (GMRES, BiCGSTAB, KGD).
bool IsDistributable(const eval::FixedPointKrr::Options& options);

/// One fit of fixed-point KRR on the rows every rank of `comm` read (base::ReadTransitionsCsvShard;
/// one process: a SerialComm and the whole file).
struct FileFit {
  eval::SolveReport report;
  /// docs/interfaces.md's summary (no arrays), the same on every rank: solver, kernel, n,
  /// lambda, gamma, iterations, relative_residual, seconds, assembly_seconds, read_seconds,
  /// allreduce_seconds, allreduce_wait_seconds, converged, termination, message and options
  /// {kernel, krr} (every field at its value).
  nlohmann::json summary;
  /// The summary plus num_centers, beta and q_hat (Q_hat at every row, in the file's order; null
  /// when the solve did not converge). Only on rank 0, and only when asked for.
  nlohmann::json full;
};

/// Fits `options` (validated by the caller) on `shard`; `read_seconds` is the read's wall time
/// (the slowest rank's). With several ranks, every rank calls it (a collective) and the solver
/// must be distributable. `with_coefficients`: fill FileFit::full (q_hat gathered on rank 0).
/// Errors are the solver's rkhs::Error (one rank's failure as base::CollectiveError).
FileFit FitOnShard(const base::TransitionsShard& shard, double read_seconds,
                   const kernels::KernelParams& kernel, const eval::FixedPointKrr::Options& options,
                   const base::Comm& comm, bool with_coefficients);

/// The keys of a fit-q config (besides experiment.kind and experiment.name).
struct FitQRunOptions {
  std::string data;                                        ///< data.path
  NextActionChoice next_action = NextActionChoice::kAuto;  ///< data.next_action
  kernels::KernelParams kernel;                            ///< kernel.*
  eval::FixedPointKrr::Options krr;                        ///< krr.* (but next_action)
  bool write_unconverged = false;                          ///< output.unconverged

  static const base::OptionSchema<FitQRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// The file a fit-q run writes into its folder (fit-q's --output JSON).
inline constexpr const char* kFitFileName = "fit.json";

ExperimentKind FitQExperimentKind();

}  // namespace rkhs::experiments
