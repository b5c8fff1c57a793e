cmake_minimum_required(VERSION 3.25)
project(orni VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
# ccache where the machine has it (developer machines, worktrees sharing one cache); CI builds
# once from clean and gains nothing, so setup does not install it.
find_program(ORNI_CCACHE ccache)
if(ORNI_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${ORNI_CCACHE}")
endif()
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(ORNI_WERROR "Treat warnings as errors" OFF)
option(ORNI_BUILD_TESTS "Build tests" ON)
option(ORNI_BUILD_BENCH "Build benchmarks" ON)
# `orni evolve --mpi` (cluster/). Without it the single-machine build is complete; --mpi then
# says this orni was built without MPI.
option(ORNI_MPI "Build the MPI evaluator (OpenMPI: libopenmpi-dev, openmpi-bin)" ON)

# Every target of the project gets the same warnings; CI turns them into errors.
add_library(orni_warnings INTERFACE)
target_compile_options(orni_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
  -Wno-sign-conversion $<$<BOOL:${ORNI_WERROR}>:-Werror>)

find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(SQLite3 REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
if(ORNI_MPI)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API only; the MPI-2 C++ bindings are deprecated
  find_package(MPI REQUIRED COMPONENTS CXX)
endif()

add_subdirectory(protocols)
add_subdirectory(firmware)
add_subdirectory(drivers)
add_subdirectory(evolve)
add_subdirectory(sim)
if(ORNI_MPI)
  add_subdirectory(cluster)
endif()
add_subdirectory(rig)
add_subdirectory(console)
add_subdirectory(apps)
add_subdirectory(tools)

if(ORNI_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(ORNI_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
