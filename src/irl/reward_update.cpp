// Reward updates (functional, vanilla, natural, natural-occupancy, trust-region) and the step
// grid search.
#include "rkhs/irl/reward_update.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"

namespace rkhs::irl {
namespace {

// |theta|_inf beyond this counts as divergence (rewards of 1e12 leave V with no digits below 1).
constexpr double kDivergedTheta = 1e12;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// KL(p || q) = sum_s p log(p / q) for two distributions (0 log 0 = 0; +inf where q = 0 < p).
double DiscreteKl(const Eigen::VectorXd& p, const Eigen::VectorXd& q) {
  double kl = 0.0;
  for (Eigen::Index s = 0; s < p.size(); ++s) {
    if (!(p(s) > 0.0)) continue;
    if (!(q(s) > 0.0)) return std::numeric_limits<double>::infinity();
    kl += p(s) * (std::log(p(s)) - std::log(q(s)));
  }
  return std::max(kl, 0.0);
}

}  // namespace

const base::OptionSchema<RewardUpdateOptions>& RewardUpdateOptions::Schema() {
  using O = RewardUpdateOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("rule", &O::rule,
               "reward update: functional, vanilla, natural, natural-occupancy, trust-region")
          .Add("step", &O::step,
               "eps (functional; natural: the step's Fisher length), alpha (vanilla, "
               "natural-occupancy), or the KL bound zeta in nats (trust-region)",
               base::FiniteAbove(0.0))
          .Add("iterations", &O::iterations, "reward updates performed", base::InRange(0, 1000000))
          .Add("tolerance", &O::tolerance, "gap G - G* counted as converged",
               base::FiniteAbove(0.0))
          .Add("max_step", &O::max_step, "trust-region: the largest eps considered",
               base::FiniteAbove(0.0))
          .Add("kl_rtol", &O::kl_rtol, "trust-region: accept zeta (1 - kl_rtol) <= KL <= zeta",
               base::InOpen(0.0, 1.0))
          .Add("max_kl_evaluations", &O::max_kl_evaluations,
               "trust-region: KL evaluations per step", base::InRange(1, 10000))
          .Nest("dual", &O::dual, DualOptions::Schema());
  return schema;
}

bool RewardUpdateOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

std::string RewardUpdateReport::BriefReport() const {
  char b[240];
  const double last =
      records.empty() ? std::numeric_limits<double>::quiet_NaN() : records.back().gap;
  std::snprintf(b, sizeof b, "%s step %.6g: %s, %zu records, iterations_to_tol %d, final gap %.3g",
                std::string(base::EnumName(rule)).c_str(), step,
                std::string(base::EnumName(termination)).c_str(), records.size(), iterations_to_tol,
                last);
  std::string out = b;
  if (!message.empty()) out.append(" (").append(message).append(")");
  return out;
}

RewardUpdateReport RunRewardUpdates(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::VectorXd>& theta0, double g_star,
                                    const RewardUpdateOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("reward update: " + why);
  if (mdp.expert_occupancy.size() == 0) throw Error("reward updates need expert_occupancy");
  const auto start = std::chrono::steady_clock::now();
  RewardUpdateReport r;
  r.rule = options.rule;
  r.step = options.step;
  r.g_star = g_star;
  Eigen::MatrixXd u;
  if (options.rule == UpdateRule::kNaturalOccupancy) u = IdentifiableSubspace(mdp);
  if (options.rule == UpdateRule::kTrustRegion)
    r.state_kl_bound = mdp.gamma * options.step / (1.0 - mdp.gamma);

  // Large MDPs: one UMFPACK symbolic analysis for every occupancy solve of the run.
  std::unique_ptr<tabular::OccupancySolver> solver;
  if (UsesSparseOccupancy(mdp, options.dual))
    solver = std::make_unique<tabular::OccupancySolver>(mdp);
  DualEvaluation e = EvaluateDual(mdp, theta0, options.dual, nullptr, solver.get());
  auto record = [&](int i, double step, double kl, double state_kl, double seconds) {
    RewardIteration it;
    it.iteration = i;
    it.dual = e.dual;
    it.gap = e.dual - g_star;
    it.gradient_norm = e.gradient.norm();
    it.step = step;
    it.kl = kl;
    it.state_kl = state_kl;
    it.seconds = seconds;
    it.soft_iterations = e.values.report.iterations;
    it.soft_seconds = e.values.report.seconds;
    it.occupancy_seconds = e.occupancy_seconds;
    it.occupancy_sweeps = e.occupancy_sweeps;
    r.records.push_back(it);
    if (r.iterations_to_tol < 0 && it.gap <= options.tolerance) r.iterations_to_tol = i;
  };
  record(0, 0.0, 0.0, 0.0, Seconds(start));
  for (int i = 1; i <= options.iterations; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    Eigen::VectorXd next;
    double step = options.step;
    DualEvaluation trial;
    bool evaluated = false;
    switch (options.rule) {
      case UpdateRule::kFunctional:
        next = e.theta - options.step * FunctionalDirection(mdp, e);
        break;
      case UpdateRule::kVanilla:
        next = e.theta - options.step * e.gradient;
        break;
      case UpdateRule::kNatural: {
        // d = F(theta)^+ grad G; a gradient with no component in the range of F (q = 0) gives
        // no step.
        const Eigen::VectorXd d = PseudoInverseSolve(RewardFisherInformation(mdp, e), e.gradient);
        const double q = e.gradient.dot(d);
        next = q > 0.0 ? Eigen::VectorXd(e.theta - (options.step / std::sqrt(q)) * d) : e.theta;
        break;
      }
      case UpdateRule::kNaturalOccupancy:
        next = e.theta -
               options.step * SubspaceSolve(FisherInformation(mdp, e.occupancy), u, e.gradient);
        break;
      case UpdateRule::kTrustRegion: {
        const Eigen::VectorXd delta = FunctionalDirection(mdp, e);
        const double zeta = options.step;
        auto kl_at = [&](double eps, DualEvaluation* out) {
          *out = EvaluateDual(mdp, e.theta - eps * delta, options.dual, &e.values.v, solver.get(),
                              &e.state_occupancy);
          return MeanPolicyKl(out->state_occupancy, out->values.log_policy, e.values.log_policy);
        };
        double lo = 0.0, hi = options.max_step;
        DualEvaluation at;
        int evaluations = 1;
        if (kl_at(hi, &at) <= zeta) {
          lo = hi;
          trial = std::move(at);
        } else {
          for (; evaluations < options.max_kl_evaluations; ++evaluations) {
            const double mid = 0.5 * (lo + hi);
            const double kl = kl_at(mid, &at);
            if (kl <= zeta) {
              lo = mid;
              trial = std::move(at);
              if (kl >= zeta * (1.0 - options.kl_rtol)) break;
            } else {
              hi = mid;
            }
          }
        }
        if (lo == 0.0) {
          r.termination = tabular::Termination::kNumericalFailure;
          r.message = "trust-region: no step with KL <= zeta found in " +
                      std::to_string(evaluations) + " evaluations";
          r.theta = e.theta;
          r.seconds = Seconds(start);
          return r;
        }
        step = lo;
        next = trial.theta;
        evaluated = true;
        break;
      }
    }
    if (!next.allFinite() || next.lpNorm<Eigen::Infinity>() > kDivergedTheta) {
      r.termination = tabular::Termination::kDiverged;
      r.message = "|theta| exceeded 1e12 at iteration " + std::to_string(i);
      break;
    }
    if (!evaluated) trial = EvaluateDual(mdp, next, options.dual, &e.values.v, solver.get(),
                              &e.state_occupancy);
    if (!std::isfinite(trial.dual)) {
      r.termination = tabular::Termination::kDiverged;
      r.message = "G became non-finite at iteration " + std::to_string(i);
      break;
    }
    const double kl =
        MeanPolicyKl(trial.state_occupancy, trial.values.log_policy, e.values.log_policy);
    const double state_kl = DiscreteKl(trial.state_occupancy, e.state_occupancy);
    e = std::move(trial);
    record(i, step, kl, state_kl, Seconds(t0));
  }
  if (r.termination != tabular::Termination::kDiverged)
    r.termination = r.iterations_to_tol >= 0 ? tabular::Termination::kConverged
                                             : tabular::Termination::kMaxIterations;
  r.theta = e.theta;
  r.seconds = Seconds(start);
  return r;
}

std::vector<double> DefaultStepGrid(UpdateRule rule) {
  const bool kl = rule == UpdateRule::kTrustRegion;
  const int lo = kl ? -5 : -3, hi = kl ? 1 : 3;
  std::vector<double> grid;
  for (int k = lo * 8; k <= hi * 8; ++k) grid.push_back(std::pow(10.0, k / 8.0));
  return grid;
}

StepSearchResult SearchBestStep(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::VectorXd>& theta0, double g_star,
                                const RewardUpdateOptions& options, std::vector<double> grid) {
  if (grid.empty()) grid = DefaultStepGrid(options.rule);
  StepSearchResult out;
  out.steps = grid;
  bool have = false;
  std::string first_error;
  // Rank: reached the tolerance (fewer iterations first), then the smaller final gap.
  auto better = [](const RewardUpdateReport& a, const RewardUpdateReport& b) {
    const bool ra = a.iterations_to_tol >= 0, rb = b.iterations_to_tol >= 0;
    if (ra != rb) return ra;
    if (ra && a.iterations_to_tol != b.iterations_to_tol)
      return a.iterations_to_tol < b.iterations_to_tol;
    return std::abs(a.records.back().gap) < std::abs(b.records.back().gap);
  };
  for (double step : grid) {
    RewardUpdateOptions o = options;
    o.step = step;
    RewardUpdateReport rep;
    try {
      rep = RunRewardUpdates(mdp, theta0, g_star, o);
    } catch (const Error& err) {
      if (first_error.empty()) first_error = err.what();
      // A step whose iterates leave the solvable range (e.g. soft values that cannot converge)
      // is a failed grid point, not a failed search.
      rep.termination = tabular::Termination::kNumericalFailure;
    }
    const bool usable = rep.termination == tabular::Termination::kConverged ||
                        rep.termination == tabular::Termination::kMaxIterations;
    out.iterations_to_tol.push_back(usable ? rep.iterations_to_tol : -1);
    out.final_gaps.push_back(usable ? rep.records.back().gap
                                    : std::numeric_limits<double>::quiet_NaN());
    if (usable && (!have || better(rep, out.best))) {
      out.best = std::move(rep);
      out.best_step = step;
      have = true;
    }
  }
  if (!have) {
    throw Error(
        "step search: every step of the grid diverged or failed" +
        (first_error.empty() ? std::string() : std::string(" (first error: ") + first_error + ")"));
  }
  return out;
}

}  // namespace rkhs::irl
