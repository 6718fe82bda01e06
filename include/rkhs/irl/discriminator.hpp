// rkhs/irl/discriminator.hpp — kernel logistic regression between expert and agent samples
// (docs/design.md §6; seed 001, GAIL / AIRL / FAIRL): the discriminator D(x) = sigmoid(h(x))
// whose logit h estimates log rho_E(x) / rho_pi(x) (the classes are weighted equally, so the
// class prior drops out of the logit).
//
//   Nystrom features  phi(x) = Lambda^{-1/2} U^T k(Z, x), K_ZZ = U Lambda U^T (eigenvalues below
//                     1e-10 lambda_max dropped), landmarks Z drawn from both sample sets;
//                     h(x) = w^T phi(x) + b = sum_j alpha_j k(z_j, x) + b with alpha = U
//                     Lambda^{-1/2} w, so ||h - b||_H = |w|_2 (the RKHS norm of the expansion).
//   objective         J(theta) = sum_i c_i log(1 + exp(-(2 y_i - 1)(x_i^T theta + o_i)))
//                                + 1/2 sum_j l2_j theta_j^2,
//                     c_i = 1 / (2 n_class(i)) (each class weighs 1/2), o_i a fixed offset
//                     (AIRL's -log pi(a|s); 0 otherwise), l2_j = l2 for every feature, 0 for the
//                     bias.
//   solver            Newton on the p-dimensional problem with a backtracking (Armijo) line
//                     search: J is strictly convex for l2 > 0 and p (a few hundred) is small, so
//                     each step (an n p^2 Hessian and a p^3 Cholesky) is cheap and the iteration
//                     converges quadratically to a gradient norm of 1e-10 in ~10 steps, with no
//                     stopping heuristics of a quasi-Newton method to tune.
//   L2                the l2 of a log-spaced grid with the smallest held-out (class-weighted)
//                     log-loss on a seeded split, then refitted on all samples.
//
// f-MAX's discriminator (seed 001; f-GAN, Nowozin et al. 2016) replaces the logistic loss by
// the variational form of an f-divergence D_f(rho_E || rho_pi) = E_pi[f(u)], u = rho_E / rho_pi:
// with the output activation T = g_f(v) of f-GAN's table and v = x^T theta + o,
//                     J_f(theta) = sum_expert c_i (-g_f(v_i)) + sum_agent c_i f*(g_f(v_i))
//                                  + 1/2 sum_j l2_j theta_j^2,
// whose unpenalized optimum is g_f(v) = f'(u) (the bound sup_T E_E[T] - E_pi[f*(T)] = D_f is
// tight there, and -2 J_f = D_f at it). Each loss below is convex in v, so the same Newton
// iteration solves it:
//   divergence         f(u)                          g_f(v)            f*(t)            v* (u)
//   forward-kl         u log u                       v                 exp(t - 1)       1 + log u
//   reverse-kl         -log u                        -exp(-v)          -1 - log(-t)     log u
//   jensen-shannon     u log u - (u+1) log((u+1)/2)  log 2 - softplus(-v)  -log(2 - e^t)  log u
//   squared-hellinger  (sqrt(u) - 1)^2               1 - exp(-v)       t / (1 - t)      log(u) / 2
//   pearson            (u - 1)^2                     v                 t^2 / 4 + t      2 (u - 1)
// (Jensen-Shannon's loss is the logistic loss minus log 2 per sample.) FLogRatio inverts v*(u):
// the log-ratio log u that a fitted v stands for, from which the report's log-loss and accuracy
// are computed for every loss alike.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::irl {

/// The f-divergences of f-MAX (file comment's table).
enum class FDivergence { kForwardKl, kReverseKl, kJensenShannon, kSquaredHellinger, kPearson };
constexpr auto EnumNamesOf(FDivergence) {
  return base::EnumTable<FDivergence, 5>{"f-divergence",
                                         {{{FDivergence::kForwardKl, "forward-kl"},
                                           {FDivergence::kReverseKl, "reverse-kl"},
                                           {FDivergence::kJensenShannon, "jensen-shannon"},
                                           {FDivergence::kSquaredHellinger, "squared-hellinger"},
                                           {FDivergence::kPearson, "pearson"}}}};
}
/// f(u), u >= 0 (the generator; f(1) = 0).
double FGenerator(FDivergence f, double u);
/// f*(t), the convex conjugate (+inf outside its domain).
double FConjugate(FDivergence f, double t);
/// T = g_f(v), f-GAN's output activation (maps R into the domain of f*).
double FActivation(FDivergence f, double v);
/// f*(g_f(v)) in closed form (the agent sample's loss; no cancellation near dom f*'s edge).
double FConjugateOfActivation(FDivergence f, double v);
/// v*(u) with g_f(v*) = f'(u), from log u (the optimal discriminator output).
double FOptimalV(FDivergence f, double log_u);
/// log u that v stands for (the inverse of FOptimalV; pearson: -inf for v <= -2).
double FLogRatio(FDivergence f, double v);

/// Nystrom features of a state-action kernel on fixed landmarks (see the file comment).
class NystromFeatureMap {
 public:
  NystromFeatureMap() = default;
  /// Landmarks: raw states (m x d) and actions. Throws rkhs::Error on empty or mismatched input.
  NystromFeatureMap(kernels::StateActionKernel kernel, kernels::Standardizer standardizer,
                    const Eigen::Ref<const Eigen::MatrixXd>& landmark_states,
                    const Eigen::Ref<const Eigen::VectorXi>& landmark_actions);
  /// Number of features p <= m (landmark directions kept).
  Eigen::Index dim() const { return projection_.cols(); }
  Eigen::Index num_landmarks() const { return centers_.rows(); }
  /// n x p features of raw states and actions.
  Eigen::MatrixXd Map(const Eigen::Ref<const Eigen::MatrixXd>& states,
                      const Eigen::Ref<const Eigen::VectorXi>& actions) const;
  /// The kernel expansion sum_j alpha_j k(z_j, .) of w^T phi(.) (bias not included).
  kernels::KernelExpansion Expansion(const Eigen::Ref<const Eigen::VectorXd>& w) const;

 private:
  kernels::StateActionKernel kernel_;
  kernels::Standardizer standardizer_;
  Eigen::MatrixXd centers_;  // standardized landmark states
  Eigen::VectorXi actions_;
  Eigen::MatrixXd projection_;  // m x p: U Lambda^{-1/2}
};

/// A two-class problem (file comment): X is n x p, y in {0, 1} (1 = expert), offset n (or
/// empty), l2 p; the loss is the class-weighted logistic J (divergence empty) or f-MAX's J_f.
/// Views of the caller's arrays, which must outlive it.
struct ClassProblem {
  Eigen::Ref<const Eigen::MatrixXd> X;
  Eigen::Ref<const Eigen::VectorXd> y;
  Eigen::Ref<const Eigen::VectorXd> offset;
  Eigen::Ref<const Eigen::VectorXd> l2;
  std::optional<FDivergence> divergence = std::nullopt;
};
/// The problem's objective at theta with its gradient and Hessian (either may be null).
double ClassObjective(const ClassProblem& problem, const Eigen::Ref<const Eigen::VectorXd>& theta,
                      Eigen::VectorXd* gradient, Eigen::MatrixXd* hessian);

struct DiscriminatorOptions {
  /// Landmarks in total, half drawn uniformly from each sample set (all if fewer). Default 300.
  int landmarks = 300;
  /// L2 grid: `l2_points` log-spaced values over [l2_min, l2_max]. Defaults 1e-6, 1e-1, 6.
  double l2_min = 1e-6;
  double l2_max = 1e-1;
  int l2_points = 6;
  /// Fraction of each class held out to choose l2. Default 0.2.
  double holdout_fraction = 0.2;
  /// Newton: stop at |grad J|_inf <= tolerance or after max_iterations. Defaults 1e-10, 50.
  double tolerance = 1e-10;
  int max_iterations = 50;
  /// Keys discriminator.* of an irl-continuous config.
  static const base::OptionSchema<DiscriminatorOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// What a discriminator fit did.
struct DiscriminatorReport {
  double l2 = 0.0;              ///< the l2 chosen
  std::vector<double> l2_grid;  ///< the grid
  /// Per grid value, the held-out objective without the penalty (class-weighted mean): the
  /// log-loss for the logistic loss, J_f (= -D_f / 2 estimated) for an f-divergence.
  std::vector<double> heldout_log_loss;
  int iterations = 0;          ///< Newton steps of the final fit (all samples)
  bool converged = false;      ///< the final fit reached the gradient tolerance
  double gradient_norm = 0.0;  ///< |grad J|_inf at the end of the final fit
  /// Class-weighted mean log-loss of sigmoid(h) on all samples, h the fitted log-ratio (the
  /// logit; for an f-divergence FLogRatio of v), so that every loss is scored alike.
  double log_loss = 0.0;
  double heldout = 0.0;   ///< heldout_log_loss at the chosen l2
  double accuracy = 0.0;  ///< balanced accuracy (h > 0 = expert) on all samples
  /// VAIRL's bottleneck (NaN for every other update): the dual variable beta used in this fit
  /// and its value after the dual step, the mean KL of the encoders to the prior on the even
  /// mixture of the two sets, and the encoders' standard deviation.
  double bottleneck_beta = std::numeric_limits<double>::quiet_NaN();
  double bottleneck_beta_next = std::numeric_limits<double>::quiet_NaN();
  double bottleneck_kl = std::numeric_limits<double>::quiet_NaN();
  double encoder_sigma = std::numeric_limits<double>::quiet_NaN();
  double seconds = 0.0;
  std::string BriefReport() const;
};

/// f(theta, gradient, hessian) -> value; gradient and hessian may be null.
using NewtonObjective =
    std::function<double(const Eigen::VectorXd&, Eigen::VectorXd*, Eigen::MatrixXd*)>;
/// Newton from *theta on a smooth strictly convex f until |grad|_inf <= tolerance or
/// max_iterations steps, each with a backtracking line search of up to `halvings` halvings for
/// Armijo's decrease (1e-4). Where none is found the decrease is below f's round-off: with
/// require_sufficient_decrease the iteration stops; without, it takes the last trial while f
/// does not grow (the logistic fits' rule). Reports steps, convergence, the gradient norm.
void MinimizeNewton(const NewtonObjective& f, Eigen::VectorXd* theta, double tolerance,
                    int max_iterations, int halvings, bool require_sufficient_decrease,
                    int* iterations, bool* converged, double* gradient_norm);

/// Newton on the problem's objective from theta = 0 (MinimizeNewton); reports iterations,
/// convergence and the final gradient's sup norm.
Eigen::VectorXd FitClassObjective(const ClassProblem& problem, double tolerance, int max_iterations,
                                  int* iterations, bool* converged, double* gradient_norm);

/// The full fit: l2 by the held-out objective on a split seeded by `seed`, then a refit on all
/// rows. X's last column must be the constant 1 (the bias, not penalized). Returns theta (p).
/// divergence: empty for the logistic loss, else f-MAX's J_f.
Eigen::VectorXd FitDiscriminator(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                 const Eigen::Ref<const Eigen::VectorXd>& y,
                                 const Eigen::Ref<const Eigen::VectorXd>& offset,
                                 const DiscriminatorOptions& options, std::uint64_t seed,
                                 DiscriminatorReport* report,
                                 const std::optional<FDivergence>& divergence = std::nullopt);

/// A state-action discriminator: h(s, a) = w^T phi(s, a) + b on Nystrom features (with an
/// f-divergence, the output v = w^T phi + b of J_f).
class KernelDiscriminator {
 public:
  KernelDiscriminator() = default;
  /// Fits expert (label 1) against agent (label 0) pairs. Landmarks: half from each set drawn
  /// with StreamSeed(seed, kDiscriminator, 0) (or fixed_map's, when given), split with
  /// StreamSeed(seed, kDiscriminator, 1).
  /// States are standardized by `standardizer` (pass one fitted on the expert's states to keep
  /// every fit in one RKHS). With `prior` (p + 1 weights [w, b] on fixed_map's features) the
  /// ridge is centred there: theta = prior + delta, delta fitted with the offset X prior.
  /// Throws rkhs::Error on empty sets or bad options.
  static KernelDiscriminator Fit(const kernels::StateActionKernel& kernel,
                                 const kernels::Standardizer& standardizer,
                                 const Eigen::Ref<const Eigen::MatrixXd>& expert_states,
                                 const Eigen::Ref<const Eigen::VectorXi>& expert_actions,
                                 const Eigen::Ref<const Eigen::MatrixXd>& agent_states,
                                 const Eigen::Ref<const Eigen::VectorXi>& agent_actions,
                                 const DiscriminatorOptions& options, std::uint64_t seed,
                                 const std::optional<FDivergence>& divergence = std::nullopt,
                                 const NystromFeatureMap* fixed_map = nullptr,
                                 const Eigen::VectorXd* prior = nullptr);
  /// h at raw states and actions (n); with an f-divergence, the output v (FLogRatio(v) is the
  /// log-ratio).
  Eigen::VectorXd Logit(const Eigen::Ref<const Eigen::MatrixXd>& states,
                        const Eigen::Ref<const Eigen::VectorXi>& actions) const;
  double bias() const { return bias_; }
  /// The fitted weights [w, b] on feature_map()'s features (p + 1).
  const Eigen::VectorXd& theta() const { return theta_; }
  /// h - b as a kernel expansion (its RKHS norm is |w|).
  const kernels::KernelExpansion& expansion() const { return expansion_; }
  const DiscriminatorReport& report() const { return report_; }
  /// The features the fit used (fixed_map's copy when one was given).
  const NystromFeatureMap& feature_map() const { return map_; }

 private:
  NystromFeatureMap map_;
  kernels::KernelExpansion expansion_;
  double bias_ = 0.0;
  Eigen::VectorXd theta_;
  DiscriminatorReport report_;
};

/// Up to `count` distinct row indices of [0, n) drawn uniformly (partial Fisher-Yates with rng
/// seeded by `seed`), in draw order.
std::vector<Eigen::Index> SampleRows(Eigen::Index n, Eigen::Index count, std::uint64_t seed);

}  // namespace rkhs::irl
