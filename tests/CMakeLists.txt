# tests/ — CMocka unit tests (C), OpenCL tests on PoCL, and the weights_tool pytest suite.
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)

set(CKP_TEST_ENV
  "POCL_CACHE_DIR=${CMAKE_BINARY_DIR}/pocl-cache"
  "ASAN_OPTIONS=detect_leaks=1:intercept_tls_get_addr=0:strict_string_checks=1"
  "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")

add_library(ckp_test_support STATIC unit/ckpw_builder.c)
target_include_directories(ckp_test_support PUBLIC unit ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(ckp_test_support PUBLIC checkerpose PkgConfig::CMOCKA m)

function(ckp_add_ctest name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE ckp_test_support)
  target_compile_options(${name} PRIVATE $<$<COMPILE_LANGUAGE:C>:${CKP_C_WARN_FLAGS}>)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS ${label} ENVIRONMENT "${CKP_TEST_ENV}")
endfunction()

ckp_add_ctest(test_weights unit unit/test_weights.c)
ckp_add_ctest(test_context opencl unit/test_context.c)
target_compile_definitions(test_context PRIVATE CKP_KERNEL_SOURCE_DIR="${PROJECT_SOURCE_DIR}/kernels")
add_test(NAME test_context_noplatform COMMAND test_context noplatform)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/empty_icd_dir)
set_tests_properties(test_context_noplatform PROPERTIES LABELS opencl
  ENVIRONMENT "${CKP_TEST_ENV};OCL_ICD_VENDORS=${CMAKE_CURRENT_BINARY_DIR}/empty_icd_dir")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/geometry/CMakeLists.txt)
  add_subdirectory(geometry)
endif()
