#pragma once
// The state carried from step to step (w^n, η^n, d^n, d^{n−1}, w_mesh^n) and the two halves of a
// step around the solve: LoadAux (state → kernel auxiliary fields) and Commit (new w → η, ALE).
// Shared by `ifsi forward` and `ifsi estimate`, so both march exactly the same scheme.
#include "ifsi/ale.hpp"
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
  PetscErrorCode Commit(Discretization &disc, const StepSystem &sys, AleExtension &ale, const Physics &ph);
  // restart support: the global vectors by name, and rebuilding the local ones at time t
  std::vector<std::pair<std::string, Vec>> Named() const;
  PetscErrorCode                           RestoreLocals(Discretization &disc, PetscReal t);
};

} // namespace ifsi
