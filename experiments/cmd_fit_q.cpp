// `rkhs fit-q`: fixed-point KRR on a transitions CSV (docs/interfaces.md). Its solver and kernel
// flags are generated from eval::FixedPointKrr::Options::Schema() and
// kernels::KernelParams::Schema(): every field is a flag `--key` ('_' -> '-'; kernel fields as
// `--kernel-key`), and the schema's aliases are the names of docs/interfaces.md where they differ
// (--tol, --max-iter, --kernel, --bandwidth).
#include <fnmatch.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.hpp"
#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/fit_q_experiment.hpp"

namespace rkhs::cli {
namespace {

using KrrOptions = eval::FixedPointKrr::Options;

// The value of one schema field as given on the command line.
struct FlagValue {
  std::string key;   // the schema key, e.g. "tolerance"
  std::string name;  // the flag users read first (its first alias, else --key), e.g. "--tol"
  bool is_bool = false;
  std::string text;  // non-boolean fields
  bool on = false;   // boolean fields
  CLI::Option* option = nullptr;
  bool given() const { return option != nullptr && option->count() > 0; }
};

struct FitQArgs {
  std::string data, output;
  int threads = 0;
  bool output_unconverged = false;
  std::vector<FlagValue> krr, kernel;  // one per schema field, in schema order
};

// "kernel.ntk_depth" -> "kernel-ntk-depth".
std::string FlagName(std::string key) {
  std::replace(key.begin(), key.end(), '_', '-');
  std::replace(key.begin(), key.end(), '.', '-');
  return key;
}

std::string TypeName(const base::FieldInfo& f) {
  switch (f.kind) {
    case base::ValueKind::kBool:
      return "";
    case base::ValueKind::kInteger:
      return "INT";
    case base::ValueKind::kReal:
      return "REAL";
    case base::ValueKind::kText:
      return "TEXT";
    case base::ValueKind::kRealList:
      return "LIST";
    case base::ValueKind::kChoice: {
      std::string names;
      for (const auto& c : f.choices) names += (names.empty() ? "" : "|") + c;
      return names;
    }
  }
  return "";
}

// A default for the help text: reals in their shortest form that reads back exactly ("0.99",
// not the 17-digit text form "0.98999999999999999").
std::string HelpDefault(const base::FieldInfo& f) {
  if (f.kind != base::ValueKind::kReal) return f.default_text;
  const double x = std::strtod(f.default_text.c_str(), nullptr);
  if (!std::isfinite(x)) return f.default_text;
  for (int digits = 1; digits < 17; ++digits) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.*g", digits, x);
    if (std::strtod(buf, nullptr) == x) return buf;
  }
  return f.default_text;
}

// One flag per field of `schema`; `prefix` ("kernel.") is prepended to the keys' flag names.
template <typename O>
void AddSchemaFlags(CLI::App& cmd, const base::OptionSchema<O>& schema, const std::string& prefix,
                    std::vector<FlagValue>& values) {
  const std::vector<base::FieldInfo> fields = schema.Fields();
  values.resize(fields.size());  // no reallocation after the options keep pointers into it
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const base::FieldInfo& f = fields[i];
    FlagValue& v = values[i];
    v.key = f.key;
    v.is_bool = f.kind == base::ValueKind::kBool;
    std::string names;
    for (const auto& alias : f.aliases) names += "--" + alias + ",";
    names += "--" + FlagName(prefix + f.key);
    v.name = names.substr(0, names.find(','));
    std::string description = f.description;
    if (!f.bounds.empty()) description += " (accepted: " + f.bounds + ")";
    std::string default_text = HelpDefault(f);
    if (prefix.empty() && f.key == "next_action") {
      description += "; auto: expected if the file has pi columns, else sampled";
      default_text = "auto";
    }
    if (v.is_bool) {
      v.option = cmd.add_flag(names, v.on, description + " (default " + default_text + ")");
    } else {
      v.option = cmd.add_option(names, v.text, description)
                     ->default_str(default_text)
                     ->type_name(TypeName(f));
    }
  }
}

// A message "key = ..." of the schema names the flag instead: "--tol = ...".
std::string WithFlagName(const std::string& message, const std::vector<FlagValue>& values) {
  for (const FlagValue& v : values)
    if (message.rfind(v.key + " = ", 0) == 0) return v.name + message.substr(v.key.size());
  return message;
}

// Sets every given flag's field of `o`; errors name the flag.
template <typename O>
void ApplyFlags(const base::OptionSchema<O>& schema, const std::vector<FlagValue>& values, O& o) {
  for (const FlagValue& v : values) {
    if (!v.given()) continue;
    try {
      schema.Set(o, v.key, v.is_bool ? (v.on ? "true" : "false") : v.text);
    } catch (const Error& e) {
      throw Error(WithFlagName(e.what(), values));
    }
  }
}

// --output is checked before the (possibly long) solve: never the input file, never something
// that is not a regular file.
void CheckOutput(const std::string& output, const std::string& data) {
  if (output.empty()) return;
  base::CheckReplaceable(output, "--output");
  std::error_code ec;
  if (std::filesystem::equivalent(output, data, ec))
    throw Error("--output '" + output + "' is the --data file; refusing to overwrite the input");
  if (data.find_first_of("*?[") != std::string::npos &&
      fnmatch(data.c_str(), output.c_str(), FNM_PATHNAME) == 0)
    throw Error("--output '" + output + "' matches the --data pattern '" + data +
                "'; refusing to overwrite an input");
}

int RunFitQ(const FitQArgs& args) {
  CheckThreads("--threads", args.threads);
  if (args.threads > 0) base::SetThreads(args.threads);  // process-wide (base/threads.hpp)
  // Under mpirun: MPI's world (docs/design.md §9), every rank reading its own byte range of
  // --data; otherwise one rank, which reads the whole file (ReadTransitionsCsv).
  const base::Comm& comm = base::WorldComm();
  const bool distributed = comm.size() > 1;
  const auto t_read = std::chrono::steady_clock::now();
  const base::TransitionsShard shard = base::ReadTransitionsCsvShard(args.data, comm);
  // The read's wall time: the slowest rank's under mpirun.
  std::int64_t read_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::steady_clock::now() - t_read)
                             .count();
  if (distributed) comm.AllreduceMax(&read_ns, 1);
  CheckOutput(args.output, args.data);

  KrrOptions options;
  const auto next_action = std::find_if(args.krr.begin(), args.krr.end(),
                                        [](const FlagValue& v) { return v.key == "next_action"; });
  // The expected form when the file carries pi(.|s'), else the sampled form ("auto").
  options.next_action = shard.has_next_action_probs ? eval::NextActionForm::kExpected
                                                    : eval::NextActionForm::kSampled;
  std::vector<FlagValue> krr_flags = args.krr;
  if (next_action != args.krr.end() && next_action->given() && next_action->text == "auto")
    krr_flags[static_cast<std::size_t>(next_action - args.krr.begin())].option = nullptr;
  ApplyFlags(KrrOptions::Schema(), krr_flags, options);
  std::string why;
  if (!options.IsValid(&why)) throw Error(WithFlagName(why, args.krr));
  if (distributed && !experiments::IsDistributable(options))
    throw Error("--solver " + std::string(base::EnumName(options.solver)) + ": under mpirun (" +
                std::to_string(comm.size()) +
                " ranks) fit-q runs --solver nystrom, or --matrix-free with --solver gmres, "
                "bicgstab or kgd");

  kernels::KernelParams kp;
  ApplyFlags(kernels::KernelParams::Schema(), args.kernel, kp);
  if (!kp.IsValid(&why)) throw Error(WithFlagName(why, args.kernel));

  experiments::FileFit fit;
  try {
    fit = experiments::FitOnShard(shard, static_cast<double>(read_ns) * 1e-9, kp, options, comm,
                                  /*with_coefficients=*/!args.output.empty());
  } catch (const base::CollectiveError&) {
    throw;  // one rank's failure, named by its rank
  } catch (const Error& e) {
    // "lambda = ..." and "bandwidth = ..." name the flags that set them.
    throw Error(WithFlagName(WithFlagName(e.what(), args.krr), args.kernel));
  }
  const eval::SolveReport& report = fit.report;
  const bool root = comm.rank() == 0;  // the rank that prints and writes
  if (root) std::cout << fit.summary.dump() << std::endl;
  if (!args.output.empty() && !report.converged && !args.output_unconverged) {
    // Coefficients of a failed solve are not a usable Q_hat: an earlier --output is kept.
    if (root)
      std::cerr << "fit-q: the solve did not converge (" << base::EnumName(report.termination)
                << "); --output '" << args.output
                << "' not written (add --output-unconverged to write it with q_hat = null)\n";
  } else if (!args.output.empty() && root) {
    base::WriteTextAtomically(args.output, fit.full.dump() + "\n", "--output");
  }
  return report.converged ? 0 : 1;
}

void InstallFitQ(CLI::App& app) {
  auto args = std::make_shared<FitQArgs>();
  CLI::App* cmd = app.add_subcommand(
      "fit-q",
      "Fixed-point kernel ridge regression for Q^pi on a transitions CSV "
      "(solves K + lambda n I - gamma C). Kernel flags are the [kernel] keys of a config "
      "(--kernel-KEY), solver flags the [krr] keys (--KEY), '_' written '-'.");
  cmd->add_option("--data", args->data,
                  "transitions CSV (docs/interfaces.md), or a quoted glob of shard files with one "
                  "header each ('shards/part-*.csv': their concatenation in name order; under "
                  "mpirun each rank reads whole files)")
      ->required();
  AddSchemaFlags(*cmd, kernels::KernelParams::Schema(), "kernel.", args->kernel);
  AddSchemaFlags(*cmd, KrrOptions::Schema(), "", args->krr);
  cmd->add_option("--threads", args->threads, "OpenMP threads (0: all cores)")
      ->capture_default_str();
  cmd->add_option("--output", args->output,
                  "write the full result (beta, q_hat) as JSON (only if the solve converged)");
  cmd->add_flag("--output-unconverged", args->output_unconverged,
                "write --output also when the solve did not converge (q_hat = null)");
  cmd->callback([args] {
    const int rc = RunFitQ(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallFitQ);

}  // namespace rkhs::cli
