#include "rkhs/policy/softmax_policy.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <string>
#include <unordered_map>
#include <vector>

#include <nlohmann/json.hpp>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::policy {
namespace {

using kernels::KernelParams;
using kernels::KernelType;
using kernels::Standardizer;
using kernels::StateActionKernel;

// Batch evaluations sweep kRowChunk query rows x kColChunk centres at a time (a 4 MiB buffer
// per thread, reused), threaded over row chunks when there are at least kParallelEntries
// kernel values (below that an OpenMP team costs more than it saves on shared cores).
constexpr Eigen::Index kRowChunk = 256;
constexpr Eigen::Index kColChunk = 2048;
constexpr Eigen::Index kParallelEntries = Eigen::Index{1} << 17;

bool SameKernel(const KernelParams& a, const KernelParams& b) {
  return a.type == b.type && a.bandwidth == b.bandwidth &&
         a.bandwidths.size() == b.bandwidths.size() &&
         (a.bandwidths.size() == 0 || a.bandwidths == b.bandwidths) && a.ntk_depth == b.ntk_depth &&
         a.ntk_bias == b.ntk_bias && a.wendland_smoothness == b.wendland_smoothness;
}

bool SameStandardizer(const Standardizer& a, const Standardizer& b) {
  return a.mean.size() == b.mean.size() && a.mean == b.mean && a.scale == b.scale;
}

// An empty standardizer means the identity; blocks always carry a d-dimensional one.
Standardizer Normalized(const Standardizer& t, Eigen::Index d) {
  return t.dim() > 0 ? t : Standardizer::Identity(d);
}

// Kernel blocks below this many entries are assembled on the calling thread: an OpenMP team
// costs more than the block (and much more when the cores are shared and threads must be woken).
constexpr Eigen::Index kSerialGramEntries = Eigen::Index{1} << 16;

// Applies the radial profile to squared scaled distances (a contiguous column): kernels'
// one implementation (Kernel::ProfileOfSquaredDistances, with the toolkit's vectorized exp:
// 0.51 ns per value against 0.80 for Eigen's exp on a 1000-vector, and each value a function of
// its input only, so results do not depend on buffer addresses).
void ApplyProfile(const kernels::Kernel& kernel, int dim, Eigen::Ref<Eigen::ArrayXd> a) {
  kernel.ProfileOfSquaredDistances(a.data(), a.size(), dim);
}

// G = k_S(X, Y). Small blocks are assembled here on the calling thread (Kernel::Gram opens an
// OpenMP team per call, which costs more than a small block, and far more when the cores are
// shared and threads must be woken); large blocks go to the threaded Kernel::Gram. Both paths
// are deterministic and chosen by size only, so results do not depend on the thread count.
void StateGram(const kernels::Kernel& k, const Eigen::Ref<const Eigen::MatrixXd>& X,
               const Eigen::Ref<const Eigen::MatrixXd>& Y, Eigen::Ref<Eigen::MatrixXd> G) {
  if (X.rows() * Y.rows() >= kSerialGramEntries || k.type() == KernelType::kNtk) {
    k.Gram(X, Y, G);
    return;
  }
  RKHS_CHECK(G.rows() == X.rows() && G.cols() == Y.rows() && X.cols() == Y.cols(),
             "small Gram block shape");
  if (k.type() == KernelType::kDelta) {
    for (Eigen::Index j = 0; j < Y.rows(); ++j)
      for (Eigen::Index i = 0; i < X.rows(); ++i)
        G(i, j) = (X.row(i).array() == Y.row(j).array()).all() ? 1.0 : 0.0;
    return;
  }
  const Eigen::MatrixXd Xs = k.Scaled(X), Ys = k.Scaled(Y);
  G.noalias() = -2.0 * Xs * Ys.transpose();
  G.colwise() += Xs.rowwise().squaredNorm();
  G.rowwise() += Ys.rowwise().squaredNorm().transpose();
  G = G.cwiseMax(0.0);
  for (Eigen::Index j = 0; j < G.cols(); ++j)
    ApplyProfile(k, static_cast<int>(X.cols()), G.col(j).array());
}

// Byte key of a state row for merging equal centres of the delta kernel (-0 becomes +0).
std::string RowKey(const Eigen::Ref<const Eigen::RowVectorXd>& row) {
  std::string key(static_cast<size_t>(row.size()) * sizeof(double), '\0');
  for (Eigen::Index k = 0; k < row.size(); ++k) {
    const double v = row[k] + 0.0;
    std::memcpy(key.data() + k * sizeof(double), &v, sizeof(double));
  }
  return key;
}

}  // namespace

// One block of f: f_block(s, a) = sum_j W(j, a) k_S(T(s), z_j). Exact terms have one non-zero
// per row (the centre's own action); the dictionary has a full row per dictionary state.
struct Block {
  StateActionKernel kernel;
  Standardizer standardizer;  // d-dimensional (identity when none)
  Eigen::MatrixXd Z;          // m x d standardized centre states
  Eigen::MatrixXd Zs;         // m x d, Z divided by the bandwidths (distance kernels)
  Eigen::VectorXd zn;         // m, |Zs_j|^2
  Eigen::MatrixXd W;          // m x A coefficients
  Eigen::RowVectorXd inv_h;   // 1 x d, 1 / bandwidth per dimension
  std::unordered_map<std::string, Eigen::Index> rows;  // delta kernel: state key -> row

  bool distance() const { return kernel.state_kernel().IsDistanceKernel(); }
  bool delta() const { return kernel.state_kernel().type() == KernelType::kDelta; }

  void Init(const StateActionKernel& k, const Standardizer& t) {
    kernel = k;
    standardizer = t;
    const auto& p = k.state_kernel().params();
    const Eigen::Index d = t.dim();
    inv_h = p.bandwidths.size() > 0 ? Eigen::RowVectorXd(p.bandwidths.transpose().cwiseInverse())
                                    : Eigen::RowVectorXd::Constant(d, 1.0 / p.bandwidth);
    Z.resize(0, d);
    Zs.resize(0, d);
    zn.resize(0);
    W.resize(0, k.num_actions());
  }

  // Appends rows (states Znew, coefficients Wnew); the delta kernel merges equal states.
  Eigen::Index Append(const Eigen::Ref<const Eigen::MatrixXd>& Znew,
                      const Eigen::Ref<const Eigen::MatrixXd>& Wnew) {
    const Eigen::Index m0 = Z.rows(), A = W.cols();
    std::vector<Eigen::Index> fresh;
    fresh.reserve(static_cast<size_t>(Znew.rows()));
    if (delta()) {
      if (rows.empty())
        for (Eigen::Index j = 0; j < m0; ++j) rows.emplace(RowKey(Z.row(j)), j);
      std::vector<Eigen::Index> target(static_cast<size_t>(Znew.rows()));
      for (Eigen::Index i = 0; i < Znew.rows(); ++i) {
        auto [it, inserted] = rows.emplace(RowKey(Znew.row(i)), m0 + fresh.size());
        if (inserted) fresh.push_back(i);
        target[static_cast<size_t>(i)] = it->second;
      }
      Resize(m0 + static_cast<Eigen::Index>(fresh.size()), A);
      for (size_t f = 0; f < fresh.size(); ++f) {
        SetRow(m0 + static_cast<Eigen::Index>(f), Znew.row(fresh[f]));
        W.row(m0 + static_cast<Eigen::Index>(f)).setZero();
      }
      for (Eigen::Index i = 0; i < Znew.rows(); ++i)
        W.row(target[static_cast<size_t>(i)]) += Wnew.row(i);
      return static_cast<Eigen::Index>(fresh.size());
    }
    Resize(m0 + Znew.rows(), A);
    for (Eigen::Index i = 0; i < Znew.rows(); ++i) SetRow(m0 + i, Znew.row(i));
    W.bottomRows(Znew.rows()) = Wnew;
    return Znew.rows();
  }

  void Resize(Eigen::Index m, Eigen::Index A) {
    Z.conservativeResize(m, Eigen::NoChange);
    Zs.conservativeResize(m, Eigen::NoChange);
    zn.conservativeResize(m);
    W.conservativeResize(m, A);
  }
  void SetRow(Eigen::Index j, const Eigen::Ref<const Eigen::RowVectorXd>& z) {
    Z.row(j) = z;
    Zs.row(j) = z.cwiseProduct(inv_h);
    zn[j] = Zs.row(j).squaredNorm();
  }

  // Standardized coordinates of raw states (the same operations as Standardizer::Apply).
  Eigen::MatrixXd ToCoordinates(const Eigen::Ref<const Eigen::MatrixXd>& raw) const {
    return standardizer.Apply(raw);
  }

  // G = k_S(U, centres j0 .. j0 + cw - 1) for points U in this block's coordinates.
  void KernelBlock(const Eigen::Ref<const Eigen::MatrixXd>& U, Eigen::Index j0, Eigen::Index cw,
                   Eigen::Ref<Eigen::MatrixXd> G) const {
    if (delta()) {
      for (Eigen::Index j = 0; j < cw; ++j)
        for (Eigen::Index i = 0; i < U.rows(); ++i)
          G(i, j) = (U.row(i).array() == Z.row(j0 + j).array()).all() ? 1.0 : 0.0;
    } else if (distance()) {
      // |u|^2 + |z|^2 - 2 u.z on bandwidth-scaled coordinates, as in the single-state path.
      const Eigen::MatrixXd Us = U * inv_h.asDiagonal();
      G.noalias() = -2.0 * Us * Zs.middleRows(j0, cw).transpose();
      G.colwise() += Us.rowwise().squaredNorm();
      G.rowwise() += zn.segment(j0, cw).transpose();
      G = G.cwiseMax(0.0);
      for (Eigen::Index j = 0; j < cw; ++j)
        ApplyProfile(kernel.state_kernel(), static_cast<int>(Z.cols()), G.col(j).array());
    } else {
      kernel.state_kernel().Gram(U, Z.middleRows(j0, cw), G);
    }
  }

  // F += sum_j k_S(U_i, z_j) Wc(j, .) at points U in this block's coordinates (n x A), with
  // coefficients Wc (default W). Row chunks of kRowChunk are threaded when there are several;
  // centres are swept in column chunks of kColChunk into a per-thread buffer that is reused
  // (first writes to fresh memory are slow on these machines: docs/design.md §3).
  void AccumulateCoordinates(const Eigen::Ref<const Eigen::MatrixXd>& U,
                             Eigen::Ref<Eigen::MatrixXd> F,
                             const Eigen::MatrixXd* Wc = nullptr) const {
    const Eigen::MatrixXd& C = Wc ? *Wc : W;
    const Eigen::Index n = U.rows(), m = Z.rows();
    if (m == 0 || n == 0) return;
    const Eigen::Index row_chunks = (n + kRowChunk - 1) / kRowChunk;
    const bool threaded = row_chunks > 1 && n * m >= kParallelEntries;
#pragma omp parallel for num_threads(base::Threads()) schedule(static) if (threaded)
    for (Eigen::Index c = 0; c < row_chunks; ++c) {
      const Eigen::Index i0 = c * kRowChunk, w = std::min(kRowChunk, n - i0);
      // Eigen-aligned (64 bytes), not a std::vector (16): column addresses modulo 64 are a
      // function of the shapes only (when Eigen's exp was applied here, its address-dependent
      // split of each column made kl and ||f||_H differ in the last bits between runs).
      thread_local Eigen::VectorXd buffer;
      const Eigen::Index cw_max = std::min(kColChunk, m);
      if (buffer.size() < w * cw_max) buffer.resize(kRowChunk * cw_max);
      for (Eigen::Index j0 = 0; j0 < m; j0 += kColChunk) {
        const Eigen::Index cw = std::min(kColChunk, m - j0);
        Eigen::Map<Eigen::MatrixXd> G(buffer.data(), w, cw);
        KernelBlock(U.middleRows(i0, w), j0, cw, G);
        F.middleRows(i0, w).noalias() += G * C.middleRows(j0, cw);
      }
    }
  }

  // logits += f_block(s, .) for one raw state; u, kv are scratch.
  void AccumulateAt(const Eigen::Ref<const Eigen::VectorXd>& s, Eigen::Ref<Eigen::VectorXd> logits,
                    Eigen::VectorXd& u, Eigen::VectorXd& kv) const {
    const Eigen::Index m = Z.rows(), d = Z.cols();
    if (m == 0) return;
    u.resize(d);
    for (Eigen::Index k = 0; k < d; ++k)
      u[k] = (s[k] - standardizer.mean[k]) / standardizer.scale[k];
    if (delta()) {
      for (Eigen::Index j = 0; j < m; ++j)
        if ((Z.row(j).transpose().array() == u.array()).all()) logits += W.row(j).transpose();
      return;
    }
    if (kv.size() < m) kv.resize(m);
    auto k = kv.head(m);
    if (distance()) {
      u.array() *= inv_h.transpose().array();
      k.noalias() = Zs * u;
      k = (zn - 2.0 * k).array() + u.squaredNorm();
      k = k.cwiseMax(0.0);
      ApplyProfile(kernel.state_kernel(), static_cast<int>(d), k.array());
    } else {
      Eigen::MatrixXd g(1, m);
      StateGram(kernel.state_kernel(), u.transpose(), Z, g);
      k = g.row(0).transpose();
    }
    logits.noalias() += W.transpose() * k;
  }

  // f_block as a kernels::KernelExpansion over (state, action) pairs with non-zero coefficients.
  kernels::KernelExpansion ToExpansion() const {
    kernels::KernelExpansion e;
    e.kernel = kernel;
    e.standardizer = standardizer;
    const Eigen::Index nz = (W.array() != 0.0).count();
    e.centers.resize(nz, Z.cols());
    e.center_actions.resize(nz);
    e.coefficients.resize(nz);
    Eigen::Index r = 0;
    for (Eigen::Index j = 0; j < W.rows(); ++j)
      for (Eigen::Index a = 0; a < W.cols(); ++a)
        if (W(j, a) != 0.0) {
          e.centers.row(r) = Z.row(j);
          e.center_actions[r] = static_cast<int>(a);
          e.coefficients[r] = W(j, a);
          ++r;
        }
    return e;
  }
};

struct SoftmaxPolicy::Impl {
  std::vector<Block> blocks;
  int steps = 0;
  double norm_sq = 0.0;
  bool norm_exact = true;
  double norm_bound = 0.0;
  // Dictionary representation.
  bool has_dictionary = false;
  Eigen::MatrixXd dict_raw;  // m x d raw dictionary states
  Eigen::MatrixXd K_dd;      // m x m state Gram of the dictionary
  Eigen::LLT<Eigen::MatrixXd> dict_llt;

  // f at points given in the coordinates of `coords` (n x A): blocks with the same kernel and
  // standardizer use them directly; others go through raw states (sets *exact = false).
  Eigen::MatrixXd EvaluateAtCoordinates(const Block& coords,
                                        const Eigen::Ref<const Eigen::MatrixXd>& U, int A,
                                        bool* exact) const {
    Eigen::MatrixXd F = Eigen::MatrixXd::Zero(U.rows(), A);
    Eigen::MatrixXd raw;
    for (const Block& b : blocks) {
      if (b.Z.rows() == 0) continue;
      if (SameStandardizer(b.standardizer, coords.standardizer)) {
        if (!SameKernel(b.kernel.state_kernel().params(), coords.kernel.state_kernel().params()))
          *exact = false;
        b.AccumulateCoordinates(U, F);
      } else {
        *exact = false;
        if (raw.size() == 0)
          raw = (U.array().rowwise() * coords.standardizer.scale.array()).rowwise() +
                coords.standardizer.mean.array();
        b.AccumulateCoordinates(b.ToCoordinates(raw), F);
      }
    }
    return F;
  }
};

const base::OptionSchema<SoftmaxPolicy::Options>& SoftmaxPolicy::Options::Schema() {
  using O = SoftmaxPolicy::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("representation", &O::representation,
               "f as all expansions (exact), projected on a dictionary, or pruned")
          .Add("prune_tolerance", &O::prune_tolerance,
               "pruned: relative l1 mass of a term's coefficients that may be dropped, [0, 1)",
               base::InHalfOpen(0.0, 1.0))
          .Add("dictionary_ridge", &O::dictionary_ridge,
               "dictionary: ridge of the projection, relative to the mean diagonal of K_DD",
               base::FiniteAtLeast(0.0));
  return schema;
}

bool SoftmaxPolicy::Options::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

SoftmaxPolicy::SoftmaxPolicy(int num_actions, Eigen::Index state_dim, Options options)
    : options_(options),
      num_actions_(num_actions),
      state_dim_(state_dim),
      impl_(std::make_unique<Impl>()) {
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
  if (state_dim < 1) throw Error(FieldValue("state_dim", state_dim) + ": must be >= 1");
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

SoftmaxPolicy::SoftmaxPolicy(int num_actions, Eigen::Index state_dim)
    : SoftmaxPolicy(num_actions, state_dim, Options{}) {}

SoftmaxPolicy::~SoftmaxPolicy() = default;
SoftmaxPolicy::SoftmaxPolicy(const SoftmaxPolicy& other)
    : options_(other.options_),
      num_actions_(other.num_actions_),
      state_dim_(other.state_dim_),
      impl_(std::make_unique<Impl>(*other.impl_)) {}
SoftmaxPolicy& SoftmaxPolicy::operator=(const SoftmaxPolicy& other) {
  if (this != &other) {
    options_ = other.options_;
    num_actions_ = other.num_actions_;
    state_dim_ = other.state_dim_;
    impl_ = std::make_unique<Impl>(*other.impl_);
  }
  return *this;
}
SoftmaxPolicy::SoftmaxPolicy(SoftmaxPolicy&&) noexcept = default;
SoftmaxPolicy& SoftmaxPolicy::operator=(SoftmaxPolicy&&) noexcept = default;

bool SoftmaxPolicy::has_dictionary() const { return impl_->has_dictionary; }

void SoftmaxPolicy::SetDictionary(const StateActionKernel& kernel, const Standardizer& standardizer,
                                  const Eigen::Ref<const Eigen::MatrixXd>& states) {
  if (options_.representation != Representation::kDictionary)
    throw Error("policy.representation = " + std::string(base::EnumName(options_.representation)) +
                ": SetDictionary needs the dictionary representation");
  if (impl_->has_dictionary || impl_->steps > 0)
    throw Error("policy dictionary: already set (it is fixed once the first step is taken)");
  if (kernel.num_actions() != num_actions_)
    throw Error(FieldValue("dictionary kernel num_actions", kernel.num_actions()) +
                ": the policy has " + std::to_string(num_actions_) + " actions");
  if (states.rows() < 1 || states.cols() != state_dim_)
    throw Error("policy dictionary: states are " + std::to_string(states.rows()) + " x " +
                std::to_string(states.cols()) + ", expected m >= 1 rows of dimension " +
                std::to_string(state_dim_));
  if (!states.allFinite()) throw Error("policy dictionary: states are not finite");
  const Standardizer t = Normalized(standardizer, state_dim_);
  if (t.dim() != state_dim_)
    throw Error(FieldValue("dictionary standardizer dimension", t.dim()) + ": expected " +
                std::to_string(state_dim_));
  Block b;
  b.Init(kernel, t);
  const Eigen::MatrixXd Z = t.Apply(states);
  b.Resize(states.rows(), num_actions_);
  for (Eigen::Index j = 0; j < Z.rows(); ++j) b.SetRow(j, Z.row(j));
  b.W.setZero();
  impl_->K_dd.resize(Z.rows(), Z.rows());
  StateGram(kernel.state_kernel(), Z, Z, impl_->K_dd);
  const double rho = options_.dictionary_ridge * impl_->K_dd.diagonal().mean();
  Eigen::MatrixXd reg = impl_->K_dd;
  reg.diagonal().array() += rho;
  impl_->dict_llt.compute(reg);
  if (impl_->dict_llt.info() != Eigen::Success)
    throw Error(FieldValue("policy.dictionary_ridge", options_.dictionary_ridge) +
                ": K_DD + rho I is not positive definite (duplicate dictionary states? raise "
                "the ridge)");
  impl_->dict_raw = states;
  impl_->blocks.clear();
  impl_->blocks.push_back(std::move(b));
  impl_->has_dictionary = true;
}

void SoftmaxPolicy::SetLandmarkExpansion(const StateActionKernel& kernel,
                                         const Standardizer& standardizer,
                                         const Eigen::Ref<const Eigen::MatrixXd>& Z,
                                         const Eigen::Ref<const Eigen::MatrixXd>& W,
                                         double rkhs_norm, double step_norm) {
  if (options_.representation != Representation::kLandmark)
    throw Error("policy.representation = " + std::string(base::EnumName(options_.representation)) +
                ": SetLandmarkExpansion needs the landmark representation");
  if (kernel.num_actions() != num_actions_ || Z.cols() != state_dim_ || W.rows() != Z.rows() ||
      W.cols() != num_actions_)
    throw Error("landmark expansion: atoms " + std::to_string(Z.rows()) + " x " +
                std::to_string(Z.cols()) + ", coefficients " + std::to_string(W.rows()) + " x " +
                std::to_string(W.cols()) + " (expected m x " + std::to_string(state_dim_) +
                " and m x " + std::to_string(num_actions_) + ")");
  if (!Z.allFinite() || !W.allFinite() || !std::isfinite(rkhs_norm) || !std::isfinite(step_norm))
    throw Error("landmark expansion: atoms, coefficients or norms are not finite");
  Block b;
  b.Init(kernel, Normalized(standardizer, state_dim_));
  b.Resize(Z.rows(), num_actions_);
  for (Eigen::Index j = 0; j < Z.rows(); ++j) b.SetRow(j, Z.row(j));
  b.W = W;
  impl_->blocks.clear();
  impl_->blocks.push_back(std::move(b));
  impl_->norm_sq = rkhs_norm * rkhs_norm;
  impl_->norm_bound += step_norm;
  ++impl_->steps;
}

std::optional<SoftmaxPolicy::LandmarkBlock> SoftmaxPolicy::landmark_block() const {
  if (options_.representation != Representation::kLandmark)
    throw Error("policy.representation = " + std::string(base::EnumName(options_.representation)) +
                ": landmark_block needs the landmark representation");
  if (impl_->blocks.empty()) return std::nullopt;
  const Block& b = impl_->blocks.front();
  return LandmarkBlock{b.kernel, b.standardizer, b.Z, b.W};
}

PolicyStepReport SoftmaxPolicy::AddStep(const kernels::KernelExpansion& q, double step,
                                        const StepHints& hints) {
  PolicyStepReport report;
  report.step = step;
  if (!std::isfinite(step)) throw Error(FieldValue("step", step) + ": must be finite");
  if (q.kernel.num_actions() != num_actions_)
    throw Error(FieldValue("q num_actions", q.kernel.num_actions()) + ": the policy has " +
                std::to_string(num_actions_) + " actions");
  const Eigen::Index n = q.size();
  if (n > 0 && q.centers.cols() != state_dim_)
    throw Error(FieldValue("q state dimension", q.centers.cols()) + ": the policy's is " +
                std::to_string(state_dim_));
  if (q.coefficients.size() != n || q.center_actions.size() != n)
    throw Error("q: centres, actions and coefficients differ in length");
  if (!q.coefficients.allFinite() || !q.centers.allFinite())
    throw Error("q: coefficients or centres are not finite");
  auto check_hint = [&](const Eigen::MatrixXd* h, const char* name) {
    if (h && (h->rows() != n || h->cols() != num_actions_))
      throw Error(std::string("AddStep hint ") + name + " is " + std::to_string(h->rows()) + " x " +
                  std::to_string(h->cols()) + ", expected " + std::to_string(n) + " x " +
                  std::to_string(num_actions_));
  };
  check_hint(hints.f_at_centers, "f_at_centers");
  check_hint(hints.q_at_centers, "q_at_centers");
  if (options_.representation == Representation::kDictionary && !impl_->has_dictionary)
    throw Error("policy.representation = dictionary: SetDictionary must precede the first step");
  if (options_.representation == Representation::kLandmark)
    throw Error("policy.representation = landmark: the step is taken by the landmark learner "
                "(SetLandmarkExpansion), not AddStep");
  ++impl_->steps;
  if (n == 0 || step == 0.0) {
    report.num_centers = num_centers();
    return report;
  }

  // The term h = step * q in its own coordinates: per-centre coefficient rows W_h (n x A).
  Eigen::MatrixXd Wh = Eigen::MatrixXd::Zero(n, num_actions_);
  for (Eigen::Index j = 0; j < n; ++j) {
    const int a = q.center_actions[j];
    if (a < 0 || a >= num_actions_)
      throw Error(FieldValue("q center_actions[" + std::to_string(j) + "]", a) + ": out of range");
    Wh(j, a) = step * q.coefficients[j];
  }
  auto make_block = [&](const std::vector<Eigen::Index>& rows) {
    Block blk;
    blk.Init(q.kernel, Normalized(q.standardizer, state_dim_));
    blk.Append(q.centers(rows, Eigen::all), Wh(rows, Eigen::all));
    return blk;
  };
  std::vector<Eigen::Index> all(static_cast<size_t>(n));
  std::iota(all.begin(), all.end(), Eigen::Index{0});
  Block term = make_block(all);
  // h at its own centre states (all actions) and ||h||^2 = sum_j W_h(j, .) . h(z_j, .).
  Eigen::MatrixXd h_at_centers;
  if (hints.q_at_centers) {
    h_at_centers = step * *hints.q_at_centers;
  } else {
    h_at_centers = Eigen::MatrixXd::Zero(n, num_actions_);
    term.AccumulateCoordinates(q.centers, h_at_centers);
  }
  const double hh = std::max(0.0, (Wh.array() * h_at_centers.array()).sum());
  impl_->norm_bound += std::sqrt(hh);

  if (options_.representation == Representation::kDictionary) {
    Block& dict = impl_->blocks.front();
    // alpha = (K_DD + rho I)^{-1} h(D, .): interpolation on the dictionary.
    Eigen::MatrixXd hD = Eigen::MatrixXd::Zero(dict.Z.rows(), num_actions_);
    term.AccumulateCoordinates(term.ToCoordinates(impl_->dict_raw), hD);
    const Eigen::MatrixXd alpha = impl_->dict_llt.solve(hD);
    // P h at the term's centre states, in the dictionary's coordinates.
    const bool same_coords = SameStandardizer(dict.standardizer, term.standardizer);
    const bool same_space = same_coords && SameKernel(dict.kernel.state_kernel().params(),
                                                      q.kernel.state_kernel().params());
    Eigen::MatrixXd U;
    if (same_coords) {
      U = q.centers;
    } else {
      const Eigen::MatrixXd raw =
          (q.centers.array().rowwise() * term.standardizer.scale.array()).rowwise() +
          term.standardizer.mean.array();
      U = dict.standardizer.Apply(raw);
    }
    Eigen::MatrixXd ph = Eigen::MatrixXd::Zero(n, num_actions_);
    dict.AccumulateCoordinates(U, ph, &alpha);
    report.sup_error = (h_at_centers - ph).cwiseAbs().maxCoeff();
    if (same_space) {
      // ||h - P h||^2 = ||h||^2 - 2 <h, P h> + ||P h||^2 with <h, k(., d)> = h(d).
      const double cross = (alpha.array() * hD.array()).sum();
      const double pp = (alpha.array() * (impl_->K_dd * alpha).array()).sum();
      report.rkhs_error = std::sqrt(std::max(0.0, hh - 2.0 * cross + pp));
    } else {
      report.rkhs_error = std::numeric_limits<double>::quiet_NaN();
    }
    dict.W += alpha;
    impl_->norm_sq = (dict.W.array() * (impl_->K_dd * dict.W).array()).sum();
    report.num_centers = num_centers();
    return report;
  }

  // Exact / pruned: which rows of the term are kept.
  std::vector<Eigen::Index> keep = all;
  double kk = hh;  // ||kept part||^2
  if (options_.representation == Representation::kPruned && options_.prune_tolerance > 0.0) {
    const Eigen::VectorXd mag = Wh.cwiseAbs().rowwise().sum();
    std::vector<Eigen::Index> order = all;
    std::stable_sort(order.begin(), order.end(),
                     [&](Eigen::Index i, Eigen::Index j) { return mag[i] < mag[j]; });
    const double budget = options_.prune_tolerance * mag.sum();
    double dropped = 0.0;
    std::vector<char> drop(static_cast<size_t>(n), 0);
    std::vector<Eigen::Index> dropped_rows;
    for (Eigen::Index i : order) {
      if (dropped + mag[i] > budget) break;
      dropped += mag[i];
      drop[static_cast<size_t>(i)] = 1;
      dropped_rows.push_back(i);
    }
    std::sort(dropped_rows.begin(), dropped_rows.end());
    report.dropped = static_cast<Eigen::Index>(dropped_rows.size());
    report.dropped_l1 = dropped;
    keep.clear();
    for (Eigen::Index i = 0; i < n; ++i)
      if (!drop[static_cast<size_t>(i)]) keep.push_back(i);
    if (report.dropped > 0) {
      // The residual is the dropped part, in the term's own RKHS: exact norm and sup.
      const Block residual = make_block(dropped_rows);
      Eigen::MatrixXd r_at = Eigen::MatrixXd::Zero(n, num_actions_);
      residual.AccumulateCoordinates(q.centers, r_at);
      report.sup_error = r_at.cwiseAbs().maxCoeff();
      report.rkhs_error = std::sqrt(std::max(
          0.0,
          (Wh(dropped_rows, Eigen::all).array() * r_at(dropped_rows, Eigen::all).array()).sum()));
      term = make_block(keep);
      Eigen::MatrixXd k_at =
          Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(keep.size()), num_actions_);
      term.AccumulateCoordinates(q.centers(keep, Eigen::all), k_at);
      kk = (Wh(keep, Eigen::all).array() * k_at.array()).sum();
    }
  }
  // ||f + h||^2 = ||f||^2 + 2 <f, h> + ||h||^2, <f, h> = sum_j W_h(j, .) . f(z_j, .).
  if (!keep.empty()) {
    for (const Block& b : impl_->blocks)
      if (b.Z.rows() > 0 &&
          !(SameStandardizer(b.standardizer, term.standardizer) &&
            SameKernel(b.kernel.state_kernel().params(), q.kernel.state_kernel().params())))
        impl_->norm_exact = false;
    Eigen::MatrixXd f_at;
    if (hints.f_at_centers) {
      f_at = (*hints.f_at_centers)(keep, Eigen::all);
    } else {
      bool unused = true;
      f_at = impl_->EvaluateAtCoordinates(term, q.centers(keep, Eigen::all), num_actions_, &unused);
    }
    impl_->norm_sq += 2.0 * (Wh(keep, Eigen::all).array() * f_at.array()).sum() + kk;
  }
  // Store: merge into a block with the same kernel and standardizer, else a new block.
  Block* target = nullptr;
  for (Block& blk : impl_->blocks)
    if (SameStandardizer(blk.standardizer, term.standardizer) &&
        SameKernel(blk.kernel.state_kernel().params(), q.kernel.state_kernel().params()))
      target = &blk;
  if (target == nullptr) {
    report.centers_added = static_cast<Eigen::Index>((term.W.array() != 0.0).count());
    impl_->blocks.push_back(std::move(term));
  } else {
    target->Append(q.centers(keep, Eigen::all), Wh(keep, Eigen::all));
    report.centers_added = static_cast<Eigen::Index>(keep.size());
  }
  report.num_centers = num_centers();
  return report;
}

Eigen::MatrixXd EvaluateExpansion(const kernels::KernelExpansion& e,
                                  const Eigen::Ref<const Eigen::MatrixXd>& states) {
  const int A = e.kernel.num_actions();
  Eigen::MatrixXd F = Eigen::MatrixXd::Zero(states.rows(), A);
  if (e.size() == 0 || states.rows() == 0) return F;
  if (states.cols() != e.centers.cols())
    throw Error("evaluate expansion: states have dimension " + std::to_string(states.cols()) +
                ", the expansion " + std::to_string(e.centers.cols()));
  Block b;
  b.Init(e.kernel, Normalized(e.standardizer, e.centers.cols()));
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(e.size(), A);
  for (Eigen::Index j = 0; j < e.size(); ++j) W(j, e.center_actions[j]) = e.coefficients[j];
  b.Resize(e.size(), A);
  for (Eigen::Index j = 0; j < e.size(); ++j) b.SetRow(j, e.centers.row(j));
  b.W = W;
  b.AccumulateCoordinates(b.ToCoordinates(states), F);
  return F;
}

Eigen::MatrixXd SoftmaxPolicy::Logits(const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  const Eigen::Index n = states.rows();
  if (n > 0 && states.cols() != state_dim_)
    throw Error(FieldValue("states dimension", states.cols()) + ": the policy's is " +
                std::to_string(state_dim_));
  Eigen::MatrixXd F = Eigen::MatrixXd::Zero(n, num_actions_);
  if (n == 0 || impl_->blocks.empty()) return F;
  for (const Block& b : impl_->blocks) b.AccumulateCoordinates(b.ToCoordinates(states), F);
  return F;
}

Eigen::MatrixXd SoftmaxPolicy::Probabilities(
    const Eigen::Ref<const Eigen::MatrixXd>& states) const {
  return rl::Softmax(Logits(states));
}

void SoftmaxPolicy::LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& state,
                             Eigen::Ref<Eigen::VectorXd> logits) const {
  if (state.size() != state_dim_ || logits.size() != num_actions_)
    throw Error("policy: state of size " + std::to_string(state.size()) + " (expected " +
                std::to_string(state_dim_) + "), logits of size " + std::to_string(logits.size()) +
                " (expected " + std::to_string(num_actions_) + ")");
  thread_local Eigen::VectorXd u, kv;
  logits.setZero();
  for (const Block& b : impl_->blocks) b.AccumulateAt(state, logits, u, kv);
}

void SoftmaxPolicy::ProbabilitiesAt(const Eigen::Ref<const Eigen::VectorXd>& state,
                                    Eigen::Ref<Eigen::VectorXd> probs) const {
  LogitsAt(state, probs);
  rl::SoftmaxInPlace(probs);
}

double SoftmaxPolicy::RkhsNorm() const { return std::sqrt(std::max(0.0, impl_->norm_sq)); }
bool SoftmaxPolicy::rkhs_norm_exact() const {
  return options_.representation == Representation::kDictionary ||
         options_.representation == Representation::kLandmark || impl_->norm_exact;
}
double SoftmaxPolicy::RkhsNormBound() const { return impl_->norm_bound; }

Eigen::Index SoftmaxPolicy::num_centers() const {
  Eigen::Index m = 0;
  for (const Block& b : impl_->blocks)
    m += options_.representation == Representation::kDictionary ? b.Z.rows() * num_actions_
         : options_.representation == Representation::kLandmark
             ? b.Z.rows()
             : static_cast<Eigen::Index>((b.W.array() != 0.0).count());
  return m;
}
int SoftmaxPolicy::num_steps() const { return impl_->steps; }
int SoftmaxPolicy::num_blocks() const { return static_cast<int>(impl_->blocks.size()); }

std::vector<kernels::KernelExpansion> SoftmaxPolicy::Expansions() const {
  std::vector<kernels::KernelExpansion> out;
  for (const Block& b : impl_->blocks) out.push_back(b.ToExpansion());
  return out;
}

// ---- policy files ----

namespace {

constexpr const char* kSoftmaxKind = "rkhs-softmax";

// Every field of `o` as {key: text} (base/options.hpp's text forms: reals with 17 digits, so
// they read back bit for bit).
template <typename O>
nlohmann::json TextFields(const base::OptionSchema<O>& schema, const O& o) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [key, text] : schema.Values(o)) j[key] = text;
  return j;
}

template <typename O>
O ReadTextFields(const base::OptionSchema<O>& schema, const nlohmann::json& j,
                 const std::string& what) {
  if (!j.is_object()) throw Error("policy file: " + what + " is not an object");
  O o{};
  for (const auto& [key, value] : j.items()) {
    if (!value.is_string())
      throw Error("policy file: " + what + " '" + Excerpt(key) + "' is not a string");
    schema.Set(o, key, value.template get<std::string>());
  }
  std::string why;
  if (!schema.Validate(o, &why)) throw Error("policy file: " + what + ": " + why);
  return o;
}

const nlohmann::json& Member(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) throw Error(std::string("policy file: policy has no '") + key + "'");
  return *it;
}

double RealText(const nlohmann::json& j, const char* key) {
  const nlohmann::json& v = Member(j, key);
  if (!v.is_string()) throw Error(std::string("policy file: policy '") + key + "' is not text");
  return base::internal::ParseRealText(key, v.get<std::string>());
}

}  // namespace

rl::PolicyFile SoftmaxPolicy::ToPolicyFile(const rl::PolicyProvenance& provenance) const {
  rl::PolicyFile file;
  file.kind = kSoftmaxKind;
  file.num_actions = num_actions_;
  file.obs_dim = static_cast<int>(state_dim_);
  file.provenance = provenance;
  nlohmann::json p = nlohmann::json::object();
  p["representation"] = std::string(base::EnumName(options_.representation));
  p["options"] = TextFields(Options::Schema(), options_);
  p["steps"] = impl_->steps;
  p["norm_squared"] = base::FormatReal(impl_->norm_sq);
  p["norm_exact"] = impl_->norm_exact;
  p["norm_bound"] = base::FormatReal(impl_->norm_bound);
  p["has_dictionary"] = impl_->has_dictionary;
  nlohmann::json blocks = nlohmann::json::array();
  for (std::size_t i = 0; i < impl_->blocks.size(); ++i) {
    const Block& b = impl_->blocks[i];
    blocks.push_back(
        {{"kernel", TextFields(KernelParams::Schema(), b.kernel.state_kernel().params())},
         {"centers", b.Z.rows()}});
    const std::string prefix = "block" + std::to_string(i) + ".";
    file.arrays.push_back({prefix + "mean", b.standardizer.mean});
    file.arrays.push_back({prefix + "scale", b.standardizer.scale});
    file.arrays.push_back({prefix + "centers", b.Z});
    file.arrays.push_back({prefix + "coefficients", b.W});
  }
  p["blocks"] = blocks;
  if (impl_->has_dictionary) file.arrays.push_back({"dictionary.states", impl_->dict_raw});
  file.policy_json = p.dump();
  return file;
}

SoftmaxPolicy SoftmaxPolicy::FromPolicyFile(const rl::PolicyFile& file) {
  try {
    return FromPolicyFileFields(file);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("policy file: malformed policy fields (") + e.what() + ")");
  } catch (const Error& e) {
    // Schemas and constructors name their field; the message says it is the file's.
    const std::string what = e.what();
    if (what.rfind("policy file", 0) == 0) throw;
    throw Error("policy file: " + what);
  }
}

SoftmaxPolicy SoftmaxPolicy::FromPolicyFileFields(const rl::PolicyFile& file) {
  if (file.kind != kSoftmaxKind)
    throw Error("policy file: kind = '" + Excerpt(file.kind) + "', expected '" + kSoftmaxKind +
                "'");
  const nlohmann::json p = nlohmann::json::parse(file.policy_json);
  const int A = file.num_actions;
  const Eigen::Index d = file.obs_dim;
  Options options = ReadTextFields(Options::Schema(), Member(p, "options"), "policy options");
  const nlohmann::json& rep = Member(p, "representation");
  if (!rep.is_string() || rep.get<std::string>() != base::EnumName(options.representation))
    throw Error("policy file: representation " + rep.dump() +
                " differs from its options' representation");
  SoftmaxPolicy pi(A, d, options);
  Impl& impl = *pi.impl_;
  const nlohmann::json& steps = Member(p, "steps");
  if (!steps.is_number_integer() || steps.get<std::int64_t>() < 0 ||
      steps.get<std::int64_t>() > std::numeric_limits<int>::max())
    throw Error("policy file: steps = " + steps.dump() + ": must be an integer >= 0");
  impl.steps = steps.get<int>();
  impl.norm_sq = RealText(p, "norm_squared");
  impl.norm_bound = RealText(p, "norm_bound");
  const nlohmann::json& exact = Member(p, "norm_exact");
  const nlohmann::json& has_dict = Member(p, "has_dictionary");
  if (!exact.is_boolean() || !has_dict.is_boolean())
    throw Error("policy file: norm_exact and has_dictionary must be true or false");
  impl.norm_exact = exact.get<bool>();
  const nlohmann::json& blocks = Member(p, "blocks");
  if (!blocks.is_array()) throw Error("policy file: policy 'blocks' is not a list");
  const bool one_block = options.representation == Representation::kDictionary ||
                         options.representation == Representation::kLandmark;
  if (one_block && blocks.size() > 1)
    throw Error("policy file: " + std::to_string(blocks.size()) + " blocks; the " +
                std::string(base::EnumName(options.representation)) +
                " representation has at most one");
  if (has_dict.get<bool>() !=
      (options.representation == Representation::kDictionary && !blocks.empty()))
    throw Error("policy file: has_dictionary disagrees with the representation and its blocks");
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    const nlohmann::json& bj = blocks[i];
    const std::string prefix = "block" + std::to_string(i) + ".";
    if (!bj.is_object()) throw Error("policy file: " + prefix + " is not an object");
    const KernelParams params =
        ReadTextFields(KernelParams::Schema(), Member(bj, "kernel"), prefix + "kernel");
    const nlohmann::json& m_json = Member(bj, "centers");
    if (!m_json.is_number_integer() || m_json.get<std::int64_t>() < 0)
      throw Error("policy file: " + prefix + "centers = " + m_json.dump() + ": must be >= 0");
    const Eigen::Index m = m_json.get<Eigen::Index>();
    if (params.bandwidths.size() != 0 && params.bandwidths.size() != d)
      throw Error("policy file: " + prefix + "kernel has " +
                  std::to_string(params.bandwidths.size()) + " bandwidths for dimension " +
                  std::to_string(d));
    Standardizer t;
    t.mean = file.Array(prefix + "mean", 1, d);
    t.scale = file.Array(prefix + "scale", 1, d);
    if (!(t.scale.array() > 0.0).all())
      throw Error("policy file: " + prefix + "scale has entries <= 0");
    Block b;
    b.Init(StateActionKernel(kernels::Kernel(params), A), t);
    const Eigen::MatrixXd& Z = file.Array(prefix + "centers", m, d);
    b.Resize(m, A);
    for (Eigen::Index j = 0; j < m; ++j) b.SetRow(j, Z.row(j));
    b.W = file.Array(prefix + "coefficients", m, A);
    impl.blocks.push_back(std::move(b));
  }
  if (has_dict.get<bool>()) {
    // The dictionary's Gram and factor, recomputed as SetDictionary computes them.
    Block& b = impl.blocks.front();
    impl.dict_raw = file.Array("dictionary.states", b.Z.rows(), d);
    if (b.Z.rows() < 1) throw Error("policy file: the dictionary has no states");
    impl.K_dd.resize(b.Z.rows(), b.Z.rows());
    StateGram(b.kernel.state_kernel(), b.Z, b.Z, impl.K_dd);
    Eigen::MatrixXd reg = impl.K_dd;
    reg.diagonal().array() += options.dictionary_ridge * impl.K_dd.diagonal().mean();
    impl.dict_llt.compute(reg);
    if (impl.dict_llt.info() != Eigen::Success)
      throw Error("policy file: the dictionary's K_DD + rho I is not positive definite");
    impl.has_dictionary = true;
  }
  return pi;
}

void SoftmaxPolicy::Save(const std::string& path, const rl::PolicyProvenance& provenance) const {
  rl::SavePolicyFile(path, ToPolicyFile(provenance));
}

SoftmaxPolicy SoftmaxPolicy::Load(const std::string& path) {
  const rl::PolicyFile file = rl::LoadPolicyFile(path);
  try {
    return FromPolicyFile(file);
  } catch (const Error& e) {
    throw Error(rl::NamingPolicyFile(path, e.what()));
  }
}

double MeanKl(const Eigen::Ref<const Eigen::MatrixXd>& logits_p,
              const Eigen::Ref<const Eigen::MatrixXd>& logits_q) {
  if (logits_p.rows() != logits_q.rows() || logits_p.cols() != logits_q.cols())
    throw Error("mean KL: logit matrices of different shapes");
  if (logits_p.rows() == 0) return 0.0;
  const Eigen::MatrixXd lp = rl::LogSoftmax(logits_p), lq = rl::LogSoftmax(logits_q);
  const double total = (lp.array().exp() * (lp - lq).array()).rowwise().sum().cwiseMax(0.0).sum();
  return total / static_cast<double>(logits_p.rows());
}

}  // namespace rkhs::policy
