# Warnings on, and kept clean. Eigen and the other dependencies are system headers.
function(rkhs_set_warnings target)
  target_compile_options(${target} INTERFACE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Wcast-align -Woverloaded-virtual -Wnull-dereference -Wimplicit-fallthrough
    -Wno-maybe-uninitialized)
endfunction()
