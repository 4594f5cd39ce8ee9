# cmake/toolchains/aarch64-linux-gnu.cmake — cross-build for 64-bit ARM Linux (Debian's
# crossbuild-essential-arm64) against a sysroot made by aarch64-sysroot.sh from Debian's arm64
# packages; ctest runs the tests through qemu-aarch64 (qemu-user).
#
#   bash cmake/toolchains/aarch64-sysroot.sh build-aarch64-sysroot
#   cmake -S . -B build-aarch64 -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu.cmake \
#         -DCKP_AARCH64_SYSROOT=$PWD/build-aarch64-sysroot
#   cmake --build build-aarch64 && ctest --test-dir build-aarch64 -L cross
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

set(CKP_AARCH64_SYSROOT "" CACHE PATH "the arm64 sysroot (cmake/toolchains/aarch64-sysroot.sh)")
if(NOT CKP_AARCH64_SYSROOT)
  if(DEFINED ENV{CKP_AARCH64_SYSROOT})
    set(CKP_AARCH64_SYSROOT "$ENV{CKP_AARCH64_SYSROOT}" CACHE PATH "" FORCE)
  else()
    message(FATAL_ERROR "set CKP_AARCH64_SYSROOT to the folder made by cmake/toolchains/aarch64-sysroot.sh")
  endif()
endif()
# try_compile projects see only the environment: pass the sysroot on to them
set(ENV{CKP_AARCH64_SYSROOT} "${CKP_AARCH64_SYSROOT}")
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES CKP_AARCH64_SYSROOT)

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_SYSROOT "${CKP_AARCH64_SYSROOT}")
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
# Debian's multiarch library folder (GNUInstallDirs picks it only for native builds): where
# the arm64 packages install the library, its CMake package and its .pc file.
set(CMAKE_INSTALL_LIBDIR lib/aarch64-linux-gnu CACHE PATH "object code libraries (lib/aarch64-linux-gnu)")

# Libraries, headers and CMake packages from the sysroot only; programs (cmake, python, the
# kernel embedder) from the host.
# (and from folders the caller adds with -DCMAKE_FIND_ROOT_PATH=..., e.g. unpacked packages)
list(APPEND CMAKE_FIND_ROOT_PATH "${CKP_AARCH64_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${CKP_AARCH64_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR}
    "${CKP_AARCH64_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${CKP_AARCH64_SYSROOT}/usr/share/pkgconfig")

# The libraries' own dependencies (libpocl's LLVM, ...) resolve inside the sysroot at link time.
foreach(_d lib/aarch64-linux-gnu usr/lib/aarch64-linux-gnu)
  string(APPEND CMAKE_EXE_LINKER_FLAGS_INIT " -Wl,-rpath-link,${CKP_AARCH64_SYSROOT}/${_d}")
  string(APPEND CMAKE_SHARED_LINKER_FLAGS_INIT " -Wl,-rpath-link,${CKP_AARCH64_SYSROOT}/${_d}")
endforeach()

# ctest runs every test binary as `qemu-aarch64 -L SYSROOT binary args`.
find_program(CKP_QEMU_AARCH64 qemu-aarch64 REQUIRED)
set(CMAKE_CROSSCOMPILING_EMULATOR "${CKP_QEMU_AARCH64};-L;${CKP_AARCH64_SYSROOT}")
# ocl-icd finds PoCL through the ICD file that names libpocl.so by its host path, and PoCL
# links its kernels with the host script DIR/host-bin/aarch64-unknown-linux-gnu-ld (see
# aarch64-sysroot.sh).
set(CKP_CROSS_TEST_ENV "OCL_ICD_VENDORS=${CKP_AARCH64_SYSROOT}/etc/OpenCL/vendors-host"
    "PATH=${CKP_AARCH64_SYSROOT}/host-bin:$ENV{PATH}")
