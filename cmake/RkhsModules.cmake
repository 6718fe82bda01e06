# rkhs_add_module(NAME SOURCES ... [PRIVATE_LIBS ...] [PUBLIC_LIBS ...])
#
# One library target rkhs_<NAME> (alias rkhs::<NAME>) per module: sources listed explicitly,
# position-independent, linked PUBLIC to the modules that src/modules.txt lists for it.
# Compile settings that must not leak (warnings, -march=native) are PRIVATE; what consumers need
# to be ABI compatible (Eigen's alignment) comes from rkhs_abi, which is PUBLIC.

# Reads src/modules.txt into RKHS_MODULE_DEPS_<m> (the direct dependencies of module m).
function(rkhs_read_module_graph file)
  file(STRINGS "${file}" lines)
  set(modules "")
  foreach(line IN LISTS lines)
    if(line MATCHES "^#" OR line STREQUAL "")
      continue()
    endif()
    string(REGEX MATCH "^([a-z_]+):(.*)$" _ "${line}")
    set(m "${CMAKE_MATCH_1}")
    string(STRIP "${CMAKE_MATCH_2}" deps)
    if(deps STREQUAL "")
      set(dep_list "")
    else()
      string(REPLACE " " ";" dep_list "${deps}")
    endif()
    set(RKHS_MODULE_DEPS_${m} "${dep_list}" PARENT_SCOPE)
    list(APPEND modules ${m})
  endforeach()
  set(RKHS_MODULES "${modules}" PARENT_SCOPE)
endfunction()

function(rkhs_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PRIVATE_LIBS;PUBLIC_LIBS" ${ARGN})
  if(NOT DEFINED RKHS_MODULE_DEPS_${name})
    message(FATAL_ERROR "module ${name} is not in src/modules.txt")
  endif()
  set(target rkhs_${name})
  add_library(${target} ${ARG_SOURCES})
  add_library(rkhs::${name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_include_directories(${target}
    PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    PRIVATE ${PROJECT_SOURCE_DIR}/src/${name})
  target_link_libraries(${target} PUBLIC rkhs_abi PRIVATE rkhs_private_options)
  foreach(dep IN LISTS RKHS_MODULE_DEPS_${name})
    target_link_libraries(${target} PUBLIC rkhs_${dep})
  endforeach()
  if(ARG_PUBLIC_LIBS)
    target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_LIBS})
  endif()
  if(ARG_PRIVATE_LIBS)
    target_link_libraries(${target} PRIVATE ${ARG_PRIVATE_LIBS})
  endif()
endfunction()
