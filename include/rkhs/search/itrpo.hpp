// rkhs/search/itrpo.hpp — implicit trust-region policy optimization (the iTRPO supplementary
// material, its Algorithm 1) as a deep actor-critic for discrete actions, on the MLPs, rollout
// collector and evaluation of the on-policy trainers (rkhs/search/on_policy.hpp). The tabular
// iteration it approximates is rkhs/search/implicit_trust_vi.hpp's modified BRAC-VI:
//   pi_{k+1} = argmax_pi <pi, Q_k - alpha log(pi / pi_beta)>  ∝ pi_beta exp(Q_k / alpha)
//   Q_{k+1}  = r + tau alpha log(pi_{k+1} / pi_beta)
//                + gamma P <pi_{k+1}, Q_k - alpha log(pi_{k+1} / pi_beta)>,
// equivalent (Theorem 1) to the trust-region form pi_{k+1} = argmax <pi, Q'_k>
// - tau alpha KL(pi || pi_k) - (1 - tau) alpha KL(pi || pi_beta), and tending (Corollary 2) to
// the soft-optimal policy of the shaped reward r + lambda log pi_beta at temperature
// lambda = alpha (1 - tau). The deep form (the seed's eqs. 36-38, actions summed exactly since
// they are discrete) on a minibatch of transitions (s_i, a_i, r_i, s'_i, d_i) with weights w_i
// (sum 1):
//   actor   L_pi(phi) = sum_i w_i sum_a pi_phi(a|s_i) [alpha (log pi_phi - log pi_beta)(a|s_i)
//                                                       - Q(s_i, a)]
//           (= alpha sum_i w_i KL(pi_phi || pi_beta e^{Q/alpha} / Z)(s_i) + const: its minimizer
//           is the tabular pi_{k+1}; Q = min over the critics)
//   target  y_i = r_i + tau alpha max(log pi_phi(a_i|s_i) - log pi_beta(a_i|s_i), l_clip)
//                 + gamma (1 - d_i) sum_a' pi_phi(a'|s'_i) [Qbar(s'_i, a')
//                                        - alpha (log pi_phi - log pi_beta)(a'|s'_i)]
//           (Qbar = min over the target critics; d_i = 1 only for a terminal s'_i)
//   critic  L_Q(theta) = 1/2 sum_i w_i (Q_theta(s_i, a_i) - y_i)^2   (its minimizer for a table:
//           Q(s, a) = the w-weighted mean of y over the samples of (s, a): the tabular Q_{k+1}
//           when the samples' weights are the transition probabilities)
// Per gradient step: one Adam step of the actor, then the targets with the updated actor and
// one Adam step of each critic, then the target critics' Polyak update
// theta_bar <- (1 - kappa) theta_bar + kappa theta (the actor first, as the tabular iteration
// computes pi_{k+1} from Q_k before Q_{k+1}; Algorithm 1 lists the critic first, which in a
// loop differs only at the first step).
//
// On-policy or off-policy: the seed's algorithm is off-policy (an offline dataset, replayed
// minibatches, a fixed behaviour policy pi_beta fitted to the data). Online here, every
// iteration collects num_envs x num_steps transitions with the current actor into a FIFO replay
// buffer and takes updates_per_iteration gradient steps on uniform minibatches of it (the
// targets sum over the actor's actions at s', so replayed data is valid for them); pi_beta is a
// frozen copy of the actor, refreshed every behaviour_lag iterations (1: the policy of the
// previous iteration, pi_k) — the policy that collected the most recent data.
//
// Offline (offline_dataset set: the seed's own setting): the replay buffer is a fixed
// transitions CSV (docs/interfaces.md; e.g. `rkhs irl demos --expert policy.bin` episodes),
// nothing is collected while training (env_steps stays 0; evaluations only), and pi_beta is
// fitted to the data set once, before training, by maximum likelihood (the seed's MLE of its
// behaviour model, here a softmax MLP of the actor's shape: FitBehaviourPolicy) and then held
// fixed; an iteration is updates_per_iteration gradient steps and there are
// offline_updates / updates_per_iteration of them.
//
// Seeding (one seed): the actor from StreamSeed(seed, kNetworkInit, 0), then the critics; the
// rollouts as rkhs/search/on_policy.hpp says; the minibatch draws from
// StreamSeed(seed, kMinibatches, 0). The result does not depend on the thread count.
#pragma once

#include <Eigen/Dense>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/training_record.hpp"
#include "rkhs/search/mlp.hpp"
#include "rkhs/search/on_policy.hpp"

namespace rkhs::search {

/// The regularization coefficients of one update.
struct ItrpoCoefficients {
  double alpha = 0.1;  ///< strength of both behaviour regularizations (> 0)
  double tau = 0.1;    ///< trade-off between KL to pi_k and KL to pi_beta, in [0, 1]
  double gamma = 0.99;
  /// l_clip: lower bound of the shaping term's log(pi / pi_beta) (the seed's -10); -inf: none.
  double log_ratio_clip = -10.0;
};

/// A minibatch of transitions with the weights of the losses (empty weights: uniform 1/N).
struct ItrpoBatch {
  Eigen::MatrixXd obs, next_obs;  ///< obs_dim x N
  Eigen::VectorXi actions;        ///< N, in [0, num_actions)
  Eigen::VectorXd rewards;        ///< N
  Eigen::VectorXd terminated;     ///< N, 1 for a terminal s' (no bootstrap), else 0
  Eigen::VectorXd weights;        ///< N non-negative summing to 1, or empty
};

/// The critic targets y_i (file comment) from the networks' outputs, all num_actions x N:
/// the actor's logits at s_i and s'_i, pi_beta's logits at s_i and s'_i, and Qbar(s'_i, .).
/// Throws rkhs::Error for inconsistent sizes or actions out of range.
Eigen::VectorXd ItrpoCriticTargets(const ItrpoBatch& batch,
                                   const Eigen::Ref<const Eigen::MatrixXd>& actor_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_actor_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_behaviour_logits,
                                   const Eigen::Ref<const Eigen::MatrixXd>& next_q,
                                   const ItrpoCoefficients& c);

/// The actor's loss L_pi at the actor's parameters on the states `obs` (obs_dim x N) with
/// Q(s_i, .) = q.col(i) and pi_beta's logits (both num_actions x N) and weights (empty:
/// uniform); when `grad` is set, its gradient in the actor's parameters is written to it
/// (per state, dL/dlogits = w pi (g - <pi, g>), g = alpha (log pi - log pi_beta) - Q).
double ItrpoActorLoss(const Mlp& actor, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                      const Eigen::Ref<const Eigen::MatrixXd>& q,
                      const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                      const Eigen::Ref<const Eigen::VectorXd>& weights, double alpha,
                      Eigen::VectorXd* grad);

/// The critic's loss L_Q of a Q-network (obs_dim -> num_actions) on (obs, actions) against
/// targets y; when `grad` is set, its gradient in the critic's parameters.
double ItrpoCriticLoss(const Mlp& critic, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                       const Eigen::Ref<const Eigen::VectorXi>& actions,
                       const Eigen::Ref<const Eigen::VectorXd>& targets,
                       const Eigen::Ref<const Eigen::VectorXd>& weights, Eigen::VectorXd* grad);

/// pi_{k+1}'s closed form per state (columns): softmax(behaviour_logits's log-softmax + q / alpha).
Eigen::MatrixXd ItrpoActorOptimum(const Eigen::Ref<const Eigen::MatrixXd>& q,
                                  const Eigen::Ref<const Eigen::MatrixXd>& behaviour_logits,
                                  double alpha);

/// pi_beta by maximum likelihood: a softmax MLP of layer sizes `sizes` (obs_dim ... num_actions)
/// initialized as the actor is (from `init_rng`), then `steps` Adam steps (learning rate
/// `learning_rate`) on the mean negative log-likelihood -log pi(a_i | s_i) of `minibatch`
/// uniform draws (with replacement, from `rng`) of the pairs (obs.col(i), actions[i]). The
/// minimizer over all logits is the empirical action frequencies at each distinct state.
struct BehaviourFit {
  Mlp policy;
  double mean_nll = 0.0;  ///< -mean_i log pi_beta(a_i | s_i) over the whole data set, at the end
};
BehaviourFit FitBehaviourPolicy(const std::vector<int>& sizes,
                                const Eigen::Ref<const Eigen::MatrixXd>& obs,
                                const Eigen::Ref<const Eigen::VectorXi>& actions, int steps,
                                double learning_rate, int minibatch, std::mt19937_64& init_rng,
                                std::mt19937_64& rng);

/// One iTRPO iteration as the callbacks and metrics.csv see it (the means are over the
/// iteration's gradient steps; NaN while no update has been taken).
struct ItrpoIteration : rl::TrainingRecord {
  int episodes = 0;              ///< training episodes that ended in this iteration
  int updates = 0;               ///< gradient steps taken in this iteration
  std::int64_t gradient_steps = 0;  ///< gradient steps up to and including this iteration
  std::int64_t buffer_size = 0;  ///< transitions in the replay buffer
  double actor_loss = std::numeric_limits<double>::quiet_NaN();
  double critic_loss = std::numeric_limits<double>::quiet_NaN();   ///< mean over the critics
  double q_mean = std::numeric_limits<double>::quiet_NaN();        ///< mean Q(s_i, a_i)
  double target_mean = std::numeric_limits<double>::quiet_NaN();   ///< mean y_i
  double shaping_mean = std::numeric_limits<double>::quiet_NaN();  ///< mean tau alpha log-ratio
  double kl_behaviour = std::numeric_limits<double>::quiet_NaN();  ///< mean KL(pi || pi_beta)
  double entropy = std::numeric_limits<double>::quiet_NaN();       ///< mean H(pi) on minibatches
  double eval_seconds = 0.0;
};

/// metrics.csv's columns: the ppo kind's ten (step_size the actor's learning rate, kl the mean
/// KL(pi || pi_beta) on the minibatches, the RKHS-only columns nan), then the record's fields.
const base::ColumnTable<ItrpoIteration>& ItrpoMetricsTable();

class Itrpo : public OnPolicyTrainer<ItrpoIteration> {
 public:
  /// The common on-policy fields (OnPolicyOptions: batch per iteration 4 x 32, gamma, the
  /// networks' shape, evaluation; gae_lambda is unused), the coefficients and the off-policy
  /// update's.
  struct Options : OnPolicyOptions {
    Options();
    double alpha = 0.1;
    double tau = 0.1;
    double log_ratio_clip = -10.0;
    int behaviour_lag = 1;               ///< iterations between refreshes of pi_beta
    double actor_learning_rate = 3e-4;   ///< the seed's lr_a
    double critic_learning_rate = 3e-4;  ///< the seed's lr_c
    double adam_eps = 1e-8;
    int minibatch_size = 64;
    int updates_per_iteration = 16;         ///< gradient steps per iteration (1 per 8 env steps)
    std::int64_t buffer_capacity = 100000;  ///< replay buffer size (transitions)
    std::int64_t learning_starts = 1000;    ///< buffered transitions before the first update
    double target_rate = 0.005;             ///< kappa of the Polyak update
    bool twin_critics = true;               ///< two critics, min over them (the seed's double Q)
    /// Offline training (file comment): a transitions CSV; "" = online.
    std::string offline_dataset;
    std::int64_t offline_updates = 50000;  ///< offline: gradient steps in all
    int behaviour_fit_steps = 10000;       ///< offline: Adam steps of pi_beta's MLE fit
    double behaviour_learning_rate = 1e-3;  ///< offline: their learning rate

    ItrpoCoefficients Coefficients() const;
    static const base::OptionSchema<Options>& Schema();
    bool IsValid(std::string* why = nullptr) const;
  };

  struct Summary : rl::TrainingSummary {
    std::vector<ItrpoIteration> iterations;
    double steps_per_second = 0.0;  ///< env_steps / wall_seconds (training incl. updates)
    std::int64_t updates = 0;       ///< gradient steps in all
    // Offline runs only (0 / NaN online):
    std::int64_t dataset_transitions = 0;  ///< rows of the offline data set
    /// pi_beta's fit: -mean log pi_beta(a_i | s_i) over the data set, and its evaluation return
    /// (eval_episodes episodes, sampled actions, as the actor's; NaN when eval_every = 0).
    double behaviour_nll = std::numeric_limits<double>::quiet_NaN();
    double behaviour_eval_return = std::numeric_limits<double>::quiet_NaN();
    std::string BriefReport() const;
  };

  /// Throws rkhs::Error naming the field for invalid options.
  explicit Itrpo(Options options);
  const Options& options() const { return options_; }
  /// Trains on clones of `environment` (offline: evaluates on them only). Throws rkhs::Error
  /// for an environment without observations or actions, and for an offline data set that
  /// cannot be read or does not fit the environment (the message names offline_dataset).
  Summary Train(const rl::Environment& environment);
  // AddCallback, actor(), critic() (the first Q-network): OnPolicyTrainer's.

 private:
  Options options_;
};

}  // namespace rkhs::search
