#pragma once
// Region physics as modules: a module is the set of pointwise volume kernels (kernels/fsi.hpp) of one
// region of the monolithic step (the fluid, the wall), registered by name in a PetscFunctionList so
// that another wall law (the membrane) or an axisymmetric weighting is a new entry, not a branch in
// shared kernels. The cell assembler (cell_assembler.hpp) calls a region's module on its cells.
#include <petscds.h>

#include <string>

namespace ifsi {

struct VolumeModule {
  std::string    name;
  // residual per test field f (0: w, 1: p): f0[f], f1[f] (NULL = no term)
  PetscPointFunc f0[2] = {nullptr, nullptr}, f1[2] = {nullptr, nullptr};
  // Jacobian per (test, trial) pair and kind g0..g3 (NULL = no term)
  PetscPointJac  g[2][2][4] = {};
  // every term of the module is proportional to this kernel constant (−1: none), so that the
  // assembler skips the region when it is zero (the pieces M_i, r_i of a wall parameter)
  PetscInt       scaleConstant = -1;
  // the auxiliary fields whose gradients the kernels read (bit f for field f): the assembler
  // evaluates only these (PETSc's path evaluates all; the reference test compares the two)
  unsigned       auxGradients = ~0u;
};

// The registered modules' names, and the module of a name (a clear error for an unknown one).
PetscErrorCode GetVolumeModule(MPI_Comm comm, const std::string &name, VolumeModule *m);
std::string    VolumeModuleNames();

} // namespace ifsi
