// The on-policy actor-critic trainers' shared parts (rkhs/search/on_policy.hpp).
#include "rkhs/search/on_policy.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <random>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/search/gae.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::search {

const base::OptionSchema<OnPolicyOptions>& OnPolicyOptions::Schema() {
  using O = OnPolicyOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("total_timesteps", &O::total_timesteps,
               "training env steps (iterations = total / (num_envs num_steps))",
               base::InRange<std::int64_t>(1, 1'000'000'000))
          .Add("num_envs", &O::num_envs, "environments stepped per iteration",
               base::InRange(1, 1024))
          .Add("num_steps", &O::num_steps, "steps per environment per iteration",
               base::InRange(1, 1'000'000))
          .Add("gamma", &O::gamma, "discount", base::InRange(0.0, 1.0))
          .Add("gae_lambda", &O::gae_lambda, "GAE lambda", base::InRange(0.0, 1.0))
          .Add("hidden_width", &O::hidden_width, "units per hidden layer", base::InRange(1, 4096))
          .Add("hidden_layers", &O::hidden_layers, "hidden tanh layers", base::InRange(0, 16))
          .Add("seed", &O::seed, "the run's one seed")
          .Add("eval_every", &O::eval_every, "evaluate every this many iterations (0: never)",
               base::InRange(0, 1'000'000))
          .Add("eval_episodes", &O::eval_episodes,
               "evaluation episodes (>= 100 for the 'solved' figures)", base::InRange(1, 100000))
          .Add("eval_report_greedy", &O::eval_report_greedy,
               "also evaluate the greedy policy on the same episodes (eval_greedy_return)")
          .Add("return_threshold", &O::return_threshold,
               "'solved' return (nan: the environment's reward threshold)", base::FiniteOrNan())
          .Add("checkpoint_every", &O::checkpoint_every,
               "rkhs run: write checkpoint.bin every this many iterations (--resume continues "
               "from it); 0 = never",
               base::InRange(0, 10'000'000))
          .Check([](const O& o) -> std::string {
            if (o.total_timesteps >= o.batch_size()) return "";
            return FieldValue("total_timesteps", o.total_timesteps) +
                   ": less than one iteration (num_envs x num_steps = " +
                   std::to_string(o.batch_size()) + ")";
          });
  return schema;
}

namespace {

double Variance(const Eigen::VectorXd& x) {
  return x.size() ? (x.array() - x.mean()).square().mean() : 0.0;
}

}  // namespace

ActorCritic MakeActorCritic(const rl::EnvSpec& spec, const OnPolicyOptions& o,
                            const std::string& who) {
  if (spec.obs_dim < 1 || spec.num_actions < 1)
    throw Error(who + ": environment '" + spec.name + "' has " + std::to_string(spec.obs_dim) +
                " observations and " + std::to_string(spec.num_actions) + " actions");
  std::mt19937_64 init_rng(base::StreamSeed(o.seed, base::Stream::kNetworkInit, 0));
  ActorCritic nets{
      Mlp(Mlp::Sizes(spec.obs_dim, o.hidden_width, o.hidden_layers, spec.num_actions)),
      Mlp(Mlp::Sizes(spec.obs_dim, o.hidden_width, o.hidden_layers, 1))};
  nets.actor.Initialize(std::sqrt(2.0), 0.01, init_rng);
  nets.critic.Initialize(std::sqrt(2.0), 1.0, init_rng);
  return nets;
}

double ValueLoss(const Mlp& critic, const Eigen::Ref<const Eigen::MatrixXd>& obs,
                 const Eigen::Ref<const Eigen::VectorXd>& returns,
                 const Eigen::Ref<const Eigen::VectorXd>& old_values, double clip, double scale,
                 Eigen::VectorXd* grad) {
  const Eigen::Index B = obs.cols();
  if (B < 1 || returns.size() != B || old_values.size() != B)
    throw Error("value loss: obs, returns and old_values must have one batch size >= 1 (obs has " +
                std::to_string(B) + " columns)");
  Mlp::Cache cache;
  Eigen::MatrixXd values;
  critic.Forward(obs, cache, values);
  Eigen::MatrixXd dvalues(1, B);
  const double inv_b = 1.0 / static_cast<double>(B);
  double loss = 0.0;
  for (Eigen::Index i = 0; i < B; ++i) {
    const double v = values(0, i), R = returns[i], v_old = old_values[i];
    const double u = (v - R) * (v - R);
    double dv = v - R;
    double vl = u;
    if (clip > 0.0) {
      const double vc = v_old + std::clamp(v - v_old, -clip, clip);
      const double c = (vc - R) * (vc - R);
      if (c > u) {
        vl = c;
        dv = 0.0;  // strictly larger only when v - v_old is outside the clip range: constant
      }
    }
    loss += 0.5 * vl * inv_b;
    dvalues(0, i) = scale * dv * inv_b;
  }
  if (grad) {
    grad->setZero(critic.num_params());
    critic.Backward(cache, dvalues, *grad);
  }
  return loss;
}

Eigen::VectorXd NormalizedAdvantages(const Eigen::Ref<const Eigen::VectorXd>& adv) {
  const Eigen::Index n = adv.size();
  if (n < 2) throw Error("advantage normalization needs at least 2 samples");
  const double mean = adv.mean();
  const double sd = std::sqrt((adv.array() - mean).square().sum() / static_cast<double>(n - 1));
  return (adv.array() - mean) / (sd + 1e-8);
}

std::string OnPolicyBriefReport(const rl::TrainingSummary& s, std::size_t iterations,
                                double steps_per_second) {
  std::ostringstream out;
  out << base::EnumName(s.status) << ": " << iterations << " iterations, " << s.env_steps
      << " env steps in " << s.wall_seconds << " s (" << steps_per_second
      << " steps/s), final mean return " << s.final_mean_return;
  if (s.steps_to_threshold)
    out << ", per-batch training mean " << s.threshold << " at " << *s.steps_to_threshold
        << " steps";
  if (s.steps_to_solved)
    out << ", solved (" << s.eval_episodes << "-episode evaluation >= " << s.threshold << ") at "
        << *s.steps_to_solved << " steps"
        << (s.stays_solved.value_or(false) ? ", stays solved" : "");
  if (!s.message.empty()) out << " (" << s.message << ")";
  return out.str();
}

double ReturnThreshold(const OnPolicyOptions& o, const rl::EnvSpec& spec) {
  return std::isnan(o.return_threshold) && spec.reward_threshold ? *spec.reward_threshold
                                                                 : o.return_threshold;
}

OnPolicyCollector::OnPolicyCollector(const rl::Environment& environment,
                                     const OnPolicyOptions& options)
    : options_(options) {
  const int E = options_.num_envs;
  // The team is asked for before any SingleThreadedGemms of the caller lowers the default.
  team_ = std::max(1, std::min(base::Threads(), E));
  collectors_.reserve(E);
  for (int e = 0; e < E; ++e) {
    rl::RolloutCollector::Options co;
    co.seed =
        base::StreamSeed(options_.seed, base::Stream::kVectorEnvs, static_cast<std::uint64_t>(e));
    co.record_logits = true;
    co.record_next_action_probs = false;
    collectors_.emplace_back(environment.Clone(), co);
  }
  rollouts_.resize(E);
}

const OnPolicyBatch& OnPolicyCollector::CollectTransitions(const Mlp& actor) {
  const int E = options_.num_envs, T = options_.num_steps;
  const Eigen::Index N = options_.batch_size();
  const int d = actor.input_dim(), A = actor.output_dim();
  OnPolicyBatch& b = batch_;
  b.obs.resize(d, N);
  b.next_obs.resize(d, N);
  b.actions.resize(N);
  b.truncated.resize(N);
  b.rewards.resize(N);
  b.terminated.resize(N);
  b.old_logits.resize(A, N);
  b.old_logp.resize(N);
  b.values.resize(0);
  b.advantages.resize(0);
  b.returns.resize(0);
  b.explained_variance = std::numeric_limits<double>::quiet_NaN();
  b.finished.clear();

  // Each environment with its own collector and streams, so the threads do not change the
  // result. An exception (an environment's error) must not leave the parallel region: each is
  // kept and the lowest environment's rethrown after it.
  const MlpPolicy policy(actor);
  std::vector<std::exception_ptr> errors(E);
#pragma omp parallel for schedule(static) num_threads(team_) if (team_ > 1)
  for (int e = 0; e < E; ++e) {
    try {
      rollouts_[e] = collectors_[e].Collect(T, policy);
    } catch (...) {
      errors[e] = std::current_exception();
    }
  }
  for (const std::exception_ptr& error : errors)
    if (error) std::rethrow_exception(error);
  for (int e = 0; e < E; ++e) {
    const rl::Rollout& r = rollouts_[e];
    const Eigen::Index off = static_cast<Eigen::Index>(e) * T;
    b.obs.middleCols(off, T) = r.data.states.transpose();
    b.next_obs.middleCols(off, T) = r.data.next_states.transpose();
    b.actions.segment(off, T) = r.data.actions;
    b.rewards.segment(off, T) = r.data.rewards;
    b.terminated.segment(off, T) = r.data.done;
    b.truncated.segment(off, T) = r.truncated;
    b.old_logits.middleCols(off, T) = r.logits.transpose();
    const Eigen::MatrixXd logp = rl::LogSoftmax(r.logits);
    for (int t = 0; t < T; ++t) b.old_logp[off + t] = logp(t, r.data.actions[t]);
    b.finished.insert(b.finished.end(), r.episode_returns.begin(), r.episode_returns.end());
  }
  return b;
}

const OnPolicyBatch& OnPolicyCollector::Collect(const Mlp& actor, const Mlp& critic) {
  CollectTransitions(actor);
  const int E = options_.num_envs, T = options_.num_steps;
  const Eigen::Index N = options_.batch_size();
  OnPolicyBatch& b = batch_;
  b.advantages.resize(N);
  b.returns.resize(N);
  b.values = critic.Evaluate(b.obs).row(0).transpose();
  const Eigen::VectorXd next_values = critic.Evaluate(b.next_obs).row(0).transpose();
  for (int e = 0; e < E; ++e) {
    const Eigen::Index off = static_cast<Eigen::Index>(e) * T;
    const Advantages g =
        GeneralizedAdvantages(b.rewards.segment(off, T), b.values.segment(off, T),
                              next_values.segment(off, T), b.terminated.segment(off, T),
                              b.truncated.segment(off, T), options_.gamma, options_.gae_lambda);
    b.advantages.segment(off, T) = g.advantages;
    b.returns.segment(off, T) = g.returns;
  }
  const double var_r = Variance(b.returns);
  b.explained_variance = var_r > 0.0 ? 1.0 - Variance(b.returns - b.values) / var_r
                                     : std::numeric_limits<double>::quiet_NaN();
  return b;
}

void OnPolicyCollector::Transfer(base::StateArchive& ar) {
  int count = static_cast<int>(collectors_.size());
  ar.Field("collectors", count);
  if (count != static_cast<int>(collectors_.size()))
    throw Error(ar.source() + ": written with " + std::to_string(count) +
                " environments, the "
                "options have " +
                std::to_string(collectors_.size()));
  for (rl::RolloutCollector& c : collectors_) c.Transfer(ar);
}

std::string ActorPolicyBytes(const Mlp& actor) {
  return rl::EncodePolicyFile(MlpPolicy(actor).ToPolicyFile());
}

Mlp ActorFromPolicyBytes(const std::string& bytes, const std::string& source) {
  return MlpPolicy::FromPolicyFile(rl::DecodePolicyFile(bytes, source)).net();
}

EvaluationFigures EvaluateActor(const Mlp& actor, const rl::Environment& environment,
                                const OnPolicyOptions& o, std::int64_t iteration) {
  EvaluationFigures f;
  if (o.eval_every <= 0 || iteration % o.eval_every != 0) return f;
  const auto t0 = std::chrono::steady_clock::now();
  const MlpPolicy trained(actor);
  rl::EvaluationOptions eo;
  eo.episodes = o.eval_episodes;
  eo.seed = o.seed;
  f.eval_return = rl::MonteCarloEvaluate(trained, environment, eo).mean_return;
  if (o.eval_report_greedy) {
    eo.greedy = true;  // the same episodes' seeds
    f.eval_greedy_return = rl::MonteCarloEvaluate(trained, environment, eo).mean_return;
  }
  f.eval_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return f;
}

SingleThreadedGemms::SingleThreadedGemms() : saved_(omp_get_max_threads()) {
  omp_set_num_threads(1);
}
SingleThreadedGemms::~SingleThreadedGemms() { omp_set_num_threads(saved_); }

void TransferActorCriticFields(base::StateArchive& ar, ActorCriticIteration& r) {
  RKHS_ARCHIVE_MEMBERS(ar, "record.", r, value_loss, entropy, explained_variance, episodes,
                       eval_seconds);
}

}  // namespace rkhs::search
