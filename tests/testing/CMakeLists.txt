# rkhs_testing: scenarios defined once and shared by tests, benchmarks and the program's
# demo-eval (STYLE.md point 11): generated data sets, tiny environments.
add_library(rkhs_testing STATIC synthetic_data.cpp corridor.cpp)
set_target_properties(rkhs_testing PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(rkhs_testing PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(rkhs_testing PUBLIC rkhs_envs PRIVATE rkhs_private_options)
