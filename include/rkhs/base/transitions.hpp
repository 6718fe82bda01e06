// rkhs/transitions.hpp — a data set of transitions (s, a, r, s', done[, a'][, pi(.|s')]) and its
// CSV format (docs/interfaces.md "Transitions CSV").
#pragma once

#include <Eigen/Dense>
#include <istream>
#include <string>
#include <vector>

namespace rkhs::base {

class Comm;  // rkhs/base/comm.hpp

/// n transitions of a d-dimensional state and A discrete actions. Row i of every matrix and
/// entry i of every vector belong to transition i.
struct Transitions {
  Eigen::MatrixXd states;       ///< n x d, s_i
  Eigen::VectorXi actions;      ///< n, a_i in [0, num_actions)
  Eigen::VectorXd rewards;      ///< n, r_i
  Eigen::MatrixXd next_states;  ///< n x d, s'_i
  /// n, 1 if s'_i is a true terminal state (time-limit truncation is 0 and still bootstraps).
  Eigen::VectorXd done;
  /// Optional (size 0 or n): sampled next action a'_i ~ pi(. | s'_i), for the sampled form.
  Eigen::VectorXi next_actions;
  /// Optional (0 x 0 or n x num_actions): pi(a | s'_i), for the expected form; rows sum to 1.
  Eigen::MatrixXd next_action_probs;
  /// Number of discrete actions A >= 1.
  int num_actions = 1;

  Eigen::Index size() const { return states.rows(); }
  Eigen::Index dim() const { return states.cols(); }
  bool has_next_actions() const { return next_actions.size() > 0; }
  bool has_next_action_probs() const { return next_action_probs.size() > 0; }

  /// Room for n transitions of a `state_dim`-dimensional state and `action_count` actions:
  /// num_actions set, states, next_states, actions, rewards and done resized (their values
  /// unset), the optional columns left as they are.
  void Resize(Eigen::Index n, Eigen::Index state_dim, int action_count);

  /// Throws rkhs::Error naming the field (and the transition index) on empty data, mismatched
  /// sizes, non-finite numbers, actions out of range, done not in {0, 1}, or probability rows that
  /// are negative or do not sum to 1 within 1e-9.
  void Validate() const;
};

/// The batches stacked in order (rows of the first, then the second, ...). Every batch must
/// have the same dimension, action count and optional columns (rkhs::Error naming the batch
/// otherwise); an empty list gives an empty set.
Transitions Concatenate(const std::vector<const Transitions*>& batches);

/// The largest action count a transitions CSV may declare (pi columns) or imply (1 + the largest
/// action): a bound on the memory a file can make the toolkit allocate.
inline constexpr int kMaxActions = 65536;

/// Reads docs/interfaces.md's transitions CSV. num_actions is the number of pi columns if present,
/// else 1 + the largest action (or next action) seen; an action outside [0, num_actions) (or
/// above kMaxActions - 1) is an error naming its line. A UTF-8 byte-order mark is skipped.
/// Throws rkhs::Error naming the file and line on malformed input (values in messages cut to
/// about 40 characters), and validates the result.
Transitions ReadTransitionsCsv(const std::string& path);

/// ReadTransitionsCsv on a stream; `source` names it in messages (in place of the file name).
Transitions ParseTransitionsCsv(std::istream& in, const std::string& source);

/// The rows of one rank of a distributed read (ReadTransitionsCsvShard).
struct TransitionsShard {
  /// This rank's rows, in file order (possibly none); num_actions is the whole file's.
  Transitions data;
  Eigen::Index first_row = 0;   ///< the file's row index of data's first row
  Eigen::Index total_rows = 0;  ///< rows of the whole file (every rank's together)
  /// The file's optional columns (na; pi0..), known also to a rank without rows.
  bool has_next_actions = false, has_next_action_probs = false;
};

/// ReadTransitionsCsv by the comm.size() ranks of `comm` together, each parsing its own part: the
/// lines after the header row are cut into comm.size() byte ranges of about equal length at line
/// boundaries (rank r reads the lines that start in [h + r (size - h) / R, h + (r + 1) (size - h)
/// / R), h the first byte after the header), the header is parsed by every rank and counted
/// once. A collective. Messages are ReadTransitionsCsv's, with the same line numbers; an error on
/// any rank is thrown on every rank (base::CollectiveError, "rank R: <file>:<line>: ..."). The
/// file must be a regular file (a pipe cannot be read in ranges), of at most R x kMaxCsvFileBytes
/// (each rank's range about 1/R of it). With one rank: exactly ReadTransitionsCsv.
///
/// A glob pattern (`shards/part-*.csv`: PATH has *, ? or [ and no file has that literal name)
/// names shard files: the data set is their concatenation in byte order of the names, each file
/// with its own header row (all the same columns in the same order). Each rank reads whole files:
/// file f goes to rank floor(R S_f / S), S_f the bytes of the files before it, S of all, so the
/// ranks get contiguous runs of about S / R bytes (a rank may get none). At most kMaxShardFiles
/// files, each at most kMaxCsvFileBytes, and at most kMaxCsvFileBytes per rank. Messages name the
/// file and its own line numbers; a pattern that matches nothing is an error.
TransitionsShard ReadTransitionsCsvShard(const std::string& path, const Comm& comm);

/// Writes the CSV (17 significant digits), including the optional columns that are present.
/// Writes to PATH.tmp and renames, so no half-written file is left behind. Each line of
/// `comment` (if any) is written first as a `# ` line (readers skip them).
void WriteTransitionsCsv(const std::string& path, const Transitions& data,
                         const std::string& comment = "");

}  // namespace rkhs::base
