// RKHS-PPO and PPO-clip from Python (rkhs.RkhsPpo, rkhs.PpoClip, their policies): options from
// the one schema, a Python callback per iteration (the GIL released while C++ trains, taken only
// for the callback and for a Python environment's reset / step), the per-iteration records as a
// dict of NumPy arrays (metrics.csv's columns).
#include <omp.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <exception>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include "options.hpp"
#include "python_env.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/experiments/irl_continuous_experiment.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::python {

py::object MakeEnvObject(const std::string& name, const envs::EnvOptions& options);  // envs.cpp

namespace {

using PpoOptions = policy::RkhsPpo::Options;

template <typename Record>
py::object RecordValue(const base::Column<Record>& c, const Record& s) {
  const double v = c.value(s);
  if (c.integer) return py::int_(static_cast<std::int64_t>(v));
  return py::float_(v);
}

// What a trainer's records add to metrics.csv's columns in Python: RKHS-PPO's action counts.
void AddExtras(py::dict& d, const policy::IterationSummary& s) {
  d["action_counts"] = s.action_counts;
}
void AddExtras(py::dict&, const search::PpoClipIteration&) {}

const base::ColumnTable<policy::IterationSummary>& TableOf(const policy::IterationSummary&) {
  return policy::MetricsTable();
}
const base::ColumnTable<search::PpoClipIteration>& TableOf(const search::PpoClipIteration&) {
  return search::PpoClipMetricsTable();
}
// The irl-continuous kind's table; its reference-return columns are NaN (train() computes
// neither the expert's nor the random policy's return).
const base::ColumnTable<irl::IrlIteration>& TableOf(const irl::IrlIteration&) {
  static const auto table = experiments::IrlContinuousMetricsTable(
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN());
  return table;
}

// One iteration as a dict: metrics.csv's columns (and the trainer's extras).
template <typename Record>
py::dict RecordDict(const Record& s) {
  py::dict d;
  for (const auto& c : TableOf(s).columns()) d[c.name.c_str()] = RecordValue(c, s);
  AddExtras(d, s);
  return d;
}

// Every iteration as a dict of metrics.csv's columns (int64 or float64 arrays).
template <typename Record>
py::dict RecordsDict(const std::vector<Record>& rows) {
  py::dict d;
  const auto n = static_cast<py::ssize_t>(rows.size());
  for (const auto& c : TableOf(Record{}).columns()) {
    if (c.integer) {
      py::array_t<std::int64_t> a(n);
      for (py::ssize_t i = 0; i < n; ++i)
        a.mutable_at(i) = static_cast<std::int64_t>(c.value(rows[static_cast<std::size_t>(i)]));
      d[c.name.c_str()] = a;
    } else {
      py::array_t<double> a(n);
      for (py::ssize_t i = 0; i < n; ++i)
        a.mutable_at(i) = c.value(rows[static_cast<std::size_t>(i)]);
      d[c.name.c_str()] = a;
    }
  }
  return d;
}

// action_counts of every iteration: iterations x A (int64).
py::array_t<std::int64_t> ActionCounts(const std::vector<policy::IterationSummary>& rows) {
  const auto n = static_cast<py::ssize_t>(rows.size());
  py::ssize_t width = 0;
  for (const auto& r : rows)
    width = std::max(width, static_cast<py::ssize_t>(r.action_counts.size()));
  py::array_t<std::int64_t> counts({n, width});
  for (py::ssize_t i = 0; i < n; ++i)
    for (py::ssize_t j = 0; j < width; ++j) {
      const auto& c = rows[static_cast<std::size_t>(i)].action_counts;
      counts.mutable_at(i, j) =
          j < static_cast<py::ssize_t>(c.size()) ? c[static_cast<std::size_t>(j)] : 0;
    }
  return counts;
}

template <typename T>
py::object Optional(const std::optional<T>& v) {
  return v ? py::cast(*v) : py::none();
}

// summary.json's training keys (rl::TrainingSummaryFields, the one list), then RKHS-PPO's
// bandwidths.
template <typename Summary>
py::dict SummaryDict(const Summary& s) {
  py::dict d;
  for (const auto& [key, value] : rl::TrainingSummaryFields(s, s.iterations.size()))
    d[py::str(key)] = std::visit(
        [](const auto& x) -> py::object {
          if constexpr (std::is_same_v<std::decay_t<decltype(x)>, std::monostate>) {
            return py::none();
          } else {
            return py::cast(x);
          }
        },
        value);
  if constexpr (std::is_same_v<Summary, policy::Summary>) d["bandwidths"] = s.bandwidths;
  return d;
}

// The Python callback: called with the iteration's record under the GIL; a true return value
// stops training; an exception stops it and is re-raised by train().
template <typename Record>
class PyCallback final : public rl::Callback<Record> {
 public:
  explicit PyCallback(py::object fn) : fn_(std::move(fn)) {}
  ~PyCallback() override {
    py::gil_scoped_acquire gil;
    fn_ = py::object();
    error_.reset();
  }
  rl::CallbackAction OnIteration(const Record& s) override {
    py::gil_scoped_acquire gil;
    try {
      const py::object r = fn_(RecordDict(s));
      if (!r.is_none() && py::cast<bool>(py::bool_(r))) return rl::CallbackAction::kStop;
    } catch (py::error_already_set& e) {
      error_.emplace(std::move(e));
      return rl::CallbackAction::kStop;
    }
    return rl::CallbackAction::kContinue;
  }
  std::string StopReason() const override {
    return error_ ? "the Python callback raised an exception" : "stopped by the Python callback";
  }
  void RethrowIfFailed() {
    if (error_) {
      py::error_already_set e = std::move(*error_);
      error_.reset();
      throw e;
    }
  }

 private:
  py::object fn_;
  std::optional<py::error_already_set> error_;
};

// predict(obs, deterministic, seed) of Stable-Baselines3's policies: one observation (1-D) gives
// an int action, a batch (2-D, one observation per row) an int64 array. Sampled actions draw
// from mt19937_64(seed) (seed None: a fresh seed from the OS, EntropySeed), one uniform each by
// inversion (base::SampleIndex, as the rollouts draw).
py::object Predict(const rl::StochasticPolicy& pi, Eigen::Index obs_dim, const py::object& obs,
                   bool deterministic, const std::optional<std::uint64_t>& seed) {
  const auto x = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obs);
  if (!x) throw base::Error("predict: obs is not an array of numbers");
  if (x.ndim() != 1 && x.ndim() != 2)
    throw base::Error("predict: obs has " + std::to_string(x.ndim()) +
                      " dimensions (one observation or a 2-D batch)");
  const Eigen::Index n = x.ndim() == 1 ? 1 : x.shape(0);
  const Eigen::Index d = x.ndim() == 1 ? x.shape(0) : x.shape(1);
  if (d != obs_dim)
    throw base::Error("predict: observations of size " + std::to_string(d) + ", the policy's " +
                      std::to_string(obs_dim));
  std::mt19937_64 rng(seed ? *seed : EntropySeed());
  py::array_t<std::int64_t> actions(n);
  {
    const double* data = x.data();
    auto out = actions.mutable_unchecked<1>();
    ReleasedGil release;
    Eigen::VectorXd probs(pi.num_actions());
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Map<const Eigen::VectorXd> s(data + i * d, d);
      if (deterministic) {
        out(i) = pi.GreedyAction(s);
      } else {
        pi.ProbabilitiesAt(s, probs);
        out(i) = base::SampleIndex(probs, rng);
      }
    }
  }
  if (x.ndim() == 1) return py::int_(actions.at(0));
  return actions;
}

constexpr const char* kPredictDoc =
    "Actions for observations, as Stable-Baselines3's predict: one observation (1-D) gives an "
    "int, a batch (2-D, one per row) an int64 array. deterministic=True takes argmax_a f(s, a) "
    "(the lowest index on ties); otherwise actions are sampled from pi(. | s) with a generator "
    "seeded by `seed` (None: a fresh random seed). Returns the action(s) only (no recurrent "
    "state).";

// The bytes of a policy file, as Python bytes, and back (save / load / pickle share them).
template <typename P>
py::bytes PolicyBytes(const P& p) {
  return py::bytes(rl::EncodePolicyFile(p.ToPolicyFile()));
}
template <typename P>
P PolicyFromBytes(const py::bytes& b) {
  const std::string bytes = b;
  return P::FromPolicyFile(rl::DecodePolicyFile(bytes, "<bytes>"));
}

// What train() returns: the summary (records included) of RkhsPpo (TrainResult) or PpoClip
// (PpoClipResult).
template <typename Summary>
struct TrainResultOf {
  Summary summary;
};
using TrainResult = TrainResultOf<policy::Summary>;
using PpoClipResult = TrainResultOf<search::PpoClip::Summary>;

// Python's SIGINT handler only sets a flag while C++ trains with the GIL released: this
// callback checks it after every iteration (PyErr_CheckSignals) and stops training, so Ctrl-C
// ends train() at the end of the current iteration instead of when training finishes.
template <typename Record>
class SignalCheck final : public rl::Callback<Record> {
 public:
  ~SignalCheck() override {
    py::gil_scoped_acquire gil;
    error_.reset();
  }
  rl::CallbackAction OnIteration(const Record&) override {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) {
      error_.emplace();  // fetches the raised KeyboardInterrupt (or the handler's exception)
      return rl::CallbackAction::kStop;
    }
    return rl::CallbackAction::kContinue;
  }
  std::string StopReason() const override { return "interrupted by a signal (Ctrl-C)"; }
  /// Re-raises the signal's exception with the partial result as its `result` attribute.
  void RethrowIfInterrupted(const py::object& partial) {
    if (!error_) return;
    py::error_already_set e = std::move(*error_);
    error_.reset();
    RaiseWithResult(std::move(e), partial);
  }

 private:
  std::optional<py::error_already_set> error_;
};

// Keeps every iteration's record, for the partial result of a train() that a Python
// environment's exception (Ctrl-C inside its step) ended before the trainer returned.
template <typename Record>
class Recorder final : public rl::Callback<Record> {
 public:
  rl::CallbackAction OnIteration(const Record& r) override {
    rows.push_back(r);
    return rl::CallbackAction::kContinue;
  }
  std::vector<Record> rows;
};

// train(env, callback) of both trainers: `env` an rkhs.Env or a Gymnasium-style object, the
// Python callback, the Ctrl-C check and the recorder attached by add(callback), train(environment)
// run with the GIL released, then keep() (the trainer's policy, also after an exception), and
// whatever Python raised re-raised: the callback's exception, the environment's (a
// KeyboardInterrupt with the partial result as .result), Ctrl-C between iterations (the same).
template <typename Summary, typename Record, typename Add, typename Train, typename Keep>
TrainResultOf<Summary> TrainFromPython(const py::object& env, const py::object& callback,
                                       const std::string& caller, Add&& add, Train&& train,
                                       Keep&& keep) {
  const TrainingEnvironment environment(env, caller);
  std::optional<PyCallback<Record>> cb;
  if (!callback.is_none()) {
    if (!PyCallable_Check(callback.ptr())) throw base::Error("callback: not callable");
    cb.emplace(callback);
    add(&*cb);
  }
  SignalCheck<Record> signals;
  Recorder<Record> recorder;
  add(&signals);
  add(&recorder);
  TrainResultOf<Summary> result;
  std::exception_ptr failure;
  {
    ReleasedGil release;
    try {
      result.summary = train(environment);
    } catch (...) {
      failure = std::current_exception();
    }
  }
  keep();
  if (cb) cb->RethrowIfFailed();
  environment.RethrowIfFailed([&] {
    TrainResultOf<Summary> partial;
    partial.summary.iterations = recorder.rows;
    partial.summary.status = rl::TrainingStatus::kStopped;
    partial.summary.message = "interrupted by a signal (Ctrl-C) in a call into the environment";
    if (!recorder.rows.empty()) partial.summary.env_steps = recorder.rows.back().env_steps;
    return py::cast(std::move(partial));
  });
  if (failure) std::rethrow_exception(failure);
  signals.RethrowIfInterrupted(py::cast(result));
  return result;
}

// The summary's keys as TrainResult / PpoClipResult show them.
template <typename Summary, typename Class>
void BindResultProperties(Class& c) {
  using R = TrainResultOf<Summary>;
  c.def_property_readonly(
       "records", [](const R& r) { return RecordsDict(r.summary.iterations); },
       "The per-iteration records as a dict of 1-D NumPy arrays keyed by metrics.csv's "
       "columns (pandas.DataFrame(result.records) is the metrics table).")
      .def_property_readonly("summary", [](const R& r) { return SummaryDict(r.summary); })
      .def_property_readonly(
          "status", [](const R& r) { return std::string(base::EnumName(r.summary.status)); })
      .def("__repr__", [](const R& r) { return r.summary.BriefReport(); });
}

constexpr const char* kTrainEnvDoc =
    "`env` is an rkhs.Env or any object with Gymnasium's API: reset(seed=None, options=None) -> "
    "(obs, info), step(action) -> (obs, reward, terminated, truncated, info), a Discrete "
    "action_space (.n) and a 1-D Box observation_space (.shape, .low, .high); its spec's "
    "max_episode_steps and reward_threshold are used when present. Training and evaluation run "
    "on copy.deepcopy(env) copies; reset(seed=s) receives the trainer's seeds, reset() draws the "
    "next episode from the environment's own generator. An exception raised by its reset or "
    "step is re-raised by train() unchanged; anything that is not such an environment raises "
    "TypeError naming what is missing. ";

constexpr const char* kInterruptDoc =
    " Ctrl-C (SIGINT) stops training at the end of the current iteration and raises "
    "KeyboardInterrupt whose .result is the partial result (status 'stopped', the completed "
    "iterations' records); .policy is the policy reached. With a Python environment Ctrl-C may "
    "arrive inside its step: the KeyboardInterrupt then carries the same .result.";

struct PyPpo {
  explicit PyPpo(PpoOptions o) : options(std::move(o)) {}
  PpoOptions options;
  std::optional<policy::SoftmaxPolicy> policy;
};

using IrlOptions = experiments::IrlContinuousOptions;
struct PyContinuousIrl {
  explicit PyContinuousIrl(IrlOptions o) : options(std::move(o)) {}
  IrlOptions options;
  std::optional<policy::SoftmaxPolicy> policy;
  std::vector<irl::IrlIteration> records;
};

using PpoClipOptions = search::PpoClip::Options;
struct PyPpoClip {
  explicit PyPpoClip(PpoClipOptions o) : options(std::move(o)) {}
  PpoClipOptions options;
  std::optional<search::MlpPolicy> policy;
};

// A trainer's class: Py(options=None, **options) over `schema`, .options, and .policy (the policy
// of the last train(); Py(o) sets its member options, train() its policy). Returns the class.
template <typename Py, typename O>
py::class_<Py> TrainerClass(py::module_& m, const char* name, const std::string& doc,
                            const base::OptionSchema<O>& schema, const char* policy_doc) {
  py::class_<Py> c(m, name, KeepDoc(doc + "Options:\n" + FieldsDoc(schema.Fields())));
  c.def(InitFromOptions(schema, [](const O& o) { return Py{o}; }), py::arg("options") = py::none())
      .def_property_readonly("options",
                             [&schema](const Py& p) { return OptionsDict(schema, p.options); })
      .def_property_readonly(
          "policy",
          [name = std::string(name)](const Py& p) {
            if (!p.policy) throw base::Error(name + ".policy: call train first");
            return *p.policy;
          },
          policy_doc);
  return c;
}

}  // namespace

void BindPolicy(py::module_& m) {
  py::class_<policy::SoftmaxPolicy>(
      m, "SoftmaxPolicy",
      "pi(a | s) ∝ exp(f(s, a)), f a sum of kernel expansions (rkhs::policy::SoftmaxPolicy).")
      .def_property_readonly("num_actions", &policy::SoftmaxPolicy::num_actions)
      .def_property_readonly("state_dim", &policy::SoftmaxPolicy::state_dim)
      .def(
          "logits",
          [](const policy::SoftmaxPolicy& p, const Eigen::Ref<const Eigen::MatrixXd>& states) {
            ReleasedGil release;
            return p.Logits(states);
          },
          py::arg("states"), "f(s_i, a): n x A at raw states.")
      .def(
          "probabilities",
          [](const policy::SoftmaxPolicy& p, const Eigen::Ref<const Eigen::MatrixXd>& states) {
            ReleasedGil release;
            return p.Probabilities(states);
          },
          py::arg("states"), "pi(a | s_i): n x A, rows sum to 1.")
      .def_property_readonly("rkhs_norm", &policy::SoftmaxPolicy::RkhsNorm, "||f||_H")
      .def_property_readonly("rkhs_norm_exact", &policy::SoftmaxPolicy::rkhs_norm_exact)
      .def_property_readonly("num_centers", &policy::SoftmaxPolicy::num_centers)
      .def_property_readonly("num_steps", &policy::SoftmaxPolicy::num_steps)
      .def_property_readonly("representation",
                             [](const policy::SoftmaxPolicy& p) {
                               return std::string(base::EnumName(p.options().representation));
                             })
      .def(
          "predict",
          [](const policy::SoftmaxPolicy& p, const py::object& obs, bool deterministic,
             const std::optional<std::uint64_t>& seed) {
            return Predict(p, p.state_dim(), obs, deterministic, seed);
          },
          py::arg("obs"), py::arg("deterministic") = false, py::arg("seed") = py::none(),
          kPredictDoc)
      .def(
          "save",
          [](const policy::SoftmaxPolicy& p, const std::string& path) {
            ReleasedGil release;
            p.Save(path);
          },
          py::arg("path"),
          "Writes the policy file (docs/cli.md \"Policy files\"; kind rkhs-softmax) "
          "atomically; `rkhs eval --policy PATH --env NAME` evaluates it.")
      .def_static(
          "load",
          [](const std::string& path) {
            ReleasedGil release;
            return policy::SoftmaxPolicy::Load(path);
          },
          py::arg("path"),
          "The policy of a policy file of kind rkhs-softmax (a ppo run's policy.bin): "
          "bit-identical logits to the saved one. Raises rkhs.Error for a bad file.")
      .def("to_bytes", &PolicyBytes<policy::SoftmaxPolicy>,
           "The policy file's bytes (what save writes).")
      .def_static("from_bytes", &PolicyFromBytes<policy::SoftmaxPolicy>, py::arg("data"))
      .def(
          py::pickle(&PolicyBytes<policy::SoftmaxPolicy>, &PolicyFromBytes<policy::SoftmaxPolicy>));

  py::class_<search::MlpPolicy>(m, "MlpPolicy",
                                "PPO-clip's policy: pi(a | s) = softmax of a tanh MLP's outputs "
                                "(rkhs::search::MlpPolicy; a ppo-clip run's policy.bin).")
      .def_property_readonly("num_actions", &search::MlpPolicy::num_actions)
      .def_property_readonly("obs_dim",
                             [](const search::MlpPolicy& p) { return p.net().input_dim(); })
      .def_property_readonly("sizes", [](const search::MlpPolicy& p) { return p.net().sizes(); })
      .def_property_readonly("params", [](const search::MlpPolicy& p) { return p.net().params(); })
      .def(
          "logits",
          [](const search::MlpPolicy& p, const Eigen::Ref<const Eigen::MatrixXd>& states) {
            if (states.cols() != p.net().input_dim())
              throw base::Error("logits: states of dimension " + std::to_string(states.cols()) +
                                ", the policy's " + std::to_string(p.net().input_dim()));
            ReleasedGil release;
            return Eigen::MatrixXd(p.net().Evaluate(states.transpose()).transpose());
          },
          py::arg("states"), "The network's outputs at raw states: n x A.")
      .def(
          "predict",
          [](const search::MlpPolicy& p, const py::object& obs, bool deterministic,
             const std::optional<std::uint64_t>& seed) {
            return Predict(p, p.net().input_dim(), obs, deterministic, seed);
          },
          py::arg("obs"), py::arg("deterministic") = false, py::arg("seed") = py::none(),
          kPredictDoc)
      .def(
          "save",
          [](const search::MlpPolicy& p, const std::string& path) {
            ReleasedGil release;
            p.Save(path);
          },
          py::arg("path"), "Writes the policy file (kind ppo-clip-mlp) atomically.")
      .def_static(
          "load",
          [](const std::string& path) {
            ReleasedGil release;
            return search::MlpPolicy::Load(path);
          },
          py::arg("path"), "The policy of a policy file of kind ppo-clip-mlp.")
      .def("to_bytes", &PolicyBytes<search::MlpPolicy>)
      .def_static("from_bytes", &PolicyFromBytes<search::MlpPolicy>, py::arg("data"))
      .def(py::pickle(&PolicyBytes<search::MlpPolicy>, &PolicyFromBytes<search::MlpPolicy>));

  m.def(
      "load_policy",
      [](const std::string& path) -> py::object {
        const rl::PolicyFile file = rl::LoadPolicyFile(path);
        try {
          if (file.kind == "ppo-clip-mlp") return py::cast(search::MlpPolicy::FromPolicyFile(file));
          return py::cast(policy::SoftmaxPolicy::FromPolicyFile(file));
        } catch (const base::Error& e) {
          throw base::Error(rl::NamingPolicyFile(path, e.what()));
        }
      },
      py::arg("path"),
      "The policy of any policy file: a SoftmaxPolicy (kind rkhs-softmax) or an MlpPolicy "
      "(kind ppo-clip-mlp).");

  py::class_<TrainResult> train_result(m, "TrainResult", "What RkhsPpo.train did.");
  BindResultProperties<policy::Summary>(train_result);
  train_result.def_property_readonly(
      "action_counts", [](const TrainResult& r) { return ActionCounts(r.summary.iterations); },
      "Actions taken per iteration: iterations x A (a bandit's arm pulls).");
  py::class_<PpoClipResult> ppo_clip_result(m, "PpoClipResult", "What PpoClip.train did.");
  BindResultProperties<search::PpoClip::Summary>(ppo_clip_result);

  TrainerClass<PyPpo>(
      m, "RkhsPpo",
      "KL-regularized policy iteration in an RKHS (rkhs::policy::RkhsPpo): pi_{k+1} ∝ pi_k "
      "exp(Delta_k Q_hat_k).\n\nRkhsPpo(options=None, **options): options are the keys of a ppo "
      "config ({'schedule': {'power': 0.5}} or {'schedule.power': 0.5}, or the keyword "
      "schedule__power=0.5). ",
      PpoOptions::Schema(), "The policy after the last train().")
      .def_static(
          "from_config",
          [](const std::string& path, const std::vector<std::string>& overrides) {
            toml::table config = experiments::LoadConfig(path);
            // The same override rule as `rkhs run --set`: key=value with a TOML value.
            if (!overrides.empty()) {
              const auto runs =
                  experiments::ExpandRuns(config, experiments::PpoExperimentDriver(), overrides);
              if (runs.size() != 1)
                throw base::Error("from_config: the config sweeps " + std::to_string(runs.size()) +
                                  " runs; override the swept keys to pick one");
              config = runs.front().config;
            } else if (config.contains("sweep")) {
              throw base::Error(
                  "from_config: '" + path +
                  "' has a [sweep] table; pass overrides for its keys to pick one run");
            }
            const experiments::PpoRunConfig run = experiments::ResolvePpoConfig(config);
            return py::make_tuple(PyPpo{run.options}, MakeEnvObject(run.env_name, run.env));
          },
          py::arg("path"), py::arg("overrides") = std::vector<std::string>{},
          "(RkhsPpo, Env) of a ppo config file, as `rkhs run` builds them (overrides: "
          "'key=value' strings as `--set`).")
      .def(
          "train",
          [](PyPpo& p, const py::object& env, const py::object& callback,
             const std::optional<policy::SoftmaxPolicy>& initial_policy) {
            policy::RkhsPpo trainer(p.options);
            return TrainFromPython<policy::Summary, policy::IterationSummary>(
                env, callback, "RkhsPpo.train",
                [&](policy::IterationCallback* c) { trainer.AddCallback(c); },
                [&](const TrainingEnvironment& e) {
                  return trainer.Train(e.env(), initial_policy ? &*initial_policy : nullptr);
                },
                [&] { p.policy = trainer.policy(); });
          },
          py::arg("env"), py::arg("callback") = py::none(), py::arg("initial_policy") = py::none(),
          KeepDoc(std::string("Trains from the uniform policy (or from `initial_policy`, a "
                              "SoftmaxPolicy of the same representation, e.g. "
                              "SoftmaxPolicy.load(path): a warm start whose terms are kept; a "
                              "landmark-span policy becomes the learner's dictionary and "
                              "coefficients, its kernel and standardizer kept, the replay empty, "
                              "the schedules restarting at k = 1; or from the options' "
                              "policy.initial file) on copies of `env`. ") +
                  kTrainEnvDoc +
                  "`callback(record)` is called after every iteration with that iteration's "
                  "record (a dict of metrics.csv's columns); returning True stops training. The "
                  "GIL is released while C++ runs. Returns a TrainResult (records, summary); the "
                  "trained policy is .policy." +
                  kInterruptDoc))
      .def_static(
          "evaluate",
          [](const policy::SoftmaxPolicy& pi, const py::object& env, int episodes,
             std::uint64_t seed, bool greedy) {
            const TrainingEnvironment e(env, "RkhsPpo.evaluate");
            double mean = 0.0;
            std::exception_ptr failure;
            {
              ReleasedGil release;
              try {
                mean = policy::RkhsPpo::Evaluate(pi, e.env(), episodes, seed, greedy);
              } catch (...) {
                failure = std::current_exception();
              }
            }
            e.RethrowIfFailed([] { return py::none(); });
            if (failure) std::rethrow_exception(failure);
            return mean;
          },
          py::arg("policy"), py::arg("env"), py::arg("episodes") = 10, py::arg("seed") = 0,
          py::arg("greedy") = false, "Mean return of `policy` over `episodes` seeded episodes.");

  TrainerClass<PyContinuousIrl>(
      m, "ContinuousIrl",
      "Inverse RL in continuous state spaces (rkhs::irl::ContinuousIrl): a kernel discriminator "
      "between the demonstrations and fresh agent samples updates a learned reward, on which "
      "RKHS-PPO trains.\n\nContinuousIrl(options=None, **options): the keys of an "
      "irl-continuous config (RKHS-PPO's, irl.*, reward_kernel.*; demos.* name the config's file "
      "and are not read by train, which takes the demonstrations). ",
      IrlOptions::Schema(), "The policy after the last train().")
      .def(
          "train",
          [](PyContinuousIrl& p, const py::object& env, const base::Transitions& demos,
             const py::object& callback) {
            policy::RkhsPpo trainer(p.options.ppo);
            irl::ContinuousIrl irl(p.options.irl, demos, p.options.reward_kernel,
                                   p.options.ppo.krr.gamma, p.options.ppo.seed);
            irl.Attach(trainer);
            return TrainFromPython<policy::Summary, policy::IterationSummary>(
                env, callback, "ContinuousIrl.train",
                [&](policy::IterationCallback* c) { trainer.AddCallback(c); },
                [&](const TrainingEnvironment& e) { return trainer.Train(e.env()); },
                [&] {
                  p.policy = trainer.policy();
                  p.records = irl.iterations();
                });
          },
          py::arg("env"), py::arg("demos"), py::arg("callback") = py::none(),
          KeepDoc(std::string("Runs the IRL loop from the uniform policy on copies of `env` with "
                              "`demos` (an rkhs.Transitions of the expert's transitions, raw "
                              "states). ") +
                  kTrainEnvDoc +
                  "`callback(record)` sees every RKHS-PPO iteration. Returns RKHS-PPO's "
                  "TrainResult (its returns are the environment's); the IRL iterations' records "
                  "are .records afterwards, the policy .policy." +
                  kInterruptDoc))
      .def_property_readonly(
          "records", [](const PyContinuousIrl& p) { return RecordsDict(p.records); },
          "The IRL iterations of the last train(): a dict of 1-D arrays keyed by the "
          "irl-continuous kind's metrics.csv columns (expert_return and random_return NaN).");

  TrainerClass<PyPpoClip>(
      m, "PpoClip",
      "PPO-clip with GAE and CleanRL's defaults (rkhs::search::PpoClip), the deep-RL "
      "baseline.\n\nPpoClip(options=None, **options): options are the keys of a ppo-clip "
      "config's [ppo_clip] table (PpoClip(total_timesteps=20000, seed=1)). ",
      PpoClipOptions::Schema(), "The actor after the last train() (an MlpPolicy).")
      .def(
          "train",
          [](PyPpoClip& p, const py::object& env, const py::object& callback,
             const std::optional<search::MlpPolicy>& initial_policy) {
            search::PpoClip trainer(p.options);
            return TrainFromPython<search::PpoClip::Summary, search::PpoClipIteration>(
                env, callback, "PpoClip.train",
                [&](rl::Callback<search::PpoClipIteration>* c) { trainer.AddCallback(c); },
                [&](const TrainingEnvironment& e) {
                  // A Python environment's copies take the GIL in turn: stepped one at a time.
                  std::optional<base::ThreadsOverride> one;
                  if (e.calls_python()) one.emplace(1);
                  return trainer.Train(e.env(), initial_policy ? &*initial_policy : nullptr);
                },
                [&] {
                  if (trainer.actor().num_params() > 0) p.policy.emplace(trainer.actor());
                });
          },
          py::arg("env"), py::arg("callback") = py::none(), py::arg("initial_policy") = py::none(),
          KeepDoc(std::string("Trains fresh networks (or, from `initial_policy`, an MlpPolicy "
                              "such as MlpPolicy.load(path) of the options' hidden_width and "
                              "hidden_layers, the actor starting as that network and the critic, "
                              "Adam and the learning-rate schedule fresh; or from the options' "
                              "initial file) on num_envs copies of `env` (stepped in "
                              "parallel for an rkhs.Env, one at a time for a Python "
                              "environment). ") +
                  kTrainEnvDoc +
                  "`callback(record)` is called after every iteration with its record (a dict "
                  "of metrics.csv's columns); returning True stops training. Returns a "
                  "PpoClipResult (records, summary); the trained actor is .policy (an "
                  "MlpPolicy)." +
                  kInterruptDoc));
}

}  // namespace rkhs::python
