// python/bindings/module.cpp — the extension module rkhs._rkhs: rkhs::Error as rkhs.Error (a
// ValueError carrying the C++ message), the thread count, and the binding groups.
#include <omp.h>
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <cstdint>

#include "options.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/limits.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_rkhs, m) {
  m.doc() =
      "rkhs-rl: kernel methods for reinforcement learning (C++20), from Python. NumPy arrays in "
      "and out; options are the C++ schemas' keys (see rkhs.option_fields); errors raise "
      "rkhs.Error with the C++ message.";
  m.attr("__version__") = RKHS_VERSION;  // project()'s version in CMakeLists.txt
  py::register_exception<rkhs::base::Error>(m, "Error", PyExc_ValueError);
  m.def(
      "set_num_threads",
      [](int n) {
        if (n < 1 || n > rkhs::base::kMaxThreads)
          throw rkhs::base::Error("threads = " + std::to_string(n) + ": must be in [1, " +
                                  std::to_string(rkhs::base::kMaxThreads) + "]");
        omp_set_num_threads(n);
      },
      py::arg("threads"),
      "OpenMP threads of the C++ code (results do not depend on it; `rkhs ... --threads`).");
  m.def(
      "get_num_threads", [] { return omp_get_max_threads(); },
      "OpenMP threads the C++ code uses (OMP_NUM_THREADS or the cores by default).");
  // For the tests of zero-copy inputs: the address the C++ side sees for a float64 matrix
  // argument (the same conversion every matrix parameter uses). A Fortran-ordered float64
  // array arrives without a copy; anything else is converted into a temporary.
  m.def(
      "_input_address",
      [](const Eigen::Ref<const Eigen::MatrixXd>& x) {
        return reinterpret_cast<std::uintptr_t>(x.data());
      },
      py::arg("x"));
  rkhs::python::BindOptionsRegistry(m);
  rkhs::python::BindKernelsAndEval(m);
  rkhs::python::BindEnvs(m);
  rkhs::python::BindPolicy(m);
  rkhs::python::BindIrl(m);
  rkhs::python::BindExperiments(m);
}
