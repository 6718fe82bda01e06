// python/bindings/python_env.hpp — the environment a trainer's train(env) runs on: the C++
// environment behind an rkhs.Env, or an rl::Environment that calls back into any Python object
// with Gymnasium's API (reset(seed=None, options=None) -> (obs, info), step(action) -> (obs,
// reward, terminated, truncated, info), a Discrete action_space, a 1-D Box observation_space).
//
// The adapter takes the GIL for each reset / step / copy and holds it for nothing else, so the
// trainer runs with the GIL released. Reset(seed) calls reset(seed=seed) and Reset() calls
// reset() (the object's own generator goes on, as Gymnasium's does), so the trainers' seeding rule
// reaches the Python environment unchanged. Clone() is copy.deepcopy of the object (the trainers
// train and evaluate on copies). spec.max_episode_steps and spec.reward_threshold are read from
// the object's `spec` when it has them (gymnasium.make's EnvSpec); truncation stays the object's
// own job (its TimeLimit), as in Gymnasium.
//
// A Python exception raised by reset / step / deepcopy (or a malformed return value, raised as
// TypeError / ValueError) is kept, the trainer is unwound by a C++ exception, and RethrowIfFailed
// re-raises the original exception after training; later calls into Python are refused.
#pragma once

#include <pybind11/pybind11.h>

#include <functional>
#include <memory>
#include <string>

#include "rkhs/rl/environment.hpp"

namespace rkhs::python {
namespace py = pybind11;

struct PythonFailure;  // the first Python exception of an adapter and its copies

class TrainingEnvironment {
 public:
  /// `env` is an rkhs.Env or a Gymnasium-style object; anything else raises TypeError naming
  /// what is missing, prefixed by `caller` ("RkhsPpo.train: env ..."). Needs the GIL.
  TrainingEnvironment(const py::object& env, const std::string& caller);
  ~TrainingEnvironment();
  TrainingEnvironment(const TrainingEnvironment&) = delete;
  TrainingEnvironment& operator=(const TrainingEnvironment&) = delete;

  const rl::Environment& env() const { return *env_; }
  /// True for a Python object (not an rkhs.Env).
  bool calls_python() const { return owned_ != nullptr; }
  /// With the GIL held, after the trainer returned or threw: re-raises the Python exception a
  /// call into the environment raised, if any. A KeyboardInterrupt gets partial() as its
  /// `result` attribute (the records of the iterations completed before it).
  void RethrowIfFailed(const std::function<py::object()>& partial) const;

 private:
  std::shared_ptr<PythonFailure> failure_;
  std::unique_ptr<rl::Environment> owned_;
  const rl::Environment* env_ = nullptr;
};

/// Raises `error` (an exception fetched from Python) again with `result` as its attribute
/// `result` (an exception type without a __dict__ is raised without it). Needs the GIL.
[[noreturn]] void RaiseWithResult(py::error_already_set error, const py::object& result);

}  // namespace rkhs::python
