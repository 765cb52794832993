#pragma once
// Field output: velocity, wall displacement, mesh displacement (vertex values of the P2 fields),
// pressure and the wall shear stress on Σ (WallShearStress), every -output_every steps, to <dir>/fields.h5 (PETSc HDF5 viewer, one time
// series) with <dir>/fields.xmf so ParaView opens it.
#include "ifsi/discretization.hpp"
#include "ifsi/wall_shear_stress.hpp"

#include <string>
#include <vector>

namespace ifsi {

class FieldWriter {
public:
  PetscErrorCode Setup(Discretization &disc, const std::string &dir, PetscReal mu); // mu: the wall shear stress's viscosity
  // wLoc: dm local (w, p); etaLoc, dLoc: dmVec local
  PetscErrorCode Write(PetscInt step, PetscReal t, Vec wLoc, Vec etaLoc, Vec dLoc);
  PetscErrorCode Finish();

private:
  Discretization     *disc_ = nullptr;
  std::string         dir_;
  DMHandle            dmV_, dmS_; // P1 vector / scalar on vertices
  VecHandle           vLoc_, sLoc_, vGlob_, sGlob_;
  ViewerHandle        viewer_;
  std::vector<double> times_;
  WallShearStress     wss_;
};

} // namespace ifsi
