# tests/cross — the tests of a cross build (CMAKE_CROSSCOMPILING, e.g.
# cmake/toolchains/aarch64-linux-gnu.cmake), run through CMAKE_CROSSCOMPILING_EMULATOR (qemu).
#
# The subset that the target can run and an emulator can afford, label `cross`:
#   pure C      test_weights, test_image (PNG and the RoI crop), test_malformed, test_metrics,
#               test_linalg (Eigen is header-only), test_status_coverage, test_knn_faults,
#               test_pnp_truth (EPnP, RANSAC-EPnP and PROSAC against synthetic ground truth),
#               test_decode (keypoint confidence and sub-cell decoding)
#   OpenCL      test_context (upload + the small resnet18 forward + estimate), test_conv,
#               test_map_ops, test_graph_ops, test_knn (FLANN), test_object_meta,
#               test_alloc_faults (every allocation of load / session / estimate fails once),
#               test_tuning_rows (three of its rows: CKP_TUNING_ROWS)
#   the tool    cross_estimate: `checkerpose estimate` with the demo model on the shipped sample,
#               compared with the host build's pose (CKP_HOST_CHECKERPOSE) within 1e-3 deg/1e-3 mm
# Left out: the OpenCV-oracle tests (test_pnp, test_crop_opencv, test_gt_codes: no arm64 OpenCV
# beside the host's), the Python tests (no Python on the target), and the runs that rebuild the
# kernels many times (test_cl_faults, test_kernel_warnings, test_threads: kernel builds are ~8x
# and heavy kernels 30-100x slower under emulation).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
find_package(PNG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

set(_unit ${PROJECT_SOURCE_DIR}/tests/unit)
set(_geo ${PROJECT_SOURCE_DIR}/tests/geometry)
set(CKP_POCL_CACHE_DIR "${CMAKE_BINARY_DIR}/pocl-cache" CACHE PATH "PoCL kernel cache of the tests")
set(CKP_CROSS_ENV "POCL_CACHE_DIR=${CKP_POCL_CACHE_DIR}" ${CKP_CROSS_TEST_ENV})

add_library(ckp_test_support STATIC ${_unit}/ckpw_builder.c ${_unit}/net_outs.c)
target_include_directories(ckp_test_support PUBLIC ${_unit} ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(ckp_test_support PUBLIC checkerpose PkgConfig::CMOCKA m)

function(ckp_cross_test name)
  add_test(NAME ${name} COMMAND ${name} ${ARGN})
  set_tests_properties(${name} PROPERTIES LABELS cross TIMEOUT 900 ENVIRONMENT "${CKP_CROSS_ENV}")
endfunction()
function(ckp_cross_unit name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE ckp_test_support)
  target_compile_options(${name} PRIVATE ${CKP_C_WARN_FLAGS})
  ckp_cross_test(${name})
endfunction()

ckp_cross_unit(test_weights ${_unit}/test_weights.c)
ckp_cross_unit(test_image ${_unit}/test_image.c)
target_link_libraries(test_image PRIVATE PNG::PNG)
ckp_cross_unit(test_malformed ${_unit}/test_malformed.c ${_unit}/malformed_gen.c)
target_link_libraries(test_malformed PRIVATE PNG::PNG)
ckp_cross_unit(test_status_coverage ${_unit}/test_status_coverage.c)
ckp_cross_unit(test_pnp_truth ${_unit}/test_pnp_truth.c)
ckp_cross_unit(test_decode ${_unit}/test_decode.c)
ckp_cross_unit(test_context ${_unit}/test_context.c)
target_compile_definitions(test_context PRIVATE CKP_KERNEL_SOURCE_DIR="${PROJECT_SOURCE_DIR}/kernels")
ckp_cross_unit(test_conv ${_unit}/test_conv.c)
ckp_cross_unit(test_map_ops ${_unit}/test_map_ops.c)
ckp_cross_unit(test_graph_ops ${_unit}/test_graph_ops.c)
ckp_cross_unit(test_knn ${_unit}/test_knn.c)
ckp_cross_unit(test_object_meta ${_unit}/test_object_meta.c)
# allocation failures along load / session / estimate (every allocation fails once), and FLANN
# failing (wrapped at link time)
ckp_cross_unit(test_alloc_faults ${_unit}/test_alloc_faults.c)
ckp_cross_unit(test_knn_faults ${_unit}/test_knn_faults.c)
target_link_options(test_knn_faults PRIVATE
  "LINKER:--wrap=flann_build_index_float,--wrap=flann_find_nearest_neighbors_index_float")
ckp_cross_unit(test_tuning_rows ${_unit}/test_tuning_rows.c)
# the device's row, "cpu" and "gpu" (each row is a full kernel build under the emulator)
set_property(TEST test_tuning_rows APPEND PROPERTY ENVIRONMENT CKP_TUNING_ROWS=1,3)

add_executable(test_linalg ${_geo}/test_linalg.cpp)
target_link_libraries(test_linalg PRIVATE ckp_core Eigen3::Eigen PkgConfig::CMOCKA m)
target_compile_options(test_linalg PRIVATE ${CKP_WARN_FLAGS})
ckp_cross_test(test_linalg)

# test_metrics reads the pybullet duck mesh from the host (qemu -L falls back to host paths).
set(CKP_DUCK_OBJ "" CACHE FILEPATH "pybullet_data/duck.obj for test_metrics")
add_executable(test_metrics ${_geo}/test_metrics.c)
target_link_libraries(test_metrics PRIVATE checkerpose PkgConfig::CMOCKA m)
target_compile_options(test_metrics PRIVATE ${CKP_C_WARN_FLAGS})
target_compile_definitions(test_metrics PRIVATE CKP_TEST_ALLOC_HOOKS
  CKP_GOLDEN_METRICS="${PROJECT_SOURCE_DIR}/tests/data/golden_pose_metrics.json"
  CKP_DUCK_OBJ_PATH="${CKP_DUCK_OBJ}")
ckp_cross_test(test_metrics)

# The demo pose on the target against the host's.
set(CKP_HOST_CHECKERPOSE "" CACHE FILEPATH "the host build's checkerpose tool (for cross_estimate)")
if(CKP_HOST_CHECKERPOSE)
  add_test(NAME cross_estimate
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/compare_estimate.sh "${CKP_HOST_CHECKERPOSE}"
            "${CMAKE_CROSSCOMPILING_EMULATOR}" $<TARGET_FILE:checkerpose_cli> ${PROJECT_SOURCE_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/cross_estimate)
  set_tests_properties(cross_estimate PROPERTIES LABELS cross TIMEOUT 900 ENVIRONMENT "${CKP_CROSS_ENV}")
else()
  message(WARNING "checkerpose: CKP_HOST_CHECKERPOSE not set, the cross_estimate test is left out")
endif()
