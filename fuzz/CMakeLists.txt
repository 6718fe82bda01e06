# The readers of untrusted bytes, shared by the libFuzzer targets and the deterministic corpus
# test (tests/experiments/fuzz_corpus_test.cpp).
add_library(rkhs_fuzz_readers STATIC readers.cpp)
target_include_directories(rkhs_fuzz_readers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(rkhs_fuzz_readers PUBLIC rkhs_experiments rkhs_tabular
                                        PRIVATE rkhs_private_options)

# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DRKHS_FUZZ=ON, then e.g.
#   ./build-fuzz/fuzz/fuzz_csv -max_total_time=60 build-fuzz/fuzz/corpus_csv
# The whole build then carries -fsanitize=fuzzer-no-link (set at the top level) so the library
# code is instrumented for coverage.
if(RKHS_FUZZ)
  foreach(reader csv json toml)
    set(_readers csv json toml)
    list(FIND _readers ${reader} index)
    add_executable(fuzz_${reader} fuzz_target.cpp)
    target_compile_definitions(fuzz_${reader} PRIVATE RKHS_FUZZ_READER=${index})
    target_link_libraries(fuzz_${reader} PRIVATE rkhs_fuzz_readers rkhs_private_options)
    target_link_options(fuzz_${reader} PRIVATE -fsanitize=fuzzer)
  endforeach()
endif()
