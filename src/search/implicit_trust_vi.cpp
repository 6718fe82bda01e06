// Implicit trust-region VI (seed 002); see the header.
#include "rkhs/search/implicit_trust_vi.hpp"

#include <cmath>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace rkhs::search {
namespace {

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void CheckShape(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& m,
                const char* what) {
  if (m.rows() != mdp.num_states || m.cols() != mdp.num_actions)
    throw Error(std::string(what) + ": expected " + std::to_string(mdp.num_states) + " x " +
                std::to_string(mdp.num_actions) + ", got " + std::to_string(m.rows()) + " x " +
                std::to_string(m.cols()));
  if (!m.allFinite()) throw Error(std::string(what) + ": not finite");
}

void CheckCoefficients(double alpha, double tau) {
  if (!(alpha > 0.0) || !std::isfinite(alpha))
    throw Error("alpha = " + std::to_string(alpha) + ": must be finite and > 0");
  if (!(tau >= 0.0 && tau < 1.0))
    throw Error("tau = " + std::to_string(tau) + ": must be in [0, 1)");
}

void CheckBehaviour(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& b) {
  tabular::CheckPolicy(mdp, b);
  for (int s = 0; s < b.rows(); ++s)
    for (int a = 0; a < b.cols(); ++a)
      if (!(b(s, a) > 0.0))
        throw Error("behaviour policy: pi_beta(" + std::to_string(a) + " | " + std::to_string(s) +
                    ") = 0: log pi_beta must be finite");
}

// The arguments both VI forms take.
void CheckViInputs(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                   const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha, double tau,
                   const Eigen::Ref<const Eigen::MatrixXd>& q0, const char* q0_name,
                   const Eigen::Ref<const Eigen::MatrixXd>& pi0, int iterations) {
  CheckCoefficients(alpha, tau);
  CheckShape(mdp, rewards, "rewards");
  CheckShape(mdp, q0, q0_name);
  CheckBehaviour(mdp, behaviour);
  tabular::CheckPolicy(mdp, pi0);
  if (iterations < 0) throw Error("iterations = " + std::to_string(iterations) + ": must be >= 0");
}

// gamma sum_s' P(s'|s,a) v(s') as an S x A matrix.
Eigen::MatrixXd Backup(const tabular::TabularMdp& mdp, const Eigen::VectorXd& v) {
  const Eigen::VectorXd pv = mdp.transitions * v;
  return mdp.gamma * Eigen::Map<const RowMajor>(pv.data(), mdp.num_states, mdp.num_actions);
}

Eigen::VectorXd RowDot(const Eigen::MatrixXd& pi, const Eigen::MatrixXd& x) {
  return (pi.array() * x.array()).rowwise().sum();
}

// KL(p || q) per state, p and q positive.
Eigen::VectorXd RowKl(const Eigen::MatrixXd& p, const Eigen::MatrixXd& q) {
  return (p.array() * (p.array().log() - q.array().log())).rowwise().sum();
}

}  // namespace

Eigen::MatrixXd RowSoftmax(const Eigen::Ref<const Eigen::MatrixXd>& logits) {
  Eigen::MatrixXd e = (logits.colwise() - logits.rowwise().maxCoeff()).array().exp();
  return e.array().colwise() / e.rowwise().sum().array();
}

ViSequence BracVi(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                  const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha, double tau,
                  const Eigen::Ref<const Eigen::MatrixXd>& q0,
                  const Eigen::Ref<const Eigen::MatrixXd>& pi0, int iterations) {
  CheckViInputs(mdp, rewards, behaviour, alpha, tau, q0, "Q_0", pi0, iterations);
  const Eigen::MatrixXd log_beta = behaviour.array().log();
  ViSequence out;
  out.policies.push_back(pi0);
  out.q.push_back(q0);
  for (int k = 0; k < iterations; ++k) {
    const Eigen::MatrixXd& q = out.q.back();
    const Eigen::MatrixXd pi = RowSoftmax(log_beta + q / alpha);
    const Eigen::MatrixXd log_ratio = pi.array().log().matrix() - log_beta;  // log(pi / pi_beta)
    const Eigen::VectorXd v = RowDot(pi, q - alpha * log_ratio);
    out.q.push_back(rewards + tau * alpha * log_ratio + Backup(mdp, v));
    out.policies.push_back(pi);
  }
  return out;
}

ViSequence TrustRegionVi(const tabular::TabularMdp& mdp,
                         const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                         const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha,
                         double tau, const Eigen::Ref<const Eigen::MatrixXd>& q0_prime,
                         const Eigen::Ref<const Eigen::MatrixXd>& pi0, int iterations) {
  CheckViInputs(mdp, rewards, behaviour, alpha, tau, q0_prime, "Q'_0", pi0, iterations);
  for (int s = 0; s < pi0.rows(); ++s)
    for (int a = 0; a < pi0.cols(); ++a)
      if (!(pi0(s, a) > 0.0) && tau > 0.0)
        throw Error("pi_0(" + std::to_string(a) + " | " + std::to_string(s) +
                    ") = 0: the KL to pi_0 needs a positive pi_0");
  const Eigen::MatrixXd log_beta = behaviour.array().log();
  ViSequence out;
  out.policies.push_back(pi0);
  out.q.push_back(q0_prime);
  for (int k = 0; k < iterations; ++k) {
    const Eigen::MatrixXd& qp = out.q.back();
    const Eigen::MatrixXd& pik = out.policies.back();
    // argmax <pi, Q'> - tau alpha KL(pi||pi_k) - (1-tau) alpha KL(pi||pi_beta)
    const Eigen::MatrixXd pi = RowSoftmax(
        (qp + tau * alpha * pik.array().log().matrix() + (1.0 - tau) * alpha * log_beta) / alpha);
    const Eigen::VectorXd v =
        RowDot(pi, qp) - tau * alpha * RowKl(pi, pik) - (1.0 - tau) * alpha * RowKl(pi, behaviour);
    out.q.push_back(rewards + Backup(mdp, v));
    out.policies.push_back(pi);
  }
  return out;
}

SoftOptimum ImplicitTrustViLimit(const tabular::TabularMdp& mdp,
                                 const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                                 const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha,
                                 double tau) {
  CheckCoefficients(alpha, tau);
  CheckShape(mdp, rewards, "rewards");
  CheckBehaviour(mdp, behaviour);
  const double lambda = alpha * (1.0 - tau);
  const Eigen::MatrixXd r_hat = rewards + lambda * behaviour.array().log().matrix();
  tabular::SoftValueOptions o;
  o.method = tabular::SoftValueMethod::kPolicyIteration;
  o.tolerance = 1e-12;
  const tabular::SoftValues sv = tabular::SolveSoftValues(mdp, r_hat / lambda, o);
  SoftOptimum out;
  out.policy = sv.policy;
  out.q = lambda * sv.q;
  out.v = lambda * sv.v;
  out.value = mdp.initial.dot(out.v);
  return out;
}

double SoftReturn(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                  const Eigen::Ref<const Eigen::MatrixXd>& pi, double lambda) {
  CheckShape(mdp, rewards, "rewards");
  tabular::CheckPolicy(mdp, pi);
  Eigen::MatrixXd r = rewards;
  for (int s = 0; s < pi.rows(); ++s)
    for (int a = 0; a < pi.cols(); ++a)
      if (pi(s, a) > 0.0) r(s, a) -= lambda * std::log(pi(s, a));
  return tabular::EvaluatePolicy(mdp, pi, r).expected_return;
}

double Theorem2Bound(double gamma, int k, double alpha, double tau, double r_hat_max,
                     int num_actions, Theorem2Form form) {
  const double lambda = alpha * (1.0 - tau);
  const double scale = r_hat_max + lambda * std::log(static_cast<double>(num_actions));
  if (form == Theorem2Form::kDerivation) {
    // gamma^k sum_j (tau / gamma)^j written as sum_j gamma^(k - j) tau^j (defined at gamma = 0).
    double sum = 0.0;
    for (int j = 1; j <= k; ++j) sum += std::pow(gamma, k - j) * std::pow(tau, j);
    return 2.0 / (1.0 - gamma) * (std::pow(gamma, k) / (1.0 - gamma) + sum) * scale;
  }
  double sum = 0.0, term = 1.0;
  for (int j = 1; j <= k; ++j) {
    term *= tau / lambda;
    sum += term;
  }
  return 2.0 * std::pow(gamma, k) / (1.0 - gamma) * (1.0 / (1.0 - gamma) + sum) *
         (r_hat_max + lambda * std::log(static_cast<double>(num_actions)));
}

OfflineMdp SampleOfflineMdp(const tabular::TabularMdp& truth,
                            const Eigen::Ref<const Eigen::MatrixXd>& behaviour, int transitions,
                            double smoothing, double unseen_reward, std::uint64_t seed) {
  tabular::CheckPolicy(truth, behaviour);
  if (transitions < 1)
    throw Error("transitions = " + std::to_string(transitions) + ": must be >= 1");
  if (!(smoothing > 0.0) || !std::isfinite(smoothing))
    throw Error("smoothing = " + std::to_string(smoothing) + ": must be finite and > 0");
  const int S = truth.num_states, A = truth.num_actions;
  const Eigen::MatrixXd occupancy = tabular::DiscountedOccupancy(truth, behaviour);
  Eigen::VectorXd sa_probs(static_cast<Eigen::Index>(S) * A);
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) sa_probs(truth.Row(s, a)) = occupancy(s, a);
  sa_probs /= sa_probs.sum();
  const Eigen::MatrixXd r = truth.Rewards();
  auto rng = base::MakeGenerator(base::StreamSeed(seed, base::Stream::kOfflineData, 0));
  Eigen::MatrixXd counts = Eigen::MatrixXd::Zero(S, A);
  Eigen::MatrixXd next_counts = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(S) * A, S);
  for (int i = 0; i < transitions; ++i) {
    const int row = base::SampleIndex(sa_probs, rng);
    Eigen::VectorXd p = Eigen::VectorXd::Zero(S);
    for (tabular::TabularMdp::SparseMatrix::InnerIterator it(truth.transitions, row); it; ++it)
      p(it.col()) = it.value();
    const int next = base::SampleIndex(p / p.sum(), rng);
    counts(row / A, row % A) += 1.0;
    next_counts(row, next) += 1.0;
  }
  OfflineMdp out;
  out.counts = counts;
  out.mdp.num_states = S;
  out.mdp.num_actions = A;
  out.mdp.gamma = truth.gamma;
  out.mdp.initial = truth.initial;
  out.mdp.theta.resize(static_cast<Eigen::Index>(S) * A);
  std::vector<Eigen::Triplet<double>> triplets;
  int visited = 0;
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) {
      const Eigen::Index row = truth.Row(s, a);
      if (counts(s, a) > 0.0) {
        ++visited;
        out.mdp.theta(row) = r(s, a);
        for (int t = 0; t < S; ++t)
          if (next_counts(row, t) > 0.0)
            triplets.emplace_back(row, t, next_counts(row, t) / counts(s, a));
      } else {
        out.mdp.theta(row) = unseen_reward;
        triplets.emplace_back(row, s, 1.0);
      }
    }
  out.mdp.transitions.resize(static_cast<Eigen::Index>(S) * A, S);
  out.mdp.transitions.setFromTriplets(triplets.begin(), triplets.end());
  out.mdp.Validate();
  out.coverage = static_cast<double>(visited) / (static_cast<double>(S) * A);
  out.behaviour.resize(S, A);
  for (int s = 0; s < S; ++s) {
    const double n = counts.row(s).sum();
    for (int a = 0; a < A; ++a)
      out.behaviour(s, a) = (counts(s, a) + smoothing) / (n + A * smoothing);
  }
  return out;
}

}  // namespace rkhs::search
