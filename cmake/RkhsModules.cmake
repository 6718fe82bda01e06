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

# Precompiled headers of the library modules (the heaviest headers, parsed once instead of in
# every source file). A precompiled header is used only by compilations with the same flags, so
# there are two: one for the modules compiled with OpenMP and one for those without (base, rl,
# envs); rkhs_add_module picks the right one (REUSE_FROM).
set(RKHS_PCH_HEADERS <Eigen/Dense> <Eigen/Sparse> <nlohmann/json.hpp> <algorithm> <cmath>
                     <functional> <map> <memory> <optional> <random> <sstream> <string>
                     <vector>)
function(rkhs_add_pch_target name with_openmp)
  add_library(${name} OBJECT ${PROJECT_SOURCE_DIR}/cmake/pch_stub.cpp)
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(${name} PRIVATE rkhs_abi rkhs_private_options Eigen3::Eigen
                                        nlohmann_json::nlohmann_json)
  if(with_openmp)
    target_link_libraries(${name} PRIVATE OpenMP::OpenMP_CXX)
  endif()
  target_precompile_headers(${name} PRIVATE ${RKHS_PCH_HEADERS})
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
  # The header (nlohmann/json) the precompiled header holds must be on the include path.
  target_link_libraries(${target} PRIVATE nlohmann_json::nlohmann_json)
endfunction()

# Attaches the matching precompiled header to every module (after all are defined, when their
# OpenMP use is known from the link graph).
function(rkhs_use_module_pch)
  if(NOT TARGET rkhs_pch_openmp)
    rkhs_add_pch_target(rkhs_pch_openmp ON)
    rkhs_add_pch_target(rkhs_pch_plain OFF)
  endif()
  foreach(m IN LISTS ARGN)
    set(uses_openmp OFF)
    set(queue rkhs_${m})
    set(seen "")
    while(queue)
      list(POP_FRONT queue t)
      if(t IN_LIST seen)
        continue()
      endif()
      list(APPEND seen ${t})
      get_target_property(libs ${t} LINK_LIBRARIES)
      get_target_property(ilibs ${t} INTERFACE_LINK_LIBRARIES)
      foreach(l IN LISTS libs ilibs)
        if(l STREQUAL "OpenMP::OpenMP_CXX")
          set(uses_openmp ON)
        elseif(l MATCHES "^rkhs_[a-z_]+$" AND TARGET ${l})
          list(APPEND queue ${l})
        endif()
      endforeach()
    endwhile()
    if(uses_openmp)
      target_precompile_headers(rkhs_${m} REUSE_FROM rkhs_pch_openmp)
    else()
      target_precompile_headers(rkhs_${m} REUSE_FROM rkhs_pch_plain)
    endif()
  endforeach()
endfunction()
