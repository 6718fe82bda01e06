# The Python module `rkhs`: the extension rkhs._rkhs (pybind11) and the pure-Python parts of the
# package (spaces, the environment checker), laid out in ${CMAKE_BINARY_DIR}/python/rkhs so that
# PYTHONPATH=build/python imports it from the build tree, and installed by `cmake --install`.
#
# The binding sources are compiled without -march=native (rkhs_private_options is not linked
# here): only the libraries' own code is tuned to the build machine; what the extension needs to
# be ABI compatible with them (C++20, Eigen's alignment) comes from rkhs_abi.
set(RKHS_PYTHON_DIR ${CMAKE_BINARY_DIR}/python/rkhs)

pybind11_add_module(rkhs_python NO_EXTRAS
  bindings/module.cpp bindings/options.cpp bindings/kernels_eval.cpp bindings/envs.cpp
  bindings/policy.cpp bindings/python_env.cpp bindings/irl.cpp bindings/experiments.cpp)
set_target_properties(rkhs_python PROPERTIES
  OUTPUT_NAME _rkhs
  LIBRARY_OUTPUT_DIRECTORY ${RKHS_PYTHON_DIR})
target_include_directories(rkhs_python PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/bindings)
add_library(rkhs_python_warnings INTERFACE)
rkhs_set_warnings(rkhs_python_warnings)
target_link_libraries(rkhs_python PRIVATE rkhs_experiments rkhs_python_warnings)

# The pure-Python files, copied at configure time (CMake re-runs when one changes).
set(RKHS_PYTHON_FILES __init__.py spaces.py env_checker.py)
foreach(f IN LISTS RKHS_PYTHON_FILES)
  configure_file(rkhs/${f} ${RKHS_PYTHON_DIR}/${f} COPYONLY)
endforeach()

# `cmake --install`: PREFIX/lib/python3/dist-packages/rkhs (Debian's layout for site packages);
# set RKHS_PYTHON_INSTALL_DIR for another place (e.g. a venv's site-packages).
set(RKHS_PYTHON_INSTALL_DIR "lib/python3/dist-packages" CACHE STRING
    "where `cmake --install` puts the rkhs package (relative to CMAKE_INSTALL_PREFIX)")
install(TARGETS rkhs_python LIBRARY DESTINATION ${RKHS_PYTHON_INSTALL_DIR}/rkhs)
foreach(f IN LISTS RKHS_PYTHON_FILES)
  install(FILES rkhs/${f} DESTINATION ${RKHS_PYTHON_INSTALL_DIR}/rkhs)
endforeach()
