// Kernels, Gram assembly, transitions and fixed-point KRR (rkhs.Kernel, rkhs.Transitions,
// rkhs.FixedPointKrr, rkhs.fit_q).
//
// Copies: matrix arguments are Eigen column-major views. A Fortran-ordered (column-major)
// float64 array is passed without a copy; a C-ordered one (NumPy's default) or another dtype is
// converted into a temporary first (n x d numbers, small next to the n x m Gram it feeds).
// Outputs are allocated as Fortran-ordered NumPy arrays and written in place (no copy), or
// written into `out=` when given.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <limits>
#include <type_traits>

#include "options.hpp"
#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::python {
namespace {

using Matrix = Eigen::MatrixXd;
using ConstRef = Eigen::Ref<const Eigen::MatrixXd>;
using FArray = py::array_t<double, py::array::f_style>;
using KrrOptions = eval::FixedPointKrr::Options;

// A Fortran-ordered float64 array of rows x cols, or `out` after checking it is one.
FArray OutputArray(const py::object& out, Eigen::Index rows, Eigen::Index cols) {
  if (out.is_none()) return FArray({rows, cols});
  if (!py::isinstance<py::array>(out))
    throw base::Error("out: expected a numpy array, got " +
                      std::string(py::str(py::type::handle_of(out).attr("__name__"))));
  py::array a = py::reinterpret_borrow<py::array>(out);
  if (!a.dtype().is(py::dtype::of<double>()) || a.ndim() != 2 ||
      !(a.flags() & py::array::f_style) || !a.writeable())
    throw base::Error(
        "out: must be a writeable Fortran-ordered float64 array (numpy.empty((n, m), order='F'))");
  if (a.shape(0) != rows || a.shape(1) != cols)
    throw base::Error("out: shape (" + std::to_string(a.shape(0)) + ", " +
                      std::to_string(a.shape(1)) + "), expected (" + std::to_string(rows) + ", " +
                      std::to_string(cols) + ")");
  return py::reinterpret_borrow<FArray>(out);
}

Eigen::Map<Matrix> MapOf(FArray& a) {
  return Eigen::Map<Matrix>(a.mutable_data(), a.shape(0), a.shape(1));
}

kernels::KernelParams KernelParamsOf(const py::object& type, const py::dict& kwargs) {
  kernels::KernelParams p;
  py::dict options;
  if (!type.is_none()) options["type"] = type;
  SetOptions(kernels::KernelParams::Schema(), p, options, kwargs);
  return p;
}

// A Transitions from arrays (copied into the C++ layout) and validated.
// Actions as ints, each element checked (2**40 and 1.5 are refused, not cut to 0 and 1).
Eigen::VectorXi ActionVector(const py::handle& value, const std::string& name) {
  const std::vector<std::int64_t> v = IntegerArray(value, name, 0, std::numeric_limits<int>::max());
  Eigen::VectorXi out(static_cast<Eigen::Index>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i)
    out[static_cast<Eigen::Index>(i)] = static_cast<int>(v[i]);
  return out;
}

base::Transitions MakeTransitions(const ConstRef& states, const py::object& actions,
                                  const Eigen::VectorXd& rewards, const ConstRef& next_states,
                                  const Eigen::VectorXd& done, const py::object& next_actions,
                                  const std::optional<Matrix>& next_action_probs,
                                  std::optional<int> num_actions) {
  base::Transitions t;
  t.states = states;
  t.actions = ActionVector(actions, "actions");
  t.rewards = rewards;
  t.next_states = next_states;
  t.done = done;
  if (!next_actions.is_none()) t.next_actions = ActionVector(next_actions, "next_actions");
  if (next_action_probs) t.next_action_probs = *next_action_probs;
  if (num_actions) {
    t.num_actions = *num_actions;
  } else if (t.has_next_action_probs()) {
    t.num_actions = static_cast<int>(t.next_action_probs.cols());
  } else {
    int largest = t.actions.size() ? t.actions.maxCoeff() : 0;
    if (t.has_next_actions()) largest = std::max(largest, t.next_actions.maxCoeff());
    t.num_actions = largest + 1;
  }
  t.Validate();
  return t;
}

// A fitted FixedPointKrr with the kernel it was fitted with (Predict needs no kernel, but the
// Python object reports it).
struct PyKrr {
  eval::FixedPointKrr krr;
  kernels::KernelParams kernel;
  bool fitted = false;
};

// SolveReport's fields as Python reads them, in order: the class's attributes and to_dict() both
// come from this one list (visit(name, member pointer)).
template <typename Visit>
void ForEachReportField(Visit&& visit) {
  using R = eval::SolveReport;
  visit("solver", &R::solver);
  visit("termination", &R::termination);
  visit("converged", &R::converged);
  visit("iterations", &R::iterations);
  visit("relative_residual", &R::relative_residual);
  visit("seconds", &R::seconds);
  visit("assembly_seconds", &R::assembly_seconds);
  visit("condition_estimate", &R::condition_estimate);
  visit("spectral_radius", &R::spectral_radius);
  visit("eta", &R::eta);
  visit("predicted_iterations", &R::predicted_iterations);
  visit("single_precision_residual", &R::single_precision_residual);
  visit("landmarks", &R::landmarks);
  visit("preconditioner", &R::preconditioner);
  visit("preconditioner_seconds", &R::preconditioner_seconds);
  visit("preconditioner_applies", &R::preconditioner_applies);
  visit("nonzeros", &R::nonzeros);
  visit("symbolic_reused", &R::symbolic_reused);
  visit("kernel_evaluations", &R::kernel_evaluations);
  visit("message", &R::message);
}

// The termination as its name ("converged", ...), as both the attribute and to_dict() give it.
std::string TerminationName(eval::Termination t) { return std::string(base::EnumName(t)); }

// A field's Python value: the termination by TerminationName, the others as they are.
template <typename T>
py::object ReportValue(const T& value) {
  if constexpr (std::is_same_v<T, eval::Termination>) {
    return py::str(TerminationName(value));
  } else {
    return py::cast(value);
  }
}

py::dict ReportDict(const eval::SolveReport& r) {
  py::dict d;
  ForEachReportField([&](const char* name, auto member) { d[name] = ReportValue(r.*member); });
  return d;
}

void CheckFitted(const PyKrr& k) {
  if (!k.fitted) throw base::Error("FixedPointKrr: not fitted (call fit first)");
  if (!k.krr.report().converged)
    throw base::Error("FixedPointKrr: the last fit did not converge (" +
                      k.krr.report().BriefReport() + "); its coefficients are not usable");
}

}  // namespace

void BindKernelsAndEval(py::module_& m) {
  // ---- kernels ----
  const std::string kernel_fields = FieldsDoc(kernels::KernelParams::Schema().Fields());
  py::class_<kernels::Kernel>(
      m, "Kernel",
      KeepDoc("A positive-definite kernel on R^d (rkhs::kernels::Kernel).\n\n"
              "Kernel(type='gaussian', **params); params:\n" +
              kernel_fields))
      .def(py::init([](const py::object& type, const py::kwargs& kw) {
             return kernels::Kernel(KernelParamsOf(type, kw));
           }),
           py::arg("type") = py::none())
      .def_property_readonly(
          "params",
          [](const kernels::Kernel& k) {
            return OptionsDict(kernels::KernelParams::Schema(), k.params());
          },
          "Every parameter as a dict (the [kernel] keys of a config).")
      .def_property_readonly(
          "type", [](const kernels::Kernel& k) { return std::string(base::EnumName(k.type())); })
      .def(
          "__call__",
          [](const kernels::Kernel& k, const Eigen::VectorXd& x, const Eigen::VectorXd& y) {
            return k(x, y);
          },
          py::arg("x"), py::arg("y"), "k(x, y) for two points of the same dimension.")
      .def(
          "gram",
          [](const kernels::Kernel& k, const ConstRef& X, const std::optional<ConstRef>& Y,
             const py::object& out) {
            const ConstRef& Yr = Y ? *Y : X;
            FArray g = OutputArray(out, X.rows(), Yr.rows());
            auto G = MapOf(g);
            {
              ReleasedGil release;
              k.Gram(X, Yr, G);
            }
            return g;
          },
          py::arg("X"), py::arg("Y") = py::none(), py::arg("out") = py::none(),
          "G[i, j] = k(X[i], Y[j]) (Y = X if omitted): points are rows. Returns a Fortran-ordered "
          "float64 array, written in place (or into `out`, which must be a Fortran-ordered "
          "float64 array of the right shape). Fortran-ordered float64 X and Y are read without a "
          "copy; other layouts are converted first. The GIL is released while it runs.")
      .def("__repr__", [](const kernels::Kernel& k) {
        std::string r = "rkhs.Kernel(";
        bool first = true;
        for (const auto& [key, text] : kernels::KernelParams::Schema().Values(k.params())) {
          r += (first ? "" : ", ") + key + "=" + text;
          first = false;
        }
        return r + ")";
      });

  // ---- transitions ----
  py::class_<base::Transitions>(
      m, "Transitions",
      "n transitions (s, a, r, s', done[, a'][, pi(.|s')]) (docs/interfaces.md 'Transitions CSV'). "
      "The arrays are copied into the C++ layout and validated (rkhs.Error names the field). "
      "Attributes are read-only NumPy views of the C++ storage.")
      .def(py::init(&MakeTransitions), py::arg("states"), py::arg("actions"), py::arg("rewards"),
           py::arg("next_states"), py::arg("done"), py::arg("next_actions") = py::none(),
           py::arg("next_action_probs") = py::none(), py::arg("num_actions") = py::none())
      .def_readonly("states", &base::Transitions::states)
      .def_readonly("actions", &base::Transitions::actions)
      .def_readonly("rewards", &base::Transitions::rewards)
      .def_readonly("next_states", &base::Transitions::next_states)
      .def_readonly("done", &base::Transitions::done)
      .def_property_readonly("next_actions",
                             [](const base::Transitions& t) -> py::object {
                               if (!t.has_next_actions()) return py::none();
                               return py::cast(t.next_actions);
                             })
      .def_property_readonly("next_action_probs",
                             [](const base::Transitions& t) -> py::object {
                               if (!t.has_next_action_probs()) return py::none();
                               return py::cast(t.next_action_probs);
                             })
      .def_readonly("num_actions", &base::Transitions::num_actions)
      .def("__len__", [](const base::Transitions& t) { return t.size(); })
      .def_property_readonly("dim", &base::Transitions::dim)
      .def("__repr__", [](const base::Transitions& t) {
        return "rkhs.Transitions(n=" + std::to_string(t.size()) +
               ", dim=" + std::to_string(t.dim()) +
               ", num_actions=" + std::to_string(t.num_actions) + ")";
      });
  m.def("read_transitions_csv", &base::ReadTransitionsCsv, py::arg("path"),
        "Reads docs/interfaces.md's transitions CSV (rkhs.Error names the file and line).");
  m.def("write_transitions_csv", &base::WriteTransitionsCsv, py::arg("path"), py::arg("data"),
        py::arg("comment") = "",
        "Writes the transitions CSV (17 significant digits; written to PATH.tmp, then renamed).");

  // ---- fixed-point KRR ----
  py::class_<eval::SolveReport> report_class(
      m, "SolveReport", "What a fixed-point KRR solve did (rkhs::eval::SolveReport).");
  ForEachReportField([&report_class](const char* name, auto member) {
    using T = std::remove_cvref_t<decltype(std::declval<const eval::SolveReport&>().*member)>;
    if constexpr (std::is_same_v<T, eval::Termination>) {
      report_class.def_property_readonly(
          name, [member](const eval::SolveReport& r) { return TerminationName(r.*member); },
          "converged | max-iterations | refused-ill-conditioned | refused-divergent | "
          "numerical-failure");
    } else {
      report_class.def_readonly(name, member);
    }
  });
  report_class.def("to_dict", &ReportDict).def("__repr__", &eval::SolveReport::BriefReport);

  const std::string krr_fields = FieldsDoc(KrrOptions::Schema().Fields());
  py::class_<PyKrr>(
      m, "FixedPointKrr",
      KeepDoc("Policy evaluation by fixed-point kernel ridge regression "
              "(rkhs::eval::FixedPointKrr): beta = (K + lambda n I - gamma C)^-1 r.\n\n"
              "FixedPointKrr(options=None, **options); `lambda` is written `lambda_` "
              "as a keyword. Options:\n" +
              krr_fields))
      .def(py::init([](const std::optional<py::dict>& options, const py::kwargs& kw) {
             KrrOptions o;
             SetOptions(KrrOptions::Schema(), o, options.value_or(py::dict()), kw);
             return PyKrr{eval::FixedPointKrr(o), {}, false};
           }),
           py::arg("options") = py::none())
      .def_property_readonly(
          "options",
          [](const PyKrr& k) { return OptionsDict(KrrOptions::Schema(), k.krr.options()); })
      .def(
          "fit",
          [](PyKrr& k, const base::Transitions& data, const kernels::Kernel& kernel) {
            const kernels::StateActionKernel sak(kernel, data.num_actions);
            eval::SolveReport report;
            {
              ReleasedGil release;
              report = k.krr.Fit(data, sak);  // throws on invalid input: nothing is marked fitted
            }
            k.kernel = kernel.params();
            k.fitted = true;
            return report;
          },
          py::arg("data"), py::arg("kernel") = kernels::Kernel(),
          "Fits Q_hat on `data` with the state kernel `kernel` (times [a == a']); returns the "
          "SolveReport. The GIL is released while it runs. Invalid input raises rkhs.Error; a "
          "numerical failure is the report's termination.")
      .def_property_readonly("report", [](const PyKrr& k) { return k.krr.report(); })
      .def(
          "predict",
          [](const PyKrr& k, const ConstRef& states, const Eigen::VectorXi& actions) {
            CheckFitted(k);
            ReleasedGil release;
            return k.krr.Predict(states, actions);
          },
          py::arg("states"), py::arg("actions"), "Q_hat(s_i, a_i) at raw states.")
      .def(
          "predict_all_actions",
          [](const PyKrr& k, const ConstRef& states) {
            CheckFitted(k);
            ReleasedGil release;
            return k.krr.PredictAllActions(states);
          },
          py::arg("states"), "Q_hat(s_i, a) for every action: n x A.")
      .def_property_readonly(
          "coefficients", [](const PyKrr& k) { return k.krr.expansion().coefficients; },
          "beta (one per centre; in the input order of the training pairs, or per landmark).")
      .def_property_readonly(
          "centers", [](const PyKrr& k) { return k.krr.expansion().centers; },
          "The expansion's centres in standardized coordinates (m x d).")
      .def_property_readonly("center_actions",
                             [](const PyKrr& k) { return k.krr.expansion().center_actions; })
      .def_property_readonly(
          "kernel",
          [](const PyKrr& k) { return OptionsDict(kernels::KernelParams::Schema(), k.kernel); })
      .def(
          "rkhs_norm",
          [](const PyKrr& k) {
            CheckFitted(k);
            return std::sqrt(std::max(0.0, k.krr.expansion().RkhsNormSquared()));
          },
          "||Q_hat||_H.");

  m.def(
      "fit_q",
      [](const py::object& data, const py::object& kernel, const std::optional<py::dict>& options,
         const py::kwargs& kw) {
        base::Transitions owned;
        const base::Transitions* t = nullptr;
        if (py::isinstance<py::str>(data) || py::hasattr(data, "__fspath__")) {
          owned = base::ReadTransitionsCsv(py::str(data));
          t = &owned;
        } else if (py::isinstance<base::Transitions>(data)) {
          t = &py::cast<const base::Transitions&>(data);
        } else {
          throw base::Error("data = " + base::Excerpt(std::string(py::str(data))) +
                            ": expected an rkhs.Transitions or the path of a transitions CSV "
                            "(got " +
                            std::string(py::str(py::type::handle_of(data).attr("__name__"))) + ")");
        }
        KrrOptions o;
        // As `rkhs fit-q`: the expected form when pi(.|s') is present, else the sampled form.
        o.next_action = t->has_next_action_probs() ? eval::NextActionForm::kExpected
                                                   : eval::NextActionForm::kSampled;
        SetOptions(KrrOptions::Schema(), o, options.value_or(py::dict()), kw);
        kernels::KernelParams kp;
        if (py::isinstance<kernels::Kernel>(kernel)) {
          kp = py::cast<const kernels::Kernel&>(kernel).params();
        } else if (py::isinstance<py::dict>(kernel)) {
          SetOptions(kernels::KernelParams::Schema(), kp, py::reinterpret_borrow<py::dict>(kernel));
        } else if (!kernel.is_none()) {
          throw base::Error("kernel: expected an rkhs.Kernel or a dict of [kernel] keys");
        }
        PyKrr k{eval::FixedPointKrr(o), kp, true};
        const kernels::StateActionKernel sak(kernels::Kernel(kp), t->num_actions);
        {
          ReleasedGil release;
          k.krr.Fit(*t, sak);
        }
        return k;
      },
      py::arg("data"), py::arg("kernel") = py::none(), py::arg("options") = py::none(),
      KeepDoc("Fixed-point KRR as `rkhs fit-q` does it: `data` is an rkhs.Transitions or a "
              "transitions CSV path, `kernel` an rkhs.Kernel or a dict of [kernel] keys (default "
              "Gaussian, bandwidth 1); next_action defaults to expected when the data carry "
              "pi(.|s'), else sampled. Returns the fitted rkhs.FixedPointKrr (its .report says "
              "how the solve ended). Options:\n" +
              krr_fields));
}

}  // namespace rkhs::python
