#pragma once
// ALE map: the fluid mesh displacement is the harmonic extension of the wall displacement
// (paper eq. 2.2) on the reference fluid mesh. Dofs in the closure of wall cells take η;
// on the sections listed in -ale_bc_list the components -ale_bc_<name>_components (default
// all) are held at zero, so nodes slide in the section's plane. The operator never changes:
// it is factored once (KSP prefix ale_).
#include "ifsi/discretization.hpp"

#include <vector>

namespace ifsi {

class AleExtension {
public:
  PetscErrorCode Setup(Discretization &disc);
  // d = Ext(η); both are global vectors on disc.dmVec
  PetscErrorCode Extend(Vec eta, Vec d);

private:
  MatHandle             A0_, A_;
  KSPHandle             ksp_;
  VecHandle             b_;
  std::vector<PetscInt> wallRows_, slideRows_; // global rows, owned
};

} // namespace ifsi
