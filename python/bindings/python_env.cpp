// The environment of train(env): an rkhs.Env's own C++ environment, or PythonEnvironment, an
// rl::Environment over a Gymnasium-style Python object (python_env.hpp).
#include "python_env.hpp"

#include <pybind11/numpy.h>

#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <utility>

#include "rkhs/base/error.hpp"

namespace rkhs::python {

const rl::Environment& EnvironmentOf(const py::object& env);  // envs.cpp
bool IsRkhsEnv(const py::handle& env);                        // envs.cpp

// Touched only with the GIL held.
struct PythonFailure {
  std::optional<py::error_already_set> error;
};

namespace {

// Unwinds the trainer after a Python call failed (the exception itself is in PythonFailure). Not
// an rkhs::Error, so that no trainer mistakes it for bad input and goes on.
struct PythonCallFailed : std::runtime_error {
  PythonCallFailed() : std::runtime_error("a call into the Python environment raised") {}
};

std::string TypeName(const py::handle& h) {
  return py::str(py::type::handle_of(h).attr("__name__"));
}

// The attribute `name` of `obj`, or None.
py::object AttributeOrNone(const py::handle& obj, const char* name) {
  return py::hasattr(obj, name) ? py::object(obj.attr(name)) : py::object(py::none());
}

// The spec of a Gymnasium-style object; TypeError naming what is missing.
rl::EnvSpec PythonSpec(const py::object& env, const std::string& caller) {
  const std::string what = caller + ": env (" + TypeName(env) + ")";
  for (const char* method : {"reset", "step"})
    if (!py::hasattr(env, method) || !PyCallable_Check(env.attr(method).ptr()))
      throw py::type_error(
          what + " has no " + method +
          "() method: expected an rkhs.Env or an object with Gymnasium's API (reset(seed=None, "
          "options=None) -> (obs, info), step(action) -> (obs, reward, terminated, truncated, "
          "info), action_space, observation_space)");
  const py::object actions = AttributeOrNone(env, "action_space");
  if (actions.is_none())
    throw py::type_error(what + " has no action_space (a Discrete space with .n is needed)");
  const py::object n = AttributeOrNone(actions, "n");
  if (n.is_none() || !PyIndex_Check(n.ptr()) || PyBool_Check(n.ptr()))
    throw py::type_error(what + ".action_space (" + TypeName(actions) +
                         ") has no integer n: only Discrete action spaces are supported "
                         "(continuous actions are not)");
  const py::object start = AttributeOrNone(actions, "start");
  if (!start.is_none() && py::int_(start).cast<long long>() != 0)
    throw py::type_error(what + ".action_space starts at " + std::string(py::str(start)) +
                         ": only Discrete(n) with actions 0, ..., n - 1 is supported");
  const long long num_actions = py::int_(n).cast<long long>();
  if (num_actions < 1 || num_actions > std::numeric_limits<int>::max())
    throw py::type_error(what + ".action_space.n = " + std::to_string(num_actions) +
                         ": must be in [1, 2^31)");

  const py::object observations = AttributeOrNone(env, "observation_space");
  if (observations.is_none())
    throw py::type_error(what + " has no observation_space (a 1-D Box is needed)");
  const py::object shape = AttributeOrNone(observations, "shape");
  if (shape.is_none() || !py::isinstance<py::tuple>(shape) || py::len(shape) != 1)
    throw py::type_error(what + ".observation_space (" + TypeName(observations) + ") has shape " +
                         std::string(py::str(shape)) +
                         ": only 1-D Box observation spaces are supported");
  const long long obs_dim = py::int_(py::tuple(shape)[0]).cast<long long>();
  if (obs_dim < 1 || obs_dim > std::numeric_limits<int>::max())
    throw py::type_error(what + ".observation_space.shape = (" + std::to_string(obs_dim) +
                         ",): must have at least one entry");

  rl::EnvSpec spec;
  const py::object gym_spec = AttributeOrNone(env, "spec");
  const py::object id =
      gym_spec.is_none() ? py::object(py::none()) : AttributeOrNone(gym_spec, "id");
  spec.name = id.is_none() ? TypeName(env) : std::string(py::str(id));
  spec.backend = "python";
  spec.obs_dim = static_cast<int>(obs_dim);
  spec.num_actions = static_cast<int>(num_actions);
  const double inf = std::numeric_limits<double>::infinity();
  spec.obs_low = Eigen::VectorXd::Constant(spec.obs_dim, -inf);
  spec.obs_high = Eigen::VectorXd::Constant(spec.obs_dim, inf);
  for (auto [name, bound] : {std::pair{"low", &spec.obs_low}, std::pair{"high", &spec.obs_high}}) {
    const py::object b = AttributeOrNone(observations, name);
    if (b.is_none()) continue;
    const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(b);
    if (!a || a.ndim() != 1 || a.shape(0) != spec.obs_dim)
      throw py::type_error(what + ".observation_space." + name + " is not " +
                           std::to_string(spec.obs_dim) + " numbers");
    for (int i = 0; i < spec.obs_dim; ++i) (*bound)[i] = a.at(i);
  }
  if (!gym_spec.is_none()) {
    const py::object steps = AttributeOrNone(gym_spec, "max_episode_steps");
    if (!steps.is_none() && PyIndex_Check(steps.ptr()))
      spec.max_episode_steps = static_cast<int>(py::int_(steps).cast<long long>());
    const py::object threshold = AttributeOrNone(gym_spec, "reward_threshold");
    if (!threshold.is_none()) spec.reward_threshold = py::float_(threshold).cast<double>();
  }
  return spec;
}

class PythonEnvironment final : public rl::Environment {
 public:
  PythonEnvironment(py::object env, rl::EnvSpec spec, std::shared_ptr<PythonFailure> failure)
      : env_(std::move(env)), spec_(std::move(spec)), failure_(std::move(failure)) {
    obs_.setZero(spec_.obs_dim);
  }
  ~PythonEnvironment() override {
    py::gil_scoped_acquire gil;
    env_ = py::object();
    failure_.reset();
  }

  const rl::EnvSpec& spec() const override { return spec_; }

  Eigen::VectorXd Reset(std::uint64_t seed) override {
    return ResetWith([&] { return env_.attr("reset")(py::arg("seed") = seed); });
  }
  Eigen::VectorXd Reset() override {
    return ResetWith([&] { return env_.attr("reset")(); });
  }

  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override {
    rl::CheckAction(action, spec_.num_actions);
    if (!started_) throw base::Error(spec_.name + ": step before the first reset");
    if (ended_) throw base::Error(spec_.name + ": step after the episode ended, without reset");
    rl::StepOutcome out;
    Call([&] {
      const py::object r = env_.attr("step")(action);
      if (!py::isinstance<py::tuple>(r) || py::len(r) != 5)
        throw py::type_error(spec_.name + ": step returned " + Describe(r) +
                             ", expected (obs, reward, terminated, truncated, info)");
      const py::tuple t(r);
      ReadObservation(t[0], "step");
      out.reward = py::float_(t[1]).cast<double>();
      out.terminated = py::bool_(t[2]).cast<bool>();
      out.truncated = py::bool_(t[3]).cast<bool>();
    });
    ended_ = out.terminated || out.truncated;
    obs = obs_;
    return out;
  }

  Eigen::VectorXd state() const override { throw NoState("state()"); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>&) override { throw NoState("SetState"); }
  Eigen::VectorXd Observation() const override { return obs_; }

  std::unique_ptr<rl::Environment> Clone() const override {
    std::unique_ptr<PythonEnvironment> copy;
    Call([&] {
      py::object deep = py::module_::import("copy").attr("deepcopy")(env_);
      copy = std::make_unique<PythonEnvironment>(std::move(deep), spec_, failure_);
    });
    copy->obs_ = obs_;
    copy->started_ = started_;
    copy->ended_ = ended_;
    return copy;
  }

 private:
  // Runs f with the GIL; a Python exception (or a TypeError / ValueError raised by the checks)
  // is kept in failure_ and unwinds the trainer. After one failure nothing calls Python again.
  template <typename F>
  void Call(F&& f) const {
    py::gil_scoped_acquire gil;
    if (failure_->error) throw PythonCallFailed();
    try {
      f();
      return;
    } catch (py::error_already_set& e) {
      failure_->error.emplace(std::move(e));
    } catch (const py::builtin_exception& e) {
      e.set_error();
      failure_->error.emplace();
    }
    throw PythonCallFailed();
  }

  template <typename F>
  Eigen::VectorXd ResetWith(F&& reset) {
    Call([&] {
      const py::object r = reset();
      if (!py::isinstance<py::tuple>(r) || py::len(r) != 2)
        throw py::type_error(spec_.name + ": reset returned " + Describe(r) +
                             ", expected (obs, info)");
      ReadObservation(py::tuple(r)[0], "reset");
    });
    started_ = true;
    ended_ = false;
    return obs_;
  }

  // obs_ = the observation (any numeric 1-D array-like of obs_dim entries), or ValueError.
  void ReadObservation(const py::handle& value, const char* method) {
    const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
    if (!a || a.ndim() != 1 || a.shape(0) != spec_.obs_dim)
      throw py::value_error(spec_.name + ": " + method + " returned an observation " +
                            Describe(value) + ", expected " + std::to_string(spec_.obs_dim) +
                            " numbers (the observation_space's shape)");
    for (int i = 0; i < spec_.obs_dim; ++i) obs_[i] = a.at(i);
  }

  static std::string Describe(const py::handle& value) {
    const py::object shape = AttributeOrNone(value, "shape");
    return "of type " + TypeName(value) +
           (shape.is_none() ? std::string() : " and shape " + std::string(py::str(shape)));
  }

  base::Error NoState(const char* what) const {
    return base::Error(spec_.name + ": " + what +
                       " is not available for a Python environment (it needs the physical "
                       "state; e.g. eval.q_check_states must be 0)");
  }

  py::object env_;
  rl::EnvSpec spec_;
  std::shared_ptr<PythonFailure> failure_;
  Eigen::VectorXd obs_;
  bool started_ = false;
  bool ended_ = false;
};

}  // namespace

TrainingEnvironment::TrainingEnvironment(const py::object& env, const std::string& caller) {
  if (IsRkhsEnv(env)) {
    env_ = &EnvironmentOf(env);
    return;
  }
  failure_ = std::make_shared<PythonFailure>();
  owned_ = std::make_unique<PythonEnvironment>(env, PythonSpec(env, caller), failure_);
  env_ = owned_.get();
}

TrainingEnvironment::~TrainingEnvironment() = default;

void TrainingEnvironment::RethrowIfFailed(const std::function<py::object()>& partial) const {
  if (!failure_ || !failure_->error) return;
  py::error_already_set e = std::move(*failure_->error);
  failure_->error.reset();
  if (e.matches(PyExc_KeyboardInterrupt)) RaiseWithResult(std::move(e), partial());
  throw e;
}

void RaiseWithResult(py::error_already_set error, const py::object& result) {
  try {
    py::setattr(error.value(), "result", result);
  } catch (py::error_already_set&) {
    // An exception type without a __dict__: raise it without the attribute.
  }
  throw error;
}

}  // namespace rkhs::python
