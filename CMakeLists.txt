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
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)
find_program(GMSH_EXECUTABLE gmsh REQUIRED)
find_program(SYSTEM_PYTHON /usr/bin/python3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
# HDF5 (the one PETSc was built with: Debian's OpenMPI flavour)
find_path(HDF5_C_INCLUDE hdf5.h PATHS /usr/include/hdf5/openmpi REQUIRED NO_DEFAULT_PATH)
find_library(HDF5_C_LIB NAMES hdf5_openmpi hdf5 PATHS /usr/lib/x86_64-linux-gnu/hdf5/openmpi /usr/lib/x86_64-linux-gnu REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

add_library(ifsi_core
  src/expression.cpp
  src/options.cpp
  src/mesh.cpp
  src/discretization.cpp
  src/boundary.cpp
  src/step_system.cpp
  src/ale.cpp
  src/observation.cpp
  src/output.cpp
  src/forward.cpp
)
target_include_directories(ifsi_core PUBLIC ${CMAKE_SOURCE_DIR}/include ${METIS_INCLUDE_DIR} ${HDF5_C_INCLUDE})
target_link_libraries(ifsi_core PUBLIC PkgConfig::PETSC PkgConfig::MUPARSER MPI::MPI_CXX ${METIS_LIBRARY} ${HDF5_C_LIB})
target_compile_definitions(ifsi_core PUBLIC IFSI_SOURCE_DIR="${CMAKE_SOURCE_DIR}" IFSI_GMSH="${GMSH_EXECUTABLE}")

add_executable(ifsi src/main.cpp)
target_link_libraries(ifsi PRIVATE ifsi_core)

# Meshes: generated from meshes/*.geo at build time (default size); other sizes on first use.
set(MESH_OUT ${CMAKE_BINARY_DIR}/meshes)
file(MAKE_DIRECTORY ${MESH_OUT})
set(MESH_TARGETS)
foreach(geo pipe2d bifurcation2d tube3d)
  if(geo STREQUAL "tube3d")
    set(gdim -3)
  else()
    set(gdim -2)
  endif()
  add_custom_command(OUTPUT ${MESH_OUT}/${geo}.msh
    COMMAND ${GMSH_EXECUTABLE} ${gdim} -v 2 ${CMAKE_SOURCE_DIR}/meshes/${geo}.geo -o ${MESH_OUT}/${geo}.msh
    DEPENDS ${CMAKE_SOURCE_DIR}/meshes/${geo}.geo
    COMMENT "gmsh ${geo}.geo")
  list(APPEND MESH_TARGETS ${MESH_OUT}/${geo}.msh)
endforeach()
add_custom_target(meshes ALL DEPENDS ${MESH_TARGETS})

enable_testing()
add_subdirectory(tests)
