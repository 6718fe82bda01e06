// The sample-complexity experiment kind: TOML config <-> SampleComplexityOptions, one run (one
// n, one repetition): closed-form and KGD fits of fixed-point KRR on a reference problem, their
// L2(nu) and L-infinity errors against the reference Q^pi.
#include "rkhs/experiments/sample_complexity_experiment.hpp"

#include <chrono>
#include <cmath>
#include <memory>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

const base::OptionSchema<SampleComplexityOptions>& SampleComplexityOptions::Schema() {
  using O = SampleComplexityOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "repetition: seeds the training and test samples")
          .Add("problem.type", &O::problem, "reference problem")
          .Nest("chain", &O::chain, reference::ChainOptions::Schema())
          .Nest("garnet", &O::garnet, reference::GarnetReferenceOptions::Schema())
          .Nest("kinked_chain", &O::kinked_chain, reference::KinkedChainOptions::Schema())
          .Add("sample.n", &O::n, "transitions drawn", base::InRange(1, 10'000'000))
          .Add("sample.test_samples", &O::test_samples, "fresh (s, a) draws for the L2 error",
               base::InRange(1, 10'000'000))
          .Nest("kernel", &O::kernel, kernels::KernelParams::Schema())
          .Nest("krr", &O::krr, eval::FixedPointKrr::Options::Schema(), {"lambda", "gamma", "seed"})
          .Add("rate.regime", &O::regime, "the theory's regime (lambda rule and slope)")
          .Add("rate.lambda_rule", &O::lambda_rule,
               "seed: the seed's lambda for the regime; power: c n^-p; fixed: c")
          .Add("rate.lambda_scale", &O::lambda_scale, "c of the lambda rule",
               base::FiniteAbove(0.0))
          .Add("rate.lambda_power", &O::lambda_power, "p of the power rule",
               base::InRange(0.0, 4.0))
          .Add("rate.smoothness", &O::smoothness,
               "s of the Sobolev/NTK theory (0: the kernel's Sobolev order)",
               base::InRange(0.0, 100.0))
          .Add("kgd.enabled", &O::kgd, "also fit by kernel GD (prescribed T and converged)")
          .Add("kgd.max_n", &O::kgd_max_n, "skip kernel GD above this n", base::InRange(1, 1 << 20))
          .Add("kgd.t_constant", &O::kgd_t_constant, "C of the prescribed T = ceil(C log n)",
               base::InRange(0.01, 1e6))
          .Add("kgd.long_max_n", &O::kgd_long_max_n, "skip the long kernel GD above this n",
               base::InRange(1, 1 << 20))
          .Add("kgd.long_t_constant", &O::kgd_long_t_constant,
               "C' of the long kernel GD's T' = ceil(C' log n)", base::InRange(0.01, 1e6))
          .Add("large.n_above", &O::large_n_above, "closed form by large.solver above this n",
               base::InRange(1, 1 << 30))
          .Add("large.solver", &O::large_solver, "the closed form's solver for large n")
          .Add("large.matrix_free", &O::large_matrix_free, "large n, Krylov: matrix-free")
          .Add("large.landmarks", &O::large_landmarks, "large n, nystrom: landmarks",
               base::InRange(1, eval::limits::kLandmarks));
  return schema;
}

bool SampleComplexityOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  if (problem != ReferenceType::kGarnet && regime == RateRegime::kSobolev && smoothness == 0.0 &&
      kernel.type != kernels::KernelType::kMatern12 &&
      kernel.type != kernels::KernelType::kMatern32 &&
      kernel.type != kernels::KernelType::kMatern52 &&
      kernel.type != kernels::KernelType::kLaplace) {
    if (why) *why = "rate.smoothness = 0: the kernel has no Sobolev order; set rate.smoothness";
    return false;
  }
  return true;
}

double SampleComplexityOptions::Smoothness(int dim) const {
  if (smoothness > 0.0) return smoothness;
  return KernelOrder(dim);
}

double SampleComplexityOptions::TheorySmoothness(int dim, double q_smoothness) const {
  if (smoothness > 0.0) return smoothness;
  if (regime == RateRegime::kSobolev && q_smoothness > 0.0) return q_smoothness;
  return KernelOrder(dim);
}

double SampleComplexityOptions::KernelOrder(int dim) const {
  switch (kernel.type) {
    case kernels::KernelType::kLaplace:
    case kernels::KernelType::kMatern12:
      return 0.5 + dim / 2.0;
    case kernels::KernelType::kMatern32:
      return 1.5 + dim / 2.0;
    case kernels::KernelType::kMatern52:
      return 2.5 + dim / 2.0;
    case kernels::KernelType::kNtk:
      return (dim + 1) / 2.0;
    default:
      return 0.0;
  }
}

double SampleComplexityOptions::Lambda(int n_samples, int dim) const {
  const double nn = n_samples;
  switch (lambda_rule) {
    case LambdaRule::kFixed:
      return lambda_scale;
    case LambdaRule::kPower:
      return lambda_scale * std::pow(nn, -lambda_power);
    case LambdaRule::kSeed:
      break;
  }
  switch (regime) {
    case RateRegime::kGaussian:
      return lambda_scale * std::pow(nn, -0.5) * std::pow(std::abs(std::log(nn)), dim);
    case RateRegime::kTabular:
      return lambda_scale / nn;
    case RateRegime::kSobolev:
    case RateRegime::kNtk: {
      const double s = Smoothness(dim);
      return lambda_scale * std::pow(nn, -(dim / 2.0) / (2.0 * s + dim));
    }
  }
  return lambda_scale;
}

double SampleComplexityOptions::TheorySlope(int dim, double q_smoothness) const {
  if (regime == RateRegime::kGaussian || regime == RateRegime::kTabular) return -0.5;
  const double s = TheorySmoothness(dim, q_smoothness);
  if (std::isinf(s)) return -0.5;  // lim -s / (2 s + d)
  return -s / (2.0 * s + dim);
}

namespace sample_complexity_kind {

constexpr const char* kKind = "sample-complexity";

std::unique_ptr<reference::ReferenceProblem> MakeProblem(const SampleComplexityOptions& o) {
  switch (o.problem) {
    case ReferenceType::kGarnet:
      return std::make_unique<reference::GarnetReference>(o.garnet);
    case ReferenceType::kKinkedChain:
      return reference::MakeKinkedChain(o.kinked_chain);
    case ReferenceType::kChain:
      break;
  }
  return std::make_unique<reference::ChainProblem>(o.chain);
}

// One estimator's figures.
struct Fit {
  std::string name;
  eval::SolveReport report;
  double l2 = std::nan(""), linf = std::nan("");
  Eigen::VectorXd linf_state;   // the grid state where the L-infinity error is attained
  Eigen::Index linf_action = 0;  // and the action
  double predict_seconds = 0.0;
};

Fit FitAndMeasure(const std::string& name, const eval::FixedPointKrr::Options& krr,
                  const base::Transitions& train, const kernels::StateActionKernel& kernel,
                  const base::Transitions& test, const Eigen::VectorXd& q_test,
                  const Eigen::MatrixXd& grid, const Eigen::MatrixXd& q_grid) {
  Fit f;
  f.name = name;
  eval::FixedPointKrr solver(krr);
  f.report = solver.Fit(train, kernel);
  // A truncated kgd ends at max-iterations by design after iterating: its coefficients are the
  // T-th iterate and are measured as such. Other non-converged fits (refused before
  // iterating, diverged, failed) are not measured.
  const bool usable =
      f.report.converged ||
      (krr.solver == eval::SolverType::kKernelGd &&
       f.report.termination == eval::Termination::kMaxIterations && f.report.iterations > 0);
  if (!usable) return f;
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::VectorXd pred = solver.expansion().Evaluate(test.states, test.actions);
  f.l2 = std::sqrt((pred - q_test).squaredNorm() / static_cast<double>(q_test.size()));
  Eigen::Index where = 0;
  f.linf = (solver.expansion().EvaluateAllActions(grid) - q_grid).cwiseAbs().maxCoeff(&where,
                                                                                    &f.linf_action);
  f.linf_state = grid.row(where).transpose();
  f.predict_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return f;
}

// One metrics.csv row: an estimator's fit at the run's n and lambda.
struct Row {
  const Fit* fit;
  int n;
  double lambda;
};

const base::ColumnTable<Row>& Columns() {
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<Row> table({
      base::Text<Row>("estimator", [](const Row& r) { return r.fit->name; }),
      Integer<Row>("n", [](const Row& r) { return r.n; }),
      Real<Row>("lambda", [](const Row& r) { return r.lambda; }),
      Integer<Row>("iterations", [](const Row& r) { return r.fit->report.iterations; }),
      Real<Row>("l2_error", [](const Row& r) { return r.fit->l2; }),
      Real<Row>("linf_error", [](const Row& r) { return r.fit->linf; }),
      base::Seconds<Row>("fit_seconds", [](const Row& r) { return r.fit->report.seconds; }),
      base::Text<Row>("termination",
                      [](const Row& r) { return std::string(base::EnumName(r.fit->report.termination)); }),
  });
  return table;
}

nlohmann::json Execute(const Run<SampleComplexityOptions>& run, const fs::path& run_dir) {
  const SampleComplexityOptions& o = run.options;
  const auto t_start = std::chrono::steady_clock::now();
  const std::unique_ptr<reference::ReferenceProblem> problem = MakeProblem(o);
  const int d = problem->dim();
  std::mt19937_64 train_rng =
      base::MakeGenerator(base::StreamSeed(o.seed, base::Stream::kReferenceSample, 0));
  std::mt19937_64 test_rng =
      base::MakeGenerator(base::StreamSeed(o.seed, base::Stream::kReferenceTest, 0));
  const base::Transitions train = problem->Sample(o.n, train_rng);
  const base::Transitions test = problem->Sample(o.test_samples, test_rng);
  Eigen::VectorXd q_test(test.size());
  {
    const Eigen::MatrixXd q_all = problem->Q(test.states);
    for (Eigen::Index i = 0; i < test.size(); ++i) q_test(i) = q_all(i, test.actions(i));
  }
  const Eigen::MatrixXd grid = problem->LinfGrid();
  const Eigen::MatrixXd q_grid = problem->Q(grid);
  const kernels::StateActionKernel kernel(kernels::Kernel(o.kernel), problem->num_actions());

  const double lambda = o.Lambda(o.n, d);
  eval::FixedPointKrr::Options base_krr = o.krr;
  base_krr.lambda = lambda;
  base_krr.gamma = problem->gamma();
  base_krr.seed = base::StreamSeed(o.seed, base::Stream::kKrrSeed, 0);

  std::vector<Fit> fits;
  eval::FixedPointKrr::Options closed = base_krr;
  if (o.n > o.large_n_above) {
    closed.solver = o.large_solver;
    closed.matrix_free = o.large_matrix_free;
    closed.landmarks = o.large_landmarks;
  }
  fits.push_back(FitAndMeasure("closed_form", closed, train, kernel, test, q_test, grid, q_grid));
  const int t_prescribed =
      static_cast<int>(std::ceil(o.kgd_t_constant * std::log(static_cast<double>(o.n))));
  if (o.kgd && o.n <= o.kgd_max_n) {
    eval::FixedPointKrr::Options kgd = base_krr;
    kgd.solver = eval::SolverType::kKernelGd;
    kgd.eta = 0.0;  // 1/n
    kgd.max_iterations = std::max(1, t_prescribed);
    kgd.tolerance = 1e-300;  // exactly T iterations
    fits.push_back(FitAndMeasure("kgd", kgd, train, kernel, test, q_test, grid, q_grid));
    if (o.n <= o.kgd_long_max_n) {
      kgd.max_iterations = std::max(
          1,
          static_cast<int>(std::ceil(o.kgd_long_t_constant * std::log(static_cast<double>(o.n)))));
      kgd.tolerance = o.krr.tolerance;  // stops early if it gets there
      fits.push_back(FitAndMeasure("kgd_long", kgd, train, kernel, test, q_test, grid, q_grid));
    }
  }

  std::vector<Row> rows;
  for (const Fit& f : fits) rows.push_back({&f, o.n, lambda});
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), Columns(), rows);
  nlohmann::json estimators = nlohmann::json::object();
  for (const Fit& f : fits) {
    nlohmann::json e;
    e["l2_error"] = std::isfinite(f.l2) ? nlohmann::json(f.l2) : nlohmann::json();
    e["linf_error"] = std::isfinite(f.linf) ? nlohmann::json(f.linf) : nlohmann::json();
    if (std::isfinite(f.linf)) {
      e["linf_state"] = std::vector<double>(f.linf_state.data(),
                                            f.linf_state.data() + f.linf_state.size());
      e["linf_action"] = f.linf_action;
    }
    e["solver"] = f.report.solver;
    e["iterations"] = f.report.iterations;
    e["fit_seconds"] = f.report.seconds;
    e["predict_seconds"] = f.predict_seconds;
    e["relative_residual"] = std::isfinite(f.report.relative_residual)
                                 ? nlohmann::json(f.report.relative_residual)
                                 : nlohmann::json();
    e["termination"] = std::string(base::EnumName(f.report.termination));
    e["message"] = f.report.message;
    estimators[f.name] = e;
  }
  nlohmann::json j;
  j["sample_complexity"] = true;
  j["problem"] = problem->Describe();
  j["regime"] = std::string(base::EnumName(o.regime));
  j["dim"] = d;
  j["kernel"] = std::string(base::EnumName(o.kernel.type));
  j["n"] = o.n;
  j["lambda"] = lambda;
  const double theory_s = o.TheorySmoothness(d, problem->QSmoothness());
  j["smoothness"] = std::isinf(theory_s) ? nlohmann::json("inf") : nlohmann::json(theory_s);
  j["kernel_order"] = o.KernelOrder(d);
  j["lambda_smoothness"] = o.Smoothness(d);
  j["theory_slope"] = o.TheorySlope(d, problem->QSmoothness());
  j["kgd_t_prescribed"] = t_prescribed;
  j["kgd_t_long"] =
      static_cast<int>(std::ceil(o.kgd_long_t_constant * std::log(static_cast<double>(o.n))));
  j["reference_discretization_error"] = problem->DiscretizationError();
  j["q_test_rms"] = std::sqrt(q_test.squaredNorm() / static_cast<double>(q_test.size()));
  j["estimators"] = estimators;
  j["run_seconds"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  j["final_mean_return"] = nullptr;  // not a return-based experiment
  j["steps_to_threshold"] = nullptr;
  j["env_steps"] = 0;
  return j;
}

}  // namespace sample_complexity_kind

ExperimentKind SampleComplexityExperimentKind() {
  return MakeKind(KindSpec<SampleComplexityOptions>{
      sample_complexity_kind::kKind,
      "fixed-point KRR and kernel GD on a reference problem with known Q^pi: L2 and "
      "L-infinity errors at one n (seed 004's sample-complexity rates)",
      EnvUse::kNone,
      "Every key of a sample-complexity config at its default, with its meaning. A [sweep]\n"
      "table maps keys to lists, e.g. \"sample.n\" = [128, 256, 512], seed = [0, 1, 2].",
      sample_complexity_kind::Execute,
      nullptr});
}

}  // namespace rkhs::experiments
