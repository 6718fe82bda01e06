# Warnings on, and kept clean. Eigen and the other dependencies are system headers.
# Not enabled: -Wnull-dereference, -Warray-bounds and -Wmaybe-uninitialized, whose GCC 12
# diagnostics fire inside inlined Eigen code (fixed-size vectors with AVX-512 loads, aligned
# allocation) at our call sites and are false positives there.
function(rkhs_set_warnings target)
  target_compile_options(${target} INTERFACE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Wcast-align -Woverloaded-virtual -Wimplicit-fallthrough
    -Wno-maybe-uninitialized -Wno-array-bounds)
endfunction()
