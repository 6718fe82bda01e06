// python/bindings/module.cpp — the extension module rkhs._rkhs: rkhs::Error as rkhs.Error (a
// ValueError carrying the C++ message), the thread count, and the binding groups.
#include <omp.h>
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <cstdint>

#include "options.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/limits.hpp"
#include "rkhs/base/threads.hpp"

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
        rkhs::base::SetThreads(n);
      },
      py::arg("threads"),
      "Threads of the C++ code's parallel regions, process-wide: every Python thread's calls "
      "use them (rkhs::base::SetThreads, the owner `rkhs ... --threads` sets too; results do not "
      "depend on it).");
  m.def(
      "get_num_threads", [] { return rkhs::base::Threads(); },
      "Threads the C++ code's parallel regions use: set_num_threads's count, else "
      "OMP_NUM_THREADS or the cores.");
  // For the tests of the process-wide count: the team size of a parallel region of the toolkit
  // started by the calling thread, and the OpenMP count (what Eigen reads) inside a call.
  m.def("_threads_seen", [] {
    int team = 0, eigen = 0;
    {
      rkhs::python::ReleasedGil release;
      eigen = omp_get_max_threads();
#pragma omp parallel num_threads(rkhs::base::Threads())
      {
#pragma omp single
        team = omp_get_num_threads();
      }
    }
    return py::make_tuple(team, eigen);
  });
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
