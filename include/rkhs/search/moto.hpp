// rkhs/search/moto.hpp — MOTO, step-based MORE (Akrour, Abdolmaleki, Abdulsamad, Peters &
// Neumann 2018, "Model-free trajectory-based policy optimization with monotonic improvement";
// seed 003; docs/design.md, "MOTO"): time-indexed linear-Gaussian policies
//     pi_t(u | x) = N(K_t x + k_t, Sigma_t),   t = 0, ..., T - 1,
// on a continuous-action environment (rl::ContinuousEnvironment) with a fixed horizon T.
//
// Iteration: run N episodes with the current policies (episode j of the run resets with
// StreamSeed(seed, kEpisodes, j) and draws its action noise from StreamSeed(seed, kMotoActions,
// j)); then, backward from t = T - 1 to 0,
//   1. fit a quadratic Q_t(x, u) = z^T A z + b^T z + c, z = (x, u), by ridge regression
//      (FitQuadraticModel, on standardized inputs) of the targets r_t + V_{t+1}(x_{t+1}) over
//      this iteration's samples and those of the previous `reuse_iterations` iterations, where
//      V_{t+1}(x) = E_{u ~ pi_{t+1}}[Q_{t+1}(x, u)] = Q_{t+1}(x, K x + k) + tr(A_uu Sigma) of the
//      ALREADY UPDATED pi_{t+1} (V_T = 0): the backward scheme;
//   2. solve   max E_{x ~ p_t} E_{u ~ pi}[Q_t(x, u)]
//              s.t. E_{x ~ p_t} KL(pi(.|x) || pi_t(.|x)) <= eps,  H(pi_t) - H(pi) <= beta
//      with p_t this iteration's states at t (their second moment), in closed form:
//      pi ∝ pi_t^{eta/(eta+omega)} exp(Q_t / (eta + omega)), i.e. with P = Sigma^{-1},
//      Q_t(x, u) = u^T R u + u^T (S x + r) + f(x) and F = eta P - 2 R,
//          K' = F^{-1}(eta P K + S),  k' = F^{-1}(eta P k + r),  Sigma' = (eta + omega) F^{-1},
//      (eta, omega) minimizing the dual (SolveContextualMoreDual in the whitened actions
//      u = K x + k + L v, Sigma = L L^T, where it is MORE's dual averaged over the states).
// Reused samples enter the regression with weight one (no importance weights: Q_t(x, u) does not
// depend on the policy at t, and the targets are recomputed with the current V_{t+1}).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/continuous_environment.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/gaussian_search.hpp"

namespace rkhs::search {

/// The policy of one time step: u ~ N(gain x + bias, covariance).
struct LinearGaussianStep {
  Eigen::MatrixXd gain;        ///< du x dx
  Eigen::VectorXd bias;        ///< du
  Eigen::MatrixXd covariance;  ///< du x du, positive definite
  Eigen::VectorXd Mean(const Eigen::Ref<const Eigen::VectorXd>& x) const { return gain * x + bias; }
};

/// What one per-step update reached.
struct MotoStepResult {
  LinearGaussianStep next;
  MoreDual dual;              ///< in the scaled, whitened problem (covariance there, no mean)
  double expected_kl = 0.0;   ///< E_x KL(next(.|x) || old(.|x)) over the states' moment
  double entropy_loss = 0.0;  ///< H(old) - H(next)
  double expected_q = 0.0;    ///< E_x E_{u ~ next}[Q(x, u)]
};

/// E_x KL(p(.|x) || q(.|x)) for two linear-Gaussian steps, x with second moment
/// `state_moment` = E[(x, 1)(x, 1)^T] ((dx + 1) x (dx + 1)).
double ExpectedKl(const LinearGaussianStep& p, const LinearGaussianStep& q,
                  const Eigen::Ref<const Eigen::MatrixXd>& state_moment);
/// E_x E_{u ~ p(.|x)}[Q(x, u)] for a quadratic Q over z = (x, u).
double ExpectedQ(const QuadraticModel& q, const LinearGaussianStep& p,
                 const Eigen::Ref<const Eigen::MatrixXd>& state_moment);
/// The value V(x) = E_{u ~ p(.|x)}[Q(x, u)] as a quadratic in x.
QuadraticModel StepValue(const QuadraticModel& q, const LinearGaussianStep& p);

/// The whitened problem of one step: A_v = L^T R L, b(x) = B_v (x, 1) with
/// B_v = L^T [2 R K + S, 2 R k + r], c = E_x Q(x, K x + k) (Q divided by `scale` > 0).
struct MotoStepDualProblem {
  Eigen::MatrixXd a;         ///< du x du
  Eigen::MatrixXd b_moment;  ///< E[b b^T] = B_v M B_v^T
  Eigen::MatrixXd b_map;     ///< B_v, du x (dx + 1)
  double c = 0.0;
  double entropy_floor = 0.0;  ///< H(N(0, I)) - beta (-inf without an entropy bound)
};
MotoStepDualProblem MakeMotoStepDualProblem(const QuadraticModel& q, const LinearGaussianStep& old,
                                            const Eigen::Ref<const Eigen::MatrixXd>& state_moment,
                                            double entropy_loss_bound, double scale = 1.0);

/// One step's update of `old` for the model `q` (over z = (x, u), x of size state_moment - 1),
/// KL bound eps > 0 and entropy-loss bound beta (+inf: none). `scale` > 0 divides Q for the dual
/// (its solution is invariant; it keeps eta of order one). Throws rkhs::Error on bad sizes.
MotoStepResult MotoStepUpdate(const QuadraticModel& q, const LinearGaussianStep& old,
                              const Eigen::Ref<const Eigen::MatrixXd>& state_moment, double epsilon,
                              double entropy_loss_bound, double scale = 1.0);

struct MotoOptions {
  int horizon = 0;  ///< T; 0: the environment's time limit
  int episodes_per_iteration = 20;
  int max_iterations = 100;
  double epsilon = 0.5;       ///< per-step bound on the expected KL
  double entropy_loss = 0.1;  ///< per-step bound on H(pi_t) - H(pi_t'); <= 0: none
  double ridge = 1e-6;        ///< the Q regression's penalty (on standardized features)
  int reuse_iterations = 2;   ///< also regress on the previous this many iterations' episodes
  double initial_std = 1.0;   ///< Sigma_t = initial_std^2 I at the start (action units)
  int eval_episodes = 10;     ///< episodes of the mean policy per evaluation (0: none)
  int eval_every = 1;         ///< evaluate every this many iterations (and the last)
  std::uint64_t seed = 0;

  static const base::OptionSchema<MotoOptions>& Schema();
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

struct MotoIteration : rl::TrainingRecord {
  std::int64_t episodes = 0;
  double mean_kl = 0.0, max_kl = 0.0;  ///< over the steps, the expected KL reached
  double mean_entropy = 0.0;           ///< mean over t of H(pi_t)
  double mean_entropy_loss = 0.0;
  double mean_eta = 0.0, mean_omega = 0.0;  ///< in the scaled problems
  double mean_model_r2 = 0.0;               ///< of the Q fits on their samples
  int dual_evaluations = 0;
  double mean_std = 0.0;  ///< mean over t of sqrt(trace Sigma_t / du)
};
/// metrics.csv of a MOTO run: the trainers' ten columns (step_size = mean_eta, kl = mean_kl),
/// episodes, then MOTO's own.
const base::ColumnTable<MotoIteration>& MotoMetricsTable();

struct MotoSummary : rl::TrainingSummary {
  std::vector<MotoIteration> iterations;
  std::vector<LinearGaussianStep> policy;  ///< the final pi_0, ..., pi_{T-1}
};

/// The mean return of the deterministic policy u_t = K_t x + k_t over `episodes` episodes reset
/// with StreamSeed(seed, kEvalEpisodes, j).
double EvaluateMeanPolicy(const rl::ContinuousEnvironment& env,
                          const std::vector<LinearGaussianStep>& policy, int episodes,
                          std::uint64_t seed);

/// Runs MOTO. Throws rkhs::Error for invalid options or an environment without a horizon; an
/// episode that terminates before the horizon, a non-finite value or a failed solve ends the run
/// with status failed.
MotoSummary RunMoto(const rl::ContinuousEnvironment& env, const MotoOptions& options,
                    const std::vector<rl::Callback<MotoIteration>*>& callbacks = {});

}  // namespace rkhs::search
