// PPO-clip (rkhs/search/ppo_clip.hpp): the loss with its hand-written gradients, and the trainer.
#include "rkhs/search/ppo_clip.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

#include <nlohmann/json.hpp>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/search/adam.hpp"

namespace rkhs::search {

MlpPolicy::MlpPolicy(Mlp net) : net_(std::move(net)) {
  if (net_.num_params() == 0) throw Error("MlpPolicy: the network has no parameters");
}

namespace {
constexpr const char* kMlpKind = "ppo-clip-mlp";
// The widest layer and the deepest network a policy file may describe.
constexpr int kMaxFileWidth = 1 << 16;
constexpr std::size_t kMaxFileLayers = 64;
}  // namespace

rl::PolicyFile MlpPolicy::ToPolicyFile(const rl::PolicyProvenance& provenance) const {
  rl::PolicyFile file;
  file.kind = kMlpKind;
  file.num_actions = net_.output_dim();
  file.obs_dim = net_.input_dim();
  file.provenance = provenance;
  file.policy_json = nlohmann::json{{"sizes", net_.sizes()}, {"activation", "tanh"}}.dump();
  file.arrays.push_back({"params", net_.params()});
  return file;
}

MlpPolicy MlpPolicy::FromPolicyFile(const rl::PolicyFile& file) {
  if (file.kind != kMlpKind)
    throw Error("policy file: kind = '" + Excerpt(file.kind) + "', expected '" + kMlpKind + "'");
  std::vector<int> sizes;
  try {
    const nlohmann::json p = nlohmann::json::parse(file.policy_json);
    if (p.value("activation", std::string()) != "tanh")
      throw Error("policy file: activation must be 'tanh'");
    const auto it = p.find("sizes");
    if (it == p.end() || !it->is_array() || it->size() < 2 || it->size() > kMaxFileLayers)
      throw Error("policy file: sizes must be a list of 2 to " + std::to_string(kMaxFileLayers) +
                  " layer widths");
    for (const auto& w : *it) {
      if (!w.is_number_integer() || w.get<std::int64_t>() < 1 ||
          w.get<std::int64_t>() > kMaxFileWidth)
        throw Error("policy file: sizes: " + w.dump() + " is not a width in [1, " +
                    std::to_string(kMaxFileWidth) + "]");
      sizes.push_back(w.get<int>());
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("policy file: malformed policy fields (") + e.what() + ")");
  }
  if (sizes.front() != file.obs_dim || sizes.back() != file.num_actions)
    throw Error("policy file: sizes " + std::to_string(sizes.front()) + " ... " +
                std::to_string(sizes.back()) +
                " disagree with obs_dim = " + std::to_string(file.obs_dim) +
                ", num_actions = " + std::to_string(file.num_actions));
  // The parameter count from the sizes, checked against the array before the net is built.
  Eigen::Index count = 0;
  for (std::size_t l = 0; l + 1 < sizes.size(); ++l)
    count += static_cast<Eigen::Index>(sizes[l + 1]) * (sizes[l] + 1);
  const Eigen::MatrixXd& params = file.Array("params", count, 1);
  Mlp net(sizes);  // valid: the widths were checked above
  RKHS_CHECK(net.num_params() == count, "Mlp parameter count");
  net.set_params(params.col(0));
  return MlpPolicy(std::move(net));
}

void MlpPolicy::Save(const std::string& path, const rl::PolicyProvenance& provenance) const {
  rl::SavePolicyFile(path, ToPolicyFile(provenance));
}

MlpPolicy MlpPolicy::Load(const std::string& path) {
  const rl::PolicyFile file = rl::LoadPolicyFile(path);
  try {
    return FromPolicyFile(file);
  } catch (const Error& e) {
    throw Error(rl::NamingPolicyFile(path, e.what()));
  }
}

void MlpPolicy::LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                         Eigen::Ref<Eigen::VectorXd> logits) const {
  net_.EvaluateOne(obs, logits);
}

PpoLoss PpoClipLoss(const Mlp& actor, const Mlp& critic, const PpoBatch& batch,
                    const PpoLossOptions& o, Eigen::VectorXd* actor_grad,
                    Eigen::VectorXd* critic_grad) {
  const Eigen::Index B = batch.obs.cols();
  if (B < 1 || batch.actions.size() != B || batch.old_logp.size() != B ||
      batch.advantages.size() != B || batch.returns.size() != B || batch.old_values.size() != B)
    throw Error(
        "ppo loss: obs, actions, old_logp, advantages, returns and old_values must have "
        "one batch size >= 1 (obs has " +
        std::to_string(B) + " columns)");
  if (o.normalize_advantages && B < 2)
    throw Error("ppo loss: normalize_advantages needs a minibatch of at least 2 samples");
  const int A = actor.output_dim();
  Mlp::Cache actor_cache;
  Eigen::MatrixXd logits;
  actor.Forward(batch.obs, actor_cache, logits);

  const Eigen::VectorXd adv =
      o.normalize_advantages ? NormalizedAdvantages(batch.advantages) : batch.advantages;
  PpoLoss loss;
  Eigen::MatrixXd dlogits(A, B);
  const double inv_b = 1.0 / static_cast<double>(B);
  for (Eigen::Index i = 0; i < B; ++i) {
    const int a = batch.actions[i];
    if (a < 0 || a >= A)
      throw Error(FieldValue("actions[" + std::to_string(i) + "]", a) + ": must be in [0, " +
                  std::to_string(A) + ")");
    const Eigen::VectorXd z = logits.col(i);
    const double m = z.maxCoeff();
    const double lse = m + std::log((z.array() - m).exp().sum());
    const Eigen::VectorXd logp = z.array() - lse;
    const Eigen::VectorXd p = logp.array().exp();
    const double h = -(p.array() * logp.array()).sum();
    const double log_ratio = logp[a] - batch.old_logp[i];
    const double r = std::exp(log_ratio);
    const double pg1 = -adv[i] * r;
    const double pg2 = -adv[i] * std::clamp(r, 1.0 - o.clip_coef, 1.0 + o.clip_coef);
    const bool unclipped = pg1 >= pg2;
    loss.policy += std::max(pg1, pg2) * inv_b;
    loss.entropy += h * inv_b;
    loss.approx_kl += ((r - 1.0) - log_ratio) * inv_b;
    loss.clip_fraction += (std::abs(r - 1.0) > o.clip_coef ? 1.0 : 0.0) * inv_b;
    // d pg / d logp_a = -A r on the unclipped branch, 0 on the (strictly larger) clipped one.
    const double dlp = unclipped ? -adv[i] * r * inv_b : 0.0;
    auto d = dlogits.col(i);
    d = -dlp * p;
    d[a] += dlp;
    // -ent_coef mean H: dH/dz_k = -p_k (logp_k + H).
    d.array() += o.ent_coef * inv_b * p.array() * (logp.array() + h);
  }
  loss.value = ValueLoss(critic, batch.obs, batch.returns, batch.old_values,
                         o.clip_value_loss ? o.clip_coef : 0.0, o.vf_coef, critic_grad);
  loss.total = loss.policy - o.ent_coef * loss.entropy + o.vf_coef * loss.value;
  if (actor_grad) {
    actor_grad->setZero(actor.num_params());
    actor.Backward(actor_cache, dlogits, *actor_grad);
  }
  return loss;
}

// ---- options ------------------------------------------------------------------------------

const base::OptionSchema<PpoClip::Options>& PpoClip::Options::Schema() {
  using O = PpoClip::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest(
              "", [](O& o) -> OnPolicyOptions& { return o; }, OnPolicyOptions::Schema())
          .Add("learning_rate", &O::learning_rate, "Adam learning rate", base::InOpen(0.0, 1.0))
          .Add("anneal_lr", &O::anneal_lr, "anneal the learning rate linearly to 0")
          .Add("num_minibatches", &O::num_minibatches, "minibatches per epoch",
               base::InRange(1, 1'000'000))
          .Add("update_epochs", &O::update_epochs, "epochs per iteration", base::InRange(1, 1000))
          .Add("norm_adv", &O::norm_adv, "normalize advantages per minibatch")
          .Add("clip_coef", &O::clip_coef, "ratio (and value) clip epsilon", base::InOpen(0.0, 1.0))
          .Add("clip_vloss", &O::clip_vloss, "clip the value loss around the old values")
          .Add("ent_coef", &O::ent_coef, "entropy bonus coefficient", base::FiniteAtLeast(0.0))
          .Add("vf_coef", &O::vf_coef, "value loss coefficient", base::FiniteAtLeast(0.0))
          .Add("max_grad_norm", &O::max_grad_norm, "global gradient-norm clip", base::Above(0.0))
          .Add("adam_eps", &O::adam_eps, "Adam epsilon", base::Above(0.0))
          .Add("initial", &O::initial_policy,
               "a policy file (a ppo-clip run's policy.bin) whose actor training starts from; "
               "\"\" = fresh networks")
          .Add("initial_hash", &O::initial_policy_hash,
               "FNV-1a 64 (16 hex digits) of initial's bytes, checked when not empty (rkhs run "
               "records it)",
               rl::PolicyHashRule());
  return schema;
}

bool PpoClip::Options::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;  // total_timesteps >= one batch included
  const std::int64_t batch = batch_size();
  if (batch % num_minibatches != 0 || batch / num_minibatches < (norm_adv ? 2 : 1)) {
    if (why)
      *why = FieldValue("num_minibatches", num_minibatches) +
             ": must divide num_envs x num_steps = " + std::to_string(batch) +
             " into minibatches of at least " + (norm_adv ? "2" : "1");
    return false;
  }
  if (initial_policy.empty() && !initial_policy_hash.empty()) {
    if (why) *why = "initial_hash = \"" + initial_policy_hash + "\": without initial";
    return false;
  }
  return true;
}

// ---- trainer ------------------------------------------------------------------------------

PpoClip::PpoClip(Options options) : OnPolicyTrainer("ppo-clip"), options_(std::move(options)) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("ppo-clip options: " + why);
}

const base::ColumnTable<PpoClipIteration>& PpoClipMetricsTable() {
  using R = PpoClipIteration;
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<R> table =
      base::ColumnTable<R>(rl::TrainingColumns<R>([](const R& r) { return r.learning_rate; },
                                                  [](const R& r) { return r.approx_kl; }))
          .Append(ActorCriticColumns<R>({
              Real<R>("clip_fraction", [](const R& r) { return r.clip_fraction; }),
              Real<R>("explained_variance", [](const R& r) { return r.explained_variance; }),
              Real<R>("policy_loss", [](const R& r) { return r.policy_loss; }),
          }));
  return table;
}

void TransferRecord(base::StateArchive& ar, PpoClipIteration& r) {
  rl::TransferRecord(ar, r);
  TransferActorCriticFields(ar, r);
  RKHS_ARCHIVE_MEMBERS(ar, "record.", r, learning_rate, policy_loss, approx_kl, clip_fraction);
}

std::string PpoClip::Summary::BriefReport() const {
  return OnPolicyBriefReport(*this, iterations.size(), steps_per_second);
}

MlpPolicy PpoClip::LoadInitialPolicy(const std::string& path, const std::string& hash) {
  const std::string key = "initial = '" + path + "'";
  const rl::PolicyFile file =
      rl::LoadWarmStartFile(path, key, hash, "initial_hash", kMlpKind, "a PPO-clip network",
                            "; an RKHS-PPO policy cannot warm-start PPO-clip");
  try {
    return MlpPolicy::FromPolicyFile(file);
  } catch (const Error& e) {
    throw Error(key + ": " + e.what());
  }
}

void PpoClip::CheckInitialPolicy(const Options& o, const rl::EnvSpec& spec,
                                 const MlpPolicy& initial, const std::string& name) {
  const std::vector<int> want =
      Mlp::Sizes(spec.obs_dim, o.hidden_width, o.hidden_layers, spec.num_actions);
  if (initial.net().sizes() == want) return;
  auto text = [](const std::vector<int>& sizes) {
    std::string out = "[";
    for (std::size_t i = 0; i < sizes.size(); ++i)
      out += (i ? ", " : "") + std::to_string(sizes[i]);
    return out + "]";
  };
  throw Error(name + ": layer sizes " + text(initial.net().sizes()) + "; environment '" +
              spec.name + "' (" + std::to_string(spec.obs_dim) + " observations, " +
              std::to_string(spec.num_actions) +
              " actions) with hidden_width = " + std::to_string(o.hidden_width) +
              ", hidden_layers = " + std::to_string(o.hidden_layers) + " gives " + text(want));
}

PpoClip::Summary PpoClip::Train(const rl::Environment& environment) {
  return Train(environment, nullptr);
}

PpoClip::Summary PpoClip::Train(const rl::Environment& environment, const MlpPolicy* initial) {
  const Options& o = options_;
  // The initial actor: the one given, or initial's file (not when resuming: the checkpoint holds
  // the actor), checked against the environment and the options.
  std::optional<MlpPolicy> from_file;
  if (!o.initial_policy.empty()) {
    if (initial != nullptr)
      throw Error("initial = '" + o.initial_policy +
                  "': and an initial policy given to Train (one at most)");
    if (!resuming()) from_file.emplace(LoadInitialPolicy(o.initial_policy, o.initial_policy_hash));
  }
  const MlpPolicy* start = from_file ? &*from_file : initial;
  if (start != nullptr && resuming())
    throw Error("initial policy: not with a resumed run (the checkpoint holds the policy)");
  if (start != nullptr)
    CheckInitialPolicy(o, environment.spec(), *start,
                       from_file ? "initial = '" + o.initial_policy + "'" : "initial policy");
  // The update's state: Adam for both networks and the minibatch generator.
  struct Step {
    const Options& o;
    Mlp& actor;
    Mlp& critic;
    Adam actor_opt, critic_opt;
    std::mt19937_64 mb_rng;
    PpoLossOptions lo;
    std::vector<Eigen::Index> index;
    Eigen::VectorXd actor_grad, critic_grad;
    PpoBatch batch;

    void Transfer(base::StateArchive& ar, Summary&) {
      actor_opt.Transfer(ar, "actor_adam");
      critic_opt.Transfer(ar, "critic_adam");
      ar.Field("minibatch_rng", mb_rng);
    }

    // Epochs of shuffled minibatches, one Adam step for both networks per minibatch after the
    // global gradient-norm clip.
    bool Update(PpoClipIteration& rec, const OnPolicyBatch& data, std::int64_t k,
                std::int64_t iterations, Summary&) {
      const double lr = o.anneal_lr
                            ? (1.0 - static_cast<double>(k - 1) / static_cast<double>(iterations)) *
                                  o.learning_rate
                            : o.learning_rate;
      actor_opt.set_learning_rate(lr);
      critic_opt.set_learning_rate(lr);
      rec.learning_rate = lr;
      const Eigen::Index N = o.batch_size(), mb = N / o.num_minibatches;
      const Eigen::Index d = data.obs.rows();
      std::iota(index.begin(), index.end(), Eigen::Index{0});
      int minibatches = 0;
      bool finite = true;
      for (int epoch = 0; epoch < o.update_epochs && finite; ++epoch) {
        std::shuffle(index.begin(), index.end(), mb_rng);
        for (Eigen::Index start = 0; start < N; start += mb) {
          batch.obs.resize(d, mb);
          batch.actions.resize(mb);
          batch.old_logp.resize(mb);
          batch.advantages.resize(mb);
          batch.returns.resize(mb);
          batch.old_values.resize(mb);
          for (Eigen::Index j = 0; j < mb; ++j) {
            const Eigen::Index i = index[start + j];
            batch.obs.col(j) = data.obs.col(i);
            batch.actions[j] = data.actions[i];
            batch.old_logp[j] = data.old_logp[i];
            batch.advantages[j] = data.advantages[i];
            batch.returns[j] = data.returns[i];
            batch.old_values[j] = data.values[i];
          }
          const PpoLoss loss = PpoClipLoss(actor, critic, batch, lo, &actor_grad, &critic_grad);
          const double norm = std::sqrt(actor_grad.squaredNorm() + critic_grad.squaredNorm());
          if (!std::isfinite(loss.total) || !std::isfinite(norm)) {
            finite = false;
            break;
          }
          // torch.nn.utils.clip_grad_norm_: scale by max_norm / (norm + 1e-6) when that is < 1.
          const double scale = o.max_grad_norm / (norm + 1e-6);
          if (scale < 1.0) {
            actor_grad *= scale;
            critic_grad *= scale;
          }
          actor_opt.Step(actor.mutable_params(), actor_grad);
          critic_opt.Step(critic.mutable_params(), critic_grad);
          rec.policy_loss = loss.policy;
          rec.value_loss = loss.value;
          rec.entropy = loss.entropy;
          rec.approx_kl = loss.approx_kl;
          rec.clip_fraction += loss.clip_fraction;
          ++minibatches;
        }
      }
      rec.clip_fraction /= std::max(minibatches, 1);
      return finite;
    }
  };
  return RunIterations<Summary>(
      environment, o, "non-finite loss or gradient",
      [&] {
        Adam::Options ao;
        ao.learning_rate = o.learning_rate;
        ao.eps = o.adam_eps;
        return Step{o,
                    actor_,
                    critic_,
                    Adam(actor_.num_params(), ao),
                    Adam(critic_.num_params(), ao),
                    std::mt19937_64(base::StreamSeed(o.seed, base::Stream::kMinibatches, 0)),
                    PpoLossOptions{o.clip_coef, o.clip_vloss, o.ent_coef, o.vf_coef, o.norm_adv},
                    std::vector<Eigen::Index>(static_cast<std::size_t>(o.batch_size())),
                    {},
                    {},
                    {}};
      },
      start != nullptr ? &start->net() : nullptr);
}

}  // namespace rkhs::search
