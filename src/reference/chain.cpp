// The chain reference problem: the 1-D Nystrom solve, the d-dimensional sum, sampling.
#include "rkhs/reference/chain.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::reference {
namespace {

constexpr double kPi = 3.14159265358979323846;

double NormalCdf(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }
double NormalPdf(double z) { return std::exp(-0.5 * z * z) / std::sqrt(2.0 * kPi); }

// P_a at m uniform nodes, with the clipped mass on the end points and trapezoid weights rescaled
// so each row's interior mass is exact.
std::vector<Eigen::MatrixXd> NodeTransitions(const ChainOptions& o, int m) {
  const int A = o.num_actions;
  const double h = 1.0 / (m - 1);
  const double sigma = o.noise;
  std::vector<Eigen::MatrixXd> P(A, Eigen::MatrixXd::Zero(m, m));
  for (int a = 0; a < A; ++a) {
    const double delta = o.shift * (a - (A - 1) / 2.0);
    for (int i = 0; i < m; ++i) {
      const double mu = i * h + delta;
      const double low = NormalCdf(-mu / sigma);
      const double high = 1.0 - NormalCdf((1.0 - mu) / sigma);
      double interior = 0.0;
      for (int j = 0; j < m; ++j) {
        const double w = (j == 0 || j == m - 1) ? 0.5 * h : h;
        P[a](i, j) = w * NormalPdf((j * h - mu) / sigma) / sigma;
        interior += P[a](i, j);
      }
      const double mass = std::max(0.0, 1.0 - low - high);
      if (interior > 0.0) P[a].row(i) *= mass / interior;
      P[a](i, 0) += low;
      P[a](i, m - 1) += high;
    }
  }
  return P;
}

// V on the nodes from V = sum_a pi_a (rho_a + gamma P_a V), and g_a = P_a V (m x A).
std::pair<Eigen::VectorXd, Eigen::MatrixXd> SolveOnNodes(const std::vector<Eigen::MatrixXd>& P,
                                                         const Eigen::MatrixXd& pi,
                                                         const Eigen::MatrixXd& rho, double gamma) {
  const Eigen::Index m = pi.rows();
  const int A = static_cast<int>(P.size());
  Eigen::MatrixXd M = Eigen::MatrixXd::Identity(m, m);
  Eigen::VectorXd r_pi = Eigen::VectorXd::Zero(m);
  for (int a = 0; a < A; ++a) {
    M.noalias() -= gamma * (pi.col(a).asDiagonal() * P[a]);
    r_pi.array() += pi.col(a).array() * rho.col(a).array();
  }
  Eigen::VectorXd v = M.partialPivLu().solve(r_pi);
  Eigen::MatrixXd g(m, A);
  for (int a = 0; a < A; ++a) g.col(a).noalias() = P[a] * v;
  return {std::move(v), std::move(g)};
}

// 4-point Lagrange on the uniform nodes of g's rows, the stencil shifted inside at the ends.
double Lagrange4(const Eigen::MatrixXd& g, double x, int a) {
  const int m = static_cast<int>(g.rows());
  const double u = x * (m - 1);
  int j0 = static_cast<int>(std::floor(u)) - 1;
  j0 = std::clamp(j0, 0, m - 4);
  double sum = 0.0;
  for (int k = 0; k < 4; ++k) {
    double w = 1.0;
    for (int l = 0; l < 4; ++l)
      if (l != k) w *= (u - (j0 + l)) / static_cast<double>(k - l);
    sum += w * g(j0 + k, a);
  }
  return sum;
}

// n continuing transitions (done = 0) of dimension d, A actions, to be filled.
base::Transitions Allocate(Eigen::Index n, int d, int A) {
  base::Transitions t;
  t.Resize(n, d, A);
  t.done.setZero();
  t.next_actions.resize(n);
  return t;
}

// Throws unless p is n x A with rows of probabilities (within 1e-9).
void CheckPolicyOutput(const Eigen::MatrixXd& p, Eigen::Index n, int A, const char* where) {
  if (p.rows() != n || p.cols() != A)
    throw Error(std::string("chain: ") + where + ": the policy returned " +
                std::to_string(p.rows()) + " x " + std::to_string(p.cols()) + " (expected " +
                std::to_string(n) + " x " + std::to_string(A) + ")");
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!p.row(i).allFinite() || (p.row(i).array() < 0.0).any() ||
        std::abs(p.row(i).sum() - 1.0) > 1e-9)
      throw Error(std::string("chain: ") + where + ": the policy's row " + std::to_string(i) +
                  " is not a probability vector");
  }
}

}  // namespace

double StandardNormal(std::mt19937_64& rng) {
  const double u1 = base::Uniform01(rng);
  const double u2 = base::Uniform01(rng);
  return std::sqrt(-2.0 * std::log1p(-u1)) * std::cos(2.0 * kPi * u2);
}

const base::OptionSchema<ChainOptions>& ChainOptions::Schema() {
  using O = ChainOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("dim", &O::dim, "state dimension d", base::InRange(1, 16))
          .Add("actions", &O::num_actions, "number of actions A", base::InRange(1, 16))
          .Add("shift", &O::shift, "shift per action step (state units)", base::InRange(0.0, 1.0))
          .Add("noise", &O::noise, "transition noise sigma", base::InRange(1e-3, 10.0))
          .Add("gamma", &O::gamma, "discount", base::InHalfOpen(0.0, 1.0))
          .Add("reward", &O::reward, "reward family: smooth cos(2 pi (x - c_a)) or |x - c_a|^q")
          .Add("reward_power", &O::reward_power, "sobolev: exponent q of |x - c_a|^q",
               base::InRange(0.01, 20.0))
          .Add("nodes", &O::nodes, "quadrature nodes of the 1-D solve (odd)", ChainNodesRule())
          .Add("grid_points", &O::grid_points,
               "points per dimension of the L-infinity grid (0: about 2e4 states in all)",
               base::InRange(0, 100000));
  return schema;
}

bool ChainOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

ChainProblem::ChainProblem(ChainOptions options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("chain: " + why);
  const int A = options_.num_actions;
  pi_.resize(A);
  for (int a = 0; a < A; ++a) pi_(a) = (a + 1.0) / (A * (A + 1.0) / 2.0);
  fine_ = Solve(options_.nodes);
  // The halved grid (every other node) against the fine one, on the L-infinity grid.
  const Table coarse = Solve((options_.nodes + 1) / 2);
  const int g = GridPoints();
  double err = 0.0;
  for (int i = 0; i < g; ++i) {
    const double x = static_cast<double>(i) / (g - 1);
    for (int a = 0; a < A; ++a)
      err = std::max(
          err, options_.gamma * std::abs(Interpolate(fine_, x, a) - Interpolate(coarse, x, a)));
  }
  // Q^pi(s, a) = (1/d) sum_k q(s_k, a): the d-dimensional error is at most the 1-D one.
  discretization_error_ = err;
}

int ChainProblem::GridPoints() const {
  if (options_.grid_points > 0) return options_.grid_points;
  return std::max(3, static_cast<int>(std::lround(std::pow(2e4, 1.0 / options_.dim))));
}

double ChainProblem::Rho(double x, int a) const {
  const double c = (a + 1.0) / (options_.num_actions + 1.0);
  if (options_.reward == ChainReward::kSmooth) return std::cos(2.0 * kPi * (x - c));
  return std::pow(std::abs(x - c), options_.reward_power);
}

double ChainProblem::Reward(const Eigen::Ref<const Eigen::VectorXd>& s, int a) const {
  double r = 0.0;
  for (Eigen::Index k = 0; k < s.size(); ++k) r += Rho(s(k), a);
  return r / static_cast<double>(s.size());
}

ChainProblem::Table ChainProblem::Solve(int m) const {
  // The state-independent policy at every node: the generic solve with pi replicated.
  const std::vector<Eigen::MatrixXd> P = NodeTransitions(options_, m);
  Eigen::MatrixXd rho(m, options_.num_actions);
  for (int j = 0; j < m; ++j)
    for (int a = 0; a < options_.num_actions; ++a) rho(j, a) = Rho(j / (m - 1.0), a);
  Table t;
  t.m = m;
  t.g = SolveOnNodes(P, pi_.transpose().replicate(m, 1), rho, options_.gamma).second;
  return t;
}

std::vector<Eigen::MatrixXd> ChainProblem::TransitionMatrices(int m) const {
  if (m < 2) throw Error("chain: transition matrices: m = " + std::to_string(m) + ": must be >= 2");
  return NodeTransitions(options_, m);
}

double ChainProblem::Interpolate(const Table& t, double x, int a) const {
  return Lagrange4(t.g, x, a);
}

double ChainProblem::OneDimQ(double x, int a) const {
  return Rho(x, a) + options_.gamma * Interpolate(fine_, x, a);
}

Eigen::MatrixXd ChainProblem::Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != options_.dim) {
    throw Error("chain: states have " + std::to_string(states.cols()) +
                " columns: expected dim = " + std::to_string(options_.dim));
  }
  const int A = options_.num_actions;
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(states.rows(), A);
  for (Eigen::Index i = 0; i < states.rows(); ++i) {
    for (Eigen::Index k = 0; k < states.cols(); ++k) {
      const double x = states(i, k);
      if (!(x >= 0.0 && x <= 1.0)) {
        char b[120];
        std::snprintf(b, sizeof b, "chain: state %lld coordinate %lld = %g: outside [0, 1]",
                      static_cast<long long>(i), static_cast<long long>(k), x);
        throw Error(b);
      }
      for (int a = 0; a < A; ++a) q(i, a) += OneDimQ(x, a);
    }
  }
  return q / static_cast<double>(options_.dim);
}

Eigen::MatrixXd ChainProblem::Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  return pi_.transpose().replicate(states.rows(), 1);
}

Eigen::VectorXd ChainProblem::Step(const Eigen::Ref<const Eigen::VectorXd>& s, int a,
                                   std::mt19937_64& rng) const {
  const double delta = options_.shift * (a - (options_.num_actions - 1) / 2.0);
  Eigen::VectorXd next(s.size());
  for (Eigen::Index k = 0; k < s.size(); ++k)
    next(k) = std::clamp(s(k) + delta + options_.noise * StandardNormal(rng), 0.0, 1.0);
  return next;
}

base::Transitions ChainProblem::Sample(Eigen::Index n, std::mt19937_64& rng) const {
  const int d = options_.dim;
  base::Transitions t = Allocate(n, d, options_.num_actions);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int k = 0; k < d; ++k) t.states(i, k) = base::Uniform01(rng);
    t.actions(i) = base::SampleIndex(pi_, rng);
    t.rewards(i) = Reward(t.states.row(i).transpose(), t.actions(i));
    t.next_states.row(i) = Step(t.states.row(i).transpose(), t.actions(i), rng).transpose();
    t.next_actions(i) = base::SampleIndex(pi_, rng);
  }
  t.next_action_probs = Policy(t.next_states);
  return t;
}

Eigen::MatrixXd ChainProblem::LinfGrid() const {
  const int d = options_.dim;
  const int g = GridPoints();
  Eigen::Index total = 1;
  for (int k = 0; k < d; ++k) total *= g;
  Eigen::MatrixXd grid(total, d);
  for (Eigen::Index i = 0; i < total; ++i) {
    Eigen::Index rest = i;
    for (int k = 0; k < d; ++k) {
      grid(i, k) = static_cast<double>(rest % g) / (g - 1);
      rest /= g;
    }
  }
  return grid;
}

double ChainProblem::QSmoothness() const {
  return options_.reward == ChainReward::kSobolev ? options_.reward_power + 0.5
                                                  : std::numeric_limits<double>::infinity();
}

std::string ChainProblem::Describe() const {
  char b[256];
  std::snprintf(b, sizeof b,
                "chain d=%d A=%d shift=%g noise=%g gamma=%g reward=%s%s nodes=%d "
                "(discretization error %.2e)",
                options_.dim, options_.num_actions, options_.shift, options_.noise, options_.gamma,
                std::string(base::EnumName(options_.reward)).c_str(),
                options_.reward == ChainReward::kSobolev
                    ? (" q=" + std::to_string(options_.reward_power)).c_str()
                    : "",
                options_.nodes, discretization_error_);
  return b;
}

base::Transitions ChainProblem::SampleUnder(Eigen::Index n, std::mt19937_64& rng,
                                            const ChainPolicy& policy,
                                            const ChainPolicy& behavior) const {
  const int d = options_.dim;
  const int A = options_.num_actions;
  base::Transitions t = Allocate(n, d, A);
  for (Eigen::Index i = 0; i < n; ++i)
    for (int k = 0; k < d; ++k) t.states(i, k) = base::Uniform01(rng);
  const Eigen::MatrixXd p = behavior ? behavior(t.states) : policy(t.states);
  CheckPolicyOutput(p, n, A, "SampleUnder (states)");
  for (Eigen::Index i = 0; i < n; ++i) {
    t.actions(i) = base::SampleIndex(p.row(i).transpose(), rng);
    t.rewards(i) = Reward(t.states.row(i).transpose(), t.actions(i));
    t.next_states.row(i) = Step(t.states.row(i).transpose(), t.actions(i), rng).transpose();
  }
  t.next_action_probs = policy(t.next_states);
  CheckPolicyOutput(t.next_action_probs, n, A, "SampleUnder (next states)");
  for (Eigen::Index i = 0; i < n; ++i)
    t.next_actions(i) = base::SampleIndex(t.next_action_probs.row(i).transpose(), rng);
  return t;
}

ChainPolicyEvaluator::ChainPolicyEvaluator(const ChainProblem& problem, int nodes)
    : problem_(problem) {
  if (problem.dim() != 1)
    throw Error("chain policy evaluation: dim = " + std::to_string(problem.dim()) +
                ": must be 1 (a state-dependent policy couples the coordinates)");
  if (nodes < 9 || nodes > 20001 || nodes % 2 == 0)
    throw Error("chain policy evaluation: nodes = " + std::to_string(nodes) +
                ": must be odd and in [9, 20001]");
  const int coarse = (nodes + 1) / 2;
  nodes_ = Eigen::VectorXd::LinSpaced(nodes, 0.0, 1.0);
  coarse_nodes_ = Eigen::VectorXd::LinSpaced(coarse, 0.0, 1.0);
  fine_P_ = NodeTransitions(problem.options(), nodes);
  coarse_P_ = NodeTransitions(problem.options(), coarse);
}

ChainPolicySolution ChainPolicyEvaluator::SolveOn(const std::vector<Eigen::MatrixXd>& P,
                                                  const Eigen::MatrixXd& pi_nodes) const {
  const Eigen::Index m = pi_nodes.rows();
  const int A = problem_.num_actions();
  Eigen::MatrixXd rho(m, A);
  for (Eigen::Index j = 0; j < m; ++j)
    for (int a = 0; a < A; ++a) rho(j, a) = problem_.Rho(j / (m - 1.0), a);
  ChainPolicySolution s;
  auto [v, g] = SolveOnNodes(P, pi_nodes, rho, problem_.gamma());
  s.v = std::move(v);
  s.g = std::move(g);
  s.policy = pi_nodes;
  return s;
}

ChainPolicySolution ChainPolicyEvaluator::Evaluate(const ChainPolicy& policy) const {
  const int A = problem_.num_actions();
  const Eigen::MatrixXd pi_fine = policy(nodes_);
  CheckPolicyOutput(pi_fine, nodes_.rows(), A, "Evaluate (fine nodes)");
  const Eigen::MatrixXd pi_coarse = policy(coarse_nodes_);
  CheckPolicyOutput(pi_coarse, coarse_nodes_.rows(), A, "Evaluate (halved nodes)");
  ChainPolicySolution fine = SolveOn(fine_P_, pi_fine);
  const ChainPolicySolution coarse = SolveOn(coarse_P_, pi_coarse);
  // q differs only through gamma g_a (rho is exact): compare on 4 (m - 1) + 1 points.
  const int points = 4 * static_cast<int>(nodes_.rows() - 1) + 1;
  double err = 0.0;
  for (int i = 0; i < points; ++i) {
    const double x = static_cast<double>(i) / (points - 1);
    for (int a = 0; a < A; ++a)
      err = std::max(err, std::abs(Lagrange4(fine.g, x, a) - Lagrange4(coarse.g, x, a)));
  }
  fine.discretization_error = problem_.gamma() * err;
  return fine;
}

Eigen::MatrixXd ChainPolicyEvaluator::Q(const ChainPolicySolution& solution,
                                        const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  if (states.cols() != 1)
    throw Error("chain policy evaluation: states have " + std::to_string(states.cols()) +
                " columns: expected 1");
  const int A = problem_.num_actions();
  Eigen::MatrixXd q(states.rows(), A);
  for (Eigen::Index i = 0; i < states.rows(); ++i) {
    const double x = states(i, 0);
    if (!(x >= 0.0 && x <= 1.0))
      throw Error("chain policy evaluation: state " + std::to_string(i) + " = " +
                  std::to_string(x) + ": outside [0, 1]");
    for (int a = 0; a < A; ++a)
      q(i, a) = problem_.Rho(x, a) + problem_.gamma() * Lagrange4(solution.g, x, a);
  }
  return q;
}

Eigen::VectorXd ChainPolicyEvaluator::V(
    const ChainPolicySolution& solution, const Eigen::Ref<const Eigen::MatrixXd>& states,
    const Eigen::Ref<const Eigen::MatrixXd>& policy_at_states) const {
  const Eigen::MatrixXd q = Q(solution, states);
  if (policy_at_states.rows() != q.rows() || policy_at_states.cols() != q.cols())
    throw Error("chain policy evaluation: V: the policy is " +
                std::to_string(policy_at_states.rows()) + " x " +
                std::to_string(policy_at_states.cols()) + ", the states need " +
                std::to_string(q.rows()) + " x " + std::to_string(q.cols()));
  return (q.array() * policy_at_states.array()).rowwise().sum();
}

ChainPolicySolution ChainPolicyEvaluator::Optimal(int max_iterations) const {
  const int A = problem_.num_actions();
  ChainPolicySolution current;
  auto greedy = [&](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    Eigen::MatrixXd p = Eigen::MatrixXd::Zero(s.rows(), A);
    if (current.g.size() == 0) return Eigen::MatrixXd(p.array() + 1.0 / A);  // uniform start
    const Eigen::MatrixXd q = Q(current, s);
    for (Eigen::Index i = 0; i < s.rows(); ++i) {
      Eigen::Index best = 0;
      q.row(i).maxCoeff(&best);
      p(i, best) = 1.0;
    }
    return p;
  };
  for (int it = 0; it < max_iterations; ++it) {
    ChainPolicySolution next = Evaluate(greedy);
    const bool same = current.policy.size() > 0 && next.policy == current.policy;
    current = std::move(next);
    if (same) break;
  }
  return current;
}

}  // namespace rkhs::reference
