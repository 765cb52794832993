#pragma once
// The data side of the least-squares problems of `ifsi estimate` and `ifsi diagnose`: which step
// fits which measurement instant, the measured values and weights of an instant, and the model's
// displacement at the observation points tracked through the step unknown.
#include "ifsi/fsi_state.hpp"
#include "ifsi/measurement.hpp"

#include <map>
#include <vector>

namespace ifsi::lsq {

// A measurement instant τ_k = (n + α)Δt, fitted at step n+1 with the model's η interpolated
// linearly in time between t^n and t^{n+1} (α = 1: on the grid); keyed by the step n+1.
struct Instant {
  PetscInt  k;
  PetscReal alpha;
};
using InstantMap = std::map<PetscInt, Instant>;
// τ_k = (n + α)Δt is fitted at step n+1 (α = 1 on the grid); of several instants inside one step
// only the last is kept (counted in skipped; offGrid: those between steps)
void BuildInstantMap(const Measurements &meas, const Physics &ph, InstantMap *map, PetscInt *offGrid, PetscInt *skipped);

// The model's displacement at the observation points, Bη, tracked through the step unknown w
// (the same BDF update as the wall, src/fsi/fsi_state.cpp):
//   Bη^{n+1} = Bη_hist + (Δt/a0) B_w w,   Bη_hist = (a1 Bη^n − a2 Bη^{n−1})/a0,
// and an instant at t^n + αΔt sees (1 − α)Bη^n + α Bη^{n+1} = Base(α) + Coefficient(α) B_w w.
// One helper for the per-instant misfit and adjoint, the window misfit and its sensitivities
// (a sensitivity ∂Bη/∂θ_i obeys the same update, from zero history).
struct ObservedDisplacement {
  VecHandle cur, prev, work; // Bη^n, Bη^{n−1} (obs space)
  Physics   ph;              // the BDF coefficients of each step (Physics::StepBdf)

  PetscErrorCode Setup(Vec obsTemplate, const Physics &phys)
  {
    PetscFunctionBeginUser;
    ph = phys;
    for (Vec *v : {cur.out(), prev.out(), work.out()}) PetscCall(VecDuplicate(obsTemplate, v));
    PetscCall(Zero());
    PetscFunctionReturn(0);
  }
  PetscErrorCode Zero()
  {
    PetscFunctionBeginUser;
    PetscCall(VecZeroEntries(cur));
    PetscCall(VecZeroEntries(prev));
    PetscFunctionReturn(0);
  }
  PetscErrorCode CopyFrom(const ObservedDisplacement &o)
  {
    PetscFunctionBeginUser;
    PetscCall(VecCopy(o.cur, cur));
    PetscCall(VecCopy(o.prev, prev));
    PetscFunctionReturn(0);
  }
  PetscErrorCode Settle() // the history of a steady state: Bη^{n−1} = Bη^n (FsiState::SettleSteady)
  {
    PetscFunctionBeginUser;
    PetscCall(VecCopy(cur, prev));
    PetscFunctionReturn(0);
  }
  PetscErrorCode AXPY(PetscReal a, const ObservedDisplacement &o) // this += a·o (a sum of tangents, a linearised shift)
  {
    PetscFunctionBeginUser;
    PetscCall(VecAXPY(cur, a, o.cur));
    PetscCall(VecAXPY(prev, a, o.prev));
    PetscFunctionReturn(0);
  }
  // of an instant inside step n (t^n → t^{n+1})
  PetscReal Coefficient(PetscReal alpha, PetscInt n) const { return alpha * ph.dt / ph.StepBdf(n).a0; }
  // out = (1 − α)Bη^n + α Bη_hist (backward Euler: Bη^n, copied exactly)
  PetscErrorCode Base(PetscReal alpha, PetscInt n, Vec out) const
  {
    const Physics::Bdf b = ph.StepBdf(n);
    PetscFunctionBeginUser;
    if (!b.second) PetscCall(VecCopy(cur, out));
    else PetscCall(VecAXPBYPCZ(out, 1.0 - alpha + alpha * b.a1 / b.a0, -alpha * b.a2 / b.a0, 0.0, cur, prev));
    PetscFunctionReturn(0);
  }
  // step n with the new B_w w
  PetscErrorCode Advance(Vec Bww, PetscInt n)
  {
    const Physics::Bdf b = ph.StepBdf(n);
    PetscFunctionBeginUser;
    if (!b.second) {
      PetscCall(VecCopy(cur, prev));
      PetscCall(VecAXPY(cur, ph.dt / b.a0, Bww)); // (a0 = 1, except in the steady start's pseudo-steps)
    } else {
      PetscCall(VecAXPBYPCZ(work, b.a1 / b.a0, -b.a2 / b.a0, 0.0, cur, prev));
      PetscCall(VecAXPY(work, ph.dt / b.a0, Bww));
      PetscCall(VecCopy(cur, prev));
      PetscCall(VecCopy(work, cur));
    }
    PetscFunctionReturn(0);
  }
};

// Measured displacement and weights (mask/σ²) of instant k, per observation row (rank 0 layout).
void InstantData(const Measurements &meas, PetscInt k, std::vector<double> &d, std::vector<double> &w);
// ½|d_k|²_W of instant k: the natural scale of its misfit (the stopping tolerances are relative to it)
PetscReal DataNorm(const Measurements &meas, PetscInt k);
PetscErrorCode VecFromArray(Vec v, const double *a); // fill the rank-0 entries of an obs vector


} // namespace ifsi::lsq
