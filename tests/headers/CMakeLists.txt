# tests/headers/ — every public header compiles on its own, as C11 and as C++17 (label: unit).
#
# For each header of include/checkerpose/ (globbed at configure time with CONFIGURE_DEPENDS: the
# next build after a header is added re-runs the configure step, which gives it its entries) and
# the generated checkerpose_version.h of the build tree, two ctest entries run the project's
# compilers on a one-line translation unit
#     #include <checkerpose/NAME.h>
# with the warnings of the project's own sources, always as errors:
#   header_c_NAME    ${CMAKE_C_COMPILER}   -std=c11   -Wall -Wextra -Wpedantic ... -Werror
#   header_cxx_NAME  ${CMAKE_CXX_COMPILER} -std=c++17 -Wall -Wextra -Wpedantic ... -Werror
# The only include paths are the two include/ trees (source and build) and the OpenCL headers'
# directory (for checkerpose_cl.h, which includes <CL/cl.h>; nothing defines
# CL_TARGET_OPENCL_VERSION, so the header must choose one itself). A header that needs a declaration
# it does not include, or warns, fails its entry. header_check_selftest compiles a translation
# unit the flags must reject (an error, not a warning), so the entries cannot pass by not really
# compiling.

if(NOT CMAKE_C_COMPILER_ID MATCHES "GNU|Clang" OR NOT CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  message(STATUS "checkerpose: header tests skipped (they use GCC/Clang command lines)")
  return()
endif()

set(_hdr_src_inc ${PROJECT_SOURCE_DIR}/include)
set(_hdr_bin_inc ${PROJECT_BINARY_DIR}/include)
file(GLOB _hdr_files CONFIGURE_DEPENDS ${_hdr_src_inc}/checkerpose/*.h)
list(APPEND _hdr_files ${_hdr_bin_inc}/checkerpose/checkerpose_version.h)
list(SORT _hdr_files)

set(_hdr_c_flags -std=c11 ${CKP_C_WARN_FLAGS} -Werror -fsyntax-only)
set(_hdr_cxx_flags -std=c++17 ${CKP_WARN_FLAGS} -Werror -fsyntax-only)
list(REMOVE_DUPLICATES _hdr_c_flags)
list(REMOVE_DUPLICATES _hdr_cxx_flags)
set(_hdr_cl_inc "")
foreach(d IN LISTS OpenCL_INCLUDE_DIRS)
  # not a directory the compilers search anyway (-I/usr/include would reorder the C++ headers)
  if(NOT d IN_LIST CMAKE_C_IMPLICIT_INCLUDE_DIRECTORIES AND NOT d IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
    list(APPEND _hdr_cl_inc -I${d})
  endif()
endforeach()

# ckp_add_header_test(<lang: c|cxx> <test name> <translation unit>)
function(ckp_add_header_test lang name tu)
  if(lang STREQUAL "c")
    set(cc ${CMAKE_C_COMPILER})
    set(flags ${_hdr_c_flags})
  else()
    set(cc ${CMAKE_CXX_COMPILER})
    set(flags ${_hdr_cxx_flags})
  endif()
  add_test(NAME ${name} COMMAND ${cc} ${flags} -I${_hdr_src_inc} -I${_hdr_bin_inc} ${_hdr_cl_inc} ${tu})
  set_tests_properties(${name} PROPERTIES LABELS unit)
endfunction()

foreach(h IN LISTS _hdr_files)
  get_filename_component(file ${h} NAME)
  get_filename_component(stem ${h} NAME_WE)
  set(content "#include <checkerpose/${file}>\n")
  if(file STREQUAL "checkerpose_version.h")
    # Macros only: ISO C wants a declaration in a translation unit; this one also checks that the
    # version macro is an integer constant expression.
    string(APPEND content "typedef char ckp_version_check[CKP_VERSION_NUMBER > 0 ? 1 : -1];\n")
  endif()
  foreach(lang c cxx)
    if(lang STREQUAL "c")
      set(ext c)
    else()
      set(ext cpp)
    endif()
    file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/${stem}.${ext} CONTENT "${content}")
    ckp_add_header_test(${lang} header_${lang}_${stem} ${CMAKE_CURRENT_BINARY_DIR}/${stem}.${ext})
  endforeach()
endforeach()

# The harness itself: a translation unit with only macros must be an error ("ISO C forbids an
# empty translation unit", -Wpedantic made an error by -Werror; GCC and Clang word it alike).
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/selftest_empty.c
     CONTENT "#include <checkerpose/checkerpose_version.h>\n")
ckp_add_header_test(c header_check_selftest ${CMAKE_CURRENT_BINARY_DIR}/selftest_empty.c)
set_tests_properties(header_check_selftest PROPERTIES PASS_REGULAR_EXPRESSION "error: ISO C[^\n]*translation unit")
