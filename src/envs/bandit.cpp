// The K-armed Bernoulli bandit as a one-step episodic environment.
#include "rkhs/envs/bandit.hpp"

#include <cmath>

#include "internal.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/envs/limits.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs {

using internal::Fail;

bool BernoulliBandit::Options::IsValid(std::string* why) const {
  if (num_arms < 2) return Fail(why, FieldValue("num_arms", num_arms) + ": must be >= 2");
  if (obs_dim < 1) return Fail(why, FieldValue("obs_dim", obs_dim) + ": must be >= 1");
  if (!probabilities.empty()) {
    if (static_cast<int>(probabilities.size()) != num_arms) {
      return Fail(why, "probabilities has " + std::to_string(probabilities.size()) +
                           " entries: must have num_arms = " + std::to_string(num_arms));
    }
    for (std::size_t i = 0; i < probabilities.size(); ++i) {
      const double p = probabilities[i];
      if (!(p >= 0.0 && p <= 1.0)) {
        return Fail(
            why, FieldValue("probabilities[" + std::to_string(i) + "]", p) + ": must be in [0, 1]");
      }
    }
  }
  return true;
}

BernoulliBandit::BernoulliBandit(Options options)
    : options_(std::move(options)), rng_(base::MakeGenerator(0)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("bandit: " + why);
  probabilities_.resize(options_.num_arms);
  if (options_.probabilities.empty()) {
    // Stream 2 of probability_seed: independent of the reward stream of any Reset seed.
    std::mt19937_64 draw = base::MakeGenerator(options_.probability_seed, 2);
    for (int a = 0; a < options_.num_arms; ++a) probabilities_(a) = base::Uniform01(draw);
  } else {
    for (int a = 0; a < options_.num_arms; ++a) probabilities_(a) = options_.probabilities[a];
  }
  probabilities_.maxCoeff(&optimal_arm_);  // Eigen returns the first maximum

  spec_.name = "bandit";
  spec_.backend = "analytic";
  spec_.obs_dim = options_.obs_dim;
  spec_.obs_low = Eigen::VectorXd::Ones(options_.obs_dim);
  spec_.obs_high = Eigen::VectorXd::Ones(options_.obs_dim);
  spec_.num_actions = options_.num_arms;
  spec_.state_dim = 0;
  spec_.dt = 0.0;
  spec_.optimal_action = optimal_arm_;
}

Eigen::VectorXd BernoulliBandit::Reset(std::uint64_t seed) {
  rng_ = base::MakeGenerator(seed);
  return Reset();
}

Eigen::VectorXd BernoulliBandit::Reset() {
  ready_ = true;
  terminated_ = false;
  return Observation();
}

void BernoulliBandit::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 0, "state");
  ready_ = true;
  terminated_ = false;
}

Eigen::VectorXd BernoulliBandit::Observation() const {
  return Eigen::VectorXd::Ones(options_.obs_dim);
}

std::unique_ptr<rl::Environment> BernoulliBandit::Clone() const {
  return std::make_unique<BernoulliBandit>(*this);
}

void BernoulliBandit::TransferState(base::StateArchive& ar) {
  ar.Field("bandit.rng", rng_);
  ar.Field("bandit.ready", ready_);
  ar.Field("bandit.terminated", terminated_);
  ar.Field("bandit.last_regret", last_regret_);
  ar.Field("bandit.cumulative_regret", cumulative_regret_);
  ar.Field("bandit.pulls", pulls_);
}

double BernoulliBandit::Regret(int arm) const {
  rl::CheckAction(arm, options_.num_arms);
  return optimal_value() - probabilities_(arm);
}

rl::StepOutcome BernoulliBandit::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != options_.obs_dim) {
    throw Error(FieldValue("obs size", obs.size()) + ": must be " +
                std::to_string(options_.obs_dim));
  }
  rl::CheckAction(action, options_.num_arms);
  if (!ready_) throw Error("bandit: Step before Reset");
  if (terminated_) throw Error("bandit: Step after a terminal step; call Reset");
  rl::StepOutcome out;
  out.reward = base::Uniform01(rng_) < probabilities_(action) ? 1.0 : 0.0;
  out.terminated = true;
  terminated_ = true;
  last_regret_ = optimal_value() - probabilities_(action);
  cumulative_regret_ += last_regret_;
  ++pulls_;
  obs.setOnes();
  return out;
}

const base::OptionSchema<BanditParameters>& BanditParameters::Schema() {
  using P = BanditParameters;
  static const auto schema =
      base::OptionSchema<P>()
          .Add("float32_observations", &P::float32_observations,
               "round observations to float32 as Gymnasium does (the state stays float64)")
          .Add("num_arms", &P::num_arms, "number of arms", base::InRange(2, limits::kArms))
          .Add("arm_probabilities", &P::arm_probabilities,
               "success probability of each arm, in [0, 1]; empty: drawn U[0, 1) from arm_seed",
               base::Rule<std::vector<double>>(
                   [](const std::vector<double>& p) {
                     for (std::size_t k = 0; k < p.size(); ++k)
                       if (!(p[k] >= 0.0 && p[k] <= 1.0))
                         return FieldValue("entry " + std::to_string(k), p[k]) +
                                " must be in [0, 1]";
                     return std::string();
                   },
                   "entries in [0, 1]"))
          .Add("arm_seed", &P::arm_seed,
               "seed of the arm probabilities' draw (independent of the reward stream)");
  return schema;
}

EnvironmentEntry BanditEntry() {
  EnvironmentEntry e;
  e.name = "bandit";
  e.id = "Bandit-v0";
  e.description =
      "K-armed Bernoulli bandit (seed 004): one-step episodes, reward 1 with the pulled arm's "
      "probability";
  e.parameters = EnvParameterSchema::Of<BanditParameters>();
  EnvBackend b = BackendOf<BanditParameters>(
      "analytic", "exact Bernoulli draws from the environment's generator",
      [](const BanditParameters& p) {
        // float32_observations has no effect: the all-ones observation is exact in float32.
        BernoulliBandit::Options bo;
        bo.num_arms = p.num_arms;
        bo.probabilities = p.arm_probabilities;
        bo.probability_seed = p.arm_seed;
        return std::make_unique<BernoulliBandit>(bo);
      });
  b.constants = [] {
    const BernoulliBandit bandit;
    const Eigen::VectorXd& p = bandit.probabilities();
    std::string probabilities = "[";
    for (Eigen::Index a = 0; a < p.size(); ++a) {
      probabilities += (a ? ", " : "") + base::FormatReal(p(a));
    }
    probabilities += "]";
    return std::vector<EnvConstant>{
        {"num_arms", base::ValueKind::kInteger, std::to_string(p.size()), "number of arms"},
        {"probabilities_arm_seed_0", base::ValueKind::kRealList, probabilities,
         "the arms' success probabilities drawn with arm_seed = 0"},
        {"optimal_arm", base::ValueKind::kInteger, std::to_string(bandit.optimal_arm()),
         "the arm with the highest probability (lowest index on ties)"}};
  };
  e.backends = {b};
  e.max_episode_steps = 0;  // one-step episodes: a time limit would never fire
  e.recorded_keys = {"num_arms", "arm_seed"};
  return e;
}

}  // namespace rkhs::envs
