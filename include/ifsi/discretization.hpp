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
  // -wall_model membrane (set before CreateDiscretization): a fluid-only mesh, the wall is the
  // Robin condition of paper eq. 6.1 on the interface faces, η lives on the interface nodes
  bool                   membrane = false;
  bool                   axisymmetric = false; // -axisymmetric (set before CreateDiscretization)
  PetscReal              kinematicViscosity = 0; // μ/ρ_f (set before CreateDiscretization): Womersley inflow profiles
  // the cells that carry the stiffness map e(x) (per local cell: index of its point, −1 if none)
  // and the points where e is evaluated (3 per carrier): the wall cells at their centroids, or
  // for the membrane the fluid cells beside Σ at their face's centroid
  std::vector<PetscInt>  stiffnessCarrier;
  std::vector<PetscReal> stiffnessPoints;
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

// Membrane (Discretization::membrane): the curvature coefficient β of paper eq. 6.1,
// β = h_s/(1 − ν²)(4ρ₁² − 2(1 − ν)ρ₂) with the mean and Gaussian curvature ρ₁, ρ₂ of Σ, into the
// aux field AUX_BETA of the cells beside Σ (docs/theory.md §2.5): axisymmetric from the meridian
// polyline of the mesh (its curvature at the nodes) and the hoop curvature n_r/r; plane 2D with
// the ring radius R of -ring_radius, β = h_s/((1 − ν²)R²). Reports the range of β.
PetscErrorCode SetMembraneCurvature(Discretization &disc, const Physics &ph);

// Load ∇_X d of a dmVec local vector into the aux field AUX_GRADD.
PetscErrorCode LoadDisplacementGradient(Discretization &disc, Vec dLoc);

// Set the P0 stiffness-map aux field: f(cell, point) on the stiffness carriers (wall cells at their
// centroid; membrane: the cells beside Σ at their face's centroid), 0 elsewhere.
PetscErrorCode SetStiffnessMap(Discretization &disc, const std::function<PetscReal(PetscInt, const PetscReal *)> &f);

} // namespace ifsi
