# tests/geometry — linear algebra, RANSAC-EPnP and pose-metric tests (label: unit), plus the
# PnP benchmark (an executable only, not a test).
#
#   test_linalg   lib/linalg.c (through the ckp_core objects: its symbols are hidden in the library)
#                 against Eigen on random matrices
#   test_pnp      ckp_solve_pnp_* against cv::solvePnPRansac on synthetic scenes; P1–P15, K1–K5
#   test_metrics  ADD, ADD-S, proj, re, te, MSSD, MSPD against tests/data/golden_pose_metrics.json
#                 (BOP toolkit values on the pybullet duck mesh), AUC, pass rates
#   bench_pnp     prints median times of ckp_solve_pnp_ransac and cv::solvePnPRansac
#
# test_metrics needs two data files and FAILS (does not skip) without them:
#   - tests/data/golden_pose_metrics.json (committed);
#   - the duck mesh of the golden cases, pybullet_data/duck.obj from the `pybullet` wheel
#     (`pip install pybullet==3.2.7`; its licence forbids committing the mesh). It is located
#     with CKP_DUCK_OBJ, or else through ${CKP_PYTHON} / python3 at configure time; the
#     environment variable CKP_DUCK_OBJ overrides both at run time.

find_package(OpenCV REQUIRED COMPONENTS core calib3d)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
if(NOT TARGET PkgConfig::CMOCKA)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
endif()

set(CKP_DUCK_OBJ "" CACHE FILEPATH "pybullet_data/duck.obj for test_metrics (empty: ask python)")
set(_ckp_duck "${CKP_DUCK_OBJ}")
if(NOT _ckp_duck)
  set(_ckp_py "${CKP_PYTHON}")
  if(NOT _ckp_py)
    find_program(_ckp_py_found NAMES python3 python)
    set(_ckp_py "${_ckp_py_found}")
  endif()
  if(_ckp_py)
    execute_process(
      COMMAND "${_ckp_py}" -c
              "import os, pybullet_data; print(os.path.join(pybullet_data.getDataPath(), 'duck.obj'))"
      OUTPUT_VARIABLE _ckp_duck OUTPUT_STRIP_TRAILING_WHITESPACE
      RESULT_VARIABLE _ckp_duck_rc ERROR_QUIET)
    if(NOT _ckp_duck_rc EQUAL 0)
      set(_ckp_duck "")
    endif()
  endif()
endif()
if(NOT _ckp_duck OR NOT EXISTS "${_ckp_duck}")
  message(WARNING "checkerpose: the pybullet duck mesh was not found; test_metrics will FAIL "
                  "(pip install pybullet==3.2.7, or set CKP_DUCK_OBJ)")
  set(_ckp_duck "")
endif()

if(NOT DEFINED CKP_TEST_ENV)
  set(CKP_TEST_ENV "")
endif()

function(ckp_geometry_test name)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit)
  if(CKP_TEST_ENV)
    set_tests_properties(${name} PROPERTIES ENVIRONMENT "${CKP_TEST_ENV}")
  endif()
endfunction()

# ---- test_linalg -------------------------------------------------------------------------------
add_executable(test_linalg test_linalg.cpp)
target_link_libraries(test_linalg PRIVATE ckp_core Eigen3::Eigen PkgConfig::CMOCKA m)
target_compile_options(test_linalg PRIVATE
  $<$<COMPILE_LANGUAGE:CXX>:${CKP_WARN_FLAGS}> $<$<COMPILE_LANGUAGE:C>:${CKP_C_WARN_FLAGS}>)
ckp_geometry_test(test_linalg)

# ---- test_pnp ------------------------------------------------------------------------------------
add_executable(test_pnp test_pnp.cpp)
target_link_libraries(test_pnp PRIVATE checkerpose ${OpenCV_LIBS} Eigen3::Eigen PkgConfig::CMOCKA m)
target_compile_options(test_pnp PRIVATE ${CKP_WARN_FLAGS})
if(NOT BUILD_SHARED_LIBS)
  # The allocation fault-injection hooks are hidden symbols: reachable from a static library only.
  target_compile_definitions(test_pnp PRIVATE CKP_TEST_ALLOC_HOOKS)
endif()
ckp_geometry_test(test_pnp)

# ---- test_metrics --------------------------------------------------------------------------------
add_executable(test_metrics test_metrics.c)
target_link_libraries(test_metrics PRIVATE checkerpose PkgConfig::CMOCKA m)
target_compile_options(test_metrics PRIVATE ${CKP_C_WARN_FLAGS})
target_compile_definitions(test_metrics PRIVATE
  CKP_GOLDEN_METRICS="${PROJECT_SOURCE_DIR}/tests/data/golden_pose_metrics.json"
  CKP_DUCK_OBJ_PATH="${_ckp_duck}")
if(NOT BUILD_SHARED_LIBS)
  target_compile_definitions(test_metrics PRIVATE CKP_TEST_ALLOC_HOOKS)
endif()
ckp_geometry_test(test_metrics)

# ---- bench_pnp (not a test) ------------------------------------------------------------------------
add_executable(bench_pnp bench_pnp.cpp)
target_link_libraries(bench_pnp PRIVATE checkerpose ${OpenCV_LIBS})
target_compile_options(bench_pnp PRIVATE ${CKP_WARN_FLAGS})

# ---- test_gt_codes: oracle codes of a synthetic BOP split -> decoding -> RANSAC-EPnP -> ADD(-S) ----
# The fixture test gt_codes_data renders duck + lego (100 test images each, fixed seed) with
# synth-bop and writes the GT codes with gt-codes (weights_tool/checkerpose_weights/data/gt_codes.py);
# test_gt_codes (issue acceptance, see its header) reads them through CKP_GT_CODES.
if(CKP_PYTHON)
  set(_ckp_gtc_dir "${CMAKE_CURRENT_BINARY_DIR}/gt_codes_work")
  add_executable(test_gt_codes test_gt_codes.cpp)
  target_link_libraries(test_gt_codes PRIVATE ckp_program_io checkerpose ${OpenCV_LIBS} m)
  target_compile_options(test_gt_codes PRIVATE
    $<$<COMPILE_LANGUAGE:CXX>:${CKP_WARN_FLAGS}> $<$<COMPILE_LANGUAGE:C>:${CKP_C_WARN_FLAGS}>)
  add_test(NAME gt_codes_data COMMAND sh -c
    "rm -rf '${_ckp_gtc_dir}' && '${CKP_PYTHON}' -m checkerpose_weights synth-bop --object duck --object lego --n-train 0 --n-test 100 --seed 7 --jobs 2 --out '${_ckp_gtc_dir}/ds' && '${CKP_PYTHON}' -m checkerpose_weights gt-codes --dataset '${_ckp_gtc_dir}/ds' --split test --keypoints-from-ply --n-keypoints 512 --out '${_ckp_gtc_dir}/gt_codes.bin'")
  set_tests_properties(gt_codes_data PROPERTIES FIXTURES_SETUP ckp_gt_codes LABELS unit TIMEOUT 300)
  add_test(NAME test_gt_codes COMMAND test_gt_codes)
  set_tests_properties(test_gt_codes PROPERTIES FIXTURES_REQUIRED ckp_gt_codes LABELS unit TIMEOUT 300
    ENVIRONMENT "${CKP_TEST_ENV};CKP_GT_CODES=${_ckp_gtc_dir}/gt_codes.bin")
endif()
