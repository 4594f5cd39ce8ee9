# lib/ — the checkerpose library (C11). OpenCL is PUBLIC (the interop header exposes cl_* types).
include(${CMAKE_CURRENT_SOURCE_DIR}/sources.cmake)
find_package(PNG REQUIRED)

# FLANN for the k-NN cross-check at model load (lib/knn.c); OFF: the same exact float64
# brute force, identical results. Debian: libflann-dev (its C library libflann.so).
option(CKP_WITH_FLANN "Build the static k-NN graph with FLANN (else brute force)" ON)
set(CKP_CONFIG_NEEDS_FLANN OFF)
set(CKP_PC_FLANN_LIBS "")
if(CKP_WITH_FLANN)
  # Not Debian's flann CMake package: its flann::flann target drags in libflann_s.a
  # (whole-archive, needs OpenMP) and lz4. The C shared library alone is what we use.
  find_path(CKP_FLANN_INCLUDE_DIR flann/flann.h)
  find_library(CKP_FLANN_LIBRARY NAMES flann)
  if(NOT CKP_FLANN_INCLUDE_DIR OR NOT CKP_FLANN_LIBRARY)
    message(FATAL_ERROR "CKP_WITH_FLANN is ON but FLANN was not found (install libflann-dev, "
                        "or pass -DCKP_WITH_FLANN=OFF for the brute-force k-NN)")
  endif()
  set(CKP_FLANN_TARGET ${CKP_FLANN_LIBRARY}) # a full path: the exported static target names it
  if(NOT BUILD_SHARED_LIBS)
    set(CKP_CONFIG_NEEDS_FLANN ON)
  endif()
  set(CKP_PC_FLANN_LIBS "-lflann")
  message(STATUS "checkerpose: k-NN graph with FLANN (${CKP_FLANN_TARGET})")
else()
  message(STATUS "checkerpose: k-NN graph by brute force (CKP_WITH_FLANN=OFF)")
endif()

configure_file(${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_version.h.in
               ${PROJECT_BINARY_DIR}/include/checkerpose/checkerpose_version.h @ONLY)

# The OpenCL-free sources as one object library: compiled once, part of the library, and linked
# directly by tests that need its hidden (non-exported) functions.
add_library(ckp_core OBJECT ${CKP_CORE_SOURCES})
target_include_directories(ckp_core
  PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_BINARY_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(ckp_core PUBLIC CL_TARGET_OPENCL_VERSION=120 PRIVATE CKP_BUILDING)
target_compile_options(ckp_core PRIVATE $<$<COMPILE_LANGUAGE:C>:${CKP_C_WARN_FLAGS}>)
target_link_libraries(ckp_core PUBLIC OpenCL::OpenCL PNG::PNG m)
set_target_properties(ckp_core PROPERTIES C_VISIBILITY_PRESET hidden POSITION_INDEPENDENT_CODE ON)
if(BUILD_SHARED_LIBS)
  target_compile_definitions(ckp_core PUBLIC CKP_SHARED)
endif()

add_library(checkerpose ${CKP_CL_SOURCES} $<TARGET_OBJECTS:ckp_core> ${CKP_KERNELS_C})
add_library(checkerpose::checkerpose ALIAS checkerpose)
add_dependencies(checkerpose ckp_kernels_embed)
target_include_directories(checkerpose
  PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(checkerpose PUBLIC CL_TARGET_OPENCL_VERSION=120 PRIVATE CKP_BUILDING)
if(BUILD_SHARED_LIBS)
  target_compile_definitions(checkerpose PUBLIC CKP_SHARED)
endif()
target_compile_options(checkerpose PRIVATE $<$<COMPILE_LANGUAGE:C>:${CKP_C_WARN_FLAGS}>)
target_link_libraries(checkerpose PUBLIC OpenCL::OpenCL PRIVATE m)
# PNG loading (lib/image.c, in ckp_core).
target_link_libraries(checkerpose PRIVATE PNG::PNG)
# FLANN (C API, exact linear index) recomputes the static k-NN graph at model load to
# cross-check the stored table (lib/knn.c). PRIVATE: a static build's consumers get it through
# find_dependency(flann) in checkerposeConfig.cmake and Libs.private in checkerpose.pc.
if(CKP_WITH_FLANN)
  target_compile_definitions(checkerpose PRIVATE CKP_WITH_FLANN)
  target_link_libraries(checkerpose PRIVATE ${CKP_FLANN_TARGET})
  if(CKP_FLANN_INCLUDE_DIR)
    target_include_directories(checkerpose SYSTEM PRIVATE ${CKP_FLANN_INCLUDE_DIR})
  endif()
endif()
set_target_properties(checkerpose PROPERTIES
  C_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  EXPORT_NAME checkerpose)

# ---- install / export ---------------------------------------------------------------------
# Components (the Debian packages of cmake/packaging.cmake): runtime (the shared library),
# dev (headers, the static library or the .so link, CMake config, pkg-config file).
install(TARGETS checkerpose EXPORT checkerposeTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime NAMELINK_COMPONENT dev
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
install(FILES
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_cl.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_geometry.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_image.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_pose.h
  ${PROJECT_BINARY_DIR}/include/checkerpose/checkerpose_version.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/checkerpose COMPONENT dev)
set(CKP_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/checkerpose)
install(EXPORT checkerposeTargets NAMESPACE checkerpose:: DESTINATION ${CKP_CMAKE_DIR} COMPONENT dev)
export(EXPORT checkerposeTargets NAMESPACE checkerpose::
       FILE ${PROJECT_BINARY_DIR}/checkerposeTargets.cmake)
if(BUILD_SHARED_LIBS)
  set(CKP_IS_STATIC 0)
else()
  set(CKP_IS_STATIC 1)
endif()
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/checkerposeConfig.cmake.in
  ${PROJECT_BINARY_DIR}/checkerposeConfig.cmake INSTALL_DESTINATION ${CKP_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/checkerposeConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/checkerposeConfig.cmake
              ${PROJECT_BINARY_DIR}/checkerposeConfigVersion.cmake
        DESTINATION ${CKP_CMAKE_DIR} COMPONENT dev)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/checkerpose.pc.in ${PROJECT_BINARY_DIR}/checkerpose.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/checkerpose.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig
        COMPONENT dev)
