find_package(GTest REQUIRED)
include(GoogleTest)
# One test executable per file: tests/<module>_test.cpp. Files named *_slow_test.cpp get
# the CTest label "slow" (statistical learning tests) and are excluded from the default run
# with `ctest -LE slow`.
file(GLOB RKHS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
foreach(src IN LISTS RKHS_TEST_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rkhs_core GTest::gtest GTest::gtest_main)
  if(TARGET rkhs_envs)
    target_link_libraries(${name} PRIVATE rkhs_envs)
  endif()
  if(name MATCHES "^experiments_" AND TARGET rkhs_experiments)
    target_link_libraries(${name} PRIVATE rkhs_experiments)
  endif()
  target_compile_definitions(${name} PRIVATE RKHS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                              RKHS_BINARY_DIR="${PROJECT_BINARY_DIR}")
  if(name MATCHES "_slow_test$")
    gtest_discover_tests(${name} TEST_PREFIX "${name}." PROPERTIES LABELS slow DISCOVERY_TIMEOUT 60)
  else()
    gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 60)
  endif()
endforeach()
