#pragma once
// The step system's linear solver beyond the default MUMPS LU: the fieldsplit route for 3D.
#include "ifsi/discretization.hpp"

#include <petscksp.h>

namespace ifsi {

// With -fwd_pc_type fieldsplit (Schur on the DM's fields velocity | pressure) and
// -fwd_fieldsplit_velocity_pc_type fieldsplit, split the velocity block once more into its wall
// dofs (closure of the wall cells, the interface included) and its fluid dofs, as the inner
// splits "wall" and "fluid". Call after KSPSetOperators and before the first KSPSolve; does
// nothing for other solvers. The operators' nonzero pattern must not change afterwards.
PetscErrorCode ConfigureVelocitySplit(KSP ksp, const Discretization &disc);

// The inner split "wall" of ConfigureVelocitySplit's velocity block (its KSP), or NULL when the
// solver has none. Call after ConfigureVelocitySplit.
PetscErrorCode GetWallSplitKSP(KSP ksp, KSP *wall);

// Whether KSPSolveTranspose cannot be used with this solver: PETSc 3.18's PCFIELDSPLIT applies
// its transpose for additive and multiplicative splits but not for the Schur factorisation.
PetscErrorCode SolverNeedsExplicitTranspose(KSP ksp, PetscBool *explicitTranspose);

} // namespace ifsi
