# lib/ — the checkerpose library (C11). OpenCL is PUBLIC (the interop header exposes cl_* types).
set(CKP_LIB_SOURCES
  status.c
  alloc.c
  version.c
  crc32c.c
  schema.c
  weights.c
  context.c
  model.c
  network.c
  session.c
  conv.c
  graph_ops.c
  map_ops.c
)
# Geometry and metrics (pure C, no OpenCL).
foreach(f linalg.c pnp.c metrics.c)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f})
    list(APPEND CKP_LIB_SOURCES ${f})
  endif()
endforeach()

configure_file(${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_version.h.in
               ${PROJECT_BINARY_DIR}/include/checkerpose/checkerpose_version.h @ONLY)

add_library(checkerpose ${CKP_LIB_SOURCES} ${CKP_KERNELS_C})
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
set_target_properties(checkerpose PROPERTIES
  C_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  EXPORT_NAME checkerpose)

# ---- install / export ---------------------------------------------------------------------
install(TARGETS checkerpose EXPORT checkerposeTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_cl.h
  ${PROJECT_SOURCE_DIR}/include/checkerpose/checkerpose_geometry.h
  ${PROJECT_BINARY_DIR}/include/checkerpose/checkerpose_version.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/checkerpose)
set(CKP_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/checkerpose)
install(EXPORT checkerposeTargets NAMESPACE checkerpose:: DESTINATION ${CKP_CMAKE_DIR})
export(EXPORT checkerposeTargets NAMESPACE checkerpose::
       FILE ${PROJECT_BINARY_DIR}/checkerposeTargets.cmake)
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/checkerposeConfig.cmake.in
  ${PROJECT_BINARY_DIR}/checkerposeConfig.cmake INSTALL_DESTINATION ${CKP_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/checkerposeConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/checkerposeConfig.cmake
              ${PROJECT_BINARY_DIR}/checkerposeConfigVersion.cmake
        DESTINATION ${CKP_CMAKE_DIR})
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/checkerpose.pc.in ${PROJECT_BINARY_DIR}/checkerpose.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/checkerpose.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
