#include "rkhs/policy/landmark_span.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::policy {
namespace {

using Clock = std::chrono::steady_clock;
using Index = Eigen::Index;

// Eigen's threaded GEMM and LU split their work by the thread count, and the split changes the
// rounding (the row tiles' remainder paths): alpha differed by 3e-7 relative between 1 and 2
// threads on a 4000-transition replay. The landmark code therefore runs Eigen on the calling
// thread only (the OpenMP thread count is a per-thread setting: other threads are unaffected)
// and threads its large products itself, over fixed column chunks. Kernel::Gram (each entry a
// function of its inputs) keeps its own threads.
class SerialEigen {
 public:
  SerialEigen() : threads_(base::Threads()) { omp_set_num_threads(1); }
  ~SerialEigen() { omp_set_num_threads(threads_); }
  SerialEigen(const SerialEigen&) = delete;
  SerialEigen& operator=(const SerialEigen&) = delete;
  int threads() const { return threads_; }

 private:
  int threads_;
};

// out += scale X^T Y, by fixed chunks of Y's columns (each chunk one serial GEMM): the same
// arithmetic for every thread count.
constexpr Index kColumnChunk = 64;
void AddTransposeProduct(const Eigen::Ref<const Eigen::MatrixXd>& X,
                         const Eigen::Ref<const Eigen::MatrixXd>& Y, double scale,
                         Eigen::Ref<Eigen::MatrixXd> out, int threads) {
  const Index chunks = (Y.cols() + kColumnChunk - 1) / kColumnChunk;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index c = 0; c < chunks; ++c) {
    const Index j0 = c * kColumnChunk, w = std::min(kColumnChunk, Y.cols() - j0);
    out.middleCols(j0, w).noalias() += scale * (X.transpose() * Y.middleCols(j0, w));
  }
}

// A fit is reported converged when the whitened system's relative residual is below this
// (a partial-pivot LU of a system with condition <= 1e6 leaves ~1e-10).
constexpr double kResidualTolerance = 1e-8;

// Forward substitution with the top-left m x m part of the lower factor L: c = L^-1 k.
Eigen::VectorXd ForwardSolve(const Eigen::MatrixXd& L, Index m, const Eigen::VectorXd& k) {
  return L.topLeftCorner(m, m).triangularView<Eigen::Lower>().solve(k);
}

// Appends the state s (in the kernel's coordinates) to a Cholesky factor L (capacity doubled as
// needed) of the Gram of `rows` given c = L^-1 k(rows, s) and the residual delta > 0.
void ExtendCholesky(Eigen::MatrixXd& L, Index m, const Eigen::VectorXd& c, double delta) {
  if (L.rows() <= m) {
    const Index cap = std::max<Index>(16, 2 * L.rows());
    Eigen::MatrixXd grown = Eigen::MatrixXd::Zero(cap, cap);
    grown.topLeftCorner(m, m) = L.topLeftCorner(m, m);
    L.swap(grown);
  }
  L.row(m).head(m) = c.transpose();
  L(m, m) = std::sqrt(delta);
}

}  // namespace

const base::OptionSchema<LandmarkOptions>& LandmarkOptions::Schema() {
  using O = LandmarkOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("ald_threshold", &O::ald_threshold,
               "ALD threshold nu: a pair becomes an atom when k(s,s) - k^T K^-1 k > nu",
               base::FiniteAbove(0.0))
          .Add("max_size", &O::max_size, "most atoms over all actions (m_max)",
               base::InRange(1, 100'000))
          .Add("when_full", &O::when_full, "what the dictionary does at max_size atoms")
          .Add("replace_per_iteration", &O::replace_per_iteration,
               "when_full = replace: most atoms replaced per iteration", base::InRange(1, 100'000))
          .Add("replace_mass_ratio", &O::replace_mass_ratio,
               "when_full = replace: a miss replaces an atom when its replayed data mass is at "
               "least this many times the atom's",
               base::FiniteAtLeast(1.0))
          .Add("replace_max_kl", &O::replace_max_kl,
               "when_full = replace: most mean KL(pi' || pi) on the batch's states a replacement "
               "may cost (the trades are halved until it holds) [nats]",
               base::FiniteAbove(0.0))
          .Add("max_cache_gib", &O::max_cache_gib,
               "bound on the cached features (16 n_replay m_max bytes) [GiB]",
               base::FiniteAbove(0.0));
  return schema;
}

// ---- LandmarkDictionary ----
LandmarkDictionary::LandmarkDictionary(kernels::Kernel state_kernel, int num_actions,
                                       Eigen::Index dim, double threshold, int capacity)
    : kernel_(std::move(state_kernel)),
      num_actions_(num_actions),
      threshold_(threshold),
      capacity_(capacity) {
  if (num_actions < 1 || dim < 1 || !(threshold > 0.0) || capacity < 1)
    throw Error("LandmarkDictionary: num_actions = " + std::to_string(num_actions) +
                ", dim = " + std::to_string(dim) + ", threshold = " + std::to_string(threshold) +
                ", capacity = " + std::to_string(capacity) + " (need >= 1, >= 1, > 0 and >= 1)");
  Z_.resize(std::min<Index>(capacity, 64), dim);
  blocks_.resize(static_cast<size_t>(num_actions));
  L_.resize(static_cast<size_t>(num_actions));
}

double LandmarkDictionary::Projection(const Eigen::Ref<const Eigen::VectorXd>& s, int a,
                                      Eigen::VectorXd& c) const {
  const std::vector<Index>& blk = blocks_[static_cast<size_t>(a)];
  const Index m = static_cast<Index>(blk.size());
  const double kss = kernel_(s, s);
  c.resize(m);
  if (m == 0) return kss;
  for (Index j = 0; j < m; ++j) c[j] = kernel_(Z_.row(blk[static_cast<size_t>(j)]).transpose(), s);
  c = ForwardSolve(L_[static_cast<size_t>(a)], m, c);
  return kss - c.squaredNorm();
}

double LandmarkDictionary::Residual(const Eigen::Ref<const Eigen::VectorXd>& s, int a) const {
  RKHS_CHECK(a >= 0 && a < num_actions_, "LandmarkDictionary::Residual: action in range");
  Eigen::VectorXd c;
  return Projection(s, a, c);
}

bool LandmarkDictionary::Offer(const Eigen::Ref<const Eigen::VectorXd>& s, int a) {
  if (a < 0 || a >= num_actions_)
    throw Error("LandmarkDictionary::Offer: action " + std::to_string(a) + " not in [0, " +
                std::to_string(num_actions_) + ")");
  if (full()) return false;
  std::vector<Index>& blk = blocks_[static_cast<size_t>(a)];
  const Index m = static_cast<Index>(blk.size());
  Eigen::VectorXd c;
  const double delta = Projection(s, a, c);
  if (!(delta > threshold_)) return false;
  const Index pos = size();
  if (Z_.rows() <= pos)
    Z_.conservativeResize(std::min<Index>(capacity_, 2 * Z_.rows()), Eigen::NoChange);
  Z_.row(pos) = s.transpose();
  atom_action_.push_back(a);
  ExtendCholesky(L_[static_cast<size_t>(a)], m, c, delta);
  blk.push_back(pos);
  ++version_;
  return true;
}

void LandmarkDictionary::Seed(const Eigen::Ref<const Eigen::MatrixXd>& states,
                              const std::vector<int>& actions) {
  if (static_cast<Index>(actions.size()) != states.rows() || states.cols() != Z_.cols())
    throw Error("LandmarkDictionary::Seed: " + std::to_string(states.rows()) + " x " +
                std::to_string(states.cols()) + " atom states with " +
                std::to_string(actions.size()) + " actions (dimension " +
                std::to_string(Z_.cols()) + ")");
  if (size() + states.rows() > capacity_)
    throw Error("LandmarkDictionary::Seed: " + std::to_string(size() + states.rows()) +
                " atoms exceed the capacity " + std::to_string(capacity_));
  for (Index l = 0; l < states.rows(); ++l) {
    const int a = actions[static_cast<size_t>(l)];
    if (a < 0 || a >= num_actions_)
      throw Error("LandmarkDictionary::Seed: atom " + std::to_string(l) + " has action " +
                  std::to_string(a) + ", not in [0, " + std::to_string(num_actions_) + ")");
    std::vector<Index>& blk = blocks_[static_cast<size_t>(a)];
    const Index m = static_cast<Index>(blk.size());
    Eigen::VectorXd c;
    const double delta = Projection(states.row(l).transpose(), a, c);
    if (!(delta > 0.0))
      throw Error("LandmarkDictionary::Seed: atom " + std::to_string(l) + " (action " +
                  std::to_string(a) + ") has residual " + base::FormatReal(delta) +
                  " against the atoms before it (repeated?)");
    const Index pos = size();
    if (Z_.rows() <= pos)
      Z_.conservativeResize(std::min<Index>(capacity_, std::max<Index>(2 * Z_.rows(), pos + 1)),
                            Eigen::NoChange);
    Z_.row(pos) = states.row(l);
    atom_action_.push_back(a);
    ExtendCholesky(L_[static_cast<size_t>(a)], m, c, delta);
    blk.push_back(pos);
    ++version_;
  }
}

void LandmarkDictionary::Remove(const std::vector<Index>& positions) {
  std::vector<char> gone(static_cast<size_t>(size()), 0);
  for (Index p : positions) {
    if (p < 0 || p >= size() || gone[static_cast<size_t>(p)])
      throw Error("LandmarkDictionary::Remove: position " + std::to_string(p) +
                  " out of range [0, " + std::to_string(size()) + ") or repeated");
    gone[static_cast<size_t>(p)] = 1;
  }
  if (positions.empty()) return;
  const SerialEigen serial;  // LLT's blocked products would split by the thread count
  std::vector<char> changed(static_cast<size_t>(num_actions_), 0);
  Index w = 0;
  std::vector<int> actions;
  actions.reserve(atom_action_.size() - positions.size());
  for (Index l = 0; l < size(); ++l) {
    if (gone[static_cast<size_t>(l)]) {
      changed[static_cast<size_t>(atom_action_[static_cast<size_t>(l)])] = 1;
      continue;
    }
    if (w != l) Z_.row(w) = Z_.row(l);
    actions.push_back(atom_action_[static_cast<size_t>(l)]);
    ++w;
  }
  atom_action_ = std::move(actions);
  for (auto& blk : blocks_) blk.clear();
  for (Index l = 0; l < size(); ++l)
    blocks_[static_cast<size_t>(atom_action_[static_cast<size_t>(l)])].push_back(l);
  for (int a = 0; a < num_actions_; ++a) {
    if (!changed[static_cast<size_t>(a)]) continue;
    const std::vector<Index>& blk = blocks_[static_cast<size_t>(a)];
    const Index m = static_cast<Index>(blk.size());
    Eigen::MatrixXd& L = L_[static_cast<size_t>(a)];
    if (m == 0) continue;
    const Eigen::MatrixXd Za = Z_(blk, Eigen::all);
    Eigen::MatrixXd K(m, m);
    kernel_.Gram(Za, Za, K);
    Eigen::LLT<Eigen::MatrixXd> llt(K);
    if (llt.info() != Eigen::Success)
      throw Error("LandmarkDictionary::Remove: the remaining atoms' Gram is not positive definite");
    L.topLeftCorner(m, m) = llt.matrixL();
  }
  ++version_;
  ++removals_;
}

Eigen::MatrixXd LandmarkDictionary::Cholesky(int a) const {
  const Index m = static_cast<Index>(block(a).size());
  if (m == 0) return Eigen::MatrixXd(0, 0);
  return L_[static_cast<size_t>(a)].topLeftCorner(m, m).triangularView<Eigen::Lower>();
}

// ---- the replacement step ----
namespace {

// f(s_i, a) = sum_{l in block a} theta_l k(s_i, z_l) at states in the kernel's coordinates.
Eigen::MatrixXd LogitsAt(const LandmarkDictionary& dict, const Eigen::VectorXd& theta,
                         const Eigen::Ref<const Eigen::MatrixXd>& states) {
  Eigen::MatrixXd X(states.rows(), dict.size());
  if (dict.size() > 0) dict.kernel().Gram(states, dict.states(), X);
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(dict.size(), dict.num_actions());
  for (Index l = 0; l < dict.size(); ++l) C(l, dict.actions()[static_cast<size_t>(l)]) = theta[l];
  return X * C;
}

// Trades out[j] -> chosen[j] in dict and projects theta (see ReplaceAtoms); returns the kept
// positions.
std::vector<Index> Trade(LandmarkDictionary& dict, const std::vector<Index>& out,
                         const std::vector<Index>& chosen,
                         const Eigen::Ref<const Eigen::MatrixXd>& candidate_states,
                         const std::vector<int>& candidate_actions, Eigen::VectorXd& theta) {
  const Index m = dict.size();
  // The old blocks (states and coefficients) of the actions that lose atoms.
  const int A = dict.num_actions();
  std::vector<char> loses(static_cast<size_t>(A), 0);
  for (Index l : out) loses[static_cast<size_t>(dict.actions()[static_cast<size_t>(l)])] = 1;
  std::vector<Eigen::MatrixXd> old_states(static_cast<size_t>(A));
  std::vector<Eigen::VectorXd> old_theta(static_cast<size_t>(A));
  for (int a = 0; a < A; ++a) {
    if (!loses[static_cast<size_t>(a)]) continue;
    old_states[static_cast<size_t>(a)] = dict.states()(dict.block(a), Eigen::all);
    old_theta[static_cast<size_t>(a)] = theta(dict.block(a));
  }
  std::vector<char> gone(static_cast<size_t>(m), 0);
  for (Index l : out) gone[static_cast<size_t>(l)] = 1;
  std::vector<Index> kept;
  for (Index l = 0; l < m; ++l)
    if (!gone[static_cast<size_t>(l)]) kept.push_back(l);
  dict.Remove(out);
  // Each thinned candidate passes ALD against fewer atoms (a residual against a subset is no
  // smaller); should rounding in the refactored block still refuse one at the threshold, its
  // slot stays free for the next batch's offers.
  for (Index i : chosen)
    dict.Offer(candidate_states.row(i).transpose(), candidate_actions[static_cast<size_t>(i)]);
  // theta in the new insertion order: kept atoms keep theirs, added ones start at 0; then the
  // blocks that lost atoms are replaced by the RKHS projection of their old f_a.
  Eigen::VectorXd next = Eigen::VectorXd::Zero(dict.size());
  for (size_t j = 0; j < kept.size(); ++j) next[static_cast<Index>(j)] = theta[kept[j]];
  for (int a = 0; a < A; ++a) {
    if (!loses[static_cast<size_t>(a)]) continue;
    const std::vector<Index>& blk = dict.block(a);
    if (blk.empty()) continue;
    const Eigen::MatrixXd Znew = dict.states()(blk, Eigen::all);
    Eigen::MatrixXd Kno(Znew.rows(), old_states[static_cast<size_t>(a)].rows());
    dict.kernel().Gram(Znew, old_states[static_cast<size_t>(a)], Kno);
    const Eigen::MatrixXd L = dict.Cholesky(a);
    Eigen::VectorXd c = Kno * old_theta[static_cast<size_t>(a)];  // f_a at the new atoms
    L.triangularView<Eigen::Lower>().solveInPlace(c);
    L.triangularView<Eigen::Lower>().transpose().solveInPlace(c);
    next(blk) = c;
  }
  theta = std::move(next);
  return kept;
}

}  // namespace

Replacement ReplaceAtoms(LandmarkDictionary& dict, const Eigen::VectorXd& atom_mass,
                         const Eigen::Ref<const Eigen::MatrixXd>& candidate_states,
                         const std::vector<int>& candidate_actions,
                         const Eigen::VectorXd& candidate_mass, double ratio, int budget,
                         const Eigen::Ref<const Eigen::MatrixXd>& check_states, double max_kl,
                         Eigen::VectorXd& theta) {
  const Index m = dict.size(), nc = candidate_states.rows();
  if (atom_mass.size() != m || theta.size() != m ||
      static_cast<Index>(candidate_actions.size()) != nc || candidate_mass.size() != nc ||
      budget < 0 || !(ratio >= 1.0) || !(max_kl > 0.0))
    throw Error("ReplaceAtoms: " + std::to_string(atom_mass.size()) + " masses and " +
                std::to_string(theta.size()) + " coefficients for " + std::to_string(m) +
                " atoms; " + std::to_string(candidate_actions.size()) + " actions and " +
                std::to_string(candidate_mass.size()) + " masses for " + std::to_string(nc) +
                " candidates; budget " + std::to_string(budget) + ", ratio " +
                std::to_string(ratio) + ", max_kl " + std::to_string(max_kl) +
                " (need >= 0, >= 1, > 0)");
  Replacement rep;
  const SerialEigen serial;
  // The candidates, heaviest first, thinned by ALD on top of the dictionary (a copy with room).
  std::vector<Index> order(static_cast<size_t>(nc));
  for (Index i = 0; i < nc; ++i) order[static_cast<size_t>(i)] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](Index i, Index j) { return candidate_mass[i] > candidate_mass[j]; });
  std::vector<Index> chosen;
  if (nc > 0 && budget > 0) {
    LandmarkDictionary probe(dict, static_cast<int>(m + std::min<Index>(nc, budget)));
    for (Index i : order) {
      if (static_cast<Index>(chosen.size()) >= budget) break;
      if (probe.Offer(candidate_states.row(i).transpose(),
                      candidate_actions[static_cast<size_t>(i)]))
        chosen.push_back(i);
    }
  }
  // The atoms, lightest first (stable: the older first), paired with the chosen candidates.
  std::vector<Index> light(static_cast<size_t>(m));
  for (Index l = 0; l < m; ++l) light[static_cast<size_t>(l)] = l;
  std::stable_sort(light.begin(), light.end(),
                   [&](Index i, Index j) { return atom_mass[i] < atom_mass[j]; });
  std::vector<Index> out;
  for (size_t j = 0; j < chosen.size() && j < light.size(); ++j) {
    if (!(candidate_mass[chosen[j]] >= ratio * atom_mass[light[j]])) break;
    out.push_back(light[j]);
  }
  // The trades, halved while the policy moves more than max_kl at the check states.
  const Eigen::MatrixXd before =
      check_states.rows() > 0 ? LogitsAt(dict, theta, check_states) : Eigen::MatrixXd();
  for (size_t t = out.size(); t > 0; t /= 2) {
    ++rep.attempts;
    LandmarkDictionary d = dict;
    Eigen::VectorXd th = theta;
    const std::vector<Index> o(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(t));
    const std::vector<Index> c(chosen.begin(), chosen.begin() + static_cast<std::ptrdiff_t>(t));
    std::vector<Index> kept = Trade(d, o, c, candidate_states, candidate_actions, th);
    const double kl = before.size() > 0 ? MeanKl(LogitsAt(d, th, check_states), before) : 0.0;
    if (kl <= max_kl) {
      dict = std::move(d);
      theta = std::move(th);
      rep.kept = std::move(kept);
      rep.removed = static_cast<Index>(t);
      rep.kl = kl;
      return rep;
    }
  }
  for (Index l = 0; l < m; ++l) rep.kept.push_back(l);
  return rep;
}

LandmarkDictionary::LandmarkDictionary(const LandmarkDictionary& other, int capacity)
    : LandmarkDictionary(other) {
  if (capacity < other.size())
    throw Error("LandmarkDictionary: capacity " + std::to_string(capacity) + " below its " +
                std::to_string(other.size()) + " atoms");
  capacity_ = capacity;
}

// ---- LandmarkSpanFit ----
LandmarkSpanFit::LandmarkSpanFit(int num_actions, kernels::Standardizer standardizer, double lambda,
                                 double gamma)
    : num_actions_(num_actions),
      standardizer_(std::move(standardizer)),
      lambda_(lambda),
      gamma_(gamma) {
  if (num_actions < 1 || standardizer_.dim() < 1 || !(lambda >= 0.0) || !std::isfinite(lambda) ||
      !(gamma >= 0.0 && gamma < 1.0))
    throw Error("LandmarkSpanFit: num_actions = " + std::to_string(num_actions) +
                ", dim = " + std::to_string(standardizer_.dim()) +
                ", lambda = " + std::to_string(lambda) + ", gamma = " + std::to_string(gamma) +
                " (need >= 1, >= 1, finite >= 0, in [0, 1))");
  S_.assign(static_cast<size_t>(num_actions), Eigen::MatrixXd());
}

void LandmarkSpanFit::EnableStateValue(double threshold) {
  if (!(threshold > 0.0)) throw Error("LandmarkSpanFit::EnableStateValue: threshold must be > 0");
  if (!batches_.empty() || m_ > 0)
    throw Error("LandmarkSpanFit::EnableStateValue: must be called before the first batch");
  state_value_ = true;
  v_threshold_ = threshold;
}

double LandmarkSpanFit::cache_bytes() const { return 16.0 * static_cast<double>(total_ * m_); }

void LandmarkSpanFit::AddBatch(const LandmarkDictionary& dict, base::Transitions batch) {
  if (dict.version() != version_ || !sums_valid_)
    throw Error("LandmarkSpanFit::AddBatch: the dictionary changed since the last Sync");
  if (batch.num_actions != num_actions_ || batch.dim() != standardizer_.dim())
    throw Error("LandmarkSpanFit::AddBatch: batch with " + std::to_string(batch.num_actions) +
                " actions and dimension " + std::to_string(batch.dim()) + " (expected " +
                std::to_string(num_actions_) + ", " + std::to_string(standardizer_.dim()) + ")");
  // Rows grouped by action (stable): every per-action product then reads a contiguous block.
  const Index n = batch.size();
  std::vector<Index> order(static_cast<size_t>(n));
  for (Index i = 0; i < n; ++i) order[static_cast<size_t>(i)] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](Index i, Index j) { return batch.actions[i] < batch.actions[j]; });
  Batch b;
  b.data.num_actions = batch.num_actions;
  b.data.states = batch.states(order, Eigen::all);
  b.data.next_states = batch.next_states(order, Eigen::all);
  b.data.actions = batch.actions(order);
  b.data.rewards = batch.rewards(order);
  b.data.done = batch.done(order);
  if (batch.has_next_actions()) b.data.next_actions = batch.next_actions(order);
  if (batch.has_next_action_probs())
    b.data.next_action_probs = batch.next_action_probs(order, Eigen::all);
  b.row_begin.assign(static_cast<size_t>(num_actions_) + 1, 0);
  for (Index i = 0; i < n; ++i) ++b.row_begin[static_cast<size_t>(b.data.actions[i]) + 1];
  for (int a = 0; a < num_actions_; ++a)
    b.row_begin[static_cast<size_t>(a) + 1] += b.row_begin[static_cast<size_t>(a)];
  b.S = standardizer_.Apply(b.data.states);
  b.Sn = standardizer_.Apply(b.data.next_states);
  b.kss.resize(b.S.rows());
  for (Index i = 0; i < b.S.rows(); ++i)
    b.kss[i] = dict.kernel()(b.S.row(i).transpose(), b.S.row(i).transpose());
  const Eigen::MatrixXd Z = dict.states();
  b.X.resize(b.S.rows(), m_);
  b.Xn.resize(b.S.rows(), m_);
  if (m_ > 0 && n > 0) {
    dict.kernel().Gram(b.S, Z, b.X);
    dict.kernel().Gram(b.Sn, Z, b.Xn);
  }
  AddSums(dict, b, 1.0);
  total_ += b.data.size();
  batches_.push_back(std::move(b));
}

void LandmarkSpanFit::Sync(const LandmarkDictionary& dict) {
  const Index m = dict.size();
  if (dict.version() == version_ && sums_valid_) return;
  // A fit that cached nothing yet may start on any dictionary.
  if ((dict.removals() != removals_ && (m_ > 0 || !batches_.empty())) || m < m_)
    throw Error("LandmarkSpanFit::Sync: atoms were removed since the last Sync (Retain first)");
  if (m > m_) {
    const Eigen::MatrixXd Znew = dict.states().middleRows(m_, m - m_);
    for (Batch& b : batches_) {
      const Index n = b.S.rows();
      b.X.conservativeResize(n, m);
      b.Xn.conservativeResize(n, m);
      if (n == 0) continue;
      dict.kernel().Gram(b.S, Znew, b.X.rightCols(m - m_));
      dict.kernel().Gram(b.Sn, Znew, b.Xn.rightCols(m - m_));
    }
  }
  m_ = m;
  if (state_value_) {
    // Offer the atoms' states not yet offered to the state-value dictionary (ALD on states).
    if (!v_dict_)
      v_dict_.emplace(dict.kernel(), 1, dict.states().cols(), v_threshold_,
                      std::numeric_limits<int>::max());
    const Eigen::MatrixXd Z = dict.states();
    for (Index l = v_offered_; l < m; ++l)
      if (v_dict_->Offer(Z.row(l).transpose(), 0)) v_atoms_.push_back(l);
  }
  v_offered_ = m;
  // After a Retain the kept sums are extended, and recomputed from scratch every kMaxExtensions
  // times (the downdates of Evict and the extensions round differently from a fresh sum).
  constexpr int kMaxExtensions = 32;
  if (extend_sums_ && extensions_ < kMaxExtensions) {
    ExtendSums(dict);
    ++extensions_;
  } else {
    RecomputeSums(dict);
    extensions_ = 0;
  }
  extend_sums_ = false;
  actions_ = dict.actions();
  sums_valid_ = true;
  version_ = dict.version();
  removals_ = dict.removals();
}

void LandmarkSpanFit::Retain(const LandmarkDictionary& dict, const std::vector<Index>& kept) {
  const Index r = static_cast<Index>(kept.size());
  if (dict.size() < r)
    throw Error("LandmarkSpanFit::Retain: " + std::to_string(r) +
                " kept atoms for a dictionary of " + std::to_string(dict.size()) +
                " (call it right after the removal)");
  for (Index j = 0; j < r; ++j)
    if (kept[static_cast<size_t>(j)] < 0 || kept[static_cast<size_t>(j)] >= m_ ||
        (j > 0 && kept[static_cast<size_t>(j)] <= kept[static_cast<size_t>(j - 1)]))
      throw Error("LandmarkSpanFit::Retain: kept positions must increase within [0, " +
                  std::to_string(m_) + ")");
  // The kept atoms' columns, moved left in place.
  for (Batch& b : batches_) {
    for (Index j = 0; j < r; ++j) {
      const Index l = kept[static_cast<size_t>(j)];
      if (l != j) b.X.col(j) = b.X.col(l), b.Xn.col(j) = b.Xn.col(l);
    }
    b.X.conservativeResize(Eigen::NoChange, r);
    b.Xn.conservativeResize(Eigen::NoChange, r);
  }
  // The sums restricted to the kept atoms: per action block, the kept members' rows and columns
  // (a block's kept atoms keep their order and come before any atom added since).
  std::vector<Index> new_position(static_cast<size_t>(m_), -1);
  for (Index j = 0; j < r; ++j) new_position[static_cast<size_t>(kept[static_cast<size_t>(j)])] = j;
  if (static_cast<Index>(actions_.size()) == m_) {
    std::vector<std::vector<Index>> sel(static_cast<size_t>(num_actions_));
    std::vector<Index> rank(static_cast<size_t>(num_actions_), 0);
    for (Index l = 0; l < m_; ++l) {
      const int a = actions_[static_cast<size_t>(l)];
      if (new_position[static_cast<size_t>(l)] >= 0)
        sel[static_cast<size_t>(a)].push_back(rank[static_cast<size_t>(a)]);
      ++rank[static_cast<size_t>(a)];
    }
    for (int a = 0; a < num_actions_; ++a) {
      Eigen::MatrixXd& S = S_[static_cast<size_t>(a)];
      const std::vector<Index>& k = sel[static_cast<size_t>(a)];
      S = S.rows() == rank[static_cast<size_t>(a)] ? Eigen::MatrixXd(S(k, k)) : Eigen::MatrixXd();
    }
    extend_sums_ = true;
  }
  // The state-value dictionary: its atoms that were removed leave it too (the others keep their
  // factor and order), their sums likewise; the atoms added since are offered by Sync.
  if (state_value_ && v_dict_) {
    std::vector<Index> v_gone, v_sel, v_atoms;
    for (Index j = 0; j < static_cast<Index>(v_atoms_.size()); ++j) {
      const Index np = new_position[static_cast<size_t>(v_atoms_[static_cast<size_t>(j)])];
      if (np < 0) {
        v_gone.push_back(j);
      } else {
        v_sel.push_back(j);
        v_atoms.push_back(np);
      }
    }
    v_dict_->Remove(v_gone);
    if (SV_.rows() == static_cast<Index>(v_atoms_.size())) {
      SV_ = Eigen::MatrixXd(SV_(v_sel, v_sel));
      SVn_ = Eigen::MatrixXd(SVn_(v_sel, v_sel));
    } else {
      extend_sums_ = false;
    }
    v_atoms_ = std::move(v_atoms);
  }
  m_ = r;
  removals_ = dict.removals();
  v_offered_ = r;
  sums_valid_ = false;
}

void LandmarkSpanFit::ExtendSums(const LandmarkDictionary& dict) {
  const SerialEigen serial;
  for (int a = 0; a < num_actions_; ++a) {
    const std::vector<Index>& blk = dict.block(a);
    const Index ma = static_cast<Index>(blk.size());
    Eigen::MatrixXd& S = S_[static_cast<size_t>(a)];
    const Index p = S.rows(), q = ma - p;
    if (q == 0) continue;
    // C = sum_i x_i[Z_a] x_i[new]^T (ma x q): the new columns, and by symmetry the new rows.
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(ma, q);
    for (const Batch& b : batches_) {
      const Index r0 = b.row_begin[static_cast<size_t>(a)];
      const Index na = b.row_begin[static_cast<size_t>(a) + 1] - r0;
      if (na == 0) continue;
      const Eigen::MatrixXd Xa = b.X.middleRows(r0, na)(Eigen::all, blk);
      AddTransposeProduct(Xa, Xa.rightCols(q), 1.0, C, serial.threads());
    }
    Eigen::MatrixXd grown(ma, ma);
    grown.topLeftCorner(p, p) = S;
    grown.rightCols(q) = C;
    grown.bottomLeftCorner(q, p) = C.topRows(p).transpose();
    S.swap(grown);
  }
  if (!state_value_) return;
  const Index mv = static_cast<Index>(v_atoms_.size()), pv = SV_.rows(), qv = mv - pv;
  if (qv == 0) return;
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(mv, qv), Cn = Eigen::MatrixXd::Zero(mv, qv),
                  Rn = Eigen::MatrixXd::Zero(mv, qv);
  for (const Batch& b : batches_) {
    const Eigen::MatrixXd XV = b.X(Eigen::all, v_atoms_);
    const Eigen::MatrixXd XVn =
        (1.0 - b.data.done.array()).matrix().asDiagonal() * b.Xn(Eigen::all, v_atoms_);
    AddTransposeProduct(XV, XV.rightCols(qv), 1.0, C, serial.threads());    // SV's new columns
    AddTransposeProduct(XV, XVn.rightCols(qv), 1.0, Cn, serial.threads());  // SVn's new columns
    AddTransposeProduct(XVn, XV.rightCols(qv), 1.0, Rn, serial.threads());  // SVn's new rows^T
  }
  Eigen::MatrixXd sv(mv, mv), svn(mv, mv);
  sv.topLeftCorner(pv, pv) = SV_;
  sv.rightCols(qv) = C;
  sv.bottomLeftCorner(qv, pv) = C.topRows(pv).transpose();
  svn.topLeftCorner(pv, pv) = SVn_;
  svn.rightCols(qv) = Cn;
  svn.bottomLeftCorner(qv, pv) = Rn.topRows(pv).transpose();
  SV_.swap(sv);
  SVn_.swap(svn);
}

Eigen::VectorXd LandmarkSpanFit::PairMass(const LandmarkDictionary& dict,
                                          const Eigen::Ref<const Eigen::MatrixXd>& states,
                                          const std::vector<int>& actions) const {
  const Index n = states.rows();
  if (static_cast<Index>(actions.size()) != n || states.cols() != standardizer_.dim())
    throw Error("LandmarkSpanFit::PairMass: " + std::to_string(n) + " states of dimension " +
                std::to_string(states.cols()) + " and " + std::to_string(actions.size()) +
                " actions (expected dimension " + std::to_string(standardizer_.dim()) + ")");
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(n);
  const kernels::Kernel& k = dict.kernel();
  for (int a = 0; a < num_actions_; ++a) {
    std::vector<Index> rows;
    for (Index j = 0; j < n; ++j)
      if (actions[static_cast<size_t>(j)] == a) rows.push_back(j);
    if (rows.empty()) continue;
    const Eigen::MatrixXd P = states(rows, Eigen::all);
    Eigen::VectorXd kpp(P.rows());
    for (Index j = 0; j < P.rows(); ++j) kpp[j] = k(P.row(j).transpose(), P.row(j).transpose());
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(P.rows());
    for (const Batch& b : batches_) {
      const Index r0 = b.row_begin[static_cast<size_t>(a)];
      const Index na = b.row_begin[static_cast<size_t>(a) + 1] - r0;
      if (na == 0) continue;
      Eigen::MatrixXd K(na, P.rows());
      k.Gram(b.S.middleRows(r0, na), P, K);
      // Column sums of K_ij^2 / (k(s_i, s_i) k(p_j, p_j)), in a fixed order.
      const Eigen::ArrayXd inv = b.kss.segment(r0, na).array().inverse();
      for (Index j = 0; j < P.rows(); ++j)
        sum[j] += (K.col(j).array().square() * inv).sum() / kpp[j];
    }
    mass(rows) = sum;
  }
  return mass;
}

void LandmarkSpanFit::RecomputeSums(const LandmarkDictionary& dict) {
  for (int a = 0; a < num_actions_; ++a) {
    const Index ma = static_cast<Index>(dict.block(a).size());
    S_[static_cast<size_t>(a)] = Eigen::MatrixXd::Zero(ma, ma);
  }
  const Index mv = static_cast<Index>(v_atoms_.size());
  SV_ = Eigen::MatrixXd::Zero(mv, mv);
  SVn_ = Eigen::MatrixXd::Zero(mv, mv);
  for (const Batch& b : batches_) AddSums(dict, b, 1.0);
}

void LandmarkSpanFit::AddSums(const LandmarkDictionary& dict, const Batch& b, double sign) {
  const Index n = b.S.rows();
  if (m_ == 0 || n == 0) return;
  const SerialEigen serial;
  for (int a = 0; a < num_actions_; ++a) {
    const std::vector<Index>& blk = dict.block(a);
    const Index r0 = b.row_begin[static_cast<size_t>(a)];
    const Index na = b.row_begin[static_cast<size_t>(a) + 1] - r0;
    if (blk.empty() || na == 0) continue;
    Eigen::MatrixXd& S = S_[static_cast<size_t>(a)];
    if (S.rows() != static_cast<Index>(blk.size()))
      S = Eigen::MatrixXd::Zero(static_cast<Index>(blk.size()), static_cast<Index>(blk.size()));
    const Eigen::MatrixXd Xa = b.X.middleRows(r0, na)(Eigen::all, blk);
    AddTransposeProduct(Xa, Xa, sign, S, serial.threads());
  }
  if (state_value_ && !v_atoms_.empty()) {
    const Index mv = static_cast<Index>(v_atoms_.size());
    if (SV_.rows() != mv) SV_ = Eigen::MatrixXd::Zero(mv, mv), SVn_ = Eigen::MatrixXd::Zero(mv, mv);
    const Eigen::MatrixXd XV = b.X(Eigen::all, v_atoms_);
    const Eigen::MatrixXd XVn =
        (1.0 - b.data.done.array()).matrix().asDiagonal() * b.Xn(Eigen::all, v_atoms_);
    AddTransposeProduct(XV, XV, sign, SV_, serial.threads());
    AddTransposeProduct(XV, XVn, sign, SVn_, serial.threads());
  }
}

void LandmarkSpanFit::Evict(const LandmarkDictionary& dict, int max_batches,
                            std::int64_t max_transitions) {
  if (dict.version() != version_ || !sums_valid_)
    throw Error("LandmarkSpanFit::Evict: the dictionary changed since the last Sync");
  // The sums are downdated by the same products that added the batch (and recomputed from
  // scratch whenever atoms are added, which bounds the drift).
  while (batches_.size() > 1 &&
         ((max_batches > 0 && static_cast<int>(batches_.size()) > max_batches) ||
          (max_transitions > 0 && total_ > max_transitions))) {
    AddSums(dict, batches_.front(), -1.0);
    total_ -= batches_.front().data.size();
    batches_.pop_front();
  }
}

const base::Transitions& LandmarkSpanFit::batch(int j) const {
  if (batches_.empty()) throw Error("LandmarkSpanFit::batch: no batch");
  if (j < 0) j = static_cast<int>(batches_.size()) - 1;
  if (j >= static_cast<int>(batches_.size()))
    throw Error("LandmarkSpanFit::batch: index " + std::to_string(j) + " out of range");
  return batches_[static_cast<size_t>(j)].data;
}

void LandmarkSpanFit::SetRewards(int j, const Eigen::VectorXd& rewards) {
  const base::Transitions& b = batch(j);
  if (rewards.size() != b.size() || !rewards.allFinite())
    throw Error("LandmarkSpanFit::SetRewards: batch " + std::to_string(j) + " has " +
                std::to_string(b.size()) + " transitions; got " + std::to_string(rewards.size()) +
                " rewards (all must be finite)");
  batches_[static_cast<size_t>(j < 0 ? batches_.size() - 1 : static_cast<size_t>(j))].data.rewards =
      rewards;
}

Eigen::MatrixXd LandmarkSpanFit::Evaluate(const LandmarkDictionary& dict, const Eigen::VectorXd& c,
                                          int j) const {
  if (batches_.empty()) throw Error("LandmarkSpanFit::Evaluate: no batch");
  if (j < 0) j = static_cast<int>(batches_.size()) - 1;
  const Batch& b = batches_[static_cast<size_t>(j)];
  RKHS_CHECK(c.size() == m_, "LandmarkSpanFit::Evaluate: coefficient count");
  if (dict.version() != version_ || !sums_valid_)
    throw Error("LandmarkSpanFit::Evaluate: the dictionary changed since the last Sync");
  const SerialEigen serial;
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(m_, num_actions_);
  for (Index l = 0; l < m_; ++l) C(l, dict.actions()[static_cast<size_t>(l)]) = c[l];
  return b.X * C;
}

Eigen::MatrixXd LandmarkSpanFit::EvaluateAt(const LandmarkDictionary& dict,
                                            const Eigen::VectorXd& c,
                                            const Eigen::Ref<const Eigen::MatrixXd>& raw) const {
  RKHS_CHECK(c.size() == m_ && dict.size() == m_, "LandmarkSpanFit::EvaluateAt: coefficient count");
  Eigen::MatrixXd X(raw.rows(), m_);
  if (m_ > 0) dict.kernel().Gram(standardizer_.Apply(raw), dict.states(), X);
  const SerialEigen serial;
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(m_, num_actions_);
  for (Index l = 0; l < m_; ++l) C(l, dict.actions()[static_cast<size_t>(l)]) = c[l];
  return X * C;
}

Eigen::VectorXd LandmarkSpanFit::StateValueAt(const LandmarkDictionary& dict,
                                              const Eigen::VectorXd& v,
                                              const Eigen::Ref<const Eigen::MatrixXd>& raw) const {
  RKHS_CHECK(v.size() == static_cast<Index>(v_atoms_.size()), "StateValueAt: coefficient count");
  if (v.size() == 0) return Eigen::VectorXd::Zero(raw.rows());
  const Eigen::MatrixXd Z = dict.states()(v_atoms_, Eigen::all);
  Eigen::MatrixXd X(raw.rows(), Z.rows());
  dict.kernel().Gram(standardizer_.Apply(raw), Z, X);
  const SerialEigen serial;
  return X * v;
}

double* LandmarkSpanFit::Workspace(Eigen::VectorXd& buffer, Index size) {
  // Grown, never shrunk: the fits of a run reuse memory that is already touched (a fresh n x m
  // buffer per fit spent more time in page faults than in its products).
  if (buffer.size() < size) buffer.resize(size);
  return buffer.data();
}

namespace {

// Solves the whitened system M w = rhs by partial-pivot LU; fills the report.
void SolveWhitened(const Eigen::MatrixXd& M, const Eigen::VectorXd& rhs, Eigen::VectorXd& w,
                   LandmarkSpanFit::Report& rep) {
  if (M.rows() == 0) {
    w.resize(0);
    rep.converged = true;
    rep.relative_residual = 0.0;
    return;
  }
  if (!M.allFinite() || !rhs.allFinite()) {
    rep.converged = false;
    rep.message = "the landmark system has non-finite entries";
    w = Eigen::VectorXd::Zero(M.rows());
    return;
  }
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(M);
  w = lu.solve(rhs);
  const double rn = rhs.norm();
  rep.relative_residual = rn > 0.0 ? (rhs - M * w).norm() / rn : (M * w).norm();
  rep.converged = w.allFinite() && rep.relative_residual <= kResidualTolerance;
  if (!rep.converged) {
    rep.message = "the landmark system's LU left a relative residual of " +
                  std::to_string(rep.relative_residual) +
                  " (singular or ill-conditioned: increase "
                  "krr.lambda or landmarks.ald_threshold)";
    if (!w.allFinite()) w.setZero();
  }
}

}  // namespace

void LandmarkSpanFit::NormalEquations::Add(const NormalEquations& other) {
  if (other.B.rows() != B.rows() || other.B.cols() != B.cols() || other.rhs.size() != rhs.size())
    throw Error("LandmarkSpanFit::NormalEquations::Add: sizes differ (" + std::to_string(B.rows()) +
                " and " + std::to_string(other.B.rows()) + ")");
  B += other.B;
  rhs += other.rhs;
  n += other.n;
}

LandmarkSpanFit::NormalEquations LandmarkSpanFit::StateValueEquations() const {
  if (!state_value_)
    throw Error("LandmarkSpanFit::StateValueEquations: the state value is not enabled");
  if (!sums_valid_) throw Error("LandmarkSpanFit::StateValueEquations: Sync after Retain");
  const SerialEigen serial;
  const Index mv = static_cast<Index>(v_atoms_.size());
  NormalEquations eq;
  eq.rhs = Eigen::VectorXd::Zero(mv);
  for (const Batch& b : batches_)
    if (mv > 0) eq.rhs.noalias() += b.X(Eigen::all, v_atoms_).transpose() * b.data.rewards;
  eq.B = SV_ - gamma_ * SVn_;
  eq.n = total_;
  return eq;
}

LandmarkSpanFit::Report LandmarkSpanFit::SolveStateValue(const NormalEquations& eq,
                                                         Eigen::VectorXd& v) const {
  const auto t0 = Clock::now();
  Report rep;
  if (!state_value_)
    throw Error("LandmarkSpanFit::SolveStateValue: the state value is not enabled");
  const SerialEigen serial;
  const Index mv = static_cast<Index>(v_atoms_.size());
  if (eq.B.rows() != mv || eq.B.cols() != mv || eq.rhs.size() != mv)
    throw Error("LandmarkSpanFit::SolveStateValue: equations of size " +
                std::to_string(eq.B.rows()) + " for " + std::to_string(mv) + " atoms");
  Eigen::VectorXd rhs = eq.rhs;
  const Eigen::MatrixXd Lv = mv > 0 ? v_dict_->Cholesky(0) : Eigen::MatrixXd(0, 0);
  const auto L = Lv.triangularView<Eigen::Lower>();
  // M = L^-1 (SV - gamma SVn) L^-T + lambda n I.
  Eigen::MatrixXd M = eq.B;
  L.solveInPlace(M);
  M.transposeInPlace();
  L.solveInPlace(M);
  M.transposeInPlace();
  M.diagonal().array() += lambda_ * static_cast<double>(eq.n);
  L.solveInPlace(rhs);
  Eigen::VectorXd w;
  SolveWhitened(M, rhs, w, rep);
  v = L.transpose().solve(w);
  rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return rep;
}

LandmarkSpanFit::Report LandmarkSpanFit::FitStateValue(Eigen::VectorXd& v) {
  const auto t0 = Clock::now();
  Report rep = SolveStateValue(StateValueEquations(), v);
  rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return rep;
}

namespace {

// Grouped order: action 0's atoms, then action 1's, ...; offset[b] starts block b.
std::vector<Index> GroupOffsets(const LandmarkDictionary& dict) {
  const int A = dict.num_actions();
  std::vector<Index> offset(static_cast<size_t>(A) + 1, 0);
  for (int a = 0; a < A; ++a)
    offset[static_cast<size_t>(a) + 1] =
        offset[static_cast<size_t>(a)] + static_cast<Index>(dict.block(a).size());
  return offset;
}

}  // namespace

LandmarkSpanFit::Report LandmarkSpanFit::FitQ(const LandmarkDictionary& dict,
                                              const Eigen::VectorXd& theta,
                                              const Eigen::VectorXd& baseline,
                                              Eigen::VectorXd& alpha) {
  const auto t0 = Clock::now();
  Report rep = SolveQ(dict, QEquations(dict, theta, baseline), alpha);
  rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return rep;
}

LandmarkSpanFit::NormalEquations LandmarkSpanFit::QEquations(const LandmarkDictionary& dict,
                                                             const Eigen::VectorXd& theta,
                                                             const Eigen::VectorXd& baseline) {
  if (dict.version() != version_ || !sums_valid_)
    throw Error("LandmarkSpanFit::FitQ: the dictionary changed since the last Sync");
  if (theta.size() != m_)
    throw Error("LandmarkSpanFit::FitQ: theta has " + std::to_string(theta.size()) +
                " coefficients for " + std::to_string(m_) + " atoms");
  if (baseline.size() != 0 && baseline.size() != static_cast<Index>(v_atoms_.size()))
    throw Error("LandmarkSpanFit::FitQ: baseline size mismatch");
  const SerialEigen serial;
  const int A = num_actions_;
  const std::vector<Index> offset = GroupOffsets(dict);
  // Theta as an m x A matrix: f(s, .) = x(s)^T Theta.
  Eigen::MatrixXd Theta = Eigen::MatrixXd::Zero(m_, A);
  for (Index l = 0; l < m_; ++l) Theta(l, dict.actions()[static_cast<size_t>(l)]) = theta[l];

  // B = Phi^T (Phi - gamma G) and rhs = Phi^T r, in grouped order.
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(m_, m_);
  for (int a = 0; a < A; ++a) {
    const Index o = offset[static_cast<size_t>(a)];
    const Index ma = offset[static_cast<size_t>(a) + 1] - o;
    if (ma > 0) B.block(o, o, ma, ma) = S_[static_cast<size_t>(a)];
  }
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(m_);
  for (const Batch& b : batches_) {
    const Index n = b.S.rows();
    // pi(. | s'_i) from theta; G(i, grouped l) = (1 - done_i) pi(b_l | s'_i) k(s'_i, z_l).
    const Eigen::MatrixXd P = rl::LogSoftmax(b.Xn * Theta).array().exp().matrix();
    Eigen::Map<Eigen::MatrixXd> G(Workspace(g_ws_, n * m_), n, m_);
    for (int a = 0; a < A; ++a) {
      const Index o = offset[static_cast<size_t>(a)];
      const std::vector<Index>& blk = dict.block(a);
      for (size_t j = 0; j < blk.size(); ++j)
        G.col(o + static_cast<Index>(j)) =
            (1.0 - b.data.done.array()) * P.col(a).array() * b.Xn.col(blk[j]).array();
    }
    Eigen::VectorXd r = b.data.rewards;
    if (baseline.size() > 0) {
      const Eigen::VectorXd vs = b.X(Eigen::all, v_atoms_) * baseline;
      const Eigen::VectorXd vn = b.Xn(Eigen::all, v_atoms_) * baseline;
      r.array() += -vs.array() + gamma_ * (1.0 - b.data.done.array()) * vn.array();
    }
    for (int a = 0; a < A; ++a) {
      const std::vector<Index>& blk = dict.block(a);
      const Index r0 = b.row_begin[static_cast<size_t>(a)];
      const Index na = b.row_begin[static_cast<size_t>(a) + 1] - r0;
      if (na == 0 || blk.empty()) continue;
      const Index o = offset[static_cast<size_t>(a)];
      const Index ma = static_cast<Index>(blk.size());
      Eigen::Map<Eigen::MatrixXd> Xa(Workspace(xa_ws_, na * ma), na, ma);
      Xa = b.X.middleRows(r0, na)(Eigen::all, blk);
      AddTransposeProduct(Xa, G.middleRows(r0, na), -gamma_, B.middleRows(o, ma), serial.threads());
      rhs.segment(o, ma).noalias() += Xa.transpose() * r.segment(r0, na);
    }
  }
  NormalEquations eq;
  eq.B = std::move(B);
  eq.rhs = std::move(rhs);
  eq.n = total_;
  return eq;
}

LandmarkSpanFit::Report LandmarkSpanFit::SolveQ(const LandmarkDictionary& dict,
                                                const NormalEquations& eq,
                                                Eigen::VectorXd& alpha) const {
  const auto t0 = Clock::now();
  Report rep;
  const Index m = dict.size();
  if (eq.B.rows() != m || eq.B.cols() != m || eq.rhs.size() != m)
    throw Error("LandmarkSpanFit::SolveQ: equations of size " + std::to_string(eq.B.rows()) +
                " for " + std::to_string(m) + " atoms");
  const SerialEigen serial;
  const int A = num_actions_;
  const std::vector<Index> offset = GroupOffsets(dict);
  std::vector<Index> grouped;  // grouped position -> insertion position
  grouped.reserve(static_cast<size_t>(m));
  for (int a = 0; a < A; ++a)
    grouped.insert(grouped.end(), dict.block(a).begin(), dict.block(a).end());
  Eigen::MatrixXd B = eq.B;
  Eigen::VectorXd rhs = eq.rhs;
  // Whiten per block: M = L^-1 B L^-T + lambda n I, rhs_w = L^-1 rhs.
  for (int a = 0; a < A; ++a) {
    const Index o = offset[static_cast<size_t>(a)];
    const Index ma = offset[static_cast<size_t>(a) + 1] - o;
    if (ma == 0) continue;
    const Eigen::MatrixXd La = dict.Cholesky(a);
    La.triangularView<Eigen::Lower>().solveInPlace(B.middleRows(o, ma));
    La.triangularView<Eigen::Lower>().solveInPlace(rhs.segment(o, ma));
  }
  B.transposeInPlace();
  for (int a = 0; a < A; ++a) {
    const Index o = offset[static_cast<size_t>(a)];
    const Index ma = offset[static_cast<size_t>(a) + 1] - o;
    if (ma == 0) continue;
    dict.Cholesky(a).triangularView<Eigen::Lower>().solveInPlace(B.middleRows(o, ma));
  }
  B.transposeInPlace();
  B.diagonal().array() += lambda_ * static_cast<double>(eq.n);
  Eigen::VectorXd w;
  SolveWhitened(B, rhs, w, rep);
  // alpha = L^-T w per block, back to insertion order.
  alpha = Eigen::VectorXd::Zero(m);
  for (int a = 0; a < A; ++a) {
    const Index o = offset[static_cast<size_t>(a)];
    const Index ma = offset[static_cast<size_t>(a) + 1] - o;
    if (ma == 0) continue;
    const Eigen::VectorXd x =
        dict.Cholesky(a).triangularView<Eigen::Lower>().transpose().solve(w.segment(o, ma));
    for (Index j = 0; j < ma; ++j) alpha[grouped[static_cast<size_t>(o + j)]] = x[j];
  }
  rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return rep;
}

}  // namespace rkhs::policy

namespace rkhs::policy {

void LandmarkDictionary::Transfer(base::StateArchive& ar, const std::string& prefix) {
  ar.Field(prefix + ".Z", Z_);
  ar.Field(prefix + ".atom_action", atom_action_);
  int blocks = static_cast<int>(blocks_.size());
  ar.Field(prefix + ".blocks", blocks);
  if (blocks != num_actions_)
    throw Error(ar.source() + ": " + prefix + " has " + std::to_string(blocks) +
                " action blocks, the run " + std::to_string(num_actions_));
  for (int a = 0; a < num_actions_; ++a) {
    ar.Field(prefix + ".block" + std::to_string(a), blocks_[static_cast<size_t>(a)]);
    ar.Field(prefix + ".L" + std::to_string(a), L_[static_cast<size_t>(a)]);
  }
  ar.Field(prefix + ".version", version_);
  ar.Field(prefix + ".removals", removals_);
  if (ar.loading()) {
    const Index m = static_cast<Index>(atom_action_.size());
    Index in_blocks = 0;
    for (const auto& b : blocks_) {
      for (const Index l : b)
        if (l < 0 || l >= m) throw Error(ar.source() + ": " + prefix + ": an atom out of range");
      in_blocks += static_cast<Index>(b.size());
    }
    if (m > Z_.rows() || in_blocks != m || m > capacity_)
      throw Error(ar.source() + ": " + prefix + ": the atoms and blocks disagree");
  }
}

void LandmarkSpanFit::Transfer(base::StateArchive& ar, const LandmarkDictionary& dict) {
  int batches = static_cast<int>(batches_.size());
  ar.Field("span.batches", batches);
  if (ar.loading()) {
    if (batches < 0) throw Error(ar.source() + ": span.batches < 0");
    batches_.assign(static_cast<size_t>(batches), Batch{});
  }
  for (int j = 0; j < batches; ++j) {
    Batch& b = batches_[static_cast<size_t>(j)];
    const std::string p = "span.batch" + std::to_string(j);
    ar.Field(p + ".data", b.data);
    ar.Field(p + ".row_begin", b.row_begin);
    ar.Field(p + ".S", b.S);
    ar.Field(p + ".Sn", b.Sn);
    ar.Field(p + ".X", b.X);
    ar.Field(p + ".Xn", b.Xn);
    ar.Field(p + ".kss", b.kss);
  }
  ar.Field("span.total", total_);
  ar.Field("span.m", m_);
  ar.Field("span.sums_valid", sums_valid_);
  ar.Field("span.extend_sums", extend_sums_);
  ar.Field("span.extensions", extensions_);
  ar.Field("span.actions", actions_);
  ar.Field("span.version", version_);
  ar.Field("span.removals", removals_);
  ar.Field("span.v_offered", v_offered_);
  int sums = static_cast<int>(S_.size());
  ar.Field("span.sums", sums);
  if (ar.loading()) {
    if (sums < 0 || sums > num_actions_) throw Error(ar.source() + ": span.sums out of range");
    S_.assign(static_cast<size_t>(sums), Eigen::MatrixXd());
  }
  for (int a = 0; a < sums; ++a) ar.Field("span.S" + std::to_string(a), S_[static_cast<size_t>(a)]);
  ar.Field("span.state_value", state_value_);
  ar.Field("span.v_threshold", v_threshold_);
  bool has_v = v_dict_.has_value();
  ar.Field("span.has_v_dict", has_v);
  if (ar.loading()) {
    v_dict_.reset();
    if (has_v)
      v_dict_.emplace(dict.kernel(), 1, dict.states().cols(), v_threshold_,
                      std::numeric_limits<int>::max());
  }
  if (has_v) v_dict_->Transfer(ar, "span.v_dict");
  ar.Field("span.v_atoms", v_atoms_);
  ar.Field("span.SV", SV_);
  ar.Field("span.SVn", SVn_);
}

}  // namespace rkhs::policy
