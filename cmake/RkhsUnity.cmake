# rkhs_unity_build(TARGET) — unity builds whose batch files name their sources by RELATIVE path.
#
# With RKHS_UNITY_BUILD (ON by default) the target's .cpp sources are compiled in batches of
# RKHS_UNITY_BATCH_SIZE (16): one generated file per batch in <binary dir>/unity/<target>/ that
# #includes them, the sources themselves marked HEADER_FILE_ONLY. The Eigen, JSON and TOML code
# the sources of a batch share is then instantiated and optimized once per batch instead of once
# per file (docs/developer_guide.md, "Build time"). CMake's own UNITY_BUILD does the same but
# writes absolute paths into its batch files (CMake 3.25), so that another copy of the tree —
# the packaging test's `pip install` of a copy of the sources — misses the compiler cache on
# every batch; these batch files are byte-identical in every copy whose build folder sits at
# the same place relative to its sources (build/ in the tree).
#
# Sources with settings of their own (COMPILE_DEFINITIONS, COMPILE_OPTIONS,
# INCLUDE_DIRECTORIES, SKIP_UNITY_BUILD_INCLUSION) stay out of the batches and compile alone.
# The sources of one target must not define the same name twice at file scope, anonymous
# namespaces included (a batch is one translation unit). Call it after the target's sources and
# their properties are all set, in the directory that added them.
option(RKHS_UNITY_BUILD "Compile each target's sources in batches (unity builds)" ON)
set(RKHS_UNITY_BATCH_SIZE 16 CACHE STRING "Sources per unity batch")

function(rkhs_unity_build target)
  if(NOT RKHS_UNITY_BUILD)
    return()
  endif()
  get_target_property(sources ${target} SOURCES)
  get_target_property(source_dir ${target} SOURCE_DIR)
  get_target_property(binary_dir ${target} BINARY_DIR)
  set(out_dir ${binary_dir}/unity/${target})
  file(MAKE_DIRECTORY ${out_dir})
  set(batched "")
  set(batch_files "")
  set(content "")
  set(count 0)
  set(index 0)
  foreach(src IN LISTS sources)
    if(NOT src MATCHES "\\.cpp$")
      continue()
    endif()
    if(IS_ABSOLUTE "${src}")
      set(abs "${src}")
    else()
      set(abs "${source_dir}/${src}")
    endif()
    set(own "")
    foreach(prop IN ITEMS COMPILE_DEFINITIONS COMPILE_OPTIONS INCLUDE_DIRECTORIES
                          SKIP_UNITY_BUILD_INCLUSION)
      get_source_file_property(value "${abs}" ${prop})
      if(value)
        set(own TRUE)
      endif()
    endforeach()
    if(own)
      continue()
    endif()
    file(RELATIVE_PATH rel "${out_dir}" "${abs}")
    string(APPEND content "#include \"${rel}\"\n")
    list(APPEND batched "${abs}")
    math(EXPR count "${count} + 1")
    if(count EQUAL RKHS_UNITY_BATCH_SIZE)
      _rkhs_unity_write("${out_dir}/batch_${index}.cpp" "${content}")
      list(APPEND batch_files "${out_dir}/batch_${index}.cpp")
      math(EXPR index "${index} + 1")
      set(count 0)
      set(content "")
    endif()
  endforeach()
  if(count GREATER 0)
    _rkhs_unity_write("${out_dir}/batch_${index}.cpp" "${content}")
    list(APPEND batch_files "${out_dir}/batch_${index}.cpp")
  endif()
  if(batched)
    set_source_files_properties(${batched} PROPERTIES HEADER_FILE_ONLY ON)
    target_sources(${target} PRIVATE ${batch_files})
  endif()
endfunction()

# Writes `content` to `file` only when it differs (an unchanged batch is not rebuilt).
function(_rkhs_unity_write file content)
  set(old "")
  if(EXISTS "${file}")
    file(READ "${file}" old)
  endif()
  if(NOT old STREQUAL content)
    file(WRITE "${file}" "${content}")
  endif()
endfunction()
