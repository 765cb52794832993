#pragma once
// Finite-element spaces and DMs of the monolithic FSI step (docs/theory.md §2):
//   dm     : fields (w P2 vector on fluid ∪ wall, p P1 on fluid vertices), essential BCs
//   dmAux  : auxiliary fields of the step kernels (kernels/fsi.hpp: χ_f, e, d, w^n, w_mesh, η^n)
//   dmVec  : one P2 vector field, no constraints: η, d, w_mesh and velocity histories live here
//   dmGrad : one discontinuous P1 dim×dim field: ∇d cell by cell (AUX_GRADD, for face integrals)
#include "ifsi/boundary.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/options.hpp"
#include "ifsi/petsc_handle.hpp"

#include <functional>
#include <vector>

namespace ifsi {

struct Discretization {
  PetscInt  dim        = 0;
  PetscInt  velDegree  = 2; // Taylor–Hood P2–P1
  DMHandle  dm, dmAux, dmVec, dmExtAux, dmGrad;
  VecHandle auxLoc;         // local aux vector of dm
  VecHandle extAuxLoc;      // local aux vector of the extension problem on dmVec (χ_f)
  VecHandle wallMaskLoc;    // dmVec local: 1 on dofs in the closure of wall cells
  VecHandle gradLoc;        // dmGrad local work vector
  LabelRef  fluid, wall, interface;
  BoundaryConditions bcs;
  std::vector<LabelRef> effectBoundaries; // groups with kernels of extraBoundaries (the effects' surfaces): they read the aux fields
};

// Kernels on surfaces beyond -bc_list (the diagnosis effects' own: src/fsi/effects.cpp), set after
// the boundary conditions and before the aux fields are attached; each adds its label to
// disc.effectBoundaries.
using BoundarySetup = std::function<PetscErrorCode(Discretization &)>;
PetscErrorCode CreateDiscretization(DM mesh, const Labels &labels, Discretization &disc, const BoundarySetup &extraBoundaries = {});

// Copy field `fFrom` of a local vector on dmFrom into field `fTo` of a local vector on dmTo (same
// mesh). Where the target has fewer dofs per point (P2 → P1) the leading ones are copied.
PetscErrorCode CopyFieldLocal(DM dmFrom, Vec from, PetscInt fFrom, DM dmTo, Vec to, PetscInt fTo);

// A global vector of disc.dm that is > 0 on the velocity dofs in the closure of a wall cell (the
// interface included) and 0 elsewhere: the wall/fluid split of the step system's velocity block.
PetscErrorCode CreateWallVelocityMark(const Discretization &disc, Vec *mark);

// Load ∇_X d of a dmVec local vector into the aux field AUX_GRADD.
PetscErrorCode LoadDisplacementGradient(Discretization &disc, Vec dLoc);

// Set the P0 stiffness-map aux field: f(cell, centroid) on wall cells, 0 on fluid cells.
PetscErrorCode SetStiffnessMap(Discretization &disc, const std::function<PetscReal(PetscInt, const PetscReal *)> &f);

} // namespace ifsi
