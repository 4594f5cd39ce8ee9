# tests/ — CMocka unit tests (C), OpenCL tests on PoCL, and the weights_tool pytest suite.
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
if(NOT CKP_PYTHON AND EXISTS ${PROJECT_SOURCE_DIR}/.venv/bin/python)
  set(CKP_PYTHON ${PROJECT_SOURCE_DIR}/.venv/bin/python)
endif()

set(CKP_POCL_CACHE_DIR "${CMAKE_BINARY_DIR}/pocl-cache" CACHE PATH "PoCL kernel cache used by the tests")
set(CKP_TEST_ENV
  "POCL_CACHE_DIR=${CKP_POCL_CACHE_DIR}"
  "ASAN_OPTIONS=detect_leaks=1:intercept_tls_get_addr=0:strict_string_checks=1"
  "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")

add_library(ckp_test_support STATIC unit/ckpw_builder.c unit/net_outs.c)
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
ckp_add_ctest(test_threads opencl unit/test_threads.c)
find_package(Threads REQUIRED)
target_link_libraries(test_threads PRIVATE Threads::Threads)
target_compile_definitions(test_context PRIVATE CKP_KERNEL_SOURCE_DIR="${PROJECT_SOURCE_DIR}/kernels")
add_test(NAME test_context_noplatform COMMAND test_context noplatform)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/empty_icd_dir)
set_tests_properties(test_context_noplatform PROPERTIES LABELS opencl
  ENVIRONMENT "${CKP_TEST_ENV};OCL_ICD_VENDORS=${CMAKE_CURRENT_BINARY_DIR}/empty_icd_dir")

add_subdirectory(geometry)
add_subdirectory(bench)
add_subdirectory(headers)

# No tracked file refers to material outside the repository (tests/check_standalone.sh).
add_test(NAME repo_standalone COMMAND bash ${PROJECT_SOURCE_DIR}/tests/check_standalone.sh)
set_tests_properties(repo_standalone PROPERTIES LABELS unit)

# The exported CMake package and the pkg-config file, used by a separate C++ project.
add_test(NAME package_consumer
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/package_consumer
          -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package_consumer -P ${CMAKE_CURRENT_SOURCE_DIR}/package_consumer/run_consumer.cmake)
set_tests_properties(package_consumer PROPERTIES LABELS integration ENVIRONMENT "${CKP_TEST_ENV}")

# weights_tool (pytest) and the Python <-> C integration tests. They need a Python with torch
# and weights_tool installed (the README's set-up makes .venv); a missing one is a configure
# error, not a silent skip.
option(CKP_PYTHON_TESTS "Run the weights_tool and Python<->C integration tests" ON)

# One ctest entry running a pytest file of tests/integration/ against the built `checkerpose`
# tool (CKP_CLI) with its own scratch directory CKP_WORK = build/tests/<work>; timeout 0 = ctest's
# default.
function(ckp_add_cli_pytest name file work timeout)
  add_test(NAME ${name}
    COMMAND ${CKP_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/integration/${file})
  set_tests_properties(${name} PROPERTIES LABELS integration
    ENVIRONMENT "${CKP_TEST_ENV};CKP_CLI=$<TARGET_FILE:checkerpose_cli>;CKP_WORK=${CMAKE_CURRENT_BINARY_DIR}/${work}")
  if(timeout)
    set_tests_properties(${name} PROPERTIES TIMEOUT ${timeout})
  endif()
endfunction()

if(CKP_PYTHON_TESTS)
  if(NOT CKP_PYTHON)
    message(FATAL_ERROR "CKP_PYTHON_TESTS is ON but no Python was given: run the README set-up "
                        "(it creates .venv) or pass -DCKP_PYTHON=... or -DCKP_PYTHON_TESTS=OFF")
  endif()
  execute_process(COMMAND ${CKP_PYTHON} -c "import torch, numpy, checkerpose_weights"
                  RESULT_VARIABLE _py_ok OUTPUT_QUIET ERROR_QUIET)
  if(NOT _py_ok EQUAL 0)
    message(FATAL_ERROR "${CKP_PYTHON} cannot import torch, numpy and checkerpose_weights "
                        "(pip install -e weights_tool in that environment)")
  endif()
  add_test(NAME weights_tool_pytest
    COMMAND ${CKP_PYTHON} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/weights_tool/tests)
  set_tests_properties(weights_tool_pytest PROPERTIES LABELS python ENVIRONMENT "${CKP_TEST_ENV}")
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/integration)
    # One ctest entry per integration file (they run in parallel under ctest -j), each with its
    # own scratch directory.
    foreach(_it roundtrip network knn_fixtures obj_ids cli_usage format_versions)
      ckp_add_cli_pytest(python_c_${_it} test_${_it}.py work_${_it} 0)
    endforeach()
    # The C++/OpenCV demo against `checkerpose estimate` on the shipped sample (examples/).
    if(TARGET checkerpose_demo)
      ckp_add_cli_pytest(cpp_demo_sample test_cpp_demo.py work_cpp_demo 0)
      set_property(TEST cpp_demo_sample APPEND PROPERTY ENVIRONMENT
                   "CKP_DEMO=$<TARGET_FILE:checkerpose_demo>")
    endif()
  endif()
endif()
# Every kernel file builds on the device with -Werror under each tuning row (no warnings reach
# the terminal through the driver).
ckp_add_ctest(test_kernel_warnings opencl unit/test_kernel_warnings.c)
add_test(NAME first_run_quiet COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/integration/first_run_quiet.sh
         $<TARGET_FILE:checkerpose_cli> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/first_run_quiet)
set_tests_properties(first_run_quiet PROPERTIES LABELS integration TIMEOUT 300)
ckp_add_ctest(test_conv opencl unit/test_conv.c)
ckp_add_ctest(test_graph_ops opencl unit/test_graph_ops.c)
ckp_add_ctest(test_map_ops opencl unit/test_map_ops.c)
ckp_add_ctest(test_knn unit unit/test_knn.c)
# The PnP solvers against the truth of synthetic scenes (no OpenCV; test_pnp has the OpenCV oracle).
ckp_add_ctest(test_pnp_truth unit unit/test_pnp_truth.c)
# Keypoint confidence and sub-cell decoding against formulas written out in the test.
ckp_add_ctest(test_decode unit unit/test_decode.c)
ckp_add_ctest(test_object_meta opencl unit/test_object_meta.c)
# FLANN reporting failure (wrapped at link time): CKP_E_INTERNAL from ckp__knn_build and
# ckp_model_create, nothing leaked. Only the FLANN build calls FLANN.
if(CKP_WITH_FLANN)
  ckp_add_ctest(test_knn_faults unit unit/test_knn_faults.c)
  target_link_options(test_knn_faults PRIVATE
    "LINKER:--wrap=flann_build_index_float,--wrap=flann_find_nearest_neighbors_index_float")
endif()

# Images, PNG and the RoI crop (lib/image.c, lib/crop.c).
find_package(PNG REQUIRED)
ckp_add_ctest(test_image unit unit/test_image.c)
target_link_libraries(test_image PRIVATE PNG::PNG)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_executable(test_crop_opencv unit/test_crop_opencv.cpp)
target_link_libraries(test_crop_opencv PRIVATE ckp_test_support ${OpenCV_LIBS})
target_include_directories(test_crop_opencv PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_options(test_crop_opencv PRIVATE ${CKP_WARN_FLAGS})
add_test(NAME test_crop_opencv COMMAND test_crop_opencv)
set_tests_properties(test_crop_opencv PROPERTIES LABELS unit ENVIRONMENT "${CKP_TEST_ENV}")

# The shipped demo model on its regenerated synthetic test split: C vs PyTorch + OpenCV, the model
# card's figures, the README sample (tests/integration/test_demo_model.py); and `checkerpose
# bop-run` on a generated BOP split (tests/integration/test_bop.py).
if(CKP_PYTHON_TESTS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/integration)
  ckp_add_cli_pytest(demo_model test_demo_model.py demo_model_work 600)
  ckp_add_cli_pytest(bop_integration test_bop.py bop_work 300)
  # The tool's file handling (doc/bad-inputs.md §3.7, issue 14): one ctest entry per class of
  # tests/integration/test_cli_files.py, label cli (tests/report_hardening.sh reports them).
  foreach(_c fifo_inputs failing_outputs aliasing partial_and_stale_outputs duplicate_scene_ids
             invalid_gt_rotations json_memory_bound)
    add_test(NAME cli_${_c}
      COMMAND ${CKP_PYTHON} -m pytest -q -rs -p no:cacheprovider
              ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_cli_files.py::test_${_c})
    set_tests_properties(cli_${_c} PROPERTIES LABELS cli TIMEOUT 300
      ENVIRONMENT "${CKP_TEST_ENV};CKP_CLI=$<TARGET_FILE:checkerpose_cli>")
  endforeach()
endif()

# Malformed weight files and PNGs (doc/bad-inputs.md §3.1/§3.2), generated in memory.
ckp_add_ctest(test_malformed unit unit/test_malformed.c unit/malformed_gen.c)
target_link_libraries(test_malformed PRIVATE PNG::PNG)

# Fault injection at every OpenCL call site of the library (doc/bad-inputs.md O5): every cl* function
# lib/ calls is wrapped (--wrap works because the test links the static library).
ckp_add_ctest(test_cl_faults opencl unit/test_cl_faults.c)
target_link_options(test_cl_faults PRIVATE
  "LINKER:--wrap=clGetPlatformIDs,--wrap=clGetPlatformInfo,--wrap=clGetDeviceIDs,--wrap=clGetDeviceInfo"
  "LINKER:--wrap=clCreateContext,--wrap=clRetainContext,--wrap=clReleaseContext"
  "LINKER:--wrap=clCreateProgramWithSource,--wrap=clBuildProgram,--wrap=clGetProgramBuildInfo,--wrap=clReleaseProgram"
  "LINKER:--wrap=clCreateCommandQueue,--wrap=clReleaseCommandQueue,--wrap=clGetCommandQueueInfo,--wrap=clFinish"
  "LINKER:--wrap=clCreateKernel,--wrap=clReleaseKernel,--wrap=clSetKernelArg,--wrap=clGetKernelWorkGroupInfo"
  "LINKER:--wrap=clCreateBuffer,--wrap=clCreateSubBuffer,--wrap=clReleaseMemObject,--wrap=clEnqueueWriteBuffer,--wrap=clEnqueueReadBuffer"
  "LINKER:--wrap=clEnqueueNDRangeKernel")
set_tests_properties(test_cl_faults PROPERTIES TIMEOUT 300)

# Allocation-failure injection (ckp__alloc_fail_after) along the model load, session create and
# estimate paths: every allocation fails once; CKP_E_NOMEM, outputs cleared, nothing leaked.
# Labelled unit so that the sanitizer pass (LSan) runs it; it needs the OpenCL device too.
ckp_add_ctest(test_alloc_faults unit unit/test_alloc_faults.c)
set_tests_properties(test_alloc_faults PROPERTIES TIMEOUT 300)

# Tuning never changes results: every row of lib/tuning.c (and odd tiles) bit-identical.
ckp_add_ctest(test_tuning_rows opencl unit/test_tuning_rows.c)
set_tests_properties(test_tuning_rows PROPERTIES TIMEOUT 300)

# The activation planner never changes results: planned arena vs a buffer per intermediate,
# bit-identical, on the small fixtures and the official hrnet_w18 / resnet34 configurations.
ckp_add_ctest(test_activation_plan opencl unit/test_activation_plan.c)
target_compile_definitions(test_activation_plan PRIVATE
  CKP_DEMO_MODEL="${PROJECT_SOURCE_DIR}/examples/models/duck_small.ckpw")
set_tests_properties(test_activation_plan PROPERTIES TIMEOUT 300)
# Sessions of three models in one workspace (shared arenas): bit-identical to their own sessions.
ckp_add_ctest(test_workspace opencl unit/test_workspace.c)
target_compile_definitions(test_workspace PRIVATE
  CKP_DEMO_MODEL="${PROJECT_SOURCE_DIR}/examples/models/duck_small.ckpw")
# A batched forward pass (ckp_session_run_tensors) equals single-RoI passes, RoI for RoI, bytewise.
ckp_add_ctest(test_batch opencl unit/test_batch.c)
target_compile_definitions(test_batch PRIVATE
  CKP_DEMO_MODEL="${PROJECT_SOURCE_DIR}/examples/models/duck_small.ckpw")
set_tests_properties(test_batch PROPERTIES TIMEOUT 600)
# ckp_session_estimate_poses: N detections in batches equal N single estimates, bit for bit.
ckp_add_ctest(test_estimate_poses opencl unit/test_estimate_poses.c)
target_compile_definitions(test_estimate_poses PRIVATE
  CKP_DEMO_MODEL="${PROJECT_SOURCE_DIR}/examples/models/duck_small.ckpw"
  CKP_SAMPLE_PNG="${PROJECT_SOURCE_DIR}/examples/data/duck_sample/rgb.png")
# CKP_CTX_DIRECT_CONV: device weights no larger than the file's, outputs as -DCKP_WINO=0.
ckp_add_ctest(test_direct_conv opencl unit/test_direct_conv.c)
set_tests_properties(test_direct_conv PROPERTIES TIMEOUT 300)
# The program cache (ckp_context_params.program_cache_dir) and ckp_session_warmup: written after
# a warm-up, loaded by the next context with identical outputs, damaged entries rebuilt.
ckp_add_ctest(test_program_cache opencl unit/test_program_cache.c)
target_compile_definitions(test_program_cache PRIVATE
  CKP_DEMO_MODEL="${PROJECT_SOURCE_DIR}/examples/models/duck_small.ckpw")
set_tests_properties(test_program_cache PROPERTIES TIMEOUT 600)

# Every public status code produced by some test (the table names where).
ckp_add_ctest(test_status_coverage unit unit/test_status_coverage.c)
