#pragma once
// Wall shear stress on the interface Σ (docs/theory.md §2.9): the tangential part of the viscous
// traction that the fluid exerts on the wall, τ_w = −(σ_v n − (n·σ_v n) n), σ_v = μ(∇u + ∇uᵀ), with
// ∇u and n on the moved geometry x = X + d (the ALE mesh displacement) and n the normal out of
// the fluid. ∇u is taken in the fluid cell beside each face of Σ at the face's vertices; a
// vertex's value is the area-weighted mean over its faces (0 off Σ).
#include "ifsi/discretization.hpp"

#include <vector>

namespace ifsi {

class WallShearStress {
public:
  // dmOut: a P1 vector field on the vertices (FieldWriter's)
  PetscErrorCode Setup(const Discretization &disc, PetscReal mu, DM dmOut);
  // wLoc: dm local (w, p); dLoc: dmVec local (mesh displacement); out: dmOut global
  PetscErrorCode Compute(Vec wLoc, Vec dLoc, Vec out);

private:
  struct Face {
    PetscInt              cell;   // the fluid cell beside it
    PetscReal             N[3];   // reference unit normal out of the fluid
    PetscReal             area;   // reference area (the mean's weight)
    std::vector<PetscInt> outOff; // its vertices' offsets in dmOut's local section
    std::vector<PetscReal> gradW, gradD; // ∇_X of the basis of w and d at the vertices: [vertex][basis][component][dim]
  };
  const Discretization *disc_ = nullptr;
  PetscReal             mu_   = 0;
  DM                    dmOut_ = nullptr;
  PetscInt              nbW_ = 0, nbD_ = 0;
  std::vector<Face>     faces_;
  VecHandle             sumLoc_, wgtLoc_, wgt_;
};

} // namespace ifsi
