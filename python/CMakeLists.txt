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
rkhs_unity_build(rkhs_python)

# The pure-Python files, copied at configure time (CMake re-runs when one changes); py.typed marks
# the package as typed (PEP 561).
set(RKHS_PYTHON_FILES __init__.py spaces.py spec.py env_checker.py gym.py py.typed)
foreach(f IN LISTS RKHS_PYTHON_FILES)
  configure_file(rkhs/${f} ${RKHS_PYTHON_DIR}/${f} COPYONLY)
endforeach()

# The type stub _rkhs.pyi, written from the built extension's signatures and docstrings
# (gen_stubs.py) after each link. Not in sanitized builds, whose extension loads only with the
# sanitizer runtimes preloaded.
# RKHS_PYTHON_STUBS also tells tests/ whether the stub and packaging tests apply.
set(RKHS_PYTHON_STUBS OFF)
if(NOT RKHS_SANITIZE AND NOT RKHS_FUZZ)
  set(RKHS_PYTHON_STUBS ON)
  add_custom_command(TARGET rkhs_python POST_BUILD
    COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/gen_stubs.py
            $<TARGET_FILE:rkhs_python> ${RKHS_PYTHON_DIR}/_rkhs.pyi
    COMMENT "Writing the type stub python/rkhs/_rkhs.pyi"
    VERBATIM)
endif()
set(RKHS_PYTHON_STUBS ${RKHS_PYTHON_STUBS} PARENT_SCOPE)

# `cmake --install`: PREFIX/<the target Python's platlib relative to its prefix>/rkhs, e.g.
# lib/python3.11/dist-packages for Debian's python3, so that with --prefix /usr/local Debian's
# python3 finds it (its default scheme, posix_local, puts site packages under sys.prefix/local), and
# lib/python3.11/site-packages for a venv's python. Set RKHS_PYTHON_INSTALL_DIR for another place.
execute_process(
  COMMAND ${Python_EXECUTABLE} -c "import os, sys, sysconfig
base = sys.prefix
if getattr(sysconfig, 'get_default_scheme', str)() == 'posix_local':
    base = os.path.join(base, 'local')
print(os.path.relpath(sysconfig.get_path('platlib'), base), end='')"
  OUTPUT_VARIABLE rkhs_python_platlib RESULT_VARIABLE rkhs_python_platlib_result)
if(NOT rkhs_python_platlib_result EQUAL 0 OR rkhs_python_platlib MATCHES "^\\.\\.")
  message(FATAL_ERROR "Could not find the site packages of ${Python_EXECUTABLE}: ${rkhs_python_platlib}")
endif()
if(RKHS_PYTHON_INSTALL_DIR STREQUAL "lib/python3/dist-packages")
  # The earlier fixed default, cached in existing build folders: not on Debian python3's sys.path
  # under /usr/local.
  unset(RKHS_PYTHON_INSTALL_DIR CACHE)
endif()
set(RKHS_PYTHON_INSTALL_DIR "${rkhs_python_platlib}" CACHE STRING
    "where `cmake --install` puts the rkhs package (relative to CMAKE_INSTALL_PREFIX)")
install(TARGETS rkhs_python LIBRARY DESTINATION ${RKHS_PYTHON_INSTALL_DIR}/rkhs)
foreach(f IN LISTS RKHS_PYTHON_FILES)
  install(FILES rkhs/${f} DESTINATION ${RKHS_PYTHON_INSTALL_DIR}/rkhs)
endforeach()
if(RKHS_PYTHON_STUBS)
  install(FILES ${RKHS_PYTHON_DIR}/_rkhs.pyi DESTINATION ${RKHS_PYTHON_INSTALL_DIR}/rkhs)
endif()
