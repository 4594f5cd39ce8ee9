# tests/fuzz — libFuzzer harnesses, a separate clang-only build of the parser/geometry sources
# (no OpenCL: the fuzzers never touch a device). Configure it on its own:
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_C_COMPILER=clang
# or use tests/fuzz/run_fuzzers.sh, which configures, builds, seeds and runs everything.
cmake_minimum_required(VERSION 3.21...3.28)
project(checkerpose_fuzz VERSION 0.1.0 LANGUAGES C)

if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "tests/fuzz needs clang (libFuzzer): configure with -DCMAKE_C_COMPILER=clang")
endif()
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

get_filename_component(CKP_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
# The version header of the main build, generated here from the same template.
file(READ ${CKP_ROOT}/CMakeLists.txt _top)
string(REGEX MATCH "project\\(checkerpose VERSION ([0-9]+)\\.([0-9]+)\\.([0-9]+)" _m "${_top}")
set(PROJECT_VERSION_MAJOR ${CMAKE_MATCH_1})
set(PROJECT_VERSION_MINOR ${CMAKE_MATCH_2})
set(PROJECT_VERSION_PATCH ${CMAKE_MATCH_3})
set(PROJECT_VERSION ${CMAKE_MATCH_1}.${CMAKE_MATCH_2}.${CMAKE_MATCH_3})
configure_file(${CKP_ROOT}/include/checkerpose/checkerpose_version.h.in
               ${CMAKE_CURRENT_BINARY_DIR}/include/checkerpose/checkerpose_version.h @ONLY)

find_package(PNG REQUIRED)

set(CKP_FUZZ_SAN -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
include(${CKP_ROOT}/lib/sources.cmake)  # CKP_CORE_SOURCES: the OpenCL-free part of the library
set(CKP_FUZZ_LIB_SOURCES ${CKP_CORE_SOURCES})
list(TRANSFORM CKP_FUZZ_LIB_SOURCES PREPEND ${CKP_ROOT}/lib/)

# The library sources under test, instrumented for coverage (fuzzer-no-link) + ASan + UBSan.
# programs/json.c and programs/bop_io.c: the command-line tools' readers (corr.json, BOP files),
# with the file access they call (programs/cli_files.c).
add_library(ckp_fuzz_lib STATIC ${CKP_FUZZ_LIB_SOURCES} ${CKP_ROOT}/programs/json.c
            ${CKP_ROOT}/programs/bop_io.c ${CKP_ROOT}/programs/cli_files.c)
target_include_directories(ckp_fuzz_lib PUBLIC ${CKP_ROOT}/include ${CMAKE_CURRENT_BINARY_DIR}/include
                           ${CKP_ROOT}/lib ${CKP_ROOT}/programs)
target_compile_definitions(ckp_fuzz_lib PUBLIC FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION CKP_BUILDING)
target_compile_options(ckp_fuzz_lib PUBLIC -g -O1 ${CKP_FUZZ_SAN} PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(ckp_fuzz_lib PUBLIC ${CKP_FUZZ_SAN})
target_link_libraries(ckp_fuzz_lib PUBLIC PNG::PNG m)

foreach(h weights png json decode pnp ply bop_json detections)
  add_executable(fuzz_${h} fuzz_${h}.c)
  target_compile_options(fuzz_${h} PRIVATE -fsanitize=fuzzer -Wall -Wextra)
  target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${h} PRIVATE ckp_fuzz_lib)
endforeach()

# Seed generator for fuzz_weights (a normal program: builds a valid small model in memory).
add_executable(gen_weights_seed gen_weights_seed.c ${CKP_ROOT}/tests/unit/ckpw_builder.c)
target_include_directories(gen_weights_seed PRIVATE ${CKP_ROOT}/tests/unit)
target_link_libraries(gen_weights_seed PRIVATE ckp_fuzz_lib)
