# Warnings on, and kept clean. Eigen and the other dependencies are system headers.
# Not enabled: -Wnull-dereference, -Warray-bounds and -Wmaybe-uninitialized, whose GCC 12
# diagnostics fire inside inlined Eigen code (fixed-size vectors with AVX-512 loads, aligned
# allocation) at our call sites and are false positives there.
function(rkhs_set_warnings target)
  target_compile_options(${target} INTERFACE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Wcast-align -Woverloaded-virtual -Wimplicit-fallthrough -Wno-array-bounds
    $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  # GCC 12's avx512fintrin.h initialises `__m512d __Y = __Y;`, which -Wuninitialized reports at
  # every inlined AVX-512 intrinsic (GCC bug 105593, fixed in GCC 13).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} INTERFACE -Wno-uninitialized)
  endif()
endfunction()
