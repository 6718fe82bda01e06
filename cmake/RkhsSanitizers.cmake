# RKHS_SANITIZE=address, undefined, or "address;undefined".
function(rkhs_set_sanitizers target)
  if(RKHS_SANITIZE)
    string(REPLACE ";" "," _list "${RKHS_SANITIZE}")
    foreach(_s IN LISTS RKHS_SANITIZE)
      if(NOT _s MATCHES "^(address|undefined)$")
        message(FATAL_ERROR "RKHS_SANITIZE: unsupported sanitizer '${_s}' (use address, undefined)")
      endif()
    endforeach()
    target_compile_options(${target} INTERFACE -fsanitize=${_list} -fno-omit-frame-pointer
                                               -fno-sanitize-recover=undefined)
    target_link_options(${target} INTERFACE -fsanitize=${_list})
  endif()
endfunction()
