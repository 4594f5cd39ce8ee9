# A stand-alone C++ project that consumes an installed checkerpose through find_package.
cmake_minimum_required(VERSION 3.21)
project(checkerpose_consumer LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(checkerpose 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE checkerpose::checkerpose)
