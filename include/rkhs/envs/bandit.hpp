// rkhs/bandit.hpp — the K-armed Bernoulli bandit of the seed's experiments (004: 5 arms), as a
// one-step episodic environment: every Step pulls an arm, pays 1 with the arm's success
// probability (else 0) and terminates. The observation is a constant vector of ones (the seed's
// "dummy state"), so a state-action kernel sees one state.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "rkhs/base/options.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

class BernoulliBandit final : public rl::Environment {
 public:
  struct Options {
    /// Number of arms K >= 2. Default 5 (the seed's experiment).
    int num_arms = 5;
    /// Success probabilities (size K, each in [0, 1]); empty: drawn U[0, 1) from
    /// probability_seed (an independent stream from the rewards' Reset seed).
    std::vector<double> probabilities;
    std::uint64_t probability_seed = 0;
    /// Length of the all-ones observation. Default 1.
    int obs_dim = 1;
    bool IsValid(std::string* why) const;
  };

  BernoulliBandit() : BernoulliBandit(Options{}) {}
  /// Throws rkhs::Error if options are invalid.
  explicit BernoulliBandit(Options options);

  const rl::EnvSpec& spec() const override { return spec_; }
  /// Reseeds the reward generator (the probabilities do not change).
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  /// Pulls arm `action`: reward 1 with probability p[action] (one uniform draw u, reward
  /// [u < p]), terminated = true.
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  /// The bandit has no physical state: an empty vector.
  Eigen::VectorXd state() const override { return Eigen::VectorXd(); }
  /// Accepts only an empty state; starts a new (one-step) episode.
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override;
  std::unique_ptr<rl::Environment> Clone() const override;
  /// The reward generator, the episode flags and the regret counters ("bandit.*").
  void TransferState(base::StateArchive& ar) override;

  const Eigen::VectorXd& probabilities() const { return probabilities_; }
  /// argmax_a p[a] (the lowest index on ties).
  int optimal_arm() const { return optimal_arm_; }
  /// max_a p[a].
  double optimal_value() const { return probabilities_(optimal_arm_); }
  /// Expected per-step regret of pulling `arm`: p* - p[arm]. Throws for an arm out of range.
  double Regret(int arm) const;
  /// Expected regret of the last pull and the sum over all pulls since construction.
  double last_regret() const { return last_regret_; }
  double cumulative_regret() const { return cumulative_regret_; }
  std::int64_t pulls() const { return pulls_; }

 private:
  Options options_;
  rl::EnvSpec spec_;
  Eigen::VectorXd probabilities_;
  int optimal_arm_ = 0;
  std::mt19937_64 rng_;
  bool ready_ = false;
  bool terminated_ = false;
  double last_regret_ = 0.0;
  double cumulative_regret_ = 0.0;
  std::int64_t pulls_ = 0;
};

/// Everything the registry's "bandit" reads (the `[env]` keys of a config besides name, backend
/// and max_episode_steps; rkhs.make's keywords), with the seed's defaults.
struct BanditParameters {
  /// Number of arms K >= 2 (default 5, as in the seed's experiments).
  int num_arms = 5;
  /// Success probabilities (size K, in [0, 1]); empty draws them U[0, 1) from arm_seed.
  std::vector<double> arm_probabilities;
  /// Seed of the probability draw (independent of the reward stream's Reset seed).
  std::uint64_t arm_seed = 0;
  /// Accepted for a uniform API with the other environments; no effect (the all-ones
  /// observation is exact in float32).
  bool float32_observations = true;

  /// The four fields above under their names, with their rules (num_arms in [2, 65536],
  /// probabilities in [0, 1], as many as arms).
  static const base::OptionSchema<BanditParameters>& Schema();
};

struct EnvironmentEntry;  // rkhs/envs/registry.hpp
/// The bandit's registry entry (backend analytic, BanditParameters, no time limit; num_arms and
/// arm_seed recorded in every resolved config).
EnvironmentEntry BanditEntry();

}  // namespace rkhs::envs
