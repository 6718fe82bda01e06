// FixedPointKrr::FitDistributed (docs/design.md §9): the nystrom fit with the rows spread over
// the ranks of a base::Comm. What is global (n, the action counts, the standardizer, the
// landmarks and their states, the m x m system) is agreed by collectives; the rows' features are
// formed and reduced where the rows are. Every step that can fail on one rank alone runs inside
// base::Collectively, so a failure reaches every rank instead of leaving the others waiting.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "problem.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "solvers/nystrom.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval {

using internal::Clock;
using internal::KrrProblem;
using internal::SecondsSince;

namespace {

// One run of equal sort keys of one rank: its rows [local_begin, local_begin + length) of that
// rank's sorted problem are the rows [global_begin, ...) of the whole data set's sorted order.
struct Segment {
  std::int64_t key = 0;
  int rank = 0;
  Eigen::Index local_begin = 0, length = 0, global_begin = 0;
};

// The sort key of BuildProblem: the action, and in the sampled form the next action within it.
std::int64_t SortKey(const KrrProblem& p, Eigen::Index k, bool sampled) {
  return static_cast<std::int64_t>(p.actions[k]) * p.num_actions +
         (sampled ? p.next_actions[k] : 0);
}

// The whole data set's sorted order from every rank's runs of equal keys. BuildProblem's stable
// sort by key over the file order puts, for each key, rank 0's rows of that key (in their own
// order) before rank 1's, and so on: the segments sorted by (key, rank).
std::vector<Segment> GlobalSegments(const KrrProblem& p, bool sampled, const base::Comm& comm) {
  std::vector<std::int64_t> runs;  // (key, length) pairs
  for (Eigen::Index k = 0; k < p.n;) {
    const std::int64_t key = SortKey(p, k, sampled);
    Eigen::Index end = k + 1;
    while (end < p.n && SortKey(p, end, sampled) == key) ++end;
    runs.push_back(key);
    runs.push_back(end - k);
    k = end;
  }
  std::vector<std::size_t> counts;
  const std::vector<std::int64_t> all = comm.Allgatherv(runs, &counts);
  std::vector<Segment> segments;
  std::size_t at = 0;
  for (int r = 0; r < comm.size(); ++r) {
    Eigen::Index local = 0;
    for (std::size_t q = 0; q < counts[static_cast<std::size_t>(r)]; q += 2, at += 2) {
      Segment s;
      s.key = all[at];
      s.rank = r;
      s.local_begin = local;
      s.length = all[at + 1];
      local += s.length;
      segments.push_back(s);
    }
  }
  std::stable_sort(segments.begin(), segments.end(),
                   [](const Segment& a, const Segment& b) { return a.key < b.key; });
  Eigen::Index g = 0;
  for (Segment& s : segments) {
    s.global_begin = g;
    g += s.length;
  }
  return segments;
}

// The segment holding global sorted position g.
const Segment& SegmentOf(const std::vector<Segment>& segments, Eigen::Index g) {
  auto it = std::upper_bound(segments.begin(), segments.end(), g,
                             [](Eigen::Index x, const Segment& s) { return x < s.global_begin; });
  RKHS_CHECK(it != segments.begin(), "a segment holds every position");
  return *(it - 1);
}

// The rows of every rank, row-major, concatenated in rank order (an n x cols matrix).
Eigen::MatrixXd GatherRows(const Eigen::MatrixXd& local, const base::Comm& comm) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const RowMajor rows = local;
  std::vector<double> flat(rows.data(), rows.data() + rows.size());
  const std::vector<double> all = comm.Allgatherv(flat);
  const Eigen::Index cols = local.cols();
  const Eigen::Index n = cols > 0 ? static_cast<Eigen::Index>(all.size()) / cols : 0;
  return Eigen::Map<const RowMajor>(all.data(), n, cols);
}

// The largest of a non-negative double over the ranks: non-negative doubles (and +inf) order as
// their bit patterns read as signed 64-bit integers.
double AllreduceMaxNonNegative(double x, const base::Comm& comm) {
  std::int64_t bits = 0;
  std::memcpy(&bits, &x, sizeof bits);
  comm.AllreduceMax(&bits, 1);
  std::memcpy(&x, &bits, sizeof x);
  return x;
}

// The names of the solvers that take matrix_free, from the table.
std::vector<std::string> MatrixFreeSolverNames() {
  std::vector<std::string> names;
  for (const SolverInfo& s : Solvers())
    if (s.capabilities.matrix_free) names.emplace_back(s.name);
  return names;
}

// Every rank's rows, in rank order (the whole data set in its file order), on every rank. The
// optional columns are the file's: a rank without rows has none of its own.
base::Transitions GatherTransitions(const base::Transitions& shard, const base::Comm& comm) {
  std::int64_t has[2] = {shard.has_next_actions() ? 1 : 0, shard.has_next_action_probs() ? 1 : 0};
  comm.AllreduceMax(has, 2);
  auto gather_ints = [&](const Eigen::VectorXi& v) {
    const std::vector<int> all = comm.Allgatherv(std::vector<int>(v.data(), v.data() + v.size()));
    return Eigen::VectorXi(
        Eigen::Map<const Eigen::VectorXi>(all.data(), static_cast<Eigen::Index>(all.size())));
  };
  auto gather_doubles = [&](const Eigen::VectorXd& v) {
    const std::vector<double> all =
        comm.Allgatherv(std::vector<double>(v.data(), v.data() + v.size()));
    return Eigen::VectorXd(
        Eigen::Map<const Eigen::VectorXd>(all.data(), static_cast<Eigen::Index>(all.size())));
  };
  base::Transitions all;
  all.num_actions = shard.num_actions;
  all.states = GatherRows(shard.states, comm);
  all.next_states = GatherRows(shard.next_states, comm);
  all.actions = gather_ints(shard.actions);
  all.rewards = gather_doubles(shard.rewards);
  all.done = gather_doubles(shard.done);
  if (has[0]) all.next_actions = gather_ints(shard.next_actions);
  if (has[1]) {
    Eigen::MatrixXd probs = shard.next_action_probs;
    if (probs.size() == 0) probs.resize(0, shard.num_actions);
    all.next_action_probs = GatherRows(probs, comm);
  }
  return all;
}

}  // namespace

SolveReport FixedPointKrr::FitDistributed(const base::Transitions& shard,
                                          const kernels::StateActionKernel& kernel,
                                          const base::Comm& comm) {
  const auto t_start = Clock::now();
  const Options& o = options_;
  report_ = internal::FreshReport(o.solver);
  expansion_ = kernels::KernelExpansion{};
  if (o.solver != SolverType::kNystrom) {
    if (!o.matrix_free || !SolverInfoOf(o.solver).capabilities.matrix_free)
      throw Error("solver = " + report_.solver +
                  ": a distributed fit (several ranks) supports solver = nystrom, or "
                  "matrix_free = true with solver = " +
                  base::JoinAlternatives(MatrixFreeSolverNames()) +
                  " (matrix_free = " + (o.matrix_free ? "true" : "false") + ")");
    // Matrix-free: every product needs every centre, so every rank holds the whole data set
    // and the ranks share each product's kernel rows (MatrixFreeOperator with a communicator).
    return FitOn(GatherTransitions(shard, comm), kernel, &comm);
  }
  const kernels::Kernel& state_kernel = kernel.state_kernel();
  const bool sampled = o.next_action == NextActionForm::kSampled;

  // The whole data set's size; its standardizer (fitted on every rank's states in the file
  // order: the same numbers Fit computes on the whole set).
  Eigen::Index n = 0;
  for (const std::int64_t c : comm.Allgather(shard.size())) n += static_cast<Eigen::Index>(c);
  if (n == 0) throw Error("transitions: empty data set (0 transitions)");
  const Eigen::Index d = shard.dim();
  kernels::Standardizer standardizer = kernels::Standardizer::Identity(d);
  if (o.standardize) standardizer = kernels::Standardizer::Fit(GatherRows(shard.states, comm));

  // This rank's rows, validated and sorted as Fit sorts the whole set.
  KrrProblem p;
  base::Collectively(comm, [&] {
    p = internal::BuildProblem(shard, kernel, o.next_action, o.standardize, &standardizer);
  });
  internal::RequireFiniteShift(o.lambda, n);
  const double shift = o.lambda * static_cast<double>(n);
  internal::RequireFiniteDistances(
      state_kernel, AllreduceMaxNonNegative(internal::ScaledReach(state_kernel, p), comm), d);

  // The whole set's sorted order: its action blocks, and where each rank's rows lie in it.
  const std::vector<Segment> segments = GlobalSegments(p, sampled, comm);
  KrrProblem global;  // what SelectLandmarks reads: n, the blocks (and, for kmeans++, the states)
  global.n = n;
  global.d = d;
  global.num_actions = p.num_actions;
  global.block_start.assign(static_cast<std::size_t>(p.num_actions) + 1, 0);
  for (const Segment& s : segments) {
    const std::int64_t action = s.key / p.num_actions;
    global.block_start[static_cast<std::size_t>(action) + 1] += s.length;
  }
  for (int a = 0; a < p.num_actions; ++a)
    global.block_start[static_cast<std::size_t>(a) + 1] += global.block_start[a];
  if (o.landmark_selection == LandmarkSelection::kKMeansPlusPlus) {
    // k-means++ reads every state of a block: gathered, in the whole set's sorted order.
    const Eigen::MatrixXd gathered = GatherRows(p.states, comm);
    std::vector<Eigen::Index> rank_start(static_cast<std::size_t>(comm.size()) + 1, 0);
    for (const Segment& s : segments) rank_start[static_cast<std::size_t>(s.rank) + 1] += s.length;
    for (int r = 0; r < comm.size(); ++r)
      rank_start[static_cast<std::size_t>(r) + 1] += rank_start[static_cast<std::size_t>(r)];
    global.states.resize(n, d);
    for (const Segment& s : segments)
      global.states.middleRows(s.global_begin, s.length) = gathered.middleRows(
          rank_start[static_cast<std::size_t>(s.rank)] + s.local_begin, s.length);
  }
  const Eigen::Index m_wanted = std::min<Eigen::Index>(o.landmarks, n);
  const std::vector<Eigen::Index> selected =
      internal::SelectLandmarks(global, state_kernel, m_wanted, o.landmark_selection, o.seed);
  global.states.resize(0, 0);

  // The selected landmarks' states: each from the rank that holds it. The others add -0.0,
  // which leaves every double (+0.0 and -0.0 included) unchanged: the sum is exact.
  const Eigen::Index ms = static_cast<Eigen::Index>(selected.size());
  Eigen::MatrixXd Zsel = Eigen::MatrixXd::Constant(ms, d, -0.0);
  std::vector<int> selected_actions(selected.size());
  for (Eigen::Index l = 0; l < ms; ++l) {
    const Eigen::Index g = selected[static_cast<std::size_t>(l)];
    const auto block = std::upper_bound(global.block_start.begin(), global.block_start.end(), g);
    selected_actions[static_cast<std::size_t>(l)] =
        static_cast<int>(block - global.block_start.begin()) - 1;
    const Segment& s = SegmentOf(segments, g);
    if (s.rank == comm.rank()) Zsel.row(l) = p.states.row(s.local_begin + (g - s.global_begin));
  }
  comm.AllreduceSum(Zsel.data(), static_cast<std::size_t>(Zsel.size()));

  // Whitening on every rank (the same numbers everywhere), this rank's rows, the sum.
  SolveReport rep;
  internal::NystromSystem sys;
  double landmark_evaluations = 0.0, row_evaluations = 0.0;
  base::Collectively(comm, [&] {
    internal::PrepareLandmarks(state_kernel, p.num_actions, selected, selected_actions, Zsel, sys,
                               &landmark_evaluations);
    internal::AccumulateNystromRows(p, state_kernel, o.gamma, sys, &row_evaluations);
  });
  const Eigen::Index m = static_cast<Eigen::Index>(sys.landmarks.size());
  const auto t_sum = std::chrono::steady_clock::now();
  comm.AllreduceSum(sys.M.data(), static_cast<std::size_t>(sys.M.size()));
  {
    std::vector<double> tail(sys.rhs.data(), sys.rhs.data() + sys.rhs.size());
    tail.push_back(row_evaluations);
    comm.AllreduceSum(tail.data(), tail.size());
    std::copy(tail.begin(), tail.begin() + m, sys.rhs.data());
    row_evaluations = tail.back();
  }
  if (comm.size() > 1) {
    // Each rank's time in the sum: the last to arrive waited for nobody (its time is the
    // communication), the first waited for the slowest rank's rows too. Max of t and of -t.
    const std::int64_t ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                std::chrono::steady_clock::now() - t_sum)
                                .count();
    std::int64_t extremes[2] = {ns, -ns};
    comm.AllreduceMax(extremes, 2);
    rep.allreduce_seconds = static_cast<double>(-extremes[1]) * 1e-9;
    rep.allreduce_wait_seconds = static_cast<double>(extremes[0] + extremes[1]) * 1e-9;
  }
  sys.M.diagonal().array() += shift;
  rep.kernel_evaluations = landmark_evaluations + row_evaluations;
  rep.assembly_seconds = SecondsSince(t_start);
  rep.landmarks = m;

  // The solve on every rank; rank 0's coefficients and verdict are everyone's.
  Eigen::VectorXd alpha;
  base::Collectively(comm, [&] {
    Eigen::MatrixXd basis;
    internal::SolveNystrom(sys, o, basis, alpha, rep);
  });
  if (comm.size() > 1) {
    alpha.resize(m);
    comm.Broadcast(alpha.data(), static_cast<std::size_t>(m) * sizeof(double), 0);
    std::int64_t termination = static_cast<std::int64_t>(rep.termination);
    comm.Broadcast(&termination, sizeof termination, 0);
    if (comm.rank() != 0) rep.SetTermination(static_cast<Termination>(termination));
  }
  rep.solver = report_.solver;
  if (!alpha.allFinite()) {
    rep.SetTermination(Termination::kNumericalFailure);
    alpha.setZero();
    rep.message += "; non-finite coefficients replaced by 0";
  }
  expansion_.kernel = kernel;
  expansion_.standardizer = standardizer;
  expansion_.centers = sys.Z;
  expansion_.center_actions.resize(m);
  for (int b = 0; b < p.num_actions; ++b)
    for (Eigen::Index l = sys.offset[b]; l < sys.offset[b + 1]; ++l)
      expansion_.center_actions[l] = b;
  expansion_.coefficients = alpha;
  rep.seconds = SecondsSince(t_start);
  report_ = rep;
  return report_;
}

}  // namespace rkhs::eval
