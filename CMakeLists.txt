cmake_minimum_required(VERSION 3.25)
project(armop VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the control loop and the benchmarks are meaningless in Debug.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(ARMOP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(ARMOP_BUILD_BENCH "Build armop-bench (Google Benchmark)" ON)
# libFuzzer targets (tests/fuzz/, run by tests/fuzz/run.sh): clang only, everything built with
# coverage instrumentation and ASan+UBSan. Off, the ordinary build is unchanged (it still builds
# the targets' replay tests).
option(ARMOP_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; ASan+UBSan)" OFF)
if(ARMOP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "ARMOP_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++-14); see tests/fuzz/run.sh")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Every dependency comes from a Debian 12 package (install.sh installs them all).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(ompl REQUIRED)
find_package(fcl REQUIRED)
find_package(assimp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(tinyxml2 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SOCKETCAN REQUIRED IMPORTED_TARGET libsocketcan)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
if(ARMOP_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(ARMOP_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()

# Warnings are errors-in-waiting: the tree stays -Wall -Wextra -Wpedantic clean.
add_library(armop_warnings INTERFACE)
target_compile_options(armop_warnings INTERFACE -Wall -Wextra -Wpedantic)

# Modules, bottom to top. A lower module never links or includes a higher one
# (tests/layering_check.sh enforces it).
add_subdirectory(control/model)
add_subdirectory(planner)
add_subdirectory(control)
add_subdirectory(control/hardware)
add_subdirectory(vision)
add_subdirectory(web)
add_subdirectory(server)

if(ARMOP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
