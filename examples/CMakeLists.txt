# examples/ — small programs a user copies: a minimal C example and the C++/OpenCV demo (not
# installed). The `checkerpose` tool lives in programs/.
add_executable(ckp_minimal minimal.c)
target_link_libraries(ckp_minimal PRIVATE checkerpose::checkerpose)
target_compile_options(ckp_minimal PRIVATE ${CKP_C_WARN_FLAGS})

# ckp_opencv_demo.cpp: cv::imread -> CKP_PIXEL_BGR8 view -> pose, axes drawn with cv::projectPoints.
find_package(OpenCV QUIET COMPONENTS core imgcodecs imgproc calib3d)
if(OpenCV_FOUND)
  add_executable(checkerpose_demo ckp_opencv_demo.cpp)
  target_link_libraries(checkerpose_demo PRIVATE checkerpose::checkerpose ${OpenCV_LIBS})
  target_include_directories(checkerpose_demo PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_options(checkerpose_demo PRIVATE ${CKP_WARN_FLAGS})
else()
  message(STATUS "checkerpose: OpenCV (core imgcodecs imgproc calib3d) not found; checkerpose_demo not built")
endif()
