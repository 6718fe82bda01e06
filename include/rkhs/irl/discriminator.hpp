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
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

#include "rkhs/base/options.hpp"
#include "rkhs/kernels/kernel_expansion.hpp"
#include "rkhs/kernels/standardizer.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::irl {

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

/// Class-weighted logistic objective J(theta) (file comment) with its gradient and Hessian
/// (either may be null). X is n x p, y in {0, 1} (1 = expert), offset n (or empty), l2 p.
double LogisticObjective(const Eigen::Ref<const Eigen::MatrixXd>& X,
                         const Eigen::Ref<const Eigen::VectorXd>& y,
                         const Eigen::Ref<const Eigen::VectorXd>& offset,
                         const Eigen::Ref<const Eigen::VectorXd>& l2,
                         const Eigen::Ref<const Eigen::VectorXd>& theta, Eigen::VectorXd* gradient,
                         Eigen::MatrixXd* hessian);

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
  double l2 = 0.0;                       ///< the l2 chosen
  std::vector<double> l2_grid;           ///< the grid
  std::vector<double> heldout_log_loss;  ///< per grid value (class-weighted mean)
  int iterations = 0;                    ///< Newton steps of the final fit (all samples)
  bool converged = false;                ///< the final fit reached the gradient tolerance
  double gradient_norm = 0.0;            ///< |grad J|_inf at the end of the final fit
  double log_loss = 0.0;  ///< class-weighted mean log-loss of the final fit on all samples
  double heldout = 0.0;   ///< held-out log-loss at the chosen l2
  double accuracy = 0.0;  ///< balanced accuracy (logit > 0 = expert) on all samples
  double seconds = 0.0;
  std::string BriefReport() const;
};

/// Newton on J (file comment) from theta = 0; reports iterations, convergence, gradient norm.
Eigen::VectorXd FitLogistic(const Eigen::Ref<const Eigen::MatrixXd>& X,
                            const Eigen::Ref<const Eigen::VectorXd>& y,
                            const Eigen::Ref<const Eigen::VectorXd>& offset,
                            const Eigen::Ref<const Eigen::VectorXd>& l2, double tolerance,
                            int max_iterations, int* iterations, bool* converged,
                            double* gradient_norm);

/// The full fit: l2 by held-out log-loss on a split seeded by `seed`, then a refit on all rows.
/// X's last column must be the constant 1 (the bias, not penalized). Returns theta (p).
Eigen::VectorXd FitDiscriminator(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                 const Eigen::Ref<const Eigen::VectorXd>& y,
                                 const Eigen::Ref<const Eigen::VectorXd>& offset,
                                 const DiscriminatorOptions& options, std::uint64_t seed,
                                 DiscriminatorReport* report);

/// A state-action discriminator: h(s, a) = w^T phi(s, a) + b on Nystrom features.
class KernelDiscriminator {
 public:
  KernelDiscriminator() = default;
  /// Fits expert (label 1) against agent (label 0) pairs. Landmarks: half from each set drawn
  /// with StreamSeed(seed, kDiscriminator, 0), split with StreamSeed(seed, kDiscriminator, 1).
  /// States are standardized by `standardizer` (pass one fitted on the expert's states to keep
  /// every fit in one RKHS). Throws rkhs::Error on empty sets or bad options.
  static KernelDiscriminator Fit(const kernels::StateActionKernel& kernel,
                                 const kernels::Standardizer& standardizer,
                                 const Eigen::Ref<const Eigen::MatrixXd>& expert_states,
                                 const Eigen::Ref<const Eigen::VectorXi>& expert_actions,
                                 const Eigen::Ref<const Eigen::MatrixXd>& agent_states,
                                 const Eigen::Ref<const Eigen::VectorXi>& agent_actions,
                                 const DiscriminatorOptions& options, std::uint64_t seed);
  /// h at raw states and actions (n).
  Eigen::VectorXd Logit(const Eigen::Ref<const Eigen::MatrixXd>& states,
                        const Eigen::Ref<const Eigen::VectorXi>& actions) const;
  double bias() const { return bias_; }
  /// h - b as a kernel expansion (its RKHS norm is |w|).
  const kernels::KernelExpansion& expansion() const { return expansion_; }
  const DiscriminatorReport& report() const { return report_; }

 private:
  kernels::KernelExpansion expansion_;
  double bias_ = 0.0;
  DiscriminatorReport report_;
};

/// Up to `count` distinct row indices of [0, n) drawn uniformly (partial Fisher-Yates with rng
/// seeded by `seed`), in draw order.
std::vector<Eigen::Index> SampleRows(Eigen::Index n, Eigen::Index count, std::uint64_t seed);

}  // namespace rkhs::irl
