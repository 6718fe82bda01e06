// Soft value iteration and soft policy iteration (Newton) with a stable log-sum-exp.
#include "rkhs/tabular/soft_values.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "anderson.hpp"

namespace rkhs::tabular {
namespace {

using RowMajorMap =
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

// Q = r + gamma P V.
Eigen::MatrixXd SoftQ(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& r,
                      const Eigen::Ref<const Eigen::VectorXd>& v) {
  const Eigen::VectorXd pv = mdp.transitions * v;
  return r + mdp.gamma * RowMajorMap(pv.data(), mdp.num_states, mdp.num_actions);
}

// Row-wise log sum exp, the row maximum subtracted.
Eigen::VectorXd LogSumExp(const Eigen::MatrixXd& q) {
  const Eigen::VectorXd m = q.rowwise().maxCoeff();
  return m + (q.colwise() - m).array().exp().rowwise().sum().log().matrix();
}

// The smallest sup-norm change distinguishable from rounding at values of this size (a few ulp).
// `amplification` is the condition number of the step's linear solve (1 for a Bellman sweep).
double RoundOffFloor(const Eigen::VectorXd& v, double amplification) {
  return 8.0 * amplification * std::numeric_limits<double>::epsilon() *
         std::max(1.0, v.lpNorm<Eigen::Infinity>());
}

std::string G(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", x);
  return b;
}

}  // namespace

const base::OptionSchema<SoftValueOptions>& SoftValueOptions::Schema() {
  using O = SoftValueOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("method", &O::method, "soft Bellman solver: value-iteration, anderson or policy-iteration")
          .Add("tolerance", &O::tolerance,
               "guaranteed sup-norm bound on |V - V*| at termination (reward units)",
               base::FiniteAbove(0.0))
          .Add("max_iterations", &O::max_iterations, "sweeps / policy evaluations cap",
               base::InRange(1, 100000000))
          .Add("anderson_depth", &O::anderson_depth,
               "anderson: the differences kept by the mixer (m of Anderson(m))",
               base::InRange(1, 50))
          .Add("threads", &O::threads,
               "value-iteration: OpenMP threads of the sweep (results identical for any count)",
               base::InRange(1, 256));
  return schema;
}

bool SoftValueOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

std::string SoftValueReport::BriefReport() const {
  std::string out(base::EnumName(method));
  out.append(": ").append(base::EnumName(termination));
  out.append(", ").append(std::to_string(iterations)).append(" iterations, |V - V*| <= ");
  out.append(G(error_bound)).append(", ").append(G(seconds)).append(" s");
  if (!message.empty()) out.append(" (").append(message).append(")");
  return out;
}

double SoftBellmanResidual(const tabular::TabularMdp& mdp,
                           const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                           const Eigen::Ref<const Eigen::VectorXd>& v) {
  return (LogSumExp(SoftQ(mdp, rewards, v)) - v).lpNorm<Eigen::Infinity>();
}

SoftValues SolveSoftValues(const tabular::TabularMdp& mdp,
                           const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                           const SoftValueOptions& options, const Eigen::VectorXd* warm_start,
                           OccupancySolver* solver) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("soft values: " + why);
  if (rewards.rows() != mdp.num_states || rewards.cols() != mdp.num_actions) {
    throw Error("rewards is " + std::to_string(rewards.rows()) + " x " +
                std::to_string(rewards.cols()) + ": must be num_states x num_actions");
  }
  for (int s = 0; s < mdp.num_states; ++s)
    for (int a = 0; a < mdp.num_actions; ++a)
      if (!std::isfinite(rewards(s, a))) {
        throw Error("reward (state " + std::to_string(s) + ", action " + std::to_string(a) +
                    ") is not finite");
      }
  const auto start = std::chrono::steady_clock::now();
  const double gamma = mdp.gamma;
  // |V_new - V*| <= factor * |V_new - V_old| for a step V_new = T V_old.
  const double factor = gamma / (1.0 - gamma);
  SoftValues out;
  out.report.method = options.method;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(mdp.num_states);
  if (warm_start != nullptr && warm_start->size() == mdp.num_states && warm_start->allFinite())
    v = *warm_start;
  double bound = std::numeric_limits<double>::infinity();
  bool floor_reached = false;
  double previous = std::numeric_limits<double>::infinity();
  int stalls = 0;
  int it = 0;
  if (options.method != SoftValueMethod::kPolicyIteration) {
    // Buffers allocated once: a sweep of a 10^6-state MDP otherwise maps fresh pages, whose
    // first writes are slow here (docs/design.md §3). The sweep is fused: per state, the A dot
    // products of P's rows with V, the log-sum-exp and the change, so no S A buffer is written.
    const int num_s = mdp.num_states, num_a = mdp.num_actions;
    const int* outer = mdp.transitions.outerIndexPtr();
    const int* inner = mdp.transitions.innerIndexPtr();
    const double* values = mdp.transitions.valuePtr();
    const double* r = rewards.data();  // column-major S x A: r(s, a) = r[a * S + s]
    const Eigen::Index r_stride = rewards.outerStride();
    Eigen::VectorXd v_new(num_s);
    const int block = SoftValueOptions::kSweepBlock;
    const int blocks = (num_s + block - 1) / block;
    // v_new = T v; returns |T v - v|_inf (infinite if a value is not finite).
    auto sweep = [&]() {
      double change = 0.0;
      bool finite = true;
      const double* vp = v.data();
      double* out_p = v_new.data();
#pragma omp parallel for schedule(static, 1) num_threads(options.threads) \
    reduction(max : change) reduction(&& : finite) if (options.threads > 1 && blocks > 1)
      for (int b = 0; b < blocks; ++b) {
        const int lo = b * block, hi = std::min(num_s, lo + block);
        double q[64];
        std::vector<double> big;
        double* qa = q;
        if (num_a > 64) {
          big.resize(static_cast<std::size_t>(num_a));
          qa = big.data();
        }
        for (int s = lo; s < hi; ++s) {
          double m = -std::numeric_limits<double>::infinity();
          for (int a = 0; a < num_a; ++a) {
            const Eigen::Index row = static_cast<Eigen::Index>(s) * num_a + a;
            double pv = 0.0;
            for (int k = outer[row]; k < outer[row + 1]; ++k) pv += values[k] * vp[inner[k]];
            qa[a] = r[a * r_stride + s] + gamma * pv;
            m = std::max(m, qa[a]);
          }
          double sum = 0.0;
          for (int a = 0; a < num_a; ++a) sum += std::exp(qa[a] - m);
          const double next = m + std::log(sum);
          out_p[s] = next;
          if (std::isfinite(next)) {
            change = std::max(change, std::abs(next - vp[s]));
          } else {
            finite = false;
          }
        }
      }
      return finite ? change : std::numeric_limits<double>::infinity();
    };
    // anderson: the sweeps' iterates mixed (src/tabular/anderson.hpp); v_new = T v is what is
    // returned, so the bound below holds whatever v was.
    std::optional<internal::AndersonMixer> mixer;
    if (options.method == SoftValueMethod::kAnderson) mixer.emplace(num_s, options.anderson_depth);
    while (it < options.max_iterations) {
      ++it;
      const double change = sweep();
      bound = factor * change;
      if (!std::isfinite(change) || bound <= options.tolerance ||
          change <= RoundOffFloor(v_new, 1.0)) {
        v.swap(v_new);
        if (std::isfinite(change) && bound > options.tolerance) floor_reached = true;
        break;
      }
      // Round-off: the change stops shrinking at a few ulp of |V| (steps below it are noise).
      // Stalls are counted, not acted on at once: rounding can break the monotone decrease once
      // before the true floor.
      if (change >= previous && change <= 1e3 * RoundOffFloor(v_new, 1.0)) ++stalls;
      // Leaving here (stalls, or the cap next) returns T v, the iterate the bound is about.
      if (stalls >= 10 || !mixer || it == options.max_iterations) {
        v.swap(v_new);
      } else {
        mixer->Next(v, v_new, change);
      }
      if (stalls >= 10) {
        floor_reached = true;
        break;
      }
      previous = change;
    }
  } else {
    // Start from the policy of the starting V (one Bellman step), then Newton steps.
    Eigen::MatrixXd q = SoftQ(mdp, rewards, v);
    Eigen::VectorXd lse = LogSumExp(q);
    while (it < options.max_iterations) {
      ++it;
      const Eigen::MatrixXd log_pi = q.colwise() - lse;
      const Eigen::MatrixXd pi = log_pi.array().exp().matrix();
      // Entropy-regularized evaluation: sum_a pi (r - log pi).
      Eigen::VectorXd v_pi;
      if (solver != nullptr) {
        solver->Factorize(pi);
        const Eigen::VectorXd b = (pi.array() * (rewards - log_pi).array()).rowwise().sum();
        v_pi = solver->SolveEvaluation(b);
      } else {
        v_pi = tabular::EvaluatePolicy(mdp, pi, rewards - log_pi).v;
      }
      q = SoftQ(mdp, rewards, v_pi);
      lse = LogSumExp(q);
      const double residual = (lse - v_pi).lpNorm<Eigen::Infinity>();
      v = lse;  // T V^pi: |T V^pi - V*| <= gamma |V^pi - V*| <= factor |T V^pi - V^pi|
      bound = factor * residual;
      if (!std::isfinite(residual)) break;
      if (bound <= options.tolerance) break;
      // Round-off: Newton's residual stops shrinking at ~cond(I - gamma P_pi) ulp of |V|,
      // cond <= (1 + gamma) / (1 - gamma).
      const double floor = RoundOffFloor(v, (1.0 + gamma) / (1.0 - gamma));
      if (residual <= floor || (it > 1 && residual >= previous && residual <= 1e3 * floor)) {
        floor_reached = true;
        break;
      }
      previous = residual;
    }
  }
  out.v = v;
  out.q = SoftQ(mdp, rewards, v);
  const Eigen::VectorXd lse = LogSumExp(out.q);
  out.log_policy = out.q.colwise() - lse;
  out.policy = out.log_policy.array().exp().matrix();
  // Renormalize the rows (exp of log-probabilities sums to 1 only to round-off).
  out.policy = out.policy.array().colwise() / out.policy.rowwise().sum().array();
  out.report.iterations = it;
  out.report.error_bound = bound;
  if (!std::isfinite(bound) || !out.v.allFinite()) {
    out.report.termination = Termination::kNumericalFailure;
    out.report.message = "non-finite values";
  } else if (bound <= options.tolerance) {
    out.report.termination = Termination::kConverged;
  } else if (floor_reached) {
    // |V| so large that steps below the tolerance are not representable: V is exact to round-off.
    out.report.termination = Termination::kConverged;
    out.report.message =
        "stopped at the round-off floor of |V|_inf = " + G(out.v.lpNorm<Eigen::Infinity>());
  } else {
    out.report.termination = Termination::kMaxIterations;
    out.report.message = "bound " + G(bound) + " above tolerance " + G(options.tolerance);
  }
  out.report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace rkhs::tabular
