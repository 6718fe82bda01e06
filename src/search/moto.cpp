// MOTO: step-based MORE with time-indexed linear-Gaussian policies; see the header.
#include "rkhs/search/moto.hpp"

#include <chrono>
#include <cmath>
#include <deque>
#include <limits>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/search/episodic_search.hpp"

namespace rkhs::search {
namespace {

// The blocks of a quadratic over z = (x, u): Q = u^T R u + u^T (S x + r) + x^T Axx x + bx^T x + c.
struct Blocks {
  Eigen::MatrixXd r_uu, s, axx;
  Eigen::VectorXd r, bx;
  double c;
};
Blocks Split(const QuadraticModel& q, int dx, int du) {
  if (q.a.rows() != dx + du || q.a.cols() != dx + du || q.b.size() != dx + du)
    throw Error("MOTO: the Q model is over " + std::to_string(q.b.size()) +
                " inputs, expected dx + du = " + std::to_string(dx + du));
  const Eigen::MatrixXd a = 0.5 * (q.a + q.a.transpose());
  return {a.bottomRightCorner(du, du),
          2.0 * a.topRightCorner(dx, du).transpose(),
          a.topLeftCorner(dx, dx),
          q.b.tail(du),
          q.b.head(dx),
          q.c};
}

void CheckStep(const LinearGaussianStep& p, int dx, int du, const char* what) {
  if (p.gain.rows() != du || p.gain.cols() != dx || p.bias.size() != du ||
      p.covariance.rows() != du || p.covariance.cols() != du)
    throw Error(std::string(what) + ": a linear-Gaussian step of the wrong size (gain " +
                std::to_string(p.gain.rows()) + " x " + std::to_string(p.gain.cols()) +
                ", expected " + std::to_string(du) + " x " + std::to_string(dx) + ")");
}

int StateDim(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  if (m.rows() != m.cols() || m.rows() < 1)
    throw Error("MOTO: the state moment must be square, (dx + 1) x (dx + 1)");
  return static_cast<int>(m.rows()) - 1;
}

// [gain, bias]: du x (dx + 1).
Eigen::MatrixXd Affine(const LinearGaussianStep& p) {
  Eigen::MatrixXd g(p.gain.rows(), p.gain.cols() + 1);
  g << p.gain, p.bias;
  return g;
}

double LogDetSpd(const Eigen::MatrixXd& s, const char* what) {
  Eigen::LLT<Eigen::MatrixXd> llt(s);
  if (llt.info() != Eigen::Success)
    throw Error(std::string(what) + ": covariance is not positive definite");
  return 2.0 * Eigen::MatrixXd(llt.matrixL()).diagonal().array().log().sum();
}

}  // namespace

double ExpectedKl(const LinearGaussianStep& p, const LinearGaussianStep& q,
                  const Eigen::Ref<const Eigen::MatrixXd>& state_moment) {
  const int dx = StateDim(state_moment), du = static_cast<int>(q.bias.size());
  CheckStep(p, dx, du, "ExpectedKl p");
  CheckStep(q, dx, du, "ExpectedKl q");
  Eigen::LLT<Eigen::MatrixXd> lq(q.covariance);
  if (lq.info() != Eigen::Success) throw Error("ExpectedKl q: covariance is not positive definite");
  const Eigen::MatrixXd d = Affine(p) - Affine(q);
  const double maha = (d.transpose() * lq.solve(d) * state_moment).trace();
  return 0.5 * (lq.solve(p.covariance).trace() + maha - du +
                LogDetSpd(q.covariance, "ExpectedKl q") - LogDetSpd(p.covariance, "ExpectedKl p"));
}

QuadraticModel StepValue(const QuadraticModel& q, const LinearGaussianStep& p) {
  const int dx = static_cast<int>(p.gain.cols()), du = static_cast<int>(p.gain.rows());
  CheckStep(p, dx, du, "StepValue");
  const Blocks bl = Split(q, dx, du);
  Eigen::MatrixXd t(dx + du, dx);
  t << Eigen::MatrixXd::Identity(dx, dx), p.gain;
  Eigen::VectorXd t0 = Eigen::VectorXd::Zero(dx + du);
  t0.tail(du) = p.bias;
  const Eigen::MatrixXd a = 0.5 * (q.a + q.a.transpose());
  QuadraticModel v;
  v.a = t.transpose() * a * t;
  v.b = 2.0 * t.transpose() * a * t0 + t.transpose() * q.b;
  v.c = t0.dot(a * t0) + q.b.dot(t0) + q.c + (bl.r_uu * p.covariance).trace();
  return v;
}

double ExpectedQ(const QuadraticModel& q, const LinearGaussianStep& p,
                 const Eigen::Ref<const Eigen::MatrixXd>& state_moment) {
  const int dx = StateDim(state_moment);
  const QuadraticModel v = StepValue(q, p);
  if (v.b.size() != dx) throw Error("ExpectedQ: the state moment does not match the policy");
  Eigen::MatrixXd w(dx + 1, dx + 1);
  w.topLeftCorner(dx, dx) = v.a;
  w.topRightCorner(dx, 1) = 0.5 * v.b;
  w.bottomLeftCorner(1, dx) = 0.5 * v.b.transpose();
  w(dx, dx) = v.c;
  return (w * state_moment).trace();
}

MotoStepDualProblem MakeMotoStepDualProblem(const QuadraticModel& q, const LinearGaussianStep& old,
                                            const Eigen::Ref<const Eigen::MatrixXd>& state_moment,
                                            double entropy_loss_bound, double scale) {
  const int dx = StateDim(state_moment), du = static_cast<int>(old.bias.size());
  CheckStep(old, dx, du, "MOTO old policy");
  if (!(scale > 0.0) || !std::isfinite(scale))
    throw Error(FieldValue("scale", scale) + ": must be finite and > 0");
  if (std::isnan(entropy_loss_bound)) throw Error("entropy_loss_bound is NaN");
  const Blocks bl = Split(q, dx, du);
  Eigen::LLT<Eigen::MatrixXd> llt(old.covariance);
  if (llt.info() != Eigen::Success)
    throw Error("MOTO: the old covariance is not positive definite");
  const Eigen::MatrixXd l = llt.matrixL();
  MotoStepDualProblem p;
  p.a = l.transpose() * bl.r_uu * l / scale;
  Eigen::MatrixXd lin(du, dx + 1);
  lin << 2.0 * bl.r_uu * old.gain + bl.s, 2.0 * bl.r_uu * old.bias + bl.r;
  p.b_map = l.transpose() * lin / scale;
  p.b_moment = p.b_map * state_moment * p.b_map.transpose();
  LinearGaussianStep mean_only = old;
  mean_only.covariance.setZero();
  p.c = ExpectedQ(q, mean_only, state_moment) / scale;
  p.entropy_floor = std::isfinite(entropy_loss_bound)
                        ? 0.5 * du * (kLog2Pi + 1.0) - entropy_loss_bound
                        : -std::numeric_limits<double>::infinity();
  return p;
}

MotoStepResult MotoStepUpdate(const QuadraticModel& q, const LinearGaussianStep& old,
                              const Eigen::Ref<const Eigen::MatrixXd>& state_moment, double epsilon,
                              double entropy_loss_bound, double scale) {
  const MotoStepDualProblem prob =
      MakeMotoStepDualProblem(q, old, state_moment, entropy_loss_bound, scale);
  const int du = static_cast<int>(old.bias.size());
  MotoStepResult out;
  out.dual = SolveContextualMoreDual(prob.a, prob.b_moment, prob.c, epsilon, prob.entropy_floor);
  const double s = out.dual.eta + out.dual.omega;
  const Eigen::MatrixXd f =
      out.dual.eta * Eigen::MatrixXd::Identity(du, du) - 2.0 * prob.a;  // positive definite
  Eigen::LLT<Eigen::MatrixXd> fl(f);
  if (fl.info() != Eigen::Success) throw Error("MOTO: eta I - 2 A is not positive definite");
  const Eigen::MatrixXd l = Eigen::LLT<Eigen::MatrixXd>(old.covariance).matrixL();
  const Eigen::MatrixXd shift = l * fl.solve(prob.b_map);  // du x (dx + 1)
  const int dx = static_cast<int>(old.gain.cols());
  out.next.gain = old.gain + shift.leftCols(dx);
  out.next.bias = old.bias + shift.col(dx);
  out.next.covariance = l * (s * fl.solve(Eigen::MatrixXd::Identity(du, du))) * l.transpose();
  out.next.covariance = 0.5 * (out.next.covariance + out.next.covariance.transpose());
  out.expected_kl = ExpectedKl(out.next, old, state_moment);
  out.entropy_loss =
      0.5 * (LogDetSpd(old.covariance, "MOTO old") - LogDetSpd(out.next.covariance, "MOTO next"));
  out.expected_q = ExpectedQ(q, out.next, state_moment);
  return out;
}

// ---- options and records -----------------------------------------------------------------------

const base::OptionSchema<MotoOptions>& MotoOptions::Schema() {
  using O = MotoOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("horizon", &O::horizon, "time steps T of the policy (0: the env's time limit)",
               base::InRange(0, 100'000))
          .Add("episodes_per_iteration", &O::episodes_per_iteration, "episodes per iteration",
               base::InRange(1, 1'000'000))
          .Add("max_iterations", &O::max_iterations, "iteration budget",
               base::InRange(1, 10'000'000))
          .Add("epsilon", &O::epsilon, "per-step bound on the expected KL", base::FiniteAbove(0.0))
          .Add("entropy_loss", &O::entropy_loss,
               "per-step bound on the entropy decrease per iteration (<= 0: none)", base::Finite())
          .Add("ridge", &O::ridge, "ridge penalty of the Q regression (standardized features)",
               base::FiniteAtLeast(0.0))
          .Add("reuse_iterations", &O::reuse_iterations,
               "also regress on the previous this many iterations' episodes",
               base::InRange(0, 1000))
          .Add("initial_std", &O::initial_std, "initial action standard deviation",
               base::FiniteAbove(0.0))
          .Add("eval_episodes", &O::eval_episodes, "episodes of the mean policy per evaluation",
               base::InRange(0, 1'000'000))
          .Add("eval_every", &O::eval_every, "evaluate every this many iterations (and the last)",
               base::InRange(1, 1'000'000))
          .Add("seed", &O::seed, "seed of the episodes and the action noise");
  return schema;
}

const base::ColumnTable<MotoIteration>& MotoMetricsTable() {
  using R = MotoIteration;
  using base::Integer;
  using base::Real;
  static const base::ColumnTable<R> table =
      base::ColumnTable<R>(rl::TrainingColumns<R>([](const R& r) { return r.mean_eta; },
                                                  [](const R& r) { return r.mean_kl; }))
          .Append({
              Integer<R>("episodes", [](const R& r) { return static_cast<double>(r.episodes); }),
              Real<R>("max_kl", [](const R& r) { return r.max_kl; }),
              Real<R>("entropy", [](const R& r) { return r.mean_entropy; }),
              Real<R>("entropy_loss", [](const R& r) { return r.mean_entropy_loss; }),
              Real<R>("eta", [](const R& r) { return r.mean_eta; }),
              Real<R>("omega", [](const R& r) { return r.mean_omega; }),
              Real<R>("model_r2", [](const R& r) { return r.mean_model_r2; }),
              Integer<R>("dual_evaluations", [](const R& r) { return r.dual_evaluations; }),
              Real<R>("mean_std", [](const R& r) { return r.mean_std; }),
          });
  return table;
}

// ---- the trainer -------------------------------------------------------------------------------

namespace {

// One iteration's episodes, by time step: x[t] is dx x N (t = 0..T), u[t] du x N, r[t] N.
struct Batch {
  std::vector<Eigen::MatrixXd> x, u;
  std::vector<Eigen::VectorXd> r;
};

// The standardized ridge fit of y on quadratic features of z, mapped back to z's coordinates;
// r2 the coefficient of determination on the samples.
QuadraticModel FitStandardized(const Eigen::MatrixXd& z, const Eigen::VectorXd& y, double ridge,
                               double* r2) {
  const Eigen::VectorXd m = z.rowwise().mean();
  Eigen::VectorXd sd = ((z.colwise() - m).array().square().rowwise().mean()).sqrt();
  for (Eigen::Index i = 0; i < sd.size(); ++i)
    if (!(sd(i) > 1e-12 * (1.0 + std::abs(m(i))))) sd(i) = 1.0;
  const double y_mean = y.mean();
  double y_sd = std::sqrt((y.array() - y_mean).square().mean());
  if (!(y_sd > 0.0)) y_sd = 1.0;
  const Eigen::MatrixXd zs = sd.cwiseInverse().asDiagonal() * (z.colwise() - m);
  const Eigen::VectorXd ys = (y.array() - y_mean) / y_sd;
  const QuadraticModel fs = FitQuadraticModel(zs, ys, ridge);
  double ss = 0.0;
  for (Eigen::Index i = 0; i < zs.cols(); ++i) ss += std::pow(ys(i) - fs.Evaluate(zs.col(i)), 2);
  *r2 = 1.0 - ss / std::max(1e-300, ys.squaredNorm());
  const Eigen::VectorXd dinv = sd.cwiseInverse();
  const Eigen::MatrixXd a1 = dinv.asDiagonal() * fs.a * dinv.asDiagonal();
  const Eigen::VectorXd db = dinv.cwiseProduct(fs.b);
  QuadraticModel q;
  q.a = y_sd * a1;
  q.b = y_sd * (db - 2.0 * a1 * m);
  q.c = y_sd * (fs.c + m.dot(a1 * m) - db.dot(m)) + y_mean;
  return q;
}

std::string Iter(int k) { return "iteration " + std::to_string(k) + ": "; }

}  // namespace

double EvaluateMeanPolicy(const rl::ContinuousEnvironment& env,
                          const std::vector<LinearGaussianStep>& policy, int episodes,
                          std::uint64_t seed) {
  if (episodes < 1) throw Error(FieldValue("episodes", episodes) + ": must be >= 1");
  auto e = env.Clone();
  double total = 0.0;
  Eigen::VectorXd obs(env.spec().obs_dim);
  for (int j = 0; j < episodes; ++j) {
    obs = e->Reset(base::StreamSeed(seed, base::Stream::kEvalEpisodes, j));
    for (std::size_t t = 0; t < policy.size(); ++t) {
      const rl::StepOutcome o = e->StepInto(policy[t].Mean(obs), obs);
      total += o.reward;
      if (o.terminated || o.truncated) break;
    }
  }
  return total / episodes;
}

MotoSummary RunMoto(const rl::ContinuousEnvironment& env, const MotoOptions& options,
                    const std::vector<rl::Callback<MotoIteration>*>& callbacks) {
  std::string why;
  if (!options.IsValid(&why)) throw Error(why);
  const rl::ContinuousEnvSpec& spec = env.spec();
  const int limit = spec.max_episode_steps;
  const int horizon = options.horizon > 0 ? options.horizon : limit;
  if (horizon < 1) throw Error("MOTO: horizon = 0 and the environment has no time limit");
  if (limit > 0 && horizon > limit)
    throw Error(FieldValue("horizon", horizon) + ": exceeds the environment's time limit " +
                std::to_string(limit));
  const int dx = spec.obs_dim, du = spec.action_dim, n = options.episodes_per_iteration;
  const auto start = std::chrono::steady_clock::now();
  auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  MotoSummary out;
  out.eval_greedy = true;  // the mean policy is evaluated
  out.eval_episodes = options.eval_episodes;
  std::vector<LinearGaussianStep> policy(horizon);
  const Eigen::VectorXd centre = 0.5 * (spec.action_low + spec.action_high);
  for (auto& p : policy) {
    p.gain = Eigen::MatrixXd::Zero(du, dx);
    p.bias = centre.allFinite() ? centre : Eigen::VectorXd::Zero(du);
    p.covariance = Eigen::MatrixXd::Identity(du, du) * options.initial_std * options.initial_std;
  }
  const double beta =
      options.entropy_loss > 0.0 ? options.entropy_loss : std::numeric_limits<double>::infinity();
  auto e = env.Clone();
  std::deque<Batch> pool;  // this iteration's batch first
  rl::ReturnTracker tracker;
  std::int64_t env_steps = 0, episodes = 0;
  double eval_seconds = 0.0;
  for (int k = 1; k <= options.max_iterations; ++k) {
    // ---- collect ----
    Batch batch;
    batch.x.assign(horizon + 1, Eigen::MatrixXd(dx, n));
    batch.u.assign(horizon, Eigen::MatrixXd(du, n));
    batch.r.assign(horizon, Eigen::VectorXd(n));
    std::vector<double> returns;
    std::vector<Eigen::MatrixXd> chol(horizon);
    for (int t = 0; t < horizon; ++t)
      chol[t] = Eigen::LLT<Eigen::MatrixXd>(policy[t].covariance).matrixL();
    Eigen::VectorXd obs(dx);
    bool failed = false;
    for (int j = 0; j < n && !failed; ++j, ++episodes) {
      const auto idx = static_cast<std::uint64_t>(episodes);
      obs = e->Reset(base::StreamSeed(options.seed, base::Stream::kEpisodes, idx));
      auto rng =
          base::MakeGenerator(base::StreamSeed(options.seed, base::Stream::kMotoActions, idx));
      const Eigen::MatrixXd noise = StandardNormals(du, horizon, rng);
      double ret = 0.0;
      for (int t = 0; t < horizon; ++t) {
        batch.x[t].col(j) = obs;
        const Eigen::VectorXd u = policy[t].Mean(obs) + chol[t] * noise.col(t);
        batch.u[t].col(j) = u;
        const rl::StepOutcome o = e->StepInto(u, obs);
        ++env_steps;
        batch.r[t](j) = o.reward;
        ret += o.reward;
        if ((o.terminated || o.truncated) && t + 1 < horizon) {
          out.status = rl::TrainingStatus::kFailed;
          out.message = Iter(k) + "an episode ended at step " + std::to_string(t + 1) +
                        " before the horizon " + std::to_string(horizon) +
                        " (MOTO needs fixed-length episodes)";
          failed = true;
          break;
        }
      }
      batch.x[horizon].col(j) = obs;
      returns.push_back(ret);
    }
    if (failed) break;
    pool.push_front(std::move(batch));
    while (static_cast<int>(pool.size()) > options.reuse_iterations + 1) pool.pop_back();

    // ---- backward update ----
    MotoIteration rec;
    rec.iteration = k;
    std::vector<LinearGaussianStep> next(horizon);
    QuadraticModel v_next{Eigen::MatrixXd::Zero(dx, dx), Eigen::VectorXd::Zero(dx), 0.0};
    const Eigen::Index total = static_cast<Eigen::Index>(pool.size()) * n;
    try {
      for (int t = horizon - 1; t >= 0; --t) {
        Eigen::MatrixXd z(dx + du, total);
        Eigen::VectorXd y(total);
        Eigen::Index at = 0;
        for (const Batch& b : pool) {
          z.block(0, at, dx, n) = b.x[t];
          z.block(dx, at, du, n) = b.u[t];
          for (int j = 0; j < n; ++j) y(at + j) = b.r[t](j) + v_next.Evaluate(b.x[t + 1].col(j));
          at += n;
        }
        if (!y.allFinite()) throw Error("a non-finite Q target at step " + std::to_string(t));
        double r2 = 0.0;
        const QuadraticModel q = FitStandardized(z, y, options.ridge, &r2);
        const Eigen::MatrixXd& xs = pool.front().x[t];
        Eigen::MatrixXd xbar(dx + 1, n);
        xbar << xs, Eigen::RowVectorXd::Ones(n);
        const Eigen::MatrixXd moment = xbar * xbar.transpose() / n;
        double scale = std::sqrt((y.array() - y.mean()).square().mean());
        if (!(scale > 0.0)) scale = 1.0;
        const MotoStepResult step =
            MotoStepUpdate(q, policy[t], moment, options.epsilon, beta, scale);
        next[t] = step.next;
        v_next = StepValue(q, next[t]);
        rec.mean_kl += step.expected_kl / horizon;
        rec.max_kl = std::max(rec.max_kl, step.expected_kl);
        rec.mean_entropy_loss += step.entropy_loss / horizon;
        rec.mean_eta += step.dual.eta / horizon;
        rec.mean_omega += step.dual.omega / horizon;
        rec.mean_model_r2 += r2 / horizon;
        rec.dual_evaluations += step.dual.evaluations;
        rec.mean_entropy +=
            0.5 * (du * (kLog2Pi + 1.0) + LogDetSpd(next[t].covariance, "MOTO")) / horizon;
        rec.mean_std += std::sqrt(next[t].covariance.trace() / du) / horizon;
      }
    } catch (const Error& err) {
      out.status = rl::TrainingStatus::kFailed;
      out.message = Iter(k) + err.what();
      break;
    }
    policy = std::move(next);
    rec.episodes = episodes;
    rec.env_steps = env_steps;
    rec.mean_return = tracker.AddIteration(k, env_steps, returns);
    if (options.eval_episodes > 0 && (k % options.eval_every == 0 || k == options.max_iterations)) {
      const double t0 = seconds();
      rec.eval_return = EvaluateMeanPolicy(env, policy, options.eval_episodes, options.seed);
      eval_seconds += seconds() - t0;
    }
    rec.wall_seconds = seconds();
    out.iterations.push_back(rec);
    bool stop = false;
    for (auto* c : callbacks)
      if (c->OnIteration(rec) == rl::CallbackAction::kStop) {
        stop = true;
        out.status = rl::TrainingStatus::kStopped;
        out.message = c->StopReason();
      }
    if (stop) break;
  }
  out.policy = policy;
  out.env_steps = env_steps;
  out.RecordReturns(tracker);
  out.RecordIterations(out.iterations);
  out.eval_seconds = eval_seconds;
  out.wall_seconds = seconds();
  return out;
}

}  // namespace rkhs::search
