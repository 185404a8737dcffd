# hopperflow: DEM simulation and laboratory data of dense granular flow in a quasi-2D hopper.
cmake_minimum_required(VERSION 3.25)
project(hopperflow VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(HOPPER_BUILD_APPS "Build the hopper command" ON)
option(HOPPER_BUILD_TESTS "Build the GoogleTest suites" ON)
option(HOPPER_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(HOPPER_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HOPPER_UNITY_BUILD "Compile each library in unity batches (cmake/HopperAddLibrary.cmake)" ON)
option(HOPPER_BUILD_FUZZERS "Build the libFuzzer harnesses of fuzz/ (clang; instruments every library)" OFF)

if(HOPPER_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(HOPPER_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HOPPER_BUILD_FUZZERS needs clang (libFuzzer): configure with CC=clang CXX=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# LLVM's lld links the project's ~70 executables in a quarter of the CPU time of GNU ld (the
# sanitizer build's hopper: 0.7 s against 4.1 s; docs/performance.md "Build and test time").
# Used when the compiler accepts it (Debian package lld); -DHOPPER_USE_LLD=OFF keeps the default.
option(HOPPER_USE_LLD "Link with lld when the compiler accepts -fuse-ld=lld" ON)
if(HOPPER_USE_LLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=lld" HOPPER_HAVE_LLD)
  if(HOPPER_HAVE_LLD)
    add_link_options(-fuse-ld=lld)
  endif()
endif()

# Dependencies (minimum versions are those of Debian 12); docs/dependencies.md says why each is here.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.5 REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(TIFF REQUIRED)  # grey TIFF frames read directly (exp/video/src/frame_source.cpp)
find_package(GSL 2.7 REQUIRED)
find_package(HDF5 1.10 REQUIRED COMPONENTS C)
find_package(Ceres 2.1 REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(CLI11 2.1 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TOMLPLUSPLUS REQUIRED IMPORTED_TARGET tomlplusplus>=3.3)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(fmt 9 REQUIRED)
find_package(OpenSSL 3.0 REQUIRED COMPONENTS Crypto)
find_package(MPI COMPONENTS C)  # optional: hopper sweep under mpirun (docs/sweeps.md)
if(HOPPER_BUILD_TESTS)
  find_package(GTest 1.12 REQUIRED)
  enable_testing()
endif()
if(HOPPER_BUILD_BENCHMARKS)
  find_package(benchmark 1.7 REQUIRED)
endif()

# Version and git commit, refreshed at every build (not only at configure time).
set(HOPPER_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
add_custom_target(hopper_git_info ALL
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUT=${HOPPER_GENERATED_DIR}/hopper_git_info.h
          -P ${CMAKE_SOURCE_DIR}/cmake/GitInfo.cmake
  BYPRODUCTS ${HOPPER_GENERATED_DIR}/hopper_git_info.h
  COMMENT "git commit for provenance")

include(cmake/HopperAddLibrary.cmake)
include(cmake/HopperAddTest.cmake)

add_subdirectory(core)   # errors, logging, TOML configuration, HDF5/JSON output, provenance
add_subdirectory(cg)     # coarse-graining shared by sim/ and exp/
add_subdirectory(sim)    # the 2D DEM solver
add_subdirectory(sweep)  # many DEM runs: cases, run cache, local/MPI execution, tables
add_subdirectory(exp)    # load cell and video
add_subdirectory(fit)    # laws, Ceres fits, calibration
include(cmake/HopperInstall.cmake)  # libraries + headers + find_package(hopperflow)
if(HOPPER_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(HOPPER_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(HOPPER_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(HOPPER_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# hopper_check_build: what the sanitizer/fuzz stage of scripts/test runs (the hopper command, the
# tests labelled "unit", the fuzz harnesses), as one target so that make builds it in parallel.
add_custom_target(hopper_check_build)
get_property(HOPPER_UNIT_TEST_TARGETS GLOBAL PROPERTY HOPPER_UNIT_TEST_TARGETS)
foreach(t hopper ${HOPPER_UNIT_TEST_TARGETS} ${HOPPER_FUZZ_TARGETS})
  if(TARGET ${t})
    add_dependencies(hopper_check_build ${t})
  endif()
endforeach()
