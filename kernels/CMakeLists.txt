# kernels/ — OpenCL C 1.2 sources. The order of CKP_KERNEL_FILES is the order in which the host
# concatenates them into one program: the prologue first, then the op files.
set(CKP_KERNEL_FILES
  ckp_common.cl
  util.cl
  conv2d.cl
  graph.cl
  maps.cl
  winograd.cl
)
set(CKP_KERNEL_FILES ${CKP_KERNEL_FILES} PARENT_SCOPE)
set(CKP_KERNEL_DIR ${CMAKE_CURRENT_SOURCE_DIR} PARENT_SCOPE)

set(_deps "")
foreach(f IN LISTS CKP_KERNEL_FILES)
  list(APPEND _deps ${CMAKE_CURRENT_SOURCE_DIR}/${f})
endforeach()
string(REPLACE ";" "," _files_arg "${CKP_KERNEL_FILES}")
set(CKP_KERNELS_C ${CMAKE_CURRENT_BINARY_DIR}/ckp_kernels_embedded.c)
add_custom_command(
  OUTPUT ${CKP_KERNELS_C}
  COMMAND ${CMAKE_COMMAND} -DOUT=${CKP_KERNELS_C} -DSRC_DIR=${CMAKE_CURRENT_SOURCE_DIR}
          -DFILES=${_files_arg} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_kernels.cmake
  DEPENDS ${_deps} ${CMAKE_CURRENT_SOURCE_DIR}/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)
add_custom_target(ckp_kernels_embed DEPENDS ${CKP_KERNELS_C})
set(CKP_KERNELS_C ${CKP_KERNELS_C} PARENT_SCOPE)

# Kernel lint: each file, after the prologue, must compile as OpenCL C 1.2 with clang alone
# (no OpenCL runtime needed).
find_program(CKP_CLANG NAMES clang-15 clang-14 clang)
if(CKP_BUILD_TESTS AND CKP_CLANG)
  foreach(f IN LISTS CKP_KERNEL_FILES)
    if(NOT f STREQUAL "ckp_common.cl")
      add_test(NAME kernel_lint_${f}
        COMMAND ${CMAKE_COMMAND} -DCLANG=${CKP_CLANG} -DPROLOGUE=${CMAKE_CURRENT_SOURCE_DIR}/ckp_common.cl
                -DFILE=${CMAKE_CURRENT_SOURCE_DIR}/${f} -DTMP=${CMAKE_CURRENT_BINARY_DIR}/lint_${f}
                -P ${CMAKE_CURRENT_SOURCE_DIR}/lint_kernel.cmake)
      set_tests_properties(kernel_lint_${f} PROPERTIES LABELS unit)
    endif()
  endforeach()
endif()
