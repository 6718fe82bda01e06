# One benchmark program per file, bench/bench_<topic>.cpp, linked to the modules it measures and
# the shared scenarios (tests/testing).
function(rkhs_add_bench name)
  cmake_parse_arguments(ARG "" "" "MODULES" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE rkhs_testing rkhs_private_options benchmark::benchmark
                                        OpenMP::OpenMP_CXX)
  foreach(m IN LISTS ARG_MODULES)
    target_link_libraries(${name} PRIVATE rkhs_${m})
  endforeach()
endfunction()

rkhs_add_bench(bench_kernels MODULES kernels)
rkhs_add_bench(bench_solvers MODULES eval envs)
rkhs_add_bench(bench_envs MODULES envs)
rkhs_add_bench(bench_policy MODULES policy envs)
rkhs_add_bench(bench_suite MODULES policy envs)
