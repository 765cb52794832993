#pragma once
// ALE map: the fluid mesh displacement is the harmonic extension of the wall displacement
// (paper eq. 2.2) on the reference fluid mesh. Dofs in the closure of wall cells take η;
// on the sections listed in -ale_bc_list the components -ale_bc_<name>_components (default
// all) are held at zero, so nodes slide in the section's plane, or, with -ale_bc_<name>_follow,
// set to the affine fit (in the other coordinates) of that component of η on the section's rim
// (its interface nodes): the section stays plane and meets the wall's end where the end moves
// along the section's normal (docs/theory.md §4). The operator never changes: it is factored
// once (KSP prefix ale_).
#include "ifsi/discretization.hpp"

#include <array>
#include <vector>

namespace ifsi {

class AleExtension {
public:
  PetscErrorCode Setup(Discretization &disc);
  // d = Ext(η); both are global vectors on disc.dmVec
  PetscErrorCode Extend(Vec eta, Vec d);
  // the cell assembler's operator against PetscFE's (relative Frobenius difference; a test aid)
  PetscErrorCode AssemblyDifference(Discretization &disc, PetscReal *rel);

private:
  PetscErrorCode        AssembleLaplacian(Discretization &disc, Vec xLoc, Mat A, bool reference);
  // a section whose held component follows its rim: owned global rows and their dof locations
  struct FollowingSection {
    PetscInt                               comp = 0;
    std::vector<PetscInt>                  rows, rimRows;
    std::vector<std::array<PetscReal, 3>> X, rimX;
  };
  PetscErrorCode                FollowRims(const PetscScalar *eta, PetscInt rs, PetscScalar *b) const;
  MatHandle                     A0_, A_;
  KSPHandle                     ksp_;
  VecHandle                     b_;
  std::vector<PetscInt>         wallRows_, slideRows_; // global rows, owned
  std::vector<FollowingSection> following_;
  PetscInt                      dim_ = 0;
  MPI_Comm                      comm_ = MPI_COMM_NULL;
};

// Discrete geometric consistency of the ALE update (docs/theory.md §4): the fluid volume
// V(d) = ∫ χ_f det(I + ∇d), the inverted volume (zero for a valid mesh), and the interface flux
// Δt ∫_Σ w·cof(F(d_mid))N with d_mid = (d^n + d^{n+1})/2. In 2D V is quadratic in d, so
// V^{n+1} − V^n equals that flux exactly when the mesh moves with the wall on Σ and slides on
// the sections; in 3D the identity holds to O(|Δd|³).
struct GeometryReport {
  PetscReal volumeOld, volumeNew, interfaceFlux, inverted;
  PetscReal mismatch() const { return (volumeNew - volumeOld) - interfaceFlux; }
};

class GeometryMonitor {
public:
  PetscErrorCode Setup(Discretization &disc);
  // dOld, dNew: dmVec global; wLoc: dm local (velocity field 0); dt: step
  PetscErrorCode Evaluate(Vec dOld, Vec dNew, Vec wLoc, PetscReal dt, GeometryReport *rep);

private:
  PetscErrorCode InterfaceFlux(Vec wLoc, PetscReal dt, PetscReal *flux);
  Discretization *disc_ = nullptr;
  DMHandle        dmGeo_;
  VecHandle       xGlob_, xLoc_, dLoc_;
};

} // namespace ifsi
