#include "rkhs/kernels/state_action_kernel.hpp"

#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/threads.hpp"

namespace rkhs::kernels {
namespace {

// Indices of the entries of `a` equal to each action.
std::vector<std::vector<Eigen::Index>> GroupByAction(const Eigen::Ref<const Eigen::VectorXi>& a,
                                                     int num_actions) {
  std::vector<std::vector<Eigen::Index>> groups(num_actions);
  for (Eigen::Index i = 0; i < a.size(); ++i) groups[a[i]].push_back(i);
  return groups;
}

// True if idx is one run first, first+1, ...: the block can be written in place.
bool IsContiguous(const std::vector<Eigen::Index>& idx) {
  return idx.empty() || idx.back() - idx.front() + 1 == static_cast<Eigen::Index>(idx.size());
}

}  // namespace

StateActionKernel::StateActionKernel(Kernel state_kernel, int num_actions)
    : state_kernel_(std::move(state_kernel)), num_actions_(num_actions) {
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
}

void StateActionKernel::CheckActions(const Eigen::Ref<const Eigen::VectorXi>& a,
                                     const char* field) const {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (a[i] < 0 || a[i] >= num_actions_)
      throw Error(FieldValue(std::string(field) + "[" + std::to_string(i) + "]", a[i]) +
                  ": action out of range [0, " + std::to_string(num_actions_) + ")");
}

double StateActionKernel::operator()(const Eigen::Ref<const Eigen::VectorXd>& s, int a,
                                     const Eigen::Ref<const Eigen::VectorXd>& t, int b) const {
  return a == b ? state_kernel_(s, t) : 0.0;
}

void StateActionKernel::Gram(const Eigen::Ref<const Eigen::MatrixXd>& S,
                             const Eigen::Ref<const Eigen::VectorXi>& a,
                             const Eigen::Ref<const Eigen::MatrixXd>& T,
                             const Eigen::Ref<const Eigen::VectorXi>& b,
                             Eigen::Ref<Eigen::MatrixXd> G) const {
  if (a.size() != S.rows() || b.size() != T.rows())
    throw Error("state-action Gram: " + std::to_string(S.rows()) + " states with " +
                std::to_string(a.size()) + " actions, " + std::to_string(T.rows()) +
                " states with " + std::to_string(b.size()) + " actions");
  if (G.rows() != S.rows() || G.cols() != T.rows())
    throw Error("state-action Gram: output has the wrong shape");
  CheckActions(a, "action");
  CheckActions(b, "action");
  const auto rows = GroupByAction(a, num_actions_);
  const auto cols = GroupByAction(b, num_actions_);
  bool grouped = true;
  for (int act = 0; act < num_actions_; ++act)
    grouped = grouped && IsContiguous(rows[act]) && IsContiguous(cols[act]);
  if (grouped) {
    // Samples grouped by action: zero only the off-diagonal blocks (entry (i, j) with
    // a_i != b_j lies in one of them; the diagonal blocks are overwritten below), so every
    // entry of G is written once instead of twice.
    // Over the actions that occur only: a loop over all A^2 pairs took seconds at A = 65536.
    std::vector<int> row_actions, col_actions;
    for (int act = 0; act < num_actions_; ++act) {
      if (!rows[act].empty()) row_actions.push_back(act);
      if (!cols[act].empty()) col_actions.push_back(act);
    }
    for (const int ra : row_actions)
      for (const int cb : col_actions)
        if (ra != cb)
          G.block(rows[ra].front(), cols[cb].front(), static_cast<Eigen::Index>(rows[ra].size()),
                  static_cast<Eigen::Index>(cols[cb].size()))
              .setZero();
  } else {
    G.setZero();
  }
  Eigen::MatrixXd block;
  for (int act = 0; act < num_actions_; ++act) {
    const auto& ri = rows[act];
    const auto& ci = cols[act];
    if (ri.empty() || ci.empty()) continue;
    const Eigen::Index nr = static_cast<Eigen::Index>(ri.size());
    const Eigen::Index nc = static_cast<Eigen::Index>(ci.size());
    if (IsContiguous(ri) && IsContiguous(ci)) {
      // Samples grouped by action (as the solvers arrange them): assemble in place.
      state_kernel_.Gram(S.middleRows(ri.front(), nr), T.middleRows(ci.front(), nc),
                         G.block(ri.front(), ci.front(), nr, nc));
    } else {
      block.resize(nr, nc);
      state_kernel_.Gram(S(ri, Eigen::all), T(ci, Eigen::all), block);
      G(ri, ci) = block;
    }
  }
}

void StateActionKernel::WeightedGram(const Eigen::Ref<const Eigen::MatrixXd>& S,
                                     const Eigen::Ref<const Eigen::MatrixXd>& W,
                                     const Eigen::Ref<const Eigen::MatrixXd>& T,
                                     const Eigen::Ref<const Eigen::VectorXi>& b,
                                     Eigen::Ref<Eigen::MatrixXd> G) const {
  if (W.rows() != S.rows() || W.cols() != num_actions_)
    throw Error("state-action weighted Gram: weights are " + std::to_string(W.rows()) + " x " +
                std::to_string(W.cols()) + ", expected " + std::to_string(S.rows()) + " x " +
                std::to_string(num_actions_));
  if (b.size() != T.rows()) throw Error("state-action weighted Gram: actions and states differ");
  CheckActions(b, "action");
  state_kernel_.Gram(S, T, G);
  // G(i, j) *= W(i, b_j): column j picks the weight of its own action.
#pragma omp parallel for num_threads(base::Threads()) schedule(static)
  for (Eigen::Index j = 0; j < T.rows(); ++j) G.col(j).array() *= W.col(b[j]).array();
}

}  // namespace rkhs::kernels
