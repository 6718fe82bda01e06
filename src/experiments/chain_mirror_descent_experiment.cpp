// The chain-mirror-descent experiment kind: TOML config <-> ChainMirrorDescentOptions; one run
// is K mirror-descent iterations on the 1-D chain with Q^{pi_k} solved exactly each iteration.
#include "rkhs/experiments/chain_mirror_descent_experiment.hpp"

#include <chrono>
#include <cmath>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/experiments/option_json.hpp"
#include "rkhs/policy/softmax_policy.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

ChainMirrorDescentOptions::ChainMirrorDescentOptions() {
  chain.dim = 1;
  chain.gamma = 0.9;
  chain.reward = reference::ChainReward::kSmooth;
  step.scale = 1.0;  // the seed's Delta_k = k^-p literally
  samples.initial = 256;
  samples.max_samples = 4096;  // dense LU: ~5 s per fit at 4096 on a loaded core
  kernel.type = kernels::KernelType::kGaussian;
  kernel.bandwidth = 0.1;
  krr.solver = eval::SolverType::kDenseLu;
}

const base::OptionSchema<ChainMirrorDescentOptions>& ChainMirrorDescentOptions::Schema() {
  using O = ChainMirrorDescentOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("experiment.seed", &O::seed, "seeds every iteration's fresh samples")
          .Nest("chain", &O::chain, reference::ChainOptions::Schema(), {"nodes", "grid_points"})
          .Add("reference.nodes", &O::reference_nodes,
               "quadrature nodes of each iteration's Q^pi_k solve (odd)",
               reference::ChainNodesRule())
          .Add("training.iterations", &O::iterations, "mirror-descent iterations K",
               base::InRange(1, 100000))
          .Nest("schedule", &O::step, policy::StepSchedule::Options::Schema())
          .Nest("samples", &O::samples, policy::SampleSchedule::Options::Schema())
          .Nest("kernel", &O::kernel, kernels::KernelParams::Schema())
          .Nest("krr", &O::krr, eval::FixedPointKrr::Options::Schema(),
                {"lambda", "gamma", "seed", "standardize"})
          .Add("fit.lambda_rule", &O::lambda_rule,
               "fixed: lambda = c; seed-gaussian: c n^-1/2 log n (the seed's Gaussian rule, d = 1)")
          .Add("fit.lambda_scale", &O::lambda_scale, "c of the lambda rule", base::FiniteAbove(0.0))
          .Add("fit.actions", &O::behavior,
               "the samples' actions: a ~ pi_k, or uniform (the next action is pi_k's)")
          .Add("measure.grid_points", &O::grid_points, "states of the sup-norm grid on [0, 1]",
               base::InRange(3, 1000000))
          .Add("measure.norm_points", &O::norm_points,
               "M: interpolation states of the ||Q^pi_k||_H lower bound (0: off)",
               base::InRange(0, 5000))
          .Add("measure.norm_ridge", &O::norm_ridge, "ridge rho of that interpolant",
               base::InRange(1e-16, 1.0));
  return schema;
}

bool ChainMirrorDescentOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  if (chain.dim != 1) {
    if (why) *why = "chain.dim = " + std::to_string(chain.dim) + ": must be 1";
    return false;
  }
  if (norm_points == 1 || norm_points == 2) {
    if (why) *why = "measure.norm_points = " + std::to_string(norm_points) + ": must be 0 or >= 3";
    return false;
  }
  return true;
}

double ChainMirrorDescentOptions::Lambda(int n) const {
  if (lambda_rule == ChainLambdaRule::kFixed) return lambda_scale;
  const double nn = n;
  return lambda_scale * std::pow(nn, -0.5) * std::abs(std::log(nn));
}

namespace chain_mirror_descent_kind {

constexpr const char* kKind = "chain-mirror-descent";
using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// ||f||_H of the ridge interpolant f of the values Y (M x A, one column per action) at the 1-D
// states X (M x 1) in the state kernel's RKHS: sum_a alpha_a^T K alpha_a, alpha_a = (K + rho
// I)^{-1} y_a. A lower bound on the RKHS norm of any function of H taking these values.
double InterpolantNorm(const kernels::Kernel& k, const Eigen::MatrixXd& X, const Eigen::MatrixXd& Y,
                       double rho) {
  const Eigen::MatrixXd K = k.Gram(X, X);
  Eigen::MatrixXd R = K;
  R.diagonal().array() += rho;
  const Eigen::MatrixXd alpha = R.ldlt().solve(Y);
  return std::sqrt(std::max(0.0, (alpha.array() * (K * alpha).array()).sum()));
}

double MeanEntropy(const Eigen::MatrixXd& p) {
  double h = 0.0;
  for (Eigen::Index i = 0; i < p.rows(); ++i)
    for (Eigen::Index a = 0; a < p.cols(); ++a)
      if (p(i, a) > 0.0) h -= p(i, a) * std::log(p(i, a));
  return h / static_cast<double>(p.rows());
}

struct Row {
  int k = 0, samples = 0, q_iterations = 0;
  bool converged = false;
  double step = 0, lambda = 0, linf = NAN, linf_pi = NAN, linf_star = NAN, l2 = NAN,
         value_gap = NAN, norm_start = 0, norm = 0;
  double q_norm = NAN, q_true_lb = NAN, q_true_lb_half = NAN, kl = 0, entropy = 0;
  double seed_rule = NAN, disc = NAN, residual = NAN, fit_s = 0, ref_s = 0;
};

// metrics.csv: one row per iteration.
const base::ColumnTable<Row>& Columns() {
  using base::Integer;
  using base::Real;
  using base::Seconds;
  static const base::ColumnTable<Row> table({
      Integer<Row>("iteration", [](const Row& r) { return r.k; }),
      Real<Row>("step_size", [](const Row& r) { return r.step; }),
      Integer<Row>("samples", [](const Row& r) { return r.samples; }),
      Real<Row>("lambda", [](const Row& r) { return r.lambda; }),
      Real<Row>("q_linf_error", [](const Row& r) { return r.linf; }),
      Real<Row>("q_linf_error_pi_k", [](const Row& r) { return r.linf_pi; }),
      Real<Row>("q_linf_error_greedy", [](const Row& r) { return r.linf_star; }),
      Real<Row>("q_l2_error", [](const Row& r) { return r.l2; }),
      Real<Row>("linf_over_step", [](const Row& r) { return r.step > 0 ? r.linf / r.step : NAN; }),
      Real<Row>("value_gap", [](const Row& r) { return r.value_gap; }),
      Real<Row>("policy_rkhs_norm_start", [](const Row& r) { return r.norm_start; }),
      Real<Row>("policy_rkhs_norm", [](const Row& r) { return r.norm; }),
      Real<Row>("q_rkhs_norm", [](const Row& r) { return r.q_norm; }),
      Real<Row>("q_true_rkhs_norm_lb", [](const Row& r) { return r.q_true_lb; }),
      Real<Row>("q_true_rkhs_norm_lb_half", [](const Row& r) { return r.q_true_lb_half; }),
      Real<Row>("kl", [](const Row& r) { return r.kl; }),
      Real<Row>("policy_entropy", [](const Row& r) { return r.entropy; }),
      Real<Row>("seed_rule_value", [](const Row& r) { return r.seed_rule; }),
      Real<Row>("reference_discretization_error", [](const Row& r) { return r.disc; }),
      Integer<Row>("q_solver_iterations", [](const Row& r) { return r.q_iterations; }),
      Real<Row>("q_relative_residual", [](const Row& r) { return r.residual; }),
      Integer<Row>("q_solver_converged", [](const Row& r) { return r.converged ? 1 : 0; }),
      Seconds<Row>("fit_seconds", [](const Row& r) { return r.fit_s; }),
      Seconds<Row>("reference_seconds", [](const Row& r) { return r.ref_s; }),
  });
  return table;
}

nlohmann::json Execute(const Run<ChainMirrorDescentOptions>& run, const fs::path& run_dir) {
  const ChainMirrorDescentOptions& o = run.options;
  const auto t_start = Clock::now();
  reference::ChainOptions chain = o.chain;
  chain.nodes = o.reference_nodes;  // its own fixed-policy solve: the same grid, not the default
  const reference::ChainProblem problem(chain);
  const reference::ChainPolicyEvaluator evaluator(problem, o.reference_nodes);
  const int A = problem.num_actions();
  const kernels::StateActionKernel kernel(kernels::Kernel(o.kernel), A);
  const policy::StepSchedule steps(o.step);
  const policy::SampleSchedule sizes(o.samples);
  policy::SoftmaxPolicy pi(A, 1);
  const reference::ChainPolicy pi_of = [&pi](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return pi.Probabilities(s);
  };
  const reference::ChainPolicy uniform = [A](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return Eigen::MatrixXd::Constant(s.rows(), A, 1.0 / A);
  };
  const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(o.grid_points, 0.0, 1.0);
  const Eigen::MatrixXd norm_x = Eigen::VectorXd::LinSpaced(o.norm_points, 0.0, 1.0);
  const Eigen::MatrixXd norm_half = Eigen::VectorXd::LinSpaced((o.norm_points + 1) / 2, 0.0, 1.0);
  // V* on the grid (the value gap's reference).
  const reference::ChainPolicySolution star = evaluator.Optimal();
  const Eigen::MatrixXd q_star = evaluator.Q(star, grid);
  const Eigen::VectorXd v_star = q_star.rowwise().maxCoeff();
  Eigen::VectorXi greedy(grid.rows());  // a*(s) on the grid
  for (Eigen::Index i = 0; i < grid.rows(); ++i) q_star.row(i).maxCoeff(&greedy(i));

  std::vector<Row> rows;
  std::string failure;
  std::int64_t total = 0;
  for (int k = 1; k <= o.iterations; ++k) {
    Row r;
    r.k = k;
    policy::SampleContext sc;
    sc.policy_rkhs_norm = pi.RkhsNorm();
    sc.gamma = problem.gamma();
    sc.dim = 1;
    r.norm_start = sc.policy_rkhs_norm;
    r.samples = sizes.Size(k, sc);
    r.seed_rule = sizes.SeedRuleValue(k, sc);
    total += r.samples;
    std::mt19937_64 rng =
        base::MakeGenerator(base::StreamSeed(o.seed, base::Stream::kChainMirrorDescent, k));
    const base::Transitions data = problem.SampleUnder(
        r.samples, rng, pi_of,
        o.behavior == ChainBehavior::kUniform ? uniform : reference::ChainPolicy{});

    // Q_hat_k: raw states, the fixed kernel (every Q_hat_j and f in one RKHS).
    auto t = Clock::now();
    eval::FixedPointKrr::Options ko = o.krr;
    ko.lambda = r.lambda = o.Lambda(r.samples);
    ko.gamma = problem.gamma();
    ko.standardize = false;
    ko.seed = base::StreamSeed(o.seed, base::Stream::kKrrSeed, static_cast<std::uint64_t>(k));
    eval::FixedPointKrr fit(ko);
    const eval::SolveReport rep = fit.Fit(data, kernel);
    r.fit_s = SecondsSince(t);
    r.q_iterations = rep.iterations;
    r.residual = rep.relative_residual;
    r.converged = rep.converged;
    if (!rep.converged) {
      failure = "iteration " + std::to_string(k) + ": Q solve failed: " + rep.message;
      rows.push_back(r);
      break;
    }
    const kernels::KernelExpansion& q = fit.expansion();

    // Q^{pi_k} and the errors on the grid.
    t = Clock::now();
    const reference::ChainPolicySolution ref = evaluator.Evaluate(pi_of);
    const Eigen::MatrixXd q_true = evaluator.Q(ref, grid);
    r.ref_s = SecondsSince(t);
    r.disc = ref.discretization_error;
    const Eigen::MatrixXd q_hat = policy::EvaluateExpansion(q, grid);
    const Eigen::MatrixXd pi_grid = pi.Probabilities(grid);
    const Eigen::MatrixXd diff = q_true - q_hat;
    r.linf = diff.cwiseAbs().maxCoeff();
    r.linf_pi = (pi_grid.array() * diff.array().abs()).rowwise().sum().maxCoeff();
    r.linf_star = 0.0;
    for (Eigen::Index i = 0; i < grid.rows(); ++i)
      r.linf_star = std::max(r.linf_star, std::abs(diff(i, greedy(i))));
    r.l2 = std::sqrt((pi_grid.array() * diff.array().square()).rowwise().sum().mean());
    r.value_gap = (v_star - (pi_grid.array() * q_true.array()).rowwise().sum().matrix()).mean();
    r.entropy = MeanEntropy(pi_grid);
    r.q_norm = std::sqrt(std::max(0.0, q.RkhsNormSquared()));
    if (o.norm_points > 0) {
      r.q_true_lb =
          InterpolantNorm(kernel.state_kernel(), norm_x, evaluator.Q(ref, norm_x), o.norm_ridge);
      r.q_true_lb_half = InterpolantNorm(kernel.state_kernel(), norm_half,
                                         evaluator.Q(ref, norm_half), o.norm_ridge);
    }

    // The step f_{k+1} = f_k + Delta_k Q_hat_k (Delta_k from the batch's states for kl-target).
    const Eigen::MatrixXd logits = pi.Logits(data.states);
    const Eigen::MatrixXd q_states = policy::EvaluateExpansion(q, data.states);
    const policy::StepDecision dec = steps.Decide(k, logits, q_states);
    r.step = dec.step;
    r.kl = dec.kl;
    policy::StepHints hints;
    if (q.size() == data.size() && (q.center_actions.array() == data.actions.array()).all() &&
        q.centers == data.states) {
      hints.f_at_centers = &logits;
      hints.q_at_centers = &q_states;
    }
    pi.AddStep(q, dec.step, hints);
    r.norm = pi.RkhsNorm();
    rows.push_back(r);
  }

  base::WriteRecordsCsv((run_dir / "metrics.csv").string(), Columns(), rows);
  if (!failure.empty()) throw Error(failure);

  // The theory's quantities over the run (seed 004, "A fundamental inequality").
  int below = 0;
  double sum_step = 0.0, sum_err = 0.0, min_gap = INFINITY;
  for (const Row& r : rows) {
    below += r.linf <= r.step ? 1 : 0;
    sum_step += r.step;
    sum_err += 2.0 * r.step * r.linf;
    min_gap = std::min(min_gap, r.value_gap);
  }
  nlohmann::json j;
  j["chain_mirror_descent"] = true;
  j["problem"] = problem.Describe();
  j["reference_nodes"] = o.reference_nodes;
  j["sample_rule"] = std::string(base::EnumName(o.samples.rule));
  j["sample_initial"] = o.samples.initial;
  j["actions"] = std::string(base::EnumName(o.behavior));
  j["step_rule"] = std::string(base::EnumName(o.step.rule));
  j["step_power"] = o.step.power;
  j["step_scale"] = o.step.scale;
  j["iterations"] = static_cast<int>(rows.size());
  j["total_samples"] = total;
  j["iterations_linf_below_step"] = below;
  j["error_term"] = sum_step > 0 ? sum_err / sum_step : NAN;  // sum 2 D_k eps_k / sum D_k
  j["min_value_gap"] = NumberOrNull(min_gap);
  j["final_value_gap"] = NumberOrNull(rows.back().value_gap);
  j["final_policy_rkhs_norm"] = rows.back().norm;
  j["final_q_linf_error"] = NumberOrNull(rows.back().linf);
  j["v_star_mean"] = v_star.mean();
  j["run_seconds"] = SecondsSince(t_start);
  j["final_mean_return"] = nullptr;  // not a return-based experiment
  j["steps_to_threshold"] = nullptr;
  j["env_steps"] = total;
  return j;
}

}  // namespace chain_mirror_descent_kind

ExperimentKind ChainMirrorDescentExperimentKind() {
  return MakeKind(KindSpec<ChainMirrorDescentOptions>{
      chain_mirror_descent_kind::kKind,
      "RKHS-PPO's mirror descent on the 1-D chain with Q^pi_k known exactly: "
      "||Q^pi_k - Q_hat_k||_inf against Delta_k, ||f_k||_H, ||Q_hat_k||_H (seed 004)",
      EnvUse::kNone,
      "Every key of a chain-mirror-descent config at its default, with its meaning. A [sweep]\n"
      "table maps keys to lists, e.g. \"schedule.power\" = [0.2, 0.5, 1.5], seed = [0, 1, 2].",
      chain_mirror_descent_kind::Execute,
      nullptr});
}

}  // namespace rkhs::experiments
