# rkhs_testing: fixtures defined once and shared by tests and benchmarks:
# tiny environments, the conformance suite, temporary folders, error matchers. The shipped program
# links none of it (its demo data come from the library: rkhs/envs/synthetic_transitions.hpp).
add_library(rkhs_testing STATIC corridor.cpp spectra.cpp)
set_target_properties(rkhs_testing PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(rkhs_testing PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(rkhs_testing PUBLIC rkhs_envs PRIVATE rkhs_private_options)
rkhs_unity_build(rkhs_testing)
