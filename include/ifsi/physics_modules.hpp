#pragma once
// Region physics of the FSI step as modules (VolumeModule, cell_assembler.hpp): the pointwise
// volume kernels (kernels/fsi.hpp) of one region (the fluid, the wall), registered by name in a
// PetscFunctionList so that another wall law (the membrane) or an axisymmetric weighting is a new
// entry, not a branch in shared kernels.
#include "ifsi/cell_assembler.hpp"

#include <string>

namespace ifsi {

// The registered modules' names, and the module of a name (a clear error for an unknown one).
PetscErrorCode GetVolumeModule(MPI_Comm comm, const std::string &name, VolumeModule *m);
std::string    VolumeModuleNames();

} // namespace ifsi
