# cmake/packaging.cmake — Debian packages of the library and the tool (`cpack -G DEB` in a build
# configured with -DBUILD_SHARED_LIBS=ON; .ci/package does it for amd64 and, from the cross
# build, arm64):
#
#   libcheckerpose0      the shared library (component runtime)
#   libcheckerpose-dev   headers, the .so link, the CMake package and checkerpose.pc (dev)
#   checkerpose-tools    the `checkerpose` command-line tool (tools)
#
# The library needs an OpenCL ICD loader (libOpenCL.so.1), not a particular driver: PoCL is
# recommended, any ICD (a GPU vendor's, PoCL, rusticl) serves. Dependencies on shared libraries
# come from dpkg-shlibdeps where it can read the target's libraries (the host's build; a cross
# build with CKP_AARCH64_SYSROOT lets it search the sysroot).
#
# lintian (Debian 12) reports no errors; the warnings left: initial-upload-closes-no-bugs (these
# are not uploads to Debian), maintscript-calls-ldconfig (CPack writes ldconfig calls into
# postinst/postrm beside the trigger file below; harmless, the trigger is what lintian wants),
# no-manual-page (`checkerpose --help` and `checkerpose help COMMAND` are the manual).
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME checkerpose)
set(CPACK_PACKAGE_VENDOR "the checkerpose developers")
# the Maintainer field (Debian requires one): set it to the releasing team's address
set(CKP_PACKAGE_MAINTAINER "checkerpose developers <checkerpose-dev@lists.debian.net>"
    CACHE STRING "Maintainer of the Debian packages")
set(CPACK_PACKAGE_CONTACT "${CKP_PACKAGE_MAINTAINER}")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
# Debian revision 1: VERSION-1, a non-native package (its changelog is changelog.Debian.gz)
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
set(_ckp_debver ${PROJECT_VERSION}-1)
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "CheckerPose 6-DoF object pose estimation in C11 + OpenCL")
set(CPACK_STRIP_FILES ON)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL runtime dev tools)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# the tool's libcheckerpose.so.0 is the one just built (the tools package names its own
# dependency on the runtime package, below)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS "${PROJECT_BINARY_DIR}/lib")
if(CMAKE_CROSSCOMPILING)
  # dpkg-shlibdeps reads the dependency information of installed packages only, and the arm64
  # libraries are in the sysroot, not installed: the arm64 packages name the same dependencies
  # as dpkg-shlibdeps gives the amd64 ones (Debian 12's versions), written out.
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS OFF)
  set(CPACK_DEBIAN_RUNTIME_PACKAGE_DEPENDS "libc6 (>= 2.35), libflann1.9 (>= 1.9.2+dfsg), \
libpng16-16 (>= 1.6.2-1), ocl-icd-libopencl1 | libopencl-1.1-1 | libopencl1")
  set(_ckp_tools_libc ", libc6 (>= 2.35)")
endif()

set(_ckp_soname_pkg libcheckerpose${PROJECT_VERSION_MAJOR})
set(CPACK_DEBIAN_RUNTIME_PACKAGE_NAME ${_ckp_soname_pkg})
set(CPACK_DEBIAN_RUNTIME_PACKAGE_SECTION libs)
set(CPACK_DEBIAN_RUNTIME_PACKAGE_RECOMMENDS "pocl-opencl-icd | opencl-icd")
# the shlibs file (packages linking the library depend on this one) and the ldconfig trigger
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS ON)
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS_POLICY ">=")
file(WRITE ${PROJECT_BINARY_DIR}/packaging/triggers "activate-noawait ldconfig\n")
set(CPACK_DEBIAN_RUNTIME_PACKAGE_CONTROL_EXTRA ${PROJECT_BINARY_DIR}/packaging/triggers)
set(CPACK_COMPONENT_RUNTIME_DESCRIPTION
    "CheckerPose 6-DoF object pose estimation - shared library
 checkerpose estimates the pose (rotation and translation) of a known rigid
 object from one RGB image by the CheckerPose method (Lian and Ling, ICCV
 2023): a network run in hand-written OpenCL kernels predicts binary codes of
 the object's keypoints, and RANSAC-EPnP turns them into a pose. It runs on
 any OpenCL 1.2 device; with PoCL, on the CPU.")

set(CPACK_DEBIAN_DEV_PACKAGE_NAME libcheckerpose-dev)
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS
    "${_ckp_soname_pkg} (= ${_ckp_debver}), ocl-icd-opencl-dev | opencl-dev")
set(CPACK_COMPONENT_DEV_DESCRIPTION
    "CheckerPose 6-DoF object pose estimation - development files
 The C headers (the public API and its documentation), the link to the shared
 library, the CMake package (find_package(checkerpose)) and the pkg-config file
 of checkerpose.")

set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME checkerpose-tools)
set(CPACK_DEBIAN_TOOLS_PACKAGE_DEPENDS "${_ckp_soname_pkg} (= ${_ckp_debver})${_ckp_tools_libc}")
set(CPACK_DEBIAN_TOOLS_PACKAGE_RECOMMENDS "pocl-opencl-icd | opencl-icd")
set(CPACK_COMPONENT_TOOLS_DESCRIPTION
    "CheckerPose 6-DoF object pose estimation - command-line tool
 The checkerpose tool: the pose of an object in one image, BOP datasets to
 BOP CSV files and metrics, PnP on given correspondences, weight file
 inspection and benchmarks.")

# Every package carries its copyright file and a changelog, where Debian policy puts them.
set(_ckp_docdir ${PROJECT_BINARY_DIR}/packaging)
string(TIMESTAMP _ckp_date "%a, %d %b %Y %H:%M:%S +0000" UTC)
foreach(_c runtime dev tools)
  string(TOUPPER ${_c} _C)
  set(_pkg ${CPACK_DEBIAN_${_C}_PACKAGE_NAME})
  file(MAKE_DIRECTORY ${_ckp_docdir}/${_pkg})
  configure_file(${PROJECT_SOURCE_DIR}/cmake/debian/copyright ${_ckp_docdir}/${_pkg}/copyright COPYONLY)
  file(WRITE ${_ckp_docdir}/${_pkg}/changelog
       "${_pkg} (${_ckp_debver}) unstable; urgency=medium\n\n"
       "  * Release ${PROJECT_VERSION}: see the repository's history.\n\n"
       " -- ${CPACK_PACKAGE_CONTACT}  ${_ckp_date}\n")
  add_custom_command(OUTPUT ${_ckp_docdir}/${_pkg}/changelog.Debian.gz
    COMMAND gzip -n -9 -c ${_ckp_docdir}/${_pkg}/changelog > ${_ckp_docdir}/${_pkg}/changelog.Debian.gz
    DEPENDS ${_ckp_docdir}/${_pkg}/changelog VERBATIM)
  list(APPEND _ckp_changelogs ${_ckp_docdir}/${_pkg}/changelog.Debian.gz)
  install(FILES ${_ckp_docdir}/${_pkg}/copyright ${_ckp_docdir}/${_pkg}/changelog.Debian.gz
          DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/${_pkg} COMPONENT ${_c})
endforeach()
add_custom_target(ckp_package_docs ALL DEPENDS ${_ckp_changelogs})

include(CPack)
