// Tabular MDPs and the tabular inverse-RL machinery (rkhs::tabular, rkhs::irl): exact policy
// evaluation, occupancies, soft values, the MaxEnt dual G(theta) and its minimizer, and the
// reward updates (functional, vanilla, natural, trust-region). Arrays in and out; transition
// matrices cross as dense (S*A) x S arrays (row s * A + a), stored sparse in C++.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "options.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/expert.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace rkhs::python {
namespace {

using tabular::TabularMdp;
using Matrix = Eigen::MatrixXd;
using ConstRef = Eigen::Ref<const Eigen::MatrixXd>;

TabularMdp MakeMdp(const Matrix& transitions, int num_actions, const Eigen::VectorXd& initial,
                   const std::optional<Eigen::VectorXd>& theta,
                   const std::optional<Matrix>& features, double gamma, double beta,
                   const std::optional<Matrix>& expert_occupancy) {
  if (num_actions < 1)
    throw base::Error("num_actions = " + std::to_string(num_actions) + ": must be >= 1");
  if (transitions.rows() % num_actions != 0)
    throw base::Error("transitions: " + std::to_string(transitions.rows()) +
                      " rows is not a multiple of num_actions = " + std::to_string(num_actions));
  TabularMdp mdp;
  mdp.num_states = static_cast<int>(transitions.rows() / num_actions);
  mdp.num_actions = num_actions;
  mdp.gamma = gamma;
  mdp.beta = beta;
  mdp.transitions = transitions.sparseView(0.0, 0.0);
  mdp.initial = initial;
  if (features) mdp.features = *features;
  mdp.theta = theta ? *theta : Eigen::VectorXd::Zero(mdp.feature_dim());
  if (expert_occupancy) mdp.expert_occupancy = *expert_occupancy;
  mdp.Validate();
  return mdp;
}

// V and Q, and the policy where the struct has one, of the tabular value structs (PolicyValues,
// OptimalValues, SoftValues): one set of keys, "v", "q", "policy", for every function returning
// them.
template <typename Values>
py::dict ValuesDict(const Values& x) {
  py::dict d;
  d["v"] = x.v;
  d["q"] = x.q;
  if constexpr (requires { x.policy; }) d["policy"] = x.policy;
  return d;
}

py::dict SoftValuesDict(const tabular::SoftValues& s) {
  py::dict d = ValuesDict(s);
  d["log_policy"] = s.log_policy;
  py::dict r;
  r["method"] = std::string(base::EnumName(s.report.method));
  r["termination"] = std::string(base::EnumName(s.report.termination));
  r["iterations"] = s.report.iterations;
  r["error_bound"] = s.report.error_bound;
  r["seconds"] = s.report.seconds;
  r["message"] = s.report.message;
  d["report"] = r;
  return d;
}

py::dict NewtonDict(const irl::DualNewtonReport& r) {
  py::dict d;
  d["termination"] = std::string(base::EnumName(r.termination));
  d["theta"] = r.theta;
  d["dual"] = r.dual;
  d["gradient_norm"] = r.gradient_norm;
  d["iterations"] = r.iterations;
  d["seconds"] = r.seconds;
  d["message"] = r.message;
  return d;
}

py::dict RewardReportDict(const irl::RewardUpdateReport& r) {
  py::dict d;
  d["rule"] = std::string(base::EnumName(r.rule));
  d["step"] = r.step;
  d["g_star"] = r.g_star;
  d["termination"] = std::string(base::EnumName(r.termination));
  d["iterations_to_tol"] = r.iterations_to_tol;
  d["theta"] = r.theta;
  d["seconds"] = r.seconds;
  d["message"] = r.message;
  const auto n = static_cast<py::ssize_t>(r.records.size());
  py::array_t<std::int64_t> it(n), soft_it(n);
  py::array_t<double> dual(n), gap(n), grad(n), step(n), kl(n), sec(n), soft_sec(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    const irl::RewardIteration& x = r.records[static_cast<std::size_t>(i)];
    it.mutable_at(i) = x.iteration;
    dual.mutable_at(i) = x.dual;
    gap.mutable_at(i) = x.gap;
    grad.mutable_at(i) = x.gradient_norm;
    step.mutable_at(i) = x.step;
    kl.mutable_at(i) = x.kl;
    sec.mutable_at(i) = x.seconds;
    soft_it.mutable_at(i) = x.soft_iterations;
    soft_sec.mutable_at(i) = x.soft_seconds;
  }
  py::dict rec;
  rec["iteration"] = it;
  rec["dual"] = dual;
  rec["gap"] = gap;
  rec["gradient_norm"] = grad;
  rec["step"] = step;
  rec["kl"] = kl;
  rec["seconds"] = sec;
  rec["soft_iterations"] = soft_it;
  rec["soft_seconds"] = soft_sec;
  d["records"] = rec;
  return d;
}

Eigen::VectorXd ThetaOr(const TabularMdp& mdp, const std::optional<Eigen::VectorXd>& theta) {
  return theta ? *theta : Eigen::VectorXd::Zero(mdp.feature_dim());
}

}  // namespace

void BindIrl(py::module_& m) {
  py::class_<TabularMdp>(m, "TabularMdp",
                         "A finite discounted MDP with linear rewards r(s, a) = theta . psi(s, a) "
                         "(rkhs::tabular::TabularMdp; docs/interfaces.md's JSON).")
      .def(py::init(&MakeMdp), py::arg("transitions"), py::arg("num_actions"), py::arg("initial"),
           py::arg("theta") = py::none(), py::arg("features") = py::none(), py::arg("gamma") = 0.9,
           py::arg("beta") = 1.0, py::arg("expert_occupancy") = py::none(),
           "transitions: (S*A) x S, row s*A + a is P(. | s, a); initial: S; theta: d (default "
           "zeros); features: (S*A) x d (default one-hot, d = S*A); expert_occupancy: S x A.")
      .def_readonly("num_states", &TabularMdp::num_states)
      .def_readonly("num_actions", &TabularMdp::num_actions)
      .def_readonly("gamma", &TabularMdp::gamma)
      .def_readonly("beta", &TabularMdp::beta)
      .def_readonly("initial", &TabularMdp::initial)
      .def_readonly("theta", &TabularMdp::theta)
      .def_property_readonly(
          "transitions", [](const TabularMdp& mdp) { return Matrix(mdp.transitions); },
          "Dense (S*A) x S copy of P.")
      .def_property_readonly("features",
                             [](const TabularMdp& mdp) -> py::object {
                               if (mdp.one_hot_features()) return py::none();
                               return py::cast(mdp.features);
                             })
      .def_property_readonly("expert_occupancy",
                             [](const TabularMdp& mdp) -> py::object {
                               if (mdp.expert_occupancy.size() == 0) return py::none();
                               return py::cast(mdp.expert_occupancy);
                             })
      .def_property_readonly("feature_dim", &TabularMdp::feature_dim)
      .def("rewards", &TabularMdp::Rewards, "S x A rewards theta . psi(s, a).")
      .def("to_json", &tabular::TabularMdpToJson)
      .def(
          "save_json",
          [](const TabularMdp& mdp, const std::string& path) {
            tabular::SaveTabularMdpJson(path, mdp);
          },
          py::arg("path"))
      .def_static("load_json", &tabular::LoadTabularMdpJson, py::arg("path"))
      .def_static("parse_json", &tabular::ParseTabularMdpJson, py::arg("text"),
                  py::arg("source") = "<json>")
      .def_static("garnet",
                  py::overload_cast<int, int, int, std::uint64_t, double>(&tabular::Garnet),
                  py::arg("num_states") = 10, py::arg("num_actions") = 2, py::arg("branching") = 3,
                  py::arg("seed") = 0, py::arg("gamma") = 0.9,
                  "A random Garnet MDP (deterministic for a seed).")
      .def_static(
          "gridworld",
          [](int width, int height, double slip, double gamma, double goal_reward,
             double step_reward, int start, int goal) {
            tabular::GridworldOptions o;
            o.width = width;
            o.height = height;
            o.slip = slip;
            o.gamma = gamma;
            o.goal_reward = goal_reward;
            o.step_reward = step_reward;
            o.start = start;
            o.goal = goal;
            return tabular::Gridworld(o);
          },
          py::arg("width") = 5, py::arg("height") = 5, py::arg("slip") = 0.1,
          py::arg("gamma") = 0.95, py::arg("goal_reward") = 1.0, py::arg("step_reward") = 0.0,
          py::arg("start") = 0, py::arg("goal") = -1)
      .def_static("kakade_two_state", &tabular::KakadeTwoStateMdp, py::arg("gamma") = 0.9,
                  py::arg("initial0") = 0.5, "Kakade (2001)'s two-state MDP (seed 000).")
      .def(
          "with_soft_optimal_expert",
          [](const TabularMdp& mdp) { return irl::WithSoftOptimalExpert(mdp); },
          "A copy whose expert occupancy is that of the soft-optimal policy of its own reward.")
      .def("__repr__", [](const TabularMdp& mdp) {
        return "rkhs.TabularMdp(S=" + std::to_string(mdp.num_states) +
               ", A=" + std::to_string(mdp.num_actions) + ", gamma=" + base::FormatReal(mdp.gamma) +
               ")";
      });

  m.def(
      "evaluate_policy",
      [](const TabularMdp& mdp, const ConstRef& pi, const std::optional<Matrix>& rewards) {
        const tabular::PolicyValues v =
            rewards ? tabular::EvaluatePolicy(mdp, pi, *rewards) : tabular::EvaluatePolicy(mdp, pi);
        py::dict d = ValuesDict(v);
        d["expected_return"] = v.expected_return;
        d["relative_residual"] = v.relative_residual;
        return d;
      },
      py::arg("mdp"), py::arg("policy"), py::arg("rewards") = py::none(),
      "Exact V^pi, Q^pi and mu0 . V^pi for an S x A policy (the MDP's reward, or S x A rewards).");
  m.def(
      "discounted_occupancy",
      [](const TabularMdp& mdp, const ConstRef& pi) {
        return tabular::DiscountedOccupancy(mdp, pi);
      },
      py::arg("mdp"), py::arg("policy"), "rho(s, a), S x A, sums to 1.");
  m.def(
      "value_iteration",
      [](const TabularMdp& mdp, double tolerance, int max_iterations) {
        const tabular::OptimalValues v = tabular::ValueIteration(mdp, tolerance, max_iterations);
        py::dict d = ValuesDict(v);
        d["iterations"] = v.iterations;
        d["converged"] = v.converged;
        return d;
      },
      py::arg("mdp"), py::arg("tolerance") = 1e-10, py::arg("max_iterations") = 100000);
  m.def(
      "solve_soft_values",
      [](const TabularMdp& mdp, const std::optional<Matrix>& rewards,
         const std::optional<py::dict>& options, const py::kwargs& kw) {
        tabular::SoftValueOptions o;
        SetOptions(tabular::SoftValueOptions::Schema(), o, options.value_or(py::dict()), kw);
        const Matrix r = rewards ? *rewards : mdp.Rewards();
        tabular::SoftValues s;
        {
          ReleasedGil release;
          s = tabular::SolveSoftValues(mdp, r, o);
        }
        return SoftValuesDict(s);
      },
      py::arg("mdp"), py::arg("rewards") = py::none(), py::arg("options") = py::none(),
      KeepDoc("Soft values V, Q and the soft-optimal policy exp(Q - V) for S x A rewards (default "
              "the MDP's). Options:\n" +
              FieldsDoc(tabular::SoftValueOptions::Schema().Fields())));
  m.def(
      "evaluate_dual",
      [](const TabularMdp& mdp, const std::optional<Eigen::VectorXd>& theta,
         const std::optional<py::dict>& options, const py::kwargs& kw) {
        irl::DualOptions o;
        SetOptions(irl::DualOptions::Schema(), o, options.value_or(py::dict()), kw);
        const irl::DualEvaluation e = irl::EvaluateDual(mdp, ThetaOr(mdp, theta), o);
        py::dict d = SoftValuesDict(e.values);
        d["theta"] = e.theta;
        d["rewards"] = e.rewards;
        d["state_occupancy"] = e.state_occupancy;
        d["occupancy"] = e.occupancy;
        d["agent_features"] = e.agent_features;
        if (e.has_dual) {
          d["dual"] = e.dual;
          d["gradient"] = e.gradient;
          d["target_occupancy"] = e.target_occupancy;
          d["target_features"] = e.target_features;
        }
        return d;
      },
      py::arg("mdp"), py::arg("theta") = py::none(), py::arg("options") = py::none(),
      KeepDoc("The soft-optimal policy of theta . psi, its occupancy and (with an expert "
              "occupancy) the dual G(theta) and its gradient. Options:\n" +
              FieldsDoc(irl::DualOptions::Schema().Fields())));
  m.def(
      "minimize_dual",
      [](const TabularMdp& mdp, const std::optional<Eigen::VectorXd>& theta0) {
        const Eigen::VectorXd t0 = ThetaOr(mdp, theta0);
        irl::DualNewtonReport r;
        {
          ReleasedGil release;
          r = irl::MinimizeDualNewton(mdp, t0);
        }
        return NewtonDict(r);
      },
      py::arg("mdp"), py::arg("theta0") = py::none(),
      "G* and theta* by damped Newton (what the irl-tabular experiment uses for G*).");
  m.def(
      "run_reward_updates",
      [](const TabularMdp& mdp, const std::optional<Eigen::VectorXd>& theta0,
         const std::optional<double>& g_star, const std::optional<py::dict>& options,
         const py::kwargs& kw) {
        irl::RewardUpdateOptions o;
        SetOptions(irl::RewardUpdateOptions::Schema(), o, options.value_or(py::dict()), kw);
        const Eigen::VectorXd t0 = ThetaOr(mdp, theta0);
        irl::RewardUpdateReport r;
        {
          ReleasedGil release;
          double gs = 0.0;
          if (g_star) {
            gs = *g_star;
          } else {
            const irl::DualNewtonReport newton = irl::MinimizeDualNewton(mdp, t0);
            if (!newton.converged()) throw base::Error("G* not found: " + newton.BriefReport());
            gs = newton.dual;
          }
          r = irl::RunRewardUpdates(mdp, t0, gs, o);
        }
        return RewardReportDict(r);
      },
      py::arg("mdp"), py::arg("theta0") = py::none(), py::arg("g_star") = py::none(),
      py::arg("options") = py::none(),
      KeepDoc("Reward updates from theta0 (default zeros); G* by minimize_dual when not given. "
              "Returns the report with per-iteration records (iteration, dual, gap, "
              "gradient_norm, step, kl, seconds, ...). Options:\n" +
              FieldsDoc(irl::RewardUpdateOptions::Schema().Fields())));
}

}  // namespace rkhs::python
