cmake_minimum_required(VERSION 3.25)
project(raf VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(RAF_WERROR "Treat warnings as errors" OFF)
option(RAF_ASAN "Build with AddressSanitizer and UBSan" OFF)
option(RAF_FUZZ "Build tests/fuzz as libFuzzer targets (clang; see scripts/fuzz)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# Strict warnings on our own targets only (not on third-party headers).
add_library(raf_warnings INTERFACE)
target_compile_options(raf_warnings INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${RAF_WERROR}>:-Werror>)
if(RAF_ASAN)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(RAF_FUZZ)
  # Coverage for every library the fuzz targets reach; they link libFuzzer.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(RafHelpers)

find_package(PkgConfig REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs calib3d aruco videoio features2d)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
pkg_check_modules(ARAVIS IMPORTED_TARGET aravis-0.8)
pkg_check_modules(SYSTEMD IMPORTED_TARGET libsystemd)

# Where a binary finds the shipped configuration when run from the build tree.
set(RAF_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR})

enable_testing()
include(GoogleTest)

add_subdirectory(proto)
add_subdirectory(services)
add_subdirectory(tests)
add_subdirectory(bench)

install(DIRECTORY config/ DESTINATION share/raf/config)
