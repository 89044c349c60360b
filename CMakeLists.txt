cmake_minimum_required(VERSION 3.21)
project(mpirl VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Header-only C++20 library for few-shot inverse RL with multi-task data")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# Tests, examples and benchmarks are built only when mpirl is the top-level
# project, so add_subdirectory / FetchContent users get the library alone.
option(MPIRL_BUILD_TESTS "Build the Catch2 test suite" ${PROJECT_IS_TOP_LEVEL})
option(MPIRL_BUILD_EXAMPLES "Build the example programs" ${PROJECT_IS_TOP_LEVEL})
option(MPIRL_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
option(MPIRL_WITH_BOX2D "Provide mpirl::box2d_envs (needs Box2D 2.4)" ON)
option(MPIRL_WITH_HDF5 "Provide mpirl::hdf5 for demo files in Minari's HDF5 layout" ON)
option(MPIRL_USE_BLAS "Route Eigen's large products to OpenBLAS (EIGEN_USE_BLAS)" OFF)
option(MPIRL_FAST_TESTS_ONLY "Register only tests not tagged [slow]" OFF)
option(MPIRL_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (clang; see the fuzz preset)" OFF)
option(MPIRL_WITH_MPI "Build run_experiment with MPI: mpirun spreads a sweep's runs over the ranks (needs an MPI, e.g. libopenmpi-dev)" OFF)

if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(MPIRL_CCACHE ccache)
  if(MPIRL_CCACHE)
    set(CMAKE_CXX_COMPILER_LAUNCHER "${MPIRL_CCACHE}")
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# ---- the library: header only; usage requirements are C++20 and Eigen ----
add_library(mpirl INTERFACE)
add_library(mpirl::mpirl ALIAS mpirl)
target_include_directories(mpirl INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(mpirl INTERFACE cxx_std_20)
target_link_libraries(mpirl INTERFACE Eigen3::Eigen)
set(MPIRL_EXPORTED_TARGETS mpirl)

# stb_image_write (header only, Debian's libstb-dev): core/image.hpp and the
# headers that draw with it (eval/plot.hpp, the environments' renderers and
# the umbrella mpirl.hpp) include <stb/stb_image_write.h>.
find_path(MPIRL_STB_INCLUDE_DIR stb/stb_image_write.h DOC "folder holding stb/stb_image_write.h")
if(MPIRL_STB_INCLUDE_DIR)
  if(NOT MPIRL_STB_INCLUDE_DIR IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
    target_include_directories(mpirl SYSTEM INTERFACE $<BUILD_INTERFACE:${MPIRL_STB_INCLUDE_DIR}>)
  endif()
elseif(PROJECT_IS_TOP_LEVEL AND (MPIRL_BUILD_TESTS OR MPIRL_BUILD_EXAMPLES OR MPIRL_BUILD_BENCHMARKS))
  message(FATAL_ERROR "stb_image_write.h not found (install libstb-dev, or set MPIRL_STB_INCLUDE_DIR): "
                      "the tests, examples and benchmarks draw images")
else()
  message(WARNING "stb_image_write.h not found: core/image.hpp, eval/plot.hpp and mpirl.hpp will not compile")
endif()

# nlohmann/json (header only, Debian's nlohmann-json3-dev): the experiment
# runner's library half (mpirl/experiment/) writes and reads its JSON files.
find_path(MPIRL_JSON_INCLUDE_DIR nlohmann/json.hpp DOC "folder holding nlohmann/json.hpp")
if(MPIRL_JSON_INCLUDE_DIR)
  if(NOT MPIRL_JSON_INCLUDE_DIR IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
    target_include_directories(mpirl SYSTEM INTERFACE $<BUILD_INTERFACE:${MPIRL_JSON_INCLUDE_DIR}>)
  endif()
elseif(PROJECT_IS_TOP_LEVEL AND (MPIRL_BUILD_TESTS OR MPIRL_BUILD_EXAMPLES))
  message(FATAL_ERROR "nlohmann/json.hpp not found (install nlohmann-json3-dev, or set MPIRL_JSON_INCLUDE_DIR): "
                      "the tests and examples run experiments")
else()
  message(WARNING "nlohmann/json.hpp not found: the mpirl/experiment/ headers will not compile")
endif()

if(MPIRL_USE_BLAS)
  find_package(BLAS REQUIRED)
  target_compile_definitions(mpirl INTERFACE EIGEN_USE_BLAS)
  target_link_libraries(mpirl INTERFACE ${BLAS_LIBRARIES})
endif()

if(MPIRL_WITH_BOX2D)
  find_package(box2d 2.4 CONFIG)
  if(box2d_FOUND)
    add_library(mpirl_box2d_envs INTERFACE)
    add_library(mpirl::box2d_envs ALIAS mpirl_box2d_envs)
    set_target_properties(mpirl_box2d_envs PROPERTIES EXPORT_NAME box2d_envs)
    target_link_libraries(mpirl_box2d_envs INTERFACE mpirl box2d::box2d)
    list(APPEND MPIRL_EXPORTED_TARGETS mpirl_box2d_envs)
  else()
    message(WARNING "Box2D 2.4 not found: mpirl::box2d_envs is not provided")
    set(MPIRL_WITH_BOX2D OFF)
  endif()
endif()

if(MPIRL_WITH_HDF5)
  enable_language(C)  # FindHDF5 probes with a C compiler
  find_package(HDF5 COMPONENTS C)
  if(HDF5_FOUND)
    add_library(mpirl_hdf5 INTERFACE)
    add_library(mpirl::hdf5 ALIAS mpirl_hdf5)
    set_target_properties(mpirl_hdf5 PROPERTIES EXPORT_NAME hdf5)
    target_link_libraries(mpirl_hdf5 INTERFACE mpirl HDF5::HDF5)
    list(APPEND MPIRL_EXPORTED_TARGETS mpirl_hdf5)
  else()
    message(WARNING "HDF5 (C API) not found: mpirl::hdf5 is not provided")
    set(MPIRL_WITH_HDF5 OFF)
  endif()
endif()

# MPI is for the runner alone (examples/run_experiment.cpp, experiment/mpi.hpp);
# the library's targets never link it.
if(MPIRL_WITH_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
endif()

# ---- install + export: find_package(mpirl CONFIG) ----
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS ${MPIRL_EXPORTED_TARGETS} EXPORT mpirlTargets)
install(EXPORT mpirlTargets NAMESPACE mpirl:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mpirl)
configure_package_config_file(cmake/mpirlConfig.cmake.in
  ${PROJECT_BINARY_DIR}/mpirlConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mpirl)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/mpirlConfigVersion.cmake
  COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/mpirlConfig.cmake ${PROJECT_BINARY_DIR}/mpirlConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mpirl)

# ---- our own programs: warnings here only, never on users ----
if(MPIRL_BUILD_TESTS OR MPIRL_BUILD_EXAMPLES OR MPIRL_BUILD_BENCHMARKS OR MPIRL_BUILD_FUZZERS)
  add_library(mpirl_dev_flags INTERFACE)
  target_compile_options(mpirl_dev_flags INTERFACE -Wall -Wextra -Wpedantic -Wno-deprecated-enum-enum-conversion)
endif()

if(MPIRL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MPIRL_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(MPIRL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(MPIRL_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MPIRL_BUILD_FUZZERS needs clang (libFuzzer ships with it), not "
                        "${CMAKE_CXX_COMPILER_ID}: configure with the fuzz preset (cmake --preset fuzz) "
                        "or -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_subdirectory(tests/fuzz)
endif()
