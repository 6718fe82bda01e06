// Environments with Gymnasium's API (rkhs.make, rkhs.Env, rkhs.VectorEnv) over the registry of
// rkhs::envs (the same environments, options and seeding as the `rkhs` program).
//
//   env = rkhs.make("cartpole", backend="box2d")
//   obs, info = env.reset(seed=0)
//   obs, reward, terminated, truncated, info = env.step(1)
//
// Observations are float32 arrays (as Gymnasium's) unless float32_observations=False, then
// float64. Stepping after a terminal or truncated step without reset raises rkhs.Error
// (Gymnasium only warns). VectorEnv steps many copies in C++ (OpenMP over the environments,
// the GIL released) with Gymnasium 1.x's default autoreset mode, "next-step": the step after an
// episode ended resets that environment and returns its first observation with reward 0 and
// both flags false (the action is ignored).
#include <omp.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "options.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/base/threads.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/envs/render.hpp"
#include "rkhs/envs/spec_json.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::python {
namespace {

// Every key (rkhs.make's keywords through KeyOfKeyword, or a possibly nested dict) through
// EnvOptions::Set, then the registry's check, which names the key of a bad one.
envs::EnvOptions EnvOptionsOf(const std::string& name, const std::optional<py::dict>& options,
                              const py::dict& kwargs) {
  std::vector<std::pair<std::string, py::object>> items;
  FlattenOptions(options.value_or(py::dict()), "", items);
  for (const auto& [k, v] : kwargs) {
    items.emplace_back(KeyOfKeyword(py::str(k)), py::reinterpret_borrow<py::object>(v));
  }
  envs::EnvOptions o;
  const std::vector<base::FieldInfo> fields = envs::EnvOptionFields();
  for (const auto& [key, value] : items) {
    CheckValueKind(key, value, fields);
    o.Set(key, ValueText(key, value));
  }
  std::string why;
  if (!o.IsValid(name, &why)) throw base::Error(why);
  return o;
}

// The resolved options {key: value}: backend, max_episode_steps and every parameter the backend
// reads.
py::dict EnvOptionsDict(const std::string& name, const envs::EnvOptions& o) {
  py::dict d = OptionsDict(envs::EnvOptions::Schema(), o);
  const envs::EnvironmentEntry& entry = envs::FindEnvironment(name);
  for (const auto& [key, text] : envs::ParameterValues(name, o))
    d[py::str(key)] = TypedValue(entry.parameters.Find(key)->kind, key, text);
  return d;
}

// The keys the options set, typed ({key: value}: backend unless analytic, max_episode_steps
// unless the default, every parameter given): the spec's kwargs, from which pickle rebuilds the
// environment (rkhs.make(name, **kwargs) makes the same one).
py::dict GivenKwargs(const std::string& name, const envs::EnvOptions& o) {
  py::dict d;
  if (o.backend != envs::EnvOptions().backend) d["backend"] = o.backend;
  if (o.max_episode_steps != envs::EnvOptions().max_episode_steps)
    d["max_episode_steps"] = o.max_episode_steps;
  const envs::EnvironmentEntry& entry = envs::FindEnvironment(name);
  for (const auto& [key, text] : o.parameters)
    d[py::str(key)] = TypedValue(entry.parameters.Find(key)->kind, key, text);
  return d;
}

// float32 observations unless the environment has float32_observations and it is false.
bool Float32Observations(const std::string& name, const envs::EnvOptions& o) {
  for (const auto& [key, text] : envs::ParameterValues(name, o))
    if (key == "float32_observations") return text == "true";
  return true;
}

// The spec: rkhs.spec.EnvSpec, Gymnasium's fields as attributes (id "rkhs/CartPole-v1", the time
// limit, the threshold, make's keywords) over the dict envs::EnvSpecJson writes (the keys of
// `rkhs env info`) as items.
py::object SpecObject(const std::string& name, const envs::EnvOptions& o, const rl::EnvSpec& s,
                      const py::dict& kwargs) {
  py::object info = py::module_::import("json").attr("loads")(envs::EnvSpecJson(name, o, s));
  py::object limit =
      s.max_episode_steps > 0 ? py::object(py::int_(s.max_episode_steps)) : py::object(py::none());
  py::object threshold =
      s.reward_threshold ? py::object(py::float_(*s.reward_threshold)) : py::object(py::none());
  return py::module_::import("rkhs.spec")
      .attr("EnvSpec")(py::arg("id") = "rkhs/" + envs::EnvironmentId(name),
                       py::arg("reward_threshold") = threshold,
                       py::arg("max_episode_steps") = limit,
                       py::arg("kwargs") = py::module_::import("copy").attr("deepcopy")(kwargs),
                       py::arg("info") = info);
}

// The spaces are the pure-Python classes of rkhs.spaces (sample(), contains(), seed()).
py::object ActionSpace(const rl::EnvSpec& s) {
  return py::module_::import("rkhs.spaces").attr("Discrete")(s.num_actions);
}
py::object ObservationSpace(const rl::EnvSpec& s, bool float32, py::ssize_t batch = -1) {
  py::module_ np = py::module_::import("numpy");
  py::object dtype = float32 ? np.attr("float32") : np.attr("float64");
  py::array_t<double> low(s.obs_dim), high(s.obs_dim);
  for (int i = 0; i < s.obs_dim; ++i) {
    low.mutable_at(i) = s.obs_low[i];
    high.mutable_at(i) = s.obs_high[i];
  }
  py::object box = py::module_::import("rkhs.spaces").attr("Box");
  if (batch < 0) return box(low, high, py::arg("dtype") = dtype);
  py::object tile = np.attr("tile");
  return box(tile(low, py::make_tuple(batch, 1)), tile(high, py::make_tuple(batch, 1)),
             py::arg("dtype") = dtype);
}

// Gymnasium's env.np_random: a NumPy Generator as gymnasium.utils.seeding.np_random(seed) makes
// it, np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed))).
py::object NpRandom(std::uint64_t seed) {
  py::module_ random = py::module_::import("numpy").attr("random");
  return random.attr("Generator")(random.attr("PCG64")(random.attr("SeedSequence")(seed)));
}

// The generator of Gymnasium's np_random / np_random_seed, kept next to the C++ environment's
// own: seeded from every reset seed (given or drawn); created from a seed drawn from the OS when
// read before any reset (that seed then also seeds the environment's first unseeded reset, so
// np_random_seed is always the seed the environment's generator was last seeded with); a
// Generator assigned to np_random has np_random_seed -1 (as in Gymnasium).
struct NpRandomState {
  py::object generator = py::none();
  std::int64_t seed_known = 0;  // 1: `seed` is np_random's seed; 0: none yet; -1: assigned
  std::uint64_t seed = 0;

  void Seed(std::uint64_t s) {
    generator = NpRandom(s);
    seed_known = 1;
    seed = s;
  }
  py::object Generator() {
    if (generator.is_none()) Seed(EntropySeed());
    return generator;
  }
  py::object SeedObject() {
    if (generator.is_none()) Seed(EntropySeed());
    if (seed_known < 0) return py::int_(-1);
    return py::int_(seed);
  }
  void Assign(const py::object& g) {
    py::object cls = py::module_::import("numpy").attr("random").attr("Generator");
    if (!py::isinstance(g, cls))
      throw base::Error("np_random = " + base::Excerpt(std::string(py::repr(g))) +
                        ": expected a numpy.random.Generator");
    generator = g;
    seed_known = -1;
  }
  // The seed of an environment's first unseeded reset: np_random's, if read before with a known
  // seed, else one drawn from the OS (np_random then seeded with it).
  std::uint64_t FirstSeed() {
    if (!generator.is_none() && seed_known == 1) return seed;
    const std::uint64_t s = EntropySeed();
    if (generator.is_none()) Seed(s);
    return s;
  }
  NpRandomState DeepCopy() const {
    NpRandomState c = *this;
    if (!generator.is_none()) c.generator = py::module_::import("copy").attr("deepcopy")(generator);
    return c;
  }
  py::tuple State() const { return py::make_tuple(generator, seed_known, seed); }
  static NpRandomState FromState(const py::tuple& t) {
    NpRandomState r;
    r.generator = t[0];
    r.seed_known = t[1].cast<std::int64_t>();
    r.seed = t[2].cast<std::uint64_t>();
    return r;
  }
};

// Gymnasium's reset options of CartPole and Acrobot: {"low": l, "high": h}, the bounds of the
// uniform initial-state draw; a bound left out is the environment's own (reset_low /
// reset_high). An empty dict is no options. Any other key, or a value that is not a real
// number (a bool, a string), is refused naming it.
std::optional<std::pair<double, double>> ResetBounds(const py::object& options,
                                                     const std::string& name,
                                                     const envs::EnvOptions& o) {
  if (options.is_none()) return std::nullopt;
  if (!py::isinstance<py::dict>(options))
    throw base::Error("options = " + base::Excerpt(std::string(py::repr(options))) +
                      ": expected a dict or None");
  const py::dict d = py::reinterpret_borrow<py::dict>(options);
  if (d.empty()) return std::nullopt;
  double low = std::numeric_limits<double>::quiet_NaN(), high = low;
  for (const auto& [key, text] : envs::ParameterValues(name, o)) {
    if (key == "reset_low") low = std::stod(text);
    if (key == "reset_high") high = std::stod(text);
  }
  for (const auto& [k, v] : d) {
    const std::string key = py::str(k);
    const std::string field = "options['" + key + "']";
    if (key != "low" && key != "high")
      throw base::Error(field + ": unknown reset option (known: low, high)");
    const std::string shown = base::Excerpt(std::string(py::repr(v)));
    if (PyBool_Check(v.ptr()) || PyUnicode_Check(v.ptr()) || PyBytes_Check(v.ptr()) ||
        !PyNumber_Check(v.ptr()))
      throw base::Error(field + " = " + shown + ": not a real number");
    const double x = PyFloat_AsDouble(v.ptr());
    if (PyErr_Occurred()) {
      PyErr_Clear();
      throw base::Error(field + " = " + shown + ": not a real number");
    }
    (key == "low" ? low : high) = x;
  }
  return std::make_pair(low, high);
}

// One environment. The observation array is created per call (a caller may keep it).
class PyEnv {
 public:
  PyEnv(std::string name, envs::EnvOptions options)
      : name_(std::move(name)),
        options_(std::move(options)),
        kwargs_(GivenKwargs(name_, options_)),
        env_(envs::MakeEnvironment(name_, options_)),
        spec_(env_->spec()),
        float32_(Float32Observations(name_, options_)) {}
  PyEnv(const PyEnv& other)
      : name_(other.name_),
        render_mode_(other.render_mode_),
        options_(other.options_),
        kwargs_(py::module_::import("copy").attr("deepcopy")(other.kwargs_)),
        env_(other.env_ ? other.env_->Clone() : nullptr),
        spec_(other.spec_),
        float32_(other.float32_),
        seeded_(other.seeded_),
        closed_(other.closed_),
        np_random_(other.np_random_.DeepCopy()) {}

  const rl::Environment& env() const {
    CheckOpen("state / training");
    return *env_;
  }
  const std::string& name() const { return name_; }
  const envs::EnvOptions& options() const { return options_; }
  const rl::EnvSpec& spec() const { return spec_; }
  const py::dict& kwargs() const { return kwargs_; }
  bool float32() const { return float32_; }
  bool closed() const { return closed_; }

  // rkhs.Error "Env.WHAT: the environment is closed" after close().
  void CheckOpen(const char* what) const {
    if (closed_)
      throw base::Error(std::string("Env.") + what + ": the environment '" + name_ +
                        "' is closed (close() was called); make a new one with rkhs.make");
  }
  // Releases the environment (its memory); reset, step, render, state, set_state, clone and
  // training then raise rkhs.Error. A second close() does nothing (as in Gymnasium).
  void Close() {
    closed_ = true;
    env_.reset();
  }

  // seed None: the next initial state of the environment's generator, or, on the first reset of
  // one never seeded, a seed drawn from the OS (as Gymnasium does), returned as info["seed"].
  // options: {"low", "high"} (ResetBounds).
  py::tuple Reset(const py::object& seed, const py::object& options) {
    CheckOpen("reset");
    const auto bounds = ResetBounds(options, name_, options_);
    py::dict info;
    std::optional<std::uint64_t> s;
    if (!seed.is_none()) {
      s = SeedValue(seed, "seed");
    } else if (!seeded_) {
      s = np_random_.FirstSeed();
      info["seed"] = *s;
    }
    Eigen::VectorXd obs;
    if (bounds)
      obs = env_->ResetInRange(s, bounds->first, bounds->second);
    else
      obs = s ? env_->Reset(*s) : env_->Reset();
    if (!seed.is_none()) np_random_.Seed(*s);
    seeded_ = true;
    return py::make_tuple(Observation(obs), info);
  }

  // action: an integer in [0, A), as Discrete.contains says (IntegerValue: 1.0, 0.7, True and
  // "1" are refused, not converted).
  py::tuple Step(const py::handle& action_value) {
    CheckOpen("step");
    const int action = static_cast<int>(
        IntegerValue(action_value, "action", 0, spec_.num_actions, Reals::kRefuse));
    const int d = spec_.obs_dim;
    scratch_.resize(d);
    const rl::StepOutcome r = env_->StepInto(action, scratch_);
    return py::make_tuple(Observation(scratch_), r.reward, r.terminated, r.truncated, py::dict());
  }

  py::object Observation(const Eigen::VectorXd& obs) const {
    const auto n = static_cast<py::ssize_t>(obs.size());
    if (float32_) {
      py::array_t<float> a(n);
      float* p = a.mutable_data();
      for (py::ssize_t i = 0; i < n; ++i) p[i] = static_cast<float>(obs[i]);
      return a;
    }
    py::array_t<double> a(n);
    std::copy(obs.data(), obs.data() + n, a.mutable_data());
    return a;
  }

  py::object action_space() {
    if (!action_space_) action_space_ = ActionSpace(spec_);
    return action_space_;
  }
  py::object observation_space() {
    if (!observation_space_) observation_space_ = ObservationSpace(spec_, float32_);
    return observation_space_;
  }
  rl::Environment& mutable_env(const char* what) {
    CheckOpen(what);
    return *env_;
  }
  NpRandomState& np_random() { return np_random_; }

  // render_mode: None or "rgb_array" (cartpole, acrobot); refused otherwise, naming it.
  void set_render_mode(const py::object& mode) {
    if (mode.is_none()) return;
    if (!py::isinstance<py::str>(mode) || mode.cast<std::string>() != "rgb_array")
      throw base::Error("render_mode = " + py::repr(mode).cast<std::string>() +
                        ": must be None or 'rgb_array'");
    if (!envs::CanRender(name_))
      throw base::Error("render_mode = 'rgb_array': environment '" + name_ +
                        "' has no pictures (rendering: cartpole, acrobot)");
    render_mode_ = "rgb_array";
    kwargs_["render_mode"] = render_mode_;
  }
  const std::string& render_mode() const { return render_mode_; }
  // The current state as an H x W x 3 uint8 array (rgb_array), or None without a render mode.
  py::object Render() const {
    CheckOpen("render");
    if (render_mode_.empty()) return py::none();
    const base::Image img = envs::RenderFrame(name_, options_, env_->state());
    py::array_t<std::uint8_t> a({static_cast<py::ssize_t>(img.height),
                                 static_cast<py::ssize_t>(img.width), py::ssize_t{3}});
    std::copy(img.rgb.begin(), img.rgb.end(), a.mutable_data());
    return a;
  }

  // pickle: (format, name, make's keywords, seeded, closed, the environment's state as a
  // base::StateArchive (rl::Environment::TransferState), np_random). Unpickling builds the
  // environment from the keywords and loads the state: it continues step for step, draw for draw.
  py::tuple GetState() const {
    py::bytes state("");
    if (!closed_) {
      base::StateArchive ar = base::StateArchive::ForSaving();
      env_->TransferState(ar);
      state = py::bytes(ar.bytes());
    }
    return py::make_tuple(kPickleFormat, name_, kwargs_, seeded_, closed_, state,
                          np_random_.State());
  }
  static PyEnv FromState(const py::tuple& t) {
    if (t.size() != 7 || !py::isinstance<py::str>(t[0]) ||
        t[0].cast<std::string>() != kPickleFormat)
      throw base::Error("pickled rkhs.Env: not a state of this version (expected format '" +
                        std::string(kPickleFormat) + "')");
    const std::string name = t[1].cast<std::string>();
    py::dict kwargs = t[2].cast<py::dict>();
    py::kwargs rest;
    py::object mode = py::none();
    for (const auto& [key, value] : kwargs) {
      if (key.cast<std::string>() == "render_mode")
        mode = py::reinterpret_borrow<py::object>(value);
      else
        rest[key] = value;
    }
    PyEnv env(name, EnvOptionsOf(name, std::nullopt, rest));
    env.set_render_mode(mode);
    env.seeded_ = t[3].cast<bool>();
    if (t[4].cast<bool>()) {
      env.Close();
    } else {
      const std::string bytes = t[5].cast<std::string>();
      base::StateArchive ar = base::StateArchive::ForLoading(bytes, "pickled rkhs.Env");
      env.env_->TransferState(ar);
      ar.ExpectEnd();
    }
    env.np_random_ = NpRandomState::FromState(t[6].cast<py::tuple>());
    return env;
  }

 private:
  static constexpr const char* kPickleFormat = "rkhs.Env/1";
  std::string name_;
  std::string render_mode_;
  envs::EnvOptions options_;
  py::dict kwargs_;  // make's keywords as given (spec.kwargs; pickle rebuilds from them)
  std::unique_ptr<rl::Environment> env_;
  rl::EnvSpec spec_;
  bool float32_;
  bool seeded_ = false;  // reset with a seed (given or drawn) at least once
  bool closed_ = false;
  NpRandomState np_random_;
  Eigen::VectorXd scratch_;
  py::object action_space_, observation_space_;
};

// The most copies of one VectorEnv (docs/cli.md, "Bounds").
constexpr int kMaxCopies = 1'000'000;
constexpr int kMaxBox2dCopies = 65'536;

// num_envs copies, stepped together in C++.
class PyVectorEnv {
 public:
  PyVectorEnv(const std::string& name, const envs::EnvOptions& options, int num_envs)
      : name_(name),
        options_(options),
        kwargs_(GivenKwargs(name, options)),
        float32_(Float32Observations(name, options)) {
    // Bounded by memory: a Box2D copy holds a world (about 15 KB; 10^6 copies took 14.6 GB),
    // an analytic copy a few hundred bytes.
    const bool box2d = options.backend == "box2d";
    const int max_copies = box2d ? kMaxBox2dCopies : kMaxCopies;
    if (num_envs < 1 || num_envs > max_copies)
      throw base::Error("num_envs = " + std::to_string(num_envs) + ": must be in [1, " +
                        std::to_string(max_copies) + "]" +
                        (box2d ? " with backend 'box2d' (about 15 KB per copy)" : ""));
    auto first = envs::MakeEnvironment(name, options);
    spec_ = first->spec();
    for (int i = 1; i < num_envs; ++i) envs_.push_back(first->Clone());
    envs_.insert(envs_.begin(), std::move(first));
    needs_reset_.assign(envs_.size(), 0);
    started_ = false;
    num_envs_ = num_envs;
    obs_.resize(spec_.obs_dim, num_envs);
  }

  PyVectorEnv(const PyVectorEnv&) = delete;
  PyVectorEnv& operator=(const PyVectorEnv&) = delete;
  PyVectorEnv(PyVectorEnv&&) = default;
  PyVectorEnv& operator=(PyVectorEnv&&) = default;

  int num_envs() const { return num_envs_; }
  const rl::EnvSpec& spec() const { return spec_; }
  const std::string& name() const { return name_; }
  const envs::EnvOptions& options() const { return options_; }
  const py::dict& kwargs() const { return kwargs_; }
  bool float32() const { return float32_; }
  bool closed() const { return closed_; }
  NpRandomState& np_random() { return np_random_; }

  void CheckOpen(const char* what) const {
    if (closed_)
      throw base::Error(std::string("VectorEnv.") + what + ": the environments are closed " +
                        "(close() was called); make new ones with rkhs.make_vec");
  }
  // Releases the copies; reset and step then raise rkhs.Error. A second close() does nothing.
  void Close() {
    closed_ = true;
    envs_.clear();
    envs_.shrink_to_fit();
    obs_.resize(0, 0);
  }

  // seed: None (each environment draws its next initial state; on the first reset each copy
  // draws its own seed from the OS, returned as info["seed"]), an int s (environment i is reset
  // with s + i, as Gymnasium's vector environments do; np_random seeded with s, as Gymnasium's
  // VectorEnv.reset does) or one seed per environment. options: {"low", "high"} for every copy.
  //
  // options["reset_mask"] (Gymnasium 1.x's SyncVectorEnv): a numpy bool array of shape
  // (num_envs,) with at least one True; only the copies where it is True are reset (with their
  // seed from `seed`, the rest of `options`) and get their pending autoreset cleared. The others
  // are not touched: their state, pending autoreset and observation row (the last one returned)
  // stay bit for bit. info holds the reset copies' entries only, each key paired with a mask
  // "_key" (Gymnasium's vector infos). Refused before the first reset (every copy must have been
  // reset once). The caller's dict is not modified.
  py::tuple Reset(const py::object& seed, const py::object& options) {
    CheckOpen("reset");
    const auto n = envs_.size();
    std::optional<std::vector<char>> mask;
    py::object rest = options;
    if (py::isinstance<py::dict>(options)) {
      const py::dict d = py::reinterpret_borrow<py::dict>(options);
      if (d.contains("reset_mask")) {
        mask = ResetMask(d["reset_mask"], n);
        py::dict copy;
        for (const auto& [k, v] : d)
          if (!(py::isinstance<py::str>(k) && std::string(py::str(k)) == "reset_mask")) copy[k] = v;
        rest = copy;
        bool all = true;
        for (const char c : *mask) all = all && c;
        if (!started_ && !all)
          throw base::Error(
              "VectorEnv.reset: options['reset_mask'] before the first reset(): every copy "
              "must be reset once (call reset() without a mask first)");
      }
    }
    const auto bounds = ResetBounds(rest, name_, options_);
    std::vector<std::uint64_t> seeds;
    std::optional<std::uint64_t> int_seed;
    if (py::isinstance<py::int_>(seed) || PyBool_Check(seed.ptr()) ||
        (py::hasattr(seed, "__index__") && !py::hasattr(seed, "__len__"))) {
      const std::uint64_t s = SeedValue(seed, "seed");
      // Environment i gets s + i: refused where that would wrap past 2^64 - 1 to 0, 1, ...
      if (s > std::numeric_limits<std::uint64_t>::max() - (n - 1))
        throw base::Error("seed = " + std::to_string(s) + ": environment i gets seed + i, which " +
                          "passes 2^64 - 1 for " + std::to_string(n) +
                          " environments; must be at most " +
                          std::to_string(std::numeric_limits<std::uint64_t>::max() - (n - 1)));
      for (std::size_t i = 0; i < n; ++i) seeds.push_back(s + i);
      int_seed = s;
    } else if (!seed.is_none()) {
      if (PyUnicode_Check(seed.ptr()) || !py::isinstance<py::sequence>(seed))
        throw base::Error("seed = " + base::Excerpt(std::string(py::str(seed))) +
                          ": expected None, an int or a list of num_envs ints");
      std::size_t i = 0;
      for (const py::handle h : seed)
        seeds.push_back(SeedValue(h, "seed[" + std::to_string(i++) + "]"));
      if (seeds.size() != n)
        throw base::Error("seed: " + std::to_string(seeds.size()) + " seeds for " +
                          std::to_string(n) + " environments");
    }
    py::dict info;
    if (seeds.empty() && !seeded_) {
      for (std::size_t i = 0; i < n; ++i)
        seeds.push_back(!mask || (*mask)[i] ? EntropySeed() : std::uint64_t{0});
      info["seed"] = py::array_t<std::uint64_t>(static_cast<py::ssize_t>(n), seeds.data());
      if (mask) {
        py::array_t<bool> reset(static_cast<py::ssize_t>(n));
        for (std::size_t i = 0; i < n; ++i) reset.mutable_data()[i] = (*mask)[i] != 0;
        info["_seed"] = reset;
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (mask && !(*mask)[i]) continue;
      const auto col = static_cast<Eigen::Index>(i);
      if (bounds)
        obs_.col(col) = envs_[i]->ResetInRange(
            seeds.empty() ? std::nullopt : std::optional<std::uint64_t>(seeds[i]), bounds->first,
            bounds->second);
      else
        obs_.col(col) = seeds.empty() ? envs_[i]->Reset() : envs_[i]->Reset(seeds[i]);
      needs_reset_[i] = 0;
    }
    if (int_seed) np_random_.Seed(*int_seed);
    started_ = true;
    seeded_ = true;
    return py::make_tuple(Observations(), info);
  }

  // options["reset_mask"], validated as Gymnasium's SyncVectorEnv.reset does, with its messages
  // and exception types (TypeError for the type and dtype, ValueError -- rkhs.Error -- for the
  // shape and an all-False mask).
  static std::vector<char> ResetMask(const py::handle& m, std::size_t n) {
    const std::string key = "`options['reset_mask']`";
    if (!py::isinstance(m, py::module_::import("numpy").attr("ndarray")))
      throw py::type_error(key + " must be a numpy array, got " +
                           std::string(py::str(py::type::of(m))));
    const py::array a = py::reinterpret_borrow<py::array>(m);
    if (a.ndim() != 1 || static_cast<std::size_t>(a.shape(0)) != n)
      throw base::Error(key + " must have shape `(" + std::to_string(n) + ",)`, got " +
                        std::string(py::str(a.attr("shape"))));
    if (!a.dtype().is(py::dtype::of<bool>()))
      throw py::type_error(key + " must have `dtype=np.bool_`, got " +
                           std::string(py::str(a.dtype())));
    std::vector<char> out(n);
    bool any = false;
    const auto b = py::array_t<bool>::ensure(a);
    const auto v = b.unchecked<1>();
    for (std::size_t i = 0; i < n; ++i) {
      out[i] = v(static_cast<py::ssize_t>(i)) ? 1 : 0;
      any = any || out[i];
    }
    if (!any)
      throw base::Error(key +
                        " must contain a boolean array with at least one True value, got "
                        "reset_mask=" +
                        std::string(py::str(m)));
    return out;
  }

  py::tuple Step(const py::object& action_values) {
    CheckOpen("step");
    const auto n = static_cast<py::ssize_t>(envs_.size());
    if (!started_) throw base::Error("VectorEnv.step: call reset() first");
    RefuseBool(action_values, "actions");
    {
      const py::array shape_of = py::array::ensure(action_values);
      if (!shape_of || shape_of.ndim() != 1 || shape_of.shape(0) != n)
        throw base::Error("actions: expected shape (" + std::to_string(n) + ",), got " +
                          (shape_of ? ShapeText(shape_of) : std::string("no array")));
    }
    // Every element an integer in [0, A): 0.5, 1.7 and -0.5 are refused, not cut to 0, 1, 0, and
    // so is 1.0 (MultiDiscrete.contains refuses a float array).
    const std::vector<std::int64_t> checked =
        IntegerArray(action_values, "actions", 0, spec_.num_actions, Reals::kRefuse);
    const std::int64_t* a = checked.data();
    py::array_t<double> rewards(n);
    py::array_t<bool> terminated(n), truncated(n);
    double* r = rewards.mutable_data();
    bool* te = terminated.mutable_data();
    bool* tr = truncated.mutable_data();
    std::vector<std::string> errors(static_cast<std::size_t>(n));
    {
      ReleasedGil release;
      // Each environment is stepped by one thread with its own state: results do not depend on
      // the thread count. A CartPole step is ~50 ns, so threads only break even near 16,000
      // copies (measured, 1 vs 2 threads: 17.2 vs 15.4e6 steps/s at 1,000 copies, 16.2 vs
      // 16.7e6 at 16,000); below kParallelEnvs one thread steps them all.
      constexpr py::ssize_t kParallelEnvs = 16384;
#pragma omp parallel for num_threads(base::Threads()) schedule(static) if (n >= kParallelEnvs)
      for (py::ssize_t i = 0; i < n; ++i) {
        const auto k = static_cast<std::size_t>(i);
        try {
          if (needs_reset_[k]) {
            obs_.col(i) = envs_[k]->Reset();
            r[i] = 0.0;
            te[i] = tr[i] = false;
            needs_reset_[k] = 0;
          } else {
            const rl::StepOutcome o = envs_[k]->StepInto(static_cast<int>(a[i]), obs_.col(i));
            r[i] = o.reward;
            te[i] = o.terminated;
            tr[i] = o.truncated;
            needs_reset_[k] = (o.terminated || o.truncated) ? 1 : 0;
          }
        } catch (const std::exception& e) {
          errors[k] = e.what();
        }
      }
    }
    for (py::ssize_t i = 0; i < n; ++i)
      if (!errors[static_cast<std::size_t>(i)].empty())
        throw base::Error("environment " + std::to_string(i) + ": " +
                          errors[static_cast<std::size_t>(i)]);
    return py::make_tuple(Observations(), rewards, terminated, truncated, py::dict());
  }

  py::object action_space() {
    if (!action_space_)
      action_space_ = py::module_::import("rkhs.spaces")
                          .attr("MultiDiscrete")(py::array_t<std::int64_t>(
                              py::ssize_t(num_envs_),
                              std::vector<std::int64_t>(num_envs_, spec_.num_actions).data()));
    return action_space_;
  }
  py::object single_action_space() { return ActionSpace(spec_); }
  py::object observation_space() {
    if (!observation_space_) observation_space_ = ObservationSpace(spec_, float32_, num_envs());
    return observation_space_;
  }
  py::object single_observation_space() { return ObservationSpace(spec_, float32_); }

  // pickle: (format, name, make_vec's keywords, num_envs, started, seeded, closed, one
  // base::StateArchive with the pending autoresets and every copy's TransferState in order, the
  // last observations, np_random).
  py::tuple GetState() const {
    py::bytes state("");
    if (!closed_) {
      base::StateArchive ar = base::StateArchive::ForSaving();
      std::vector<int> pending(needs_reset_.begin(), needs_reset_.end());
      ar.Field("vector.needs_reset", pending);
      Eigen::MatrixXd obs = obs_;
      ar.Field("vector.obs", obs);
      for (const auto& e : envs_) e->TransferState(ar);
      state = py::bytes(ar.bytes());
    }
    return py::make_tuple(kPickleFormat, name_, kwargs_, num_envs_, started_, seeded_, closed_,
                          state, np_random_.State());
  }
  static PyVectorEnv FromState(const py::tuple& t) {
    if (t.size() != 9 || !py::isinstance<py::str>(t[0]) ||
        t[0].cast<std::string>() != kPickleFormat)
      throw base::Error("pickled rkhs.VectorEnv: not a state of this version (expected format '" +
                        std::string(kPickleFormat) + "')");
    const std::string name = t[1].cast<std::string>();
    PyVectorEnv v(name, EnvOptionsOf(name, std::nullopt, t[2].cast<py::dict>()), t[3].cast<int>());
    v.started_ = t[4].cast<bool>();
    v.seeded_ = t[5].cast<bool>();
    if (t[6].cast<bool>()) {
      v.Close();
    } else {
      const std::string bytes = t[7].cast<std::string>();
      base::StateArchive ar = base::StateArchive::ForLoading(bytes, "pickled rkhs.VectorEnv");
      std::vector<int> pending;
      ar.Field("vector.needs_reset", pending);
      if (pending.size() != v.envs_.size())
        throw base::Error("pickled rkhs.VectorEnv: " + std::to_string(pending.size()) +
                          " autoreset flags for " + std::to_string(v.envs_.size()) +
                          " environments");
      for (std::size_t i = 0; i < pending.size(); ++i)
        v.needs_reset_[i] = static_cast<char>(pending[i] != 0);
      Eigen::MatrixXd obs;
      ar.Field("vector.obs", obs);
      if (obs.rows() != v.obs_.rows() || obs.cols() != v.obs_.cols())
        throw base::Error("pickled rkhs.VectorEnv: the observations have the wrong shape");
      v.obs_ = obs;
      for (auto& e : v.envs_) e->TransferState(ar);
      ar.ExpectEnd();
    }
    v.np_random_ = NpRandomState::FromState(t[8].cast<py::tuple>());
    return v;
  }

 private:
  static constexpr const char* kPickleFormat = "rkhs.VectorEnv/1";
  static std::string ShapeText(const py::array& a) {
    std::string s = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i)
      s += std::to_string(a.shape(i)) + (a.ndim() == 1 ? "," : (i + 1 < a.ndim() ? ", " : ""));
    return s + ")";
  }
  // (num_envs, obs_dim), C-ordered, from the column-per-environment buffer.
  py::object Observations() const {
    const auto n = static_cast<py::ssize_t>(obs_.cols()), d = static_cast<py::ssize_t>(obs_.rows());
    if (float32_) {
      py::array_t<float> out({n, d});
      Eigen::Map<Eigen::MatrixXf>(out.mutable_data(), d, n) = obs_.cast<float>();
      return out;
    }
    py::array_t<double> out({n, d});
    Eigen::Map<Eigen::MatrixXd>(out.mutable_data(), d, n) = obs_;
    return out;
  }

  std::string name_;
  envs::EnvOptions options_;
  py::dict kwargs_;  // make_vec's keywords as given (spec.kwargs; pickle rebuilds from them)
  bool float32_;
  rl::EnvSpec spec_;
  int num_envs_ = 0;
  std::vector<std::unique_ptr<rl::Environment>> envs_;
  std::vector<char> needs_reset_;
  bool started_ = false;
  bool seeded_ = false;  // every copy reset with a seed (given or drawn) at least once
  bool closed_ = false;
  NpRandomState np_random_;
  Eigen::MatrixXd obs_;  // obs_dim x num_envs: column i is environment i's observation
  py::object action_space_, observation_space_;
};

}  // namespace

// For train(env) (python_env.cpp): whether env is an rkhs.Env, and the C++ environment behind it.
bool IsRkhsEnv(const py::handle& env) { return py::isinstance<PyEnv>(env); }
const rl::Environment& EnvironmentOf(const py::object& env) {
  return py::cast<const PyEnv&>(env).env();  // rkhs.Error for a closed one
}

py::object MakeEnvObject(const std::string& name, const envs::EnvOptions& options) {
  return py::cast(PyEnv(name, options));
}

void BindEnvs(py::module_& m) {
  const std::string env_fields = FieldsDoc(envs::EnvOptionFields());
  py::class_<PyEnv>(m, "Env",
                    "An environment of the registry with Gymnasium's API: reset(seed=None, "
                    "options=None) -> (obs, info), step(action) -> (obs, reward, terminated, "
                    "truncated, info), action_space, observation_space, spec, np_random, "
                    "close(); pickle and copy.deepcopy continue it exactly. Build it with "
                    "rkhs.make.")
      .def("reset", &PyEnv::Reset, py::kw_only(), py::arg("seed") = py::none(),
           py::arg("options") = py::none(),
           "Reseeds with `seed` (an int) and draws an initial state, or (seed=None) draws the "
           "next initial state from the environment's own generator; the first reset of an "
           "environment never seeded draws its seed from the OS's entropy (as Gymnasium does) "
           "and returns it as info['seed']. options: None or Gymnasium's {'low': l, 'high': h} "
           "of CartPole and Acrobot (every component of the initial state ~ U[low, high); a "
           "bound left out is the environment's reset_low / reset_high); any other key raises "
           "rkhs.Error naming it. Returns (obs, info).")
      .def("step", &PyEnv::Step, py::arg("action"),
           "Advances one step: (obs, reward, terminated, truncated, {}). action: an integer in "
           "[0, n) (a Python or NumPy integer, a 0-d integer array: what action_space.contains "
           "accepts); a bool, a float (1.0 too) or a string raises rkhs.Error naming the action "
           "(no silent conversion).")
      .def_property_readonly("action_space", &PyEnv::action_space)
      .def_property_readonly("observation_space", &PyEnv::observation_space)
      .def_property_readonly(
          "spec",
          [](const PyEnv& e) { return SpecObject(e.name(), e.options(), e.spec(), e.kwargs()); },
          "Gymnasium's EnvSpec (rkhs.EnvSpec): id ('rkhs/CartPole-v1'), max_episode_steps, "
          "reward_threshold, kwargs (make's keywords), ...; its items are the description "
          "`rkhs env info` prints (spec['state_names'], spec['parameters'], ...).")
      .def_property(
          "np_random", [](PyEnv& e) { return e.np_random().Generator(); },
          [](PyEnv& e, const py::object& g) { e.np_random().Assign(g); },
          "Gymnasium's np_random: a numpy.random.Generator seeded from every reset seed "
          "(Generator(PCG64(SeedSequence(seed))), as gymnasium.utils.seeding.np_random); read "
          "before any reset it is seeded from the OS, and that seed then also seeds the first "
          "unseeded reset. The environment's own draws come from its C++ generator; np_random is "
          "for the caller's (wrappers', agents') randomness.")
      .def_property_readonly(
          "np_random_seed", [](PyEnv& e) { return e.np_random().SeedObject(); },
          "The seed of np_random (the last reset seed, given or drawn); -1 after np_random was "
          "assigned a Generator.")
      .def_property_readonly("name", &PyEnv::name)
      .def_property_readonly("backend", [](const PyEnv& e) { return e.spec().backend; })
      .def_property_readonly("options",
                             [](const PyEnv& e) { return EnvOptionsDict(e.name(), e.options()); })
      .def_property_readonly(
          "state", [](const PyEnv& e) { return e.env().state(); },
          "The physical state (float64; the bandit has none).")
      .def(
          "set_state",
          [](PyEnv& e, const Eigen::VectorXd& s) {
            rl::Environment& env = e.mutable_env("set_state");
            env.SetState(s);
            return e.Observation(env.Observation());
          },
          py::arg("state"), "Starts an episode from `state`; returns its observation.")
      .def(
          "clone",
          [](const PyEnv& e) {
            e.CheckOpen("clone");
            return PyEnv(e);
          },
          "An independent deep copy (state, generator, episode flags, np_random).")
      .def(
          "__deepcopy__", [](const PyEnv& e, const py::object&) { return PyEnv(e); },
          py::arg("memo"), "copy.deepcopy: clone() (a closed environment copies as closed).")
      .def(py::pickle([](const PyEnv& e) { return e.GetState(); },
                      [](const py::tuple& t) { return PyEnv::FromState(t); }))
      .def("close", &PyEnv::Close,
           "Releases the environment; reset, step, render, state, set_state, clone and training "
           "on it then raise rkhs.Error. Closing twice does nothing.")
      .def_property_readonly("closed", &PyEnv::closed)
      .def_property_readonly("unwrapped", [](py::object self) { return self; })
      .def_property_readonly("render_mode",
                             [](const PyEnv& e) -> py::object {
                               if (e.render_mode().empty()) return py::none();
                               return py::str(e.render_mode());
                             })
      .def("render", &PyEnv::Render,
           "With render_mode='rgb_array' (cartpole, acrobot): the current state drawn as "
           "Gymnasium's renderer lays it out, an (H, W, 3) uint8 array (cartpole 400 x 600, "
           "acrobot 500 x 500); None without a render mode.")
      .def_property_readonly("metadata",
                             [](const PyEnv& e) {
                               py::dict d;
                               py::list modes;
                               if (envs::CanRender(e.name())) {
                                 modes.append("rgb_array");
                                 d["render_fps"] = envs::RenderFps(e.name());
                               }
                               d["render_modes"] = modes;
                               return d;
                             })
      .def("__repr__", [](const PyEnv& e) {
        return "rkhs.Env('" + e.name() + "', backend='" + e.spec().backend + "'" +
               (e.closed() ? ", closed" : "") + ")";
      });

  py::class_<PyVectorEnv>(m, "VectorEnv",
                          "num_envs copies of an environment stepped together in C++ (OpenMP "
                          "over the environments, the GIL released), with Gymnasium 1.x's "
                          "'next-step' autoreset. Build it with rkhs.make_vec.")
      .def("reset", &PyVectorEnv::Reset, py::kw_only(), py::arg("seed") = py::none(),
           py::arg("options") = py::none(),
           "seed: None, an int s (environment i gets s + i; np_random is seeded with s) or a "
           "list of num_envs seeds. options: None or {'low': l, 'high': h} for every copy (as "
           "Env.reset). Returns (obs of shape (num_envs, obs_dim), info). The first reset with "
           "seed=None draws one seed per copy from the OS's entropy (the copies differ), "
           "returned as info['seed'] (a uint64 array). options['reset_mask'] (Gymnasium 1.x): a "
           "numpy bool array of shape (num_envs,) with at least one True resets only those "
           "copies (seeds and the other options as above; their pending autoreset cleared); "
           "the others keep their state, pending autoreset and observation row bit for bit, "
           "and info holds only the reset copies' entries, each key with a '_key' mask. A mask "
           "of another type or dtype raises TypeError, of another shape or all False "
           "ValueError (Gymnasium's messages); a partial mask before the first reset raises "
           "rkhs.Error.")
      .def("step", &PyVectorEnv::Step, py::arg("actions"),
           "actions: num_envs integers (a list or an integer array: what action_space.contains "
           "accepts; floats, 1.0 too, and bools raise rkhs.Error naming the element). Returns "
           "(obs, rewards, "
           "terminated, truncated, {}) as arrays; "
           "an environment whose episode ended on the previous call is reset instead of "
           "stepped (reward 0, flags false).")
      .def("step_batch", &PyVectorEnv::Step, py::arg("actions"), "Same as step.")
      .def_property_readonly("num_envs", &PyVectorEnv::num_envs)
      .def_property_readonly("action_space", &PyVectorEnv::action_space)
      .def_property_readonly("single_action_space", &PyVectorEnv::single_action_space)
      .def_property_readonly("observation_space", &PyVectorEnv::observation_space)
      .def_property_readonly("single_observation_space", &PyVectorEnv::single_observation_space)
      .def_property_readonly("spec",
                             [](const PyVectorEnv& e) {
                               return SpecObject(e.name(), e.options(), e.spec(), e.kwargs());
                             })
      .def_property(
          "np_random", [](PyVectorEnv& e) { return e.np_random().Generator(); },
          [](PyVectorEnv& e, const py::object& g) { e.np_random().Assign(g); },
          "Gymnasium's VectorEnv.np_random: seeded by reset(seed=int), from the OS when read "
          "before.")
      .def_property_readonly("np_random_seed",
                             [](PyVectorEnv& e) { return e.np_random().SeedObject(); })
      .def(
          "__deepcopy__",
          [](const PyVectorEnv& e, const py::object&) {
            return PyVectorEnv::FromState(e.GetState());
          },
          py::arg("memo"), "copy.deepcopy: through the pickled state (every copy continues).")
      .def(py::pickle([](const PyVectorEnv& e) { return e.GetState(); },
                      [](const py::tuple& t) { return PyVectorEnv::FromState(t); }))
      .def("close", &PyVectorEnv::Close,
           "Releases the copies; reset and step then raise rkhs.Error. Closing twice does "
           "nothing.")
      .def_property_readonly("closed", &PyVectorEnv::closed)
      .def_property_readonly("metadata", [](const PyVectorEnv&) {
        py::dict d;
        d["autoreset_mode"] = "next-step";
        return d;
      });

  m.def(
      "make",
      [](const std::string& id, const std::optional<py::dict>& options, const py::kwargs& kw) {
        const std::string name = envs::ResolveEnvironmentName(id);
        // render_mode is Gymnasium's keyword, not an environment option.
        py::kwargs rest;
        py::object mode = py::none();
        for (const auto& [key, value] : kw) {
          if (key.cast<std::string>() == "render_mode")
            mode = py::reinterpret_borrow<py::object>(value);
          else
            rest[key] = value;
        }
        PyEnv env(name, EnvOptionsOf(name, options, rest));
        env.set_render_mode(mode);
        return env;
      },
      py::arg("name"), py::arg("options") = py::none(),
      KeepDoc("Builds environment `name` (cartpole, acrobot, bandit, or their ids CartPole-v1, "
              "Acrobot-v1, Bandit-v0, with or without the namespace 'rkhs/') as gym.make does "
              "(TimeLimit included). The keywords set every constant `rkhs env info` lists "
              "(make('CartPole-v1', gravity=9.8, masspole=0.2)); a bad value raises rkhs.Error "
              "naming the key. render_mode='rgb_array' (cartpole, acrobot) makes env.render() "
              "return the picture of the current state. Options (keywords or a dict; keys that "
              "do not apply to the environment must keep their defaults):\n" +
              env_fields));
  m.def(
      "make_vec",
      [](const std::string& id, int num_envs, const std::optional<py::dict>& options,
         const py::kwargs& kw) {
        const std::string name = envs::ResolveEnvironmentName(id);
        return PyVectorEnv(name, EnvOptionsOf(name, options, kw), num_envs);
      },
      py::arg("name"), py::arg("num_envs"), py::arg("options") = py::none(),
      "num_envs copies of rkhs.make(name, ...) as one rkhs.VectorEnv.");
  m.def("env_names", &envs::EnvironmentNames, "The registered environments.");
  m.def("env_backends", &envs::EnvironmentBackends, py::arg("name"));
  m.def(
      "env_parameters",
      [](const std::string& name, const std::string& backend) {
        return FieldsList(envs::EnvironmentParameters(name, backend));
      },
      py::arg("name"), py::arg("backend") = "analytic",
      "The options that apply to `name` with `backend`.");
  // The C++ cost of a step, for the overhead benchmark: `steps` steps of a clone with actions
  // cycling 0, 1, ..., resetting after every episode; returns seconds.
  m.def(
      "_time_cxx_steps",
      [](const PyEnv& e, std::int64_t steps) {
        auto env = e.env().Clone();
        Eigen::VectorXd obs(env->spec().obs_dim);
        env->Reset(0);
        ReleasedGil release;
        const auto t0 = std::chrono::steady_clock::now();
        for (std::int64_t i = 0; i < steps; ++i) {
          const rl::StepOutcome o =
              env->StepInto(static_cast<int>(i % env->spec().num_actions), obs);
          if (o.terminated || o.truncated) env->Reset();
        }
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      },
      py::arg("env"), py::arg("steps"));
}

}  // namespace rkhs::python
