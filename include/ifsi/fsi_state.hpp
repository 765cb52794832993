#pragma once
// The state carried from step to step (w^n, η^n, d^n, d^{n−1}, w_mesh^n) and the two halves of a
// step around the solve: LoadAux (state → kernel auxiliary fields) and Commit (new w → η, ALE).
// Shared by `ifsi forward` and `ifsi estimate`, so both march exactly the same scheme.
#include "ifsi/ale.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/step_system.hpp"

#include <string>
#include <utility>
#include <vector>

namespace ifsi {

struct FsiState {
  VecHandle w, wLoc;                              // FSI DM: step unknowns (global) and with BCs (local)
  VecHandle eta, d, dPrev, wm;                    // vector DM, global
  VecHandle etaLoc, dLoc, wmLoc, wVecLoc;         // vector DM, local

  PetscErrorCode Setup(Discretization &disc);
  PetscErrorCode LoadAux(Discretization &disc) const;
  // w holds the new step solution: η^{n+1} = η^n + Δt w (wall dofs), d^{n+1} = Ext(η^{n+1}),
  // w_mesh = (d^{n+1} − d^n)/Δt.
  // homogeneous: essential BCs are taken as zero (a sensitivity state ∂(state)/∂θ_i, whose
  // update is the same linear map without the boundary data)
  PetscErrorCode Commit(Discretization &disc, const StepSystem &sys, AleExtension &ale, const Physics &ph, bool homogeneous = false);
  PetscErrorCode CopyFrom(const FsiState &o);
  PetscErrorCode Zero(); // every vector
  // the local vectors that LoadAux reads: this = a + s·b
  PetscErrorCode SetLocalsCombination(const FsiState &a, PetscReal s, const FsiState &b);
  PetscErrorCode MaxAbs(PetscReal *m) const; // largest entry of η, d, w (scales perturbations)
  // restart support: the global vectors by name, and rebuilding the local ones at time t
  std::vector<std::pair<std::string, Vec>> Named() const;
  PetscErrorCode                           RestoreLocals(Discretization &disc, PetscReal t);
};

// What every command builds from the case options: the mesh and its discretisation ...
struct FsiCase {
  MeshOptions    mo;
  Physics        ph;
  Labels         lb;
  DMHandle       mesh;
  Discretization disc;
  PetscErrorCode Create(MPI_Comm comm); // reads -mesh*, physics and label options
};

// ... and the machinery that marches it (kept separate so a command can validate its own
// input, e.g. measurements, before the costlier assembly and factorisations).
struct FsiStepper {
  Parameterization par;
  StepSystem       sys;
  AleExtension     ale;
  FsiState         st;
  PetscErrorCode   Setup(FsiCase &c); // -E_param ..., step system, ALE factorisation, state
};

} // namespace ifsi
