// rkhs/search/episodic_search.hpp — episodic policy search with a Gaussian search distribution
// (REPS or MORE, gaussian_search.hpp) on an objective R(theta) to maximize: benchmark functions
// with known optima (a rotated ill-conditioned quadratic, Rosenbrock) and the return of a linear
// policy on an environment (the episodic objective of seed 003's robotics setting).
//
// Iteration k: draw N samples theta_i ~ N(mu_k, Sigma_k) from StreamSeed(seed, kSearchSamples,
// k) (bit-exact Box-Muller normals), evaluate R(theta_i) (evaluation counter e for the i-th
// evaluation of the run), update with REPS or MORE (MORE may reuse the samples of the last
// `reuse_iterations` iterations for its regression), record KL, entropy, the dual variables and
// R(mu_{k+1}) (not counted as an evaluation: a report, as the distance to the optimum is).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/continuous_environment.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/gaussian_search.hpp"

namespace rkhs::search {

/// An objective to maximize.
class EpisodicObjective {
 public:
  virtual ~EpisodicObjective() = default;
  virtual int dim() const = 0;
  /// R(theta). `evaluation` numbers the call within a run (stochastic objectives draw their
  /// episodes from it, so a run is deterministic for its seed).
  virtual double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta,
                          std::uint64_t evaluation) = 0;
  /// The maximizer, if known.
  virtual std::optional<Eigen::VectorXd> optimum() const { return std::nullopt; }
  /// A noise-free report of R(theta) (the mean policy's value); default Evaluate with an index
  /// outside the run's range.
  virtual double Report(const Eigen::Ref<const Eigen::VectorXd>& theta) {
    return Evaluate(theta, ~std::uint64_t{0});
  }
  /// Environment steps used so far (0 for functions).
  virtual std::int64_t env_steps() const { return 0; }
};

/// R(x) = -(1/2) (x - x*)^T Q^T D Q (x - x*), D = diag(condition^{i/(d-1)}), Q a random rotation
/// (QR of a standard normal matrix drawn from `seed`), x* = (1, ..., 1). Maximum 0 at x*.
class RotatedQuadratic final : public EpisodicObjective {
 public:
  RotatedQuadratic(int dim, double condition, std::uint64_t seed);
  int dim() const override { return static_cast<int>(optimum_.size()); }
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t) override;
  std::optional<Eigen::VectorXd> optimum() const override { return optimum_; }
  const Eigen::MatrixXd& hessian() const { return hessian_; }  ///< Q^T D Q

 private:
  Eigen::MatrixXd hessian_;
  Eigen::VectorXd optimum_;
};

/// R(x) = -sum_{i<d} [100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2]. Maximum 0 at (1, ..., 1).
class Rosenbrock final : public EpisodicObjective {
 public:
  explicit Rosenbrock(int dim);
  int dim() const override { return dim_; }
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t) override;
  std::optional<Eigen::VectorXd> optimum() const override { return Eigen::VectorXd::Ones(dim_); }

 private:
  int dim_;
};

/// What the linear-policy objectives below share: Evaluate(theta, e) is the mean undiscounted
/// return of `episodes` counted episodes, episode j starting from Reset(StreamSeed(seed,
/// kEpisodes, e * episodes + j)); Report(theta) the mean of `report_episodes` uncounted ones from
/// the kEvalEpisodes stream; env_steps() counts the counted episodes' steps. A subclass runs one
/// episode of the policy theta (Episode).
class LinearPolicyObjective : public EpisodicObjective {
 public:
  int dim() const override { return dim_; }
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& theta,
                  std::uint64_t evaluation) override;
  double Report(const Eigen::Ref<const Eigen::VectorXd>& theta) override;
  std::int64_t env_steps() const override { return env_steps_; }

 protected:
  /// `who` and `env_name` name the objective and its environment in messages; throws
  /// rkhs::Error unless obs_dim >= 1 and has_actions (the message then says the environment needs
  /// `actions_needed`), the environment has a time limit and both episode counts are >= 1.
  LinearPolicyObjective(const std::string& who, const std::string& env_name, int obs_dim,
                        bool has_actions, const char* actions_needed, int max_episode_steps,
                        int dim, int episodes, int report_episodes, std::uint64_t seed);
  /// One episode of the policy theta from Reset(reset_seed); its steps added to env_steps_ if
  /// `count`. Returns its undiscounted return.
  virtual double Episode(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t reset_seed,
                         bool count) = 0;
  int obs_dim_, dim_;
  std::int64_t env_steps_ = 0;

 private:
  int episodes_, report_episodes_;
  std::uint64_t seed_;
};

/// The mean undiscounted return of the deterministic linear policy a = argmax_a (W obs + w0)_a
/// (theta = W and w0 row-major, A x (obs_dim + 1); for A = 2 one row, a = [w . obs + w0 > 0]),
/// over episodes as LinearPolicyObjective says.
class LinearPolicyReturn final : public LinearPolicyObjective {
 public:
  LinearPolicyReturn(const rl::Environment& env, int episodes, int report_episodes,
                     std::uint64_t seed);
  /// The action of the policy theta at `obs`.
  int Act(const Eigen::Ref<const Eigen::VectorXd>& theta,
          const Eigen::Ref<const Eigen::VectorXd>& obs) const;

 private:
  double Episode(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t reset_seed,
                 bool count) override;
  std::unique_ptr<rl::Environment> env_;
  int actions_, rows_;
};

/// The mean undiscounted return of the deterministic linear feedback u = W obs + w0 (clipped by
/// the environment to its action box; theta = [W, w0] row-major, du x (obs_dim + 1)) on a
/// continuous-action environment, over episodes as LinearPolicyObjective says.
class LinearFeedbackReturn final : public LinearPolicyObjective {
 public:
  LinearFeedbackReturn(const rl::ContinuousEnvironment& env, int episodes, int report_episodes,
                       std::uint64_t seed);
  /// The action of theta at `obs` (before the environment's clipping).
  Eigen::VectorXd Act(const Eigen::Ref<const Eigen::VectorXd>& theta,
                      const Eigen::Ref<const Eigen::VectorXd>& obs) const;

 private:
  double Episode(const Eigen::Ref<const Eigen::VectorXd>& theta, std::uint64_t reset_seed,
                 bool count) override;
  std::unique_ptr<rl::ContinuousEnvironment> env_;
  int action_dim_;
};

enum class SearchAlgorithm { kReps, kMore };
constexpr auto EnumNamesOf(SearchAlgorithm) {
  return base::EnumTable<SearchAlgorithm, 2>{
      "search algorithm", {{{SearchAlgorithm::kReps, "reps"}, {SearchAlgorithm::kMore, "more"}}}};
}

struct EpisodicSearchOptions {
  SearchAlgorithm algorithm = SearchAlgorithm::kReps;
  int samples_per_iteration = 100;  ///< N
  int max_iterations = 500;
  double epsilon = 0.5;  ///< KL bound per iteration
  /// MORE: beta, the bound on H(pi_k) - H(pi_{k+1}); <= 0 means no entropy constraint.
  double entropy_loss = 0.0;
  double ridge = 1e-6;        ///< MORE: the regression penalty (mean squared error units)
  int reuse_iterations = 0;   ///< MORE: also regress on the last this many iterations' samples
  double min_variance = 0.0;  ///< REPS: added to the ML covariance's diagonal
  double initial_std = 1.0;   ///< Sigma_0 = initial_std^2 I
  double initial_mean = 0.0;  ///< mu_0 = initial_mean (1, ..., 1)
  /// Stop once |mu - theta*| <= target_distance (objectives with a known optimum), or once
  /// R(mu) >= target_return (when finite). Neither: run max_iterations.
  double target_distance = 1e-3;
  double target_return = std::numeric_limits<double>::quiet_NaN();
  /// Stop when a target is met (else record the first iteration that met it and go on).
  bool stop_at_target = true;
  /// Stop when the search distribution collapsed: trace(Sigma) <= this (0: never).
  double min_trace = 1e-20;
  std::uint64_t seed = 0;

  static const base::OptionSchema<EpisodicSearchOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct EpisodicSearchIteration : rl::TrainingRecord {
  std::int64_t evaluations = 0;  ///< objective evaluations so far
  double mean_sample_return = 0.0;
  double best_sample_return = 0.0;
  double mean_objective = 0.0;                                 ///< R(mu_{k+1}) by Report
  double distance = std::numeric_limits<double>::quiet_NaN();  ///< |mu_{k+1} - theta*|
  double kl = 0.0;                                             ///< KL(pi_{k+1} || pi_k) reached
  double dual_kl = 0.0;       ///< REPS: the weights' KL; MORE: the dual's KL
  double entropy = 0.0;       ///< H(pi_{k+1})
  double entropy_loss = 0.0;  ///< H(pi_k) - H(pi_{k+1})
  double eta = 0.0, omega = 0.0;
  int dual_evaluations = 0;
  double model_r2 = std::numeric_limits<double>::quiet_NaN();  ///< MORE's fit
  double std_max = 0.0;  ///< sqrt of Sigma's largest eigenvalue
};

/// metrics.csv's columns for a search's iterations: the ppo kind's ten (step_size is eta; the
/// three RKHS-only columns nan), episodes (= evaluations), then the search's own.
const base::ColumnTable<EpisodicSearchIteration>& EpisodicSearchMetricsTable();

/// A search's summary: the trainers' common fields (rl::TrainingSummary: status, message,
/// wall_seconds, ...; env_steps and the return figures are the objective's, set by the caller
/// that knows it is an environment) and the search's own.
struct EpisodicSearchSummary : rl::TrainingSummary {
  std::vector<EpisodicSearchIteration> iterations;
  Gaussian final;
  double final_objective = 0.0;
  double final_distance = std::numeric_limits<double>::quiet_NaN();
  /// The first iteration (and evaluations) where the target was met; empty if never.
  std::optional<int> iterations_to_target;
  std::optional<std::int64_t> evaluations_to_target;
};

/// Runs the search. Callbacks (not owned) see every iteration and may stop it. Throws
/// rkhs::Error for invalid options or an objective of dimension < 1.
EpisodicSearchSummary RunEpisodicSearch(
    EpisodicObjective& objective, const EpisodicSearchOptions& options,
    const std::vector<rl::Callback<EpisodicSearchIteration>*>& callbacks = {});

/// d x n standard normals from `rng` by Box-Muller on base::Uniform01 (bit-exact everywhere).
Eigen::MatrixXd StandardNormals(int d, int n, std::mt19937_64& rng);

}  // namespace rkhs::search
