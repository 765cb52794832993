cmake_minimum_required(VERSION 3.18)
project(ifsi LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(PETSC REQUIRED IMPORTED_TARGET petsc>=3.18)
pkg_check_modules(MUPARSER REQUIRED IMPORTED_TARGET muparser)
find_package(MPI REQUIRED COMPONENTS C CXX)
find_package(nlohmann_json 3 REQUIRED)
find_package(LAPACK REQUIRED) # small dense solves (petscblaslapack.h): PETSc does not re-export it
find_package(Boost 1.71 REQUIRED) # header-only Boost.Math: the χ² tail of the least-squares statistics
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
find_program(GMSH_EXECUTABLE gmsh REQUIRED)
# HDF5 (the one PETSc was built with: Debian's OpenMPI flavour)
find_path(HDF5_C_INCLUDE hdf5.h PATHS /usr/include/hdf5/openmpi REQUIRED NO_DEFAULT_PATH)
find_library(HDF5_C_LIB NAMES hdf5_openmpi hdf5 PATHS /usr/lib/x86_64-linux-gnu/hdf5/openmpi /usr/lib/x86_64-linux-gnu REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# AddressSanitizer + UBSan build of everything (scripts/check-sanitizers runs a short ctest on it)
option(IFSI_SANITIZE "build with -fsanitize=address,undefined" OFF)
if(IFSI_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# src/ by layer, in the order of the data flow: core (options, expressions) → mesh (mesh,
# spaces, boundary conditions, ALE) → fsi (the step system, its parameters and effects, the time
# loop) → lsq (the least-squares layer: window problem, dense algebra, statistics, Taylor test,
# the bounded fit) → estimation (per-instant and window fits) and diagnose (the model-gap
# workflow), both on lsq; io beside.
add_library(ifsi_core
  src/core/expression.cpp
  src/core/options.cpp
  src/core/log.cpp
  src/core/womersley.cpp
  src/mesh/mesh.cpp
  src/mesh/discretization.cpp
  src/mesh/surface_curvature.cpp
  src/mesh/boundary.cpp
  src/mesh/flow_inlet.cpp
  src/mesh/cell_assembler.cpp
  src/mesh/ale.cpp
  src/fsi/physics_modules.cpp
  src/fsi/step_system.cpp
  src/fsi/step_solver.cpp
  src/fsi/effects.cpp
  src/fsi/parameterization.cpp
  src/fsi/fsi_state.cpp
  src/fsi/steady_start.cpp
  src/fsi/forward.cpp
  src/fsi/wall_shear_stress.cpp
  src/io/files.cpp
  src/io/measurement.cpp
  src/io/observation.cpp
  src/io/output.cpp
  src/io/checkpoint.cpp
  src/lsq/dense.cpp
  src/lsq/statistics.cpp
  src/lsq/observed.cpp
  src/lsq/taylor.cpp
  src/lsq/window_problem.cpp
  src/lsq/bounded_fit.cpp
  src/estimation/estimate.cpp
  src/estimation/estimate_options.cpp
  src/estimation/instant_tao.cpp
  src/estimation/per_instant.cpp
  src/estimation/morozov.cpp
  src/estimation/window_estimate.cpp
  src/estimation/error_check.cpp
  src/estimation/summary.cpp
  src/diagnose/noise.cpp
  src/diagnose/report.cpp
  src/diagnose/diagnose.cpp
)
target_include_directories(ifsi_core PUBLIC ${CMAKE_SOURCE_DIR}/include ${METIS_INCLUDE_DIR} ${HDF5_C_INCLUDE})
target_link_libraries(ifsi_core PUBLIC PkgConfig::PETSC PkgConfig::MUPARSER MPI::MPI_CXX nlohmann_json::nlohmann_json LAPACK::LAPACK Boost::headers ${METIS_LIBRARY} ${HDF5_C_LIB})
target_compile_definitions(ifsi_core PUBLIC IFSI_GMSH="${GMSH_EXECUTABLE}" IFSI_SCRIPTS_DIR="${CMAKE_SOURCE_DIR}/scripts")

add_executable(ifsi src/main.cpp)
target_link_libraries(ifsi PRIVATE ifsi_core)

# Meshes are generated from meshes/*.geo on first use (src/mesh.cpp), cached per size.

enable_testing()
add_subdirectory(tests)
