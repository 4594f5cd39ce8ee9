# examples/ — the `checkerpose` command-line tool.
add_executable(checkerpose_cli checkerpose_cli.c cli_pnp.c cli_estimate.c json.c)
set_target_properties(checkerpose_cli PROPERTIES OUTPUT_NAME checkerpose)
target_link_libraries(checkerpose_cli PRIVATE checkerpose::checkerpose m)
target_compile_options(checkerpose_cli PRIVATE ${CKP_C_WARN_FLAGS})
install(TARGETS checkerpose_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The peer benchmark's forward-pass server and conv micro-benchmark (tests/bench/peer_bench.py;
# not installed, not tests). conv_micro calls the private conv launcher, so it needs the static
# library (the shared one hides those symbols).
add_executable(checkerpose_bench_serve bench_serve.c)
target_link_libraries(checkerpose_bench_serve PRIVATE checkerpose::checkerpose)
target_compile_options(checkerpose_bench_serve PRIVATE ${CKP_C_WARN_FLAGS})
if(NOT BUILD_SHARED_LIBS)
  add_executable(checkerpose_conv_micro ${PROJECT_SOURCE_DIR}/tests/bench/conv_micro.c)
  target_include_directories(checkerpose_conv_micro PRIVATE ${PROJECT_SOURCE_DIR}/lib)
  target_link_libraries(checkerpose_conv_micro PRIVATE checkerpose::checkerpose m)
  target_compile_options(checkerpose_conv_micro PRIVATE ${CKP_C_WARN_FLAGS})
endif()

# `checkerpose bop-run` (cli_bop.c) and its BOP readers (bop_io.c).
target_sources(checkerpose_cli PRIVATE cli_bop.c bop_io.c)

# ckp_opencv_demo.cpp: cv::imread -> CKP_PIXEL_BGR8 view -> pose, axes drawn with cv::projectPoints
# (not installed).
find_package(OpenCV QUIET COMPONENTS core imgcodecs imgproc calib3d)
if(OpenCV_FOUND)
  add_executable(checkerpose_demo ckp_opencv_demo.cpp)
  target_link_libraries(checkerpose_demo PRIVATE checkerpose::checkerpose ${OpenCV_LIBS})
  target_include_directories(checkerpose_demo PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_options(checkerpose_demo PRIVATE ${CKP_WARN_FLAGS})
else()
  message(STATUS "checkerpose: OpenCV (core imgcodecs imgproc calib3d) not found; checkerpose_demo not built")
endif()
