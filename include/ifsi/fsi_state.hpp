#pragma once
// The state carried from step to step and the two halves of a step around the solve: LoadAux
// (state → kernel auxiliary fields: the time scheme's histories and extrapolations, a linear map
// of the state) and Commit (new w → η, ALE, shift of the histories). Backward Euler reads
// w^n, η^n, d^n, w_mesh^n; BDF2 also w^{n−1}, η^{n−1}, d^{n−1}, w_mesh^{n−1} (and Commit d^{n−2}).
// Shared by `ifsi forward` and `ifsi estimate`, so both march exactly the same scheme.
#include "ifsi/ale.hpp"
#include "ifsi/effects.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/step_system.hpp"

#include <string>
#include <utility>
#include <vector>

namespace ifsi {

struct FsiState {
  VecHandle w, wLoc;                              // FSI DM: step unknowns (global) and with BCs (local)
  VecHandle wPrev, wPrevLoc;                      // FSI DM: w^{n−1} (local: with the BCs of t^{n−1})
  VecHandle eta, d, dPrev, wm;                    // vector DM, global: η^n, d^n, d^{n−1}, w_mesh^n
  VecHandle etaPrev, dPrev2, wmPrev;              // vector DM, global: η^{n−1}, d^{n−2}, w_mesh^{n−1}
  VecHandle etaLoc, dLoc, wmLoc, wVecLoc;         // vector DM, local
  VecHandle etaPrevLoc, dPrevLoc, wmPrevLoc;      // vector DM, local histories
  // Windkessel outlets (PressureBC::rcr): P_c^n and P_c^{n−1}, one entry per outlet, all on rank 0
  // (null without RCR outlets). At rest: P_c = P_c(0) (a sensitivity: 0, after Zero()).
  VecHandle pc, pcPrev;

  PetscErrorCode Setup(Discretization &disc, const Physics &ph);
  // n: the step being taken (t^n → t^{n+1}), which fixes its BDF coefficients (Physics::StepBdf)
  PetscErrorCode LoadAux(Discretization &disc, PetscInt n) const;
  // w holds the new step solution: η^{n+1} = η_hist + (Δt/a0) w (wall dofs), d^{n+1} = Ext(η^{n+1}),
  // w_mesh^{n+1} = (a0 d^{n+1} − a1 d^n + a2 d^{n−1})/Δt, every history shifted by one step.
  // homogeneous: essential BCs are taken as zero (a sensitivity state ∂(state)/∂θ_i, whose
  // update is the same linear map without the boundary data)
  // Windkessel outlets: P_c^{n+1} = α (C/k P_c,hist + P_d/R_d + Q^{n+1}) with Q^{n+1} = StepSystem::
  // OutletFluxes(w) (homogeneous: without P_d, and plus dQgeom, the flux's geometric part D_s Q[∂s],
  // when given: a sensitivity's dQ = bᵀ ∂w + (∂b)ᵀ w)
  PetscErrorCode Commit(Discretization &disc, const StepSystem &sys, AleExtension &ale, const Physics &ph, PetscInt n, bool homogeneous = false, const std::vector<PetscReal> *dQgeom = nullptr);
  // P_c^n of every Windkessel outlet, on every rank (empty without them)
  PetscErrorCode WindkesselPressures(std::vector<PetscReal> &pcn) const;
  // the histories of a state that has been steady for all t ≤ 0: (·)^{n−1} = (·)^{n−2} = (·)^n,
  // mesh velocities zero (the steady start, after its pseudo-steps converged)
  PetscErrorCode SettleSteady();
  PetscErrorCode CopyFrom(const FsiState &o);
  PetscErrorCode Zero(); // every vector
  PetscErrorCode AXPY(PetscReal a, const FsiState &x); // every vector: this += a·x (a sum of tangents)
  // the local vectors that LoadAux reads: this = a + s·b
  PetscErrorCode SetLocalsCombination(const FsiState &a, PetscReal s, const FsiState &b);
  PetscErrorCode MaxAbs(PetscReal *m) const; // largest entry of η, d, w (scales perturbations)
  // restart support: the global vectors by name, and rebuilding the local ones at time t
  std::vector<std::pair<std::string, Vec>> Named() const;
  PetscErrorCode                           RestoreLocals(Discretization &disc, PetscReal t);
  // every vector, local ones included, in one fixed order (Zero, CopyFrom; a window evaluation's
  // checkpoint keeps each one's local part)
  std::vector<Vec> All() const;

private:
  PetscErrorCode   WindkesselHistory(const Physics::Bdf &b, std::vector<PetscReal> &hist) const;
  Physics          ph_;
  std::vector<const Windkessel *> wk_; // per RCR outlet (in disc.bcs)
  VecHandle        workVec_, workFsi_; // LoadAux's combinations (vector DM, FSI DM, local)
};

// One `rcr` line per Windkessel outlet (flux Q, P_c and the outlet pressure P = R_p Q + P_c) of the
// state after `step` at time t; nothing without Windkessel outlets
PetscErrorCode PrintWindkessels(MPI_Comm comm, const Discretization &disc, const StepSystem &sys, const FsiState &st, PetscInt step, PetscReal t);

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
  std::vector<Effect> effects; // -effects: parameters par.size() ... of the step system, in order
  StepSystem       sys;
  AleExtension     ale;
  FsiState         st;
  PetscErrorCode   Setup(FsiCase &c); // -E_param ..., -effects, step system, ALE factorisation, state
  std::vector<std::string> ParameterNames() const; // stiffness parameters, then the effects'
};

} // namespace ifsi
