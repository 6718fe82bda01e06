// Sparse solves with the policy matrix I - gamma P_pi^T: a fixed sparsity pattern, one UMFPACK
// symbolic analysis, a numeric factorization per policy, and both the plain and the transposed
// solve from each factorization.
#include "rkhs/tabular/occupancy_solver.hpp"

#include <Eigen/Sparse>
#include <Eigen/UmfPackSupport>
#include <algorithm>
#include <chrono>
#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::tabular {
namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The index of entry (row, col) in a compressed column-major matrix (it must exist).
Eigen::Index Find(const Eigen::SparseMatrix<double>& m, Eigen::Index row, Eigen::Index col) {
  const int* begin = m.innerIndexPtr() + m.outerIndexPtr()[col];
  const int* end = m.innerIndexPtr() + m.outerIndexPtr()[col + 1];
  const int* it = std::lower_bound(begin, end, static_cast<int>(row));
  RKHS_CHECK(it != end && *it == row, "pattern entry missing");
  return it - m.innerIndexPtr();
}

}  // namespace

// Eigen's UMFPACK wrapper with the transposed solve (UMFPACK_At) on the same factorization; a
// name of this file's own rather than an anonymous one, because OccupancySolver::Impl holds one.
namespace occupancy_solver_internal {
class Umfpack : public Eigen::UmfPackLU<Eigen::SparseMatrix<double>> {
 public:
  bool SolveTransposed(const Eigen::VectorXd& b, Eigen::VectorXd& x) const {
    x.resize(b.size());
    double info[UMFPACK_INFO];
    const int status = umfpack_di_solve(UMFPACK_At, mp_matrix.outerIndexPtr(),
                                        mp_matrix.innerIndexPtr(), mp_matrix.valuePtr(), x.data(),
                                        b.data(), m_numeric, m_control.data(), info);
    return status == UMFPACK_OK;
  }
};

}  // namespace occupancy_solver_internal

struct OccupancySolver::Impl {
  Eigen::SparseMatrix<double> m;       // I - gamma P_pi^T, column-major, fixed pattern
  std::vector<Eigen::Index> entry;     // value index in m of each nonzero of P (row-major order)
  std::vector<Eigen::Index> diagonal;  // value index of m(s, s)
  occupancy_solver_internal::Umfpack lu;
  Eigen::MatrixXd policy;  // the policy of the current factorization (empty: none)
};

OccupancySolver::~OccupancySolver() = default;

OccupancySolver::OccupancySolver(const TabularMdp& mdp)
    : mdp_(&mdp), impl_(std::make_unique<Impl>()) {
  Eigen::SparseMatrix<double>& m = impl_->m;
  std::vector<Eigen::Index>& entry = impl_->entry;
  std::vector<Eigen::Index>& diagonal = impl_->diagonal;
  auto& lu = impl_->lu;
  const auto t0 = std::chrono::steady_clock::now();
  const int ns = mdp.num_states, na = mdp.num_actions;
  // m(s', s) = [s' = s] - gamma sum_a pi(a|s) P(s'|s, a): column s holds the next states of s.
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<std::size_t>(mdp.transitions.nonZeros() + ns));
  for (int s = 0; s < ns; ++s) {
    triplets.emplace_back(s, s, 1.0);
    for (int a = 0; a < na; ++a)
      for (TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions, mdp.Row(s, a)); it; ++it)
        triplets.emplace_back(static_cast<int>(it.col()), s, 1.0);
  }
  m.resize(ns, ns);
  m.setFromTriplets(triplets.begin(), triplets.end());
  m.makeCompressed();
  entry.reserve(static_cast<std::size_t>(mdp.transitions.nonZeros()));
  for (int s = 0; s < ns; ++s)
    for (int a = 0; a < na; ++a)
      for (TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions, mdp.Row(s, a)); it; ++it)
        entry.push_back(Find(m, it.col(), s));
  diagonal.resize(static_cast<std::size_t>(ns));
  for (int s = 0; s < ns; ++s) diagonal[static_cast<std::size_t>(s)] = Find(m, s, s);
  lu.analyzePattern(m);
  if (lu.info() != Eigen::Success) throw Error("OccupancySolver: UMFPACK symbolic analysis failed");
  analyze_seconds_ = Since(t0);
}

bool OccupancySolver::factorized() const { return impl_->policy.size() > 0; }

const Eigen::MatrixXd& OccupancySolver::factorized_policy() const { return impl_->policy; }

void OccupancySolver::Factorize(const Eigen::Ref<const Eigen::MatrixXd>& pi) {
  const TabularMdp& mdp = *mdp_;
  CheckPolicy(mdp, pi);
  if (factorized() && impl_->policy == pi) return;
  Eigen::SparseMatrix<double>& m = impl_->m;
  const std::vector<Eigen::Index>& entry = impl_->entry;
  const std::vector<Eigen::Index>& diagonal = impl_->diagonal;
  auto& lu = impl_->lu;
  const auto t0 = std::chrono::steady_clock::now();
  impl_->policy.resize(0, 0);
  double* values = m.valuePtr();
  std::fill(values, values + m.nonZeros(), 0.0);
  for (std::size_t s = 0; s < diagonal.size(); ++s) values[diagonal[s]] = 1.0;
  std::size_t k = 0;
  for (int s = 0; s < mdp.num_states; ++s)
    for (int a = 0; a < mdp.num_actions; ++a) {
      const double w = mdp.gamma * pi(s, a);
      for (TabularMdp::SparseMatrix::InnerIterator it(mdp.transitions, mdp.Row(s, a)); it; ++it)
        values[entry[k++]] -= w * it.value();
    }
  lu.factorize(m);
  if (lu.info() != Eigen::Success) throw Error("OccupancySolver: UMFPACK factorization failed");
  impl_->policy = pi;
  ++factorizations_;
  factorize_seconds_ += Since(t0);
}

Eigen::VectorXd OccupancySolver::SolveOccupancySystem(
    const Eigen::Ref<const Eigen::VectorXd>& b) const {
  RKHS_CHECK(factorized(), "OccupancySolver: solve before Factorize");
  RKHS_CHECK(b.size() == mdp_->num_states, "OccupancySolver: right-hand side size");
  const auto t0 = std::chrono::steady_clock::now();
  Eigen::VectorXd x = impl_->lu.solve(Eigen::VectorXd(b));
  ++solves_;
  solve_seconds_ += Since(t0);
  if (!x.allFinite()) throw Error("OccupancySolver: the solve returned non-finite values");
  return x;
}

Eigen::VectorXd OccupancySolver::SolveEvaluation(const Eigen::Ref<const Eigen::VectorXd>& b) const {
  RKHS_CHECK(factorized(), "OccupancySolver: solve before Factorize");
  RKHS_CHECK(b.size() == mdp_->num_states, "OccupancySolver: right-hand side size");
  const auto t0 = std::chrono::steady_clock::now();
  Eigen::VectorXd x;
  if (!impl_->lu.SolveTransposed(Eigen::VectorXd(b), x))
    throw Error("OccupancySolver: UMFPACK's transposed solve failed");
  ++solves_;
  solve_seconds_ += Since(t0);
  if (!x.allFinite()) throw Error("OccupancySolver: the solve returned non-finite values");
  return x;
}

Eigen::VectorXd OccupancySolver::SolveState(const Eigen::Ref<const Eigen::MatrixXd>& pi) {
  Factorize(pi);
  return SolveOccupancySystem((1.0 - mdp_->gamma) * mdp_->initial);
}

}  // namespace rkhs::tabular
