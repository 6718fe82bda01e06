// TRPO (rkhs/search/trpo.hpp): the surrogate and mean KL with their gradients, Fisher-vector
// products, conjugate gradient, the line search, the policy step and the trainer.
#include "rkhs/search/trpo.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/search/adam.hpp"

namespace rkhs::search {

namespace {

void CheckBatch(const Mlp& actor, const TrpoBatch& b, const char* who) {
  const Eigen::Index N = b.obs.cols();
  if (N < 1 || b.actions.size() != N || b.advantages.size() != N || b.old_logits.cols() != N ||
      b.old_logits.rows() != actor.output_dim())
    throw Error(std::string(who) +
                ": obs, actions, advantages and old_logits (num_actions rows) must have one batch "
                "size >= 1 (obs has " +
                std::to_string(N) + " columns)");
}

// Column-wise log-softmax of logits (num_actions x N) into `out` (resized only when needed).
void LogSoftmaxColumns(const Eigen::MatrixXd& z, Eigen::MatrixXd& out) {
  out.resize(z.rows(), z.cols());
  for (Eigen::Index i = 0; i < z.cols(); ++i) {
    const double m = z.col(i).maxCoeff();
    const double lse = m + std::log((z.col(i).array() - m).exp().sum());
    out.col(i) = z.col(i).array() - lse;
  }
}

// The surrogate loss and the mean KL of a batch at an actor's parameters from one forward pass,
// with pi_old's log-probabilities computed once and the buffers kept across calls (the line
// search's trials: batches of thousands make fresh buffers page-fault on every call).
class Objective {
 public:
  Objective(const Mlp& actor, const TrpoBatch& batch, double ent_coef, const char* who)
      : b_(batch), ent_coef_(ent_coef), who_(who) {
    Anchor(actor);
  }
  // Checks the batch and reads pi_old from it again (the trainer refills one batch per
  // iteration and keeps the objective, whose buffers keep their size).
  void Anchor(const Mlp& actor) {
    CheckBatch(actor, b_, who_);
    const int A = actor.output_dim();
    for (Eigen::Index i = 0; i < b_.actions.size(); ++i)
      if (b_.actions[i] < 0 || b_.actions[i] >= A)
        throw Error(FieldValue("actions[" + std::to_string(i) + "]", b_.actions[i]) +
                    ": must be in [0, " + std::to_string(A) + ")");
    LogSoftmaxColumns(b_.old_logits, old_logp_);
    old_p_ = old_logp_.array().exp();
  }
  const Eigen::MatrixXd& old_logp() const { return old_logp_; }

  struct Value {
    double loss = 0.0, kl = 0.0;
  };
  // Loss and KL at the actor's parameters; the gradients whose pointers are set are written.
  Value Evaluate(const Mlp& actor, Eigen::VectorXd* loss_grad, Eigen::VectorXd* kl_grad) {
    const Eigen::Index N = b_.obs.cols();
    actor.Forward(b_.obs, cache_, logits_);
    LogSoftmaxColumns(logits_, logp_);
    const double inv_n = 1.0 / static_cast<double>(N);
    Value v;
    v.kl = (old_p_.array() * (old_logp_ - logp_).array()).sum() * inv_n;
    if (loss_grad) dlogits_.resize(logp_.rows(), N);
    for (Eigen::Index i = 0; i < N; ++i) {
      const int a = b_.actions[i];
      const double h = -(logp_.col(i).array().exp() * logp_.col(i).array()).sum();
      const double r = std::exp(logp_(a, i) - old_logp_(a, i));
      v.loss += (-r * b_.advantages[i] - ent_coef_ * h) * inv_n;
      if (!loss_grad) continue;
      // d(-r A)/dz = -r A (e_a - p); d(-ent_coef H)/dz_k = ent_coef p_k (logp_k + H).
      auto d = dlogits_.col(i);
      const auto p = logp_.col(i).array().exp();
      const double c = -r * b_.advantages[i] * inv_n;
      d = -c * p;
      d[a] += c;
      d.array() += ent_coef_ * inv_n * p * (logp_.col(i).array() + h);
    }
    if (loss_grad) {
      loss_grad->setZero(actor.num_params());
      actor.Backward(cache_, dlogits_, *loss_grad, &scratch_);
    }
    if (kl_grad) {
      // dKL_i / dz = p_theta - p_old.
      dlogits_ = (logp_.array().exp() - old_p_.array()) * inv_n;
      kl_grad->setZero(actor.num_params());
      actor.Backward(cache_, dlogits_, *kl_grad, &scratch_);
    }
    return v;
  }

 private:
  const TrpoBatch& b_;
  double ent_coef_;
  const char* who_;
  Eigen::MatrixXd old_logp_, old_p_;
  Mlp::Cache cache_;
  Eigen::MatrixXd logits_, logp_, dlogits_;
  Mlp::Scratch scratch_;
};

}  // namespace

double TrpoSurrogateLoss(const Mlp& actor, const TrpoBatch& b, double ent_coef,
                         Eigen::VectorXd* grad) {
  return Objective(actor, b, ent_coef, "trpo surrogate").Evaluate(actor, grad, nullptr).loss;
}

double TrpoMeanKl(const Mlp& actor, const TrpoBatch& b, Eigen::VectorXd* grad) {
  return Objective(actor, b, 0.0, "trpo mean kl").Evaluate(actor, nullptr, grad).kl;
}

FisherVectorProduct::FisherVectorProduct(const Mlp& actor,
                                         const Eigen::Ref<const Eigen::MatrixXd>& obs)
    : actor_(actor) {
  Linearize(obs);
}

void FisherVectorProduct::Linearize(const Eigen::Ref<const Eigen::MatrixXd>& obs) {
  if (obs.cols() < 1) throw Error("fisher-vector product: the batch is empty");
  actor_.Forward(obs, cache_, logits_);
  LogSoftmaxColumns(logits_, probs_);
  probs_ = probs_.array().exp();
}

void FisherVectorProduct::Apply(const Eigen::Ref<const Eigen::VectorXd>& v,
                                Eigen::VectorXd& out) const {
  if (v.size() != actor_.num_params())
    throw Error(FieldValue("fisher-vector product: v size", v.size()) + ": the actor has " +
                std::to_string(actor_.num_params()) + " parameters");
  actor_.ForwardTangent(cache_, v, tangent_, &scratch_);  // u_i = J_i v
  // (diag p_i - p_i p_i^T) u_i / N, column by column.
  const double inv_n = 1.0 / static_cast<double>(probs_.cols());
  const Eigen::RowVectorXd pu = (probs_.array() * tangent_.array()).colwise().sum();
  tangent_.array() = probs_.array() * (tangent_.rowwise() - pu).array() * inv_n;
  out.setZero(actor_.num_params());
  actor_.Backward(cache_, tangent_, out, &scratch_);
}

CgReport ConjugateGradient(
    const std::function<void(const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd&)>& apply,
    const Eigen::Ref<const Eigen::VectorXd>& b, int max_iterations, double tolerance,
    Eigen::VectorXd& x) {
  if (max_iterations < 1)
    throw Error(FieldValue("cg iterations", max_iterations) + ": must be >= 1");
  if (!(tolerance >= 0.0)) throw Error(FieldValue("cg tolerance", tolerance) + ": must be >= 0");
  CgReport report;
  x.setZero(b.size());
  Eigen::VectorXd r = b, p = b, Ap;
  double rr = r.squaredNorm();
  const double target = tolerance * tolerance * rr;
  report.residual_norm = std::sqrt(rr);
  report.converged = rr <= target;
  while (!report.converged && report.iterations < max_iterations) {
    apply(p, Ap);
    const double pAp = p.dot(Ap);
    if (!(pAp > 0.0) || !std::isfinite(pAp)) {
      report.breakdown = true;
      break;
    }
    const double alpha = rr / pAp;
    x += alpha * p;
    r -= alpha * Ap;
    const double rr_next = r.squaredNorm();
    ++report.iterations;
    report.residual_norm = std::sqrt(rr_next);
    report.converged = rr_next <= target;
    p = r + (rr_next / rr) * p;
    rr = rr_next;
  }
  return report;
}

const base::OptionSchema<TrpoStepOptions>& TrpoStepOptions::Schema() {
  using O = TrpoStepOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("max_kl", &O::max_kl, "delta: the mean-KL trust region of a step [nats]",
               base::FiniteAbove(0.0))
          .Add("cg_iters", &O::cg_iters, "conjugate-gradient iterations per step",
               base::InRange(1, 10000))
          .Add("cg_tolerance", &O::cg_tolerance,
               "CG stops when the residual <= this times the gradient's norm",
               base::FiniteAtLeast(0.0))
          .Add("cg_damping", &O::cg_damping, "added to the Fisher's diagonal",
               base::FiniteAtLeast(0.0))
          .Add("backtrack_iters", &O::backtrack_iters, "line-search trials", base::InRange(1, 1000))
          .Add("backtrack_coef", &O::backtrack_coef, "line-search shrink factor per trial",
               base::InOpen(0.0, 1.0))
          .Add("ent_coef", &O::ent_coef, "entropy bonus in the surrogate",
               base::FiniteAtLeast(0.0));
  return schema;
}

namespace {

// TrpoLineSearch on an objective anchored at the batch.
TrpoLineSearchResult LineSearch(Mlp& actor, Objective& objective,
                                const Eigen::Ref<const Eigen::VectorXd>& full_step, double loss_old,
                                const TrpoStepOptions& o) {
  const Eigen::VectorXd theta_old = actor.params();
  if (full_step.size() != theta_old.size())
    throw Error(FieldValue("trpo line search: step size", full_step.size()) + ": the actor has " +
                std::to_string(theta_old.size()) + " parameters");
  TrpoLineSearchResult result;
  result.loss = loss_old;
  double fraction = 1.0;
  for (int j = 0; j < o.backtrack_iters; ++j, fraction *= o.backtrack_coef) {
    actor.set_params(theta_old + fraction * full_step);
    ++result.trials;
    const Objective::Value v = objective.Evaluate(actor, nullptr, nullptr);
    const double loss = v.loss, kl = v.kl;
    if (std::isfinite(loss) && std::isfinite(kl) && kl <= o.max_kl && loss < loss_old) {
      result.accepted = true;
      result.step_fraction = fraction;
      result.loss = loss;
      result.kl = kl;
      return result;
    }
  }
  actor.set_params(theta_old);
  return result;
}

// TrpoPolicyStep with the objective anchored at the batch and the Fisher linearized at the
// actor's parameters on its states (both kept by the trainer across iterations).
TrpoStepReport PolicyStep(Mlp& actor, Objective& objective, const FisherVectorProduct& fisher,
                          const TrpoStepOptions& o) {
  TrpoStepReport report;
  Eigen::VectorXd g;
  report.loss_old = objective.Evaluate(actor, &g, nullptr).loss;
  {
    const Eigen::MatrixXd& logp = objective.old_logp();
    report.entropy = -(logp.array().exp() * logp.array()).sum() / static_cast<double>(logp.cols());
  }
  if (!std::isfinite(report.loss_old) || !g.allFinite()) {
    report.finite = false;
    return report;
  }
  const double damping = o.cg_damping;
  const auto damped = [&](const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::VectorXd& out) {
    fisher.Apply(v, out);
    out += damping * v;
  };
  Eigen::VectorXd x, Fx;
  report.cg = ConjugateGradient(damped, -g, o.cg_iters, o.cg_tolerance, x);
  const double g_norm = g.norm();
  report.cg.residual_norm = g_norm > 0.0 ? report.cg.residual_norm / g_norm : 0.0;
  damped(x, Fx);
  const double xFx = x.dot(Fx);
  if (g_norm == 0.0 || !(xFx > 0.0)) {
    // A zero gradient (e.g. all advantages zero): nothing to step along.
    report.finite = std::isfinite(xFx) && x.allFinite();
    report.line_search.loss = report.loss_old;
    return report;
  }
  if (!std::isfinite(xFx) || !x.allFinite()) {
    report.finite = false;
    return report;
  }
  report.step_scale = std::sqrt(2.0 * o.max_kl / xFx);
  const Eigen::VectorXd full_step = report.step_scale * x;
  report.expected_improvement = -g.dot(full_step);
  report.line_search = LineSearch(actor, objective, full_step, report.loss_old, o);
  return report;
}

}  // namespace

TrpoLineSearchResult TrpoLineSearch(Mlp& actor, const TrpoBatch& batch,
                                    const Eigen::Ref<const Eigen::VectorXd>& full_step,
                                    double loss_old, const TrpoStepOptions& o) {
  Objective objective(actor, batch, o.ent_coef, "trpo line search");
  return LineSearch(actor, objective, full_step, loss_old, o);
}

TrpoStepReport TrpoPolicyStep(Mlp& actor, const TrpoBatch& batch, const TrpoStepOptions& o) {
  Objective objective(actor, batch, o.ent_coef, "trpo policy step");
  const FisherVectorProduct fisher(actor, batch.obs);
  return PolicyStep(actor, objective, fisher, o);
}

// ---- options ------------------------------------------------------------------------------

Trpo::Options::Options() {
  num_steps = 512;
  gae_lambda = 0.97;
}

const base::OptionSchema<Trpo::Options>& Trpo::Options::Schema() {
  using O = Trpo::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest(
              "", [](O& o) -> OnPolicyOptions& { return o; }, OnPolicyOptions::Schema())
          .Nest("", &O::step, TrpoStepOptions::Schema())
          .Add("norm_adv", &O::norm_adv, "normalize the advantages over the batch")
          .Add("vf_learning_rate", &O::vf_learning_rate, "the critic's Adam learning rate",
               base::InOpen(0.0, 1.0))
          .Add("vf_epochs", &O::vf_epochs, "value-fit epochs per iteration", base::InRange(1, 1000))
          .Add("vf_minibatches", &O::vf_minibatches, "value-fit minibatches per epoch",
               base::InRange(1, 1'000'000))
          .Add("adam_eps", &O::adam_eps, "the critic's Adam epsilon", base::Above(0.0));
  return schema;
}

bool Trpo::Options::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;  // total_timesteps >= one batch included
  const Eigen::Index batch = batch_size();
  if (batch % vf_minibatches != 0) {
    if (why)
      *why = FieldValue("vf_minibatches", vf_minibatches) +
             ": must divide num_envs x num_steps = " + std::to_string(batch);
    return false;
  }
  if (norm_adv && batch < 2) {
    if (why) *why = "norm_adv: needs a batch (num_envs x num_steps) of at least 2 transitions";
    return false;
  }
  return true;
}

// ---- trainer ------------------------------------------------------------------------------

Trpo::Trpo(Options options) : OnPolicyTrainer("trpo"), options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("trpo options: " + why);
}

const base::ColumnTable<TrpoIteration>& TrpoMetricsTable() {
  using R = TrpoIteration;
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<R> table =
      base::ColumnTable<R>(rl::TrainingColumns<R>([](const R& r) { return r.step_size; },
                                                  [](const R& r) { return r.kl; }))
          .Append(ActorCriticColumns<R>({
              Integer<R>("step_accepted", [](const R& r) { return r.step_accepted; }),
              Real<R>("step_fraction", [](const R& r) { return r.step_fraction; }),
              Integer<R>("line_search_trials", [](const R& r) { return r.line_search_trials; }),
              Real<R>("surrogate_loss", [](const R& r) { return r.surrogate_loss; }),
              Real<R>("surrogate_improvement", [](const R& r) { return r.surrogate_improvement; }),
              Real<R>("expected_improvement", [](const R& r) { return r.expected_improvement; }),
              Integer<R>("cg_iterations", [](const R& r) { return r.cg_iterations; }),
              Real<R>("cg_residual", [](const R& r) { return r.cg_residual; }),
              Real<R>("explained_variance", [](const R& r) { return r.explained_variance; }),
          }));
  return table;
}

std::string Trpo::Summary::BriefReport() const {
  return OnPolicyBriefReport(*this, iterations.size(), steps_per_second) + ", " +
         std::to_string(rejected_steps) + " rejected steps";
}

void TransferRecord(base::StateArchive& ar, TrpoIteration& r) {
  rl::TransferRecord(ar, r);
  TransferActorCriticFields(ar, r);
  RKHS_ARCHIVE_MEMBERS(ar, "record.", r, step_size, kl, surrogate_loss, surrogate_improvement,
                       expected_improvement, step_fraction, line_search_trials, step_accepted,
                       cg_iterations, cg_residual);
}

Trpo::Summary Trpo::Train(const rl::Environment& environment) {
  const Options& o = options_;
  // The update's state: the critic's Adam, the minibatch generator, the step's buffers
  // (megabytes for a batch of thousands, kept across iterations).
  struct Step {
    const Options& o;
    Mlp& actor;
    Mlp& critic;
    Adam critic_opt;
    std::mt19937_64 mb_rng;
    std::vector<Eigen::Index> index;
    TrpoBatch batch;
    Eigen::MatrixXd mb_obs;
    Eigen::VectorXd mb_returns, mb_values, critic_grad;
    std::unique_ptr<Objective> objective;
    std::unique_ptr<FisherVectorProduct> fisher;

    void Transfer(base::StateArchive& ar, Summary& summary) {
      ar.Field("rejected_steps", summary.rejected_steps);
      critic_opt.Transfer(ar, "critic_adam");
      ar.Field("minibatch_rng", mb_rng);
    }

    bool Update(TrpoIteration& rec, const OnPolicyBatch& data, std::int64_t, std::int64_t,
                Summary& summary) {
      // Policy step on the whole batch.
      batch.obs = data.obs;
      batch.actions = data.actions;
      batch.old_logits = data.old_logits;
      batch.advantages = o.norm_adv ? NormalizedAdvantages(data.advantages) : data.advantages;
      if (!objective) {
        objective = std::make_unique<Objective>(actor, batch, o.step.ent_coef, "trpo");
        fisher = std::make_unique<FisherVectorProduct>(actor, batch.obs);
      } else {
        objective->Anchor(actor);
        fisher->Linearize(batch.obs);
      }
      const TrpoStepReport step = PolicyStep(actor, *objective, *fisher, o.step);
      bool finite = step.finite;
      rec.surrogate_loss = step.loss_old;
      rec.expected_improvement = step.expected_improvement;
      rec.entropy = step.entropy;
      rec.cg_iterations = step.cg.iterations;
      rec.cg_residual = step.cg.residual_norm;
      rec.line_search_trials = step.line_search.trials;
      rec.step_accepted = step.line_search.accepted ? 1 : 0;
      rec.step_fraction = step.line_search.step_fraction;
      rec.step_size = step.line_search.step_fraction * step.step_scale;
      rec.kl = step.line_search.kl;
      rec.surrogate_improvement = step.loss_old - step.line_search.loss;
      if (finite && !step.line_search.accepted) ++summary.rejected_steps;

      // Value fit: epochs of shuffled minibatches, one Adam step each, on 0.5 mean (V - R)^2.
      const Eigen::Index N = o.batch_size(), mb = N / o.vf_minibatches;
      std::iota(index.begin(), index.end(), Eigen::Index{0});
      for (int epoch = 0; epoch < o.vf_epochs && finite; ++epoch) {
        std::shuffle(index.begin(), index.end(), mb_rng);
        for (Eigen::Index start = 0; start < N; start += mb) {
          for (Eigen::Index j = 0; j < mb; ++j) {
            const Eigen::Index i = index[start + j];
            mb_obs.col(j) = data.obs.col(i);
            mb_returns[j] = data.returns[i];
            mb_values[j] = data.values[i];
          }
          rec.value_loss = ValueLoss(critic, mb_obs, mb_returns, mb_values, 0.0, 1.0, &critic_grad);
          if (!std::isfinite(rec.value_loss) || !critic_grad.allFinite()) {
            finite = false;
            break;
          }
          critic_opt.Step(critic.mutable_params(), critic_grad);
        }
      }
      return finite;
    }
  };
  return RunIterations<Summary>(
      environment, o, "non-finite surrogate, gradient, CG direction or value loss", [&] {
        Adam::Options ao;
        ao.learning_rate = o.vf_learning_rate;
        ao.eps = o.adam_eps;
        const Eigen::Index N = o.batch_size(), mb = N / o.vf_minibatches;
        return Step{o,
                    actor_,
                    critic_,
                    Adam(critic_.num_params(), ao),
                    std::mt19937_64(base::StreamSeed(o.seed, base::Stream::kMinibatches, 0)),
                    std::vector<Eigen::Index>(static_cast<std::size_t>(N)),
                    {},
                    Eigen::MatrixXd(environment.spec().obs_dim, mb),
                    Eigen::VectorXd(mb),
                    Eigen::VectorXd(mb),
                    {},
                    {},
                    {}};
      });
}

}  // namespace rkhs::search
