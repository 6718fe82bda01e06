#include "problem.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::eval::internal {

Eigen::VectorXd KrrProblem::ToOriginalOrder(const Eigen::VectorXd& sorted) const {
  RKHS_CHECK(sorted.size() == n, "sorted vector of the wrong size");
  Eigen::VectorXd out(n);
  for (Eigen::Index k = 0; k < n; ++k) out[order[k]] = sorted[k];
  return out;
}

KrrProblem BuildProblem(const base::Transitions& data, const kernels::StateActionKernel& kernel,
                        NextActionForm form, bool standardize,
                        const kernels::Standardizer* fitted) {
  const bool empty_shard = fitted != nullptr && data.size() == 0;
  if (!empty_shard) data.Validate();
  const Eigen::Index n = data.size();
  const Eigen::Index d = data.dim();
  const int A = data.num_actions;
  if (kernel.num_actions() != A)
    throw Error(FieldValue("num_actions", A) + ": the data has " + std::to_string(A) +
                " actions but the state-action kernel has " + std::to_string(kernel.num_actions()));
  const auto& bandwidths = kernel.state_kernel().params().bandwidths;
  if (bandwidths.size() != 0 && bandwidths.size() != d)
    throw Error(FieldValue("bandwidths.size()", bandwidths.size()) +
                ": must equal the state dimension d = " + std::to_string(d));
  if (form == NextActionForm::kSampled && !data.has_next_actions() && !empty_shard)
    throw Error(
        "next_actions: missing; the sampled next-action form needs a'_i for every transition "
        "(in a transitions CSV: add the column 'na', or the columns pi0..pi" +
        std::to_string(A - 1) + " of pi(.|s') for the expected form)");
  if (form == NextActionForm::kExpected && !data.has_next_action_probs() && !empty_shard)
    throw Error(
        "next_action_probs: missing; the expected next-action form needs pi(.|s'_i) for every "
        "transition (in a transitions CSV: add the columns pi0..pi" +
        std::to_string(A - 1) + ", or use the sampled form with the column 'na')");

  KrrProblem p;
  p.n = n;
  p.d = d;
  p.num_actions = A;

  // Stable sort by action (and, in the sampled form, by next action within each block, so that
  // row chunks of C touch one next-action block): block a holds the transitions with a_i = a.
  // A comparison sort, O(n log n) and independent of A (a counting sort over the A^2 keys
  // (a, a') cost A^2 memory: 34 GB at A = 65536, issue 33).
  const bool sampled = form == NextActionForm::kSampled;
  auto key = [&](Eigen::Index i) {
    return static_cast<std::int64_t>(data.actions[i]) * A + (sampled ? data.next_actions[i] : 0);
  };
  p.order.resize(n);
  std::iota(p.order.begin(), p.order.end(), Eigen::Index{0});
  std::stable_sort(p.order.begin(), p.order.end(),
                   [&](Eigen::Index i, Eigen::Index j) { return key(i) < key(j); });
  p.block_start.assign(static_cast<std::size_t>(A) + 1, 0);
  for (Eigen::Index i = 0; i < n; ++i) ++p.block_start[data.actions[i] + 1];
  for (int a = 0; a < A; ++a) p.block_start[a + 1] += p.block_start[a];

  p.standardizer = fitted        ? *fitted
                   : standardize ? kernels::Standardizer::Fit(data.states)
                                 : kernels::Standardizer::Identity(d);
  p.states.resize(n, d);
  p.next_states.resize(n, d);
  p.actions.resize(n);
  p.rewards.resize(n);
  p.next_weights = Eigen::MatrixXd::Zero(n, A);
  if (form == NextActionForm::kSampled) p.next_actions.resize(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const Eigen::Index i = p.order[k];
    // The Standardizer's own map: the centres of every expansion equal the queries bit for bit.
    p.states.row(k) = p.standardizer.ApplyRow(data.states.row(i));
    p.next_states.row(k) = p.standardizer.ApplyRow(data.next_states.row(i));
    p.actions[k] = data.actions[i];
    p.rewards[k] = data.rewards[i];
    const double live = 1.0 - data.done[i];
    if (form == NextActionForm::kSampled) {
      p.next_actions[k] = data.next_actions[i];
      p.next_weights(k, data.next_actions[i]) = live;
    } else {
      p.next_weights.row(k) = live * data.next_action_probs.row(i);
    }
  }

  // Per next action b: the rows with a non-zero weight, and their next states gathered.
  p.terms.resize(A);
  for (int b = 0; b < A; ++b) {
    NextActionTerm& t = p.terms[b];
    for (Eigen::Index k = 0; k < n; ++k)
      if (p.next_weights(k, b) != 0.0) t.rows.push_back(k);
    const Eigen::Index m = static_cast<Eigen::Index>(t.rows.size());
    t.weights.resize(m);
    t.next_states.resize(m, d);
    for (Eigen::Index q = 0; q < m; ++q) {
      t.weights[q] = p.next_weights(t.rows[q], b);
      t.next_states.row(q) = p.next_states.row(t.rows[q]);
    }
  }
  return p;
}

SolveReport FreshReport(SolverType solver) {
  SolveReport report;
  report.solver = std::string(base::EnumName(solver));
  report.message = "no fit: the last Fit threw on invalid input";
  return report;
}

void RequireFiniteShift(double lambda, Eigen::Index n) {
  if (!std::isfinite(lambda * static_cast<double>(n)))
    throw Error(FieldValue("lambda", lambda) +
                ": lambda n overflows (n = " + std::to_string(n) + "); lambda must be at most " +
                base::FormatReal(std::numeric_limits<double>::max() / static_cast<double>(n)));
}

double ScaledReach(const kernels::Kernel& state_kernel, const KrrProblem& p) {
  if (p.n == 0) return 0.0;
  return std::max(state_kernel.Scaled(p.states).cwiseAbs().maxCoeff(),
                  state_kernel.Scaled(p.next_states).cwiseAbs().maxCoeff());
}

void RequireFiniteDistances(const kernels::Kernel& state_kernel, double reach, Eigen::Index d) {
  if (std::isfinite(4.0 * static_cast<double>(d) * reach * reach)) return;
  const auto& kp = state_kernel.params();
  throw Error((kp.bandwidths.size() > 0 ? std::string("bandwidths = ") + "[...]"
                                        : FieldValue("bandwidth", kp.bandwidth)) +
              ": the scaled states s / bandwidth overflow (their squared distances are not "
              "finite); use a larger bandwidth");
}

double KernelEvaluationsOfK(const KrrProblem& p) {
  double e = 0.0;
  for (int a = 0; a < p.num_actions; ++a)
    e += static_cast<double>(p.BlockSize(a)) * static_cast<double>(p.BlockSize(a));
  return e;
}

double KernelEvaluationsOfC(const KrrProblem& p) {
  double e = 0.0;
  for (int b = 0; b < p.num_actions; ++b)
    e += static_cast<double>(p.terms[b].rows.size()) * static_cast<double>(p.BlockSize(b));
  return e;
}

}  // namespace rkhs::eval::internal
