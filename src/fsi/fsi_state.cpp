#include "ifsi/fsi_state.hpp"

#include "ifsi/log.hpp"
#include "ifsi/kernels/fsi.hpp"

namespace ifsi {

namespace {
// a rank-0 vector's entries on every rank
PetscErrorCode Replicated(Vec v, std::vector<PetscReal> &out)
{
  PetscInt           n, nloc;
  const PetscScalar *a;
  PetscFunctionBeginUser;
  PetscCall(VecGetSize(v, &n));
  PetscCall(VecGetLocalSize(v, &nloc));
  out.assign(n, 0.0);
  PetscCall(VecGetArrayRead(v, &a));
  for (PetscInt i = 0; i < nloc; ++i) out[i] = PetscRealPart(a[i]);
  PetscCall(VecRestoreArrayRead(v, &a));
  if (n) PetscCallMPI(MPI_Bcast(out.data(), (int)n, MPIU_REAL, 0, PetscObjectComm((PetscObject)v)));
  PetscFunctionReturn(0);
}
// set a rank-0 vector from values known on every rank
PetscErrorCode SetReplicated(Vec v, const std::vector<PetscReal> &vals)
{
  PetscInt     nloc;
  PetscScalar *a;
  PetscFunctionBeginUser;
  PetscCall(VecGetLocalSize(v, &nloc));
  PetscCall(VecGetArray(v, &a));
  for (PetscInt i = 0; i < nloc; ++i) a[i] = vals[i];
  PetscCall(VecRestoreArray(v, &a));
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode FsiState::Setup(Discretization &disc, const Physics &ph)
{
  PetscFunctionBeginUser;
  ph_ = ph;
  PetscCall(DMCreateGlobalVector(disc.dm, w.out()));
  PetscCall(VecDuplicate(w, wPrev.out()));
  PetscCall(DMCreateLocalVector(disc.dm, wLoc.out()));
  PetscCall(VecDuplicate(wLoc, wPrevLoc.out()));
  PetscCall(VecDuplicate(wLoc, workFsi_.out()));
  PetscCall(DMCreateGlobalVector(disc.dmVec, eta.out()));
  for (Vec *v : {d.out(), dPrev.out(), wm.out(), etaPrev.out(), dPrev2.out(), wmPrev.out()}) PetscCall(VecDuplicate(eta, v));
  PetscCall(DMCreateLocalVector(disc.dmVec, etaLoc.out()));
  for (Vec *v : {dLoc.out(), wmLoc.out(), wVecLoc.out(), etaPrevLoc.out(), dPrevLoc.out(), wmPrevLoc.out(), workVec_.out()}) PetscCall(VecDuplicate(etaLoc, v));
  wk_.clear();
  for (const PressureBC &pb : disc.bcs.pressure)
    if (pb.rcr >= 0) wk_.push_back(&pb.wk);
  if (!wk_.empty()) {
    PetscMPIInt rank;
    PetscCallMPI(MPI_Comm_rank(PetscObjectComm((PetscObject)disc.dm.get()), &rank));
    PetscCall(VecCreateMPI(PetscObjectComm((PetscObject)disc.dm.get()), rank ? 0 : (PetscInt)wk_.size(), (PetscInt)wk_.size(), pc.out()));
    PetscCall(VecDuplicate(pc, pcPrev.out()));
  }
  PetscCall(Zero()); // at rest for t <= 0: the exact history of every scheme (no start-up step)
  if (!wk_.empty()) { // ... with the Windkessels' initial pressure
    std::vector<PetscReal> p0(wk_.size());
    for (size_t i = 0; i < wk_.size(); ++i) p0[i] = wk_[i]->Pc0;
    PetscCall(SetReplicated(pc, p0));
    PetscCall(SetReplicated(pcPrev, p0));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::WindkesselPressures(std::vector<PetscReal> &pcn) const
{
  PetscFunctionBeginUser;
  pcn.clear();
  if (pc) PetscCall(Replicated(pc, pcn));
  PetscFunctionReturn(0);
}

std::vector<Vec> FsiState::All() const
{
  std::vector<Vec> v = {w, wLoc, wPrev, wPrevLoc, eta, d, dPrev, wm, etaPrev, dPrev2, wmPrev, etaLoc, dLoc, wmLoc, wVecLoc, etaPrevLoc, dPrevLoc, wmPrevLoc};
  if (pc) v.insert(v.end(), {pc, pcPrev});
  return v;
}

PetscErrorCode FsiState::Zero()
{
  PetscFunctionBeginUser;
  for (Vec v : All()) PetscCall(VecZeroEntries(v));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::AXPY(PetscReal a, const FsiState &x)
{
  const std::vector<Vec> from = x.All(), to = All();
  PetscFunctionBeginUser;
  for (size_t i = 0; i < to.size(); ++i) PetscCall(VecAXPY(to[i], a, from[i]));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::LoadAux(Discretization &disc, PetscInt n) const
{
  const Physics::Bdf b = ph_.StepBdf(n);
  PetscFunctionBeginUser;
  PetscCall(InStage(&LogStages::aux, [&]() -> PetscErrorCode {
    if (!b.second) { // backward Euler: the state itself (d* = d^n, u* = w_hist = w^n, w_mesh* = w_mesh^n, η_hist = η^n)
      PetscCall(CopyFieldLocal(disc.dmVec, dLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_D));
      PetscCall(LoadDisplacementGradient(disc, dLoc));
      PetscCall(CopyFieldLocal(disc.dm, wLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_U));
      PetscCall(CopyFieldLocal(disc.dm, wLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_UC));
      PetscCall(CopyFieldLocal(disc.dmVec, wmLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_WM));
      PetscCall(CopyFieldLocal(disc.dmVec, etaLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_ETA));
      return PetscErrorCode(0);
    }
    // BDF2: second-order extrapolations y* = 2y^n − y^{n−1} of the geometry and the convective
    // velocity (geometry-convective explicit), histories y_hist = (a1 y^n − a2 y^{n−1})/a0
    PetscCall(VecAXPBYPCZ(workVec_, 2.0, -1.0, 0.0, dLoc, dPrevLoc));
    PetscCall(CopyFieldLocal(disc.dmVec, workVec_, 0, disc.dmAux, disc.auxLoc, kernels::AUX_D));
    PetscCall(LoadDisplacementGradient(disc, workVec_));
    PetscCall(VecAXPBYPCZ(workVec_, 2.0, -1.0, 0.0, wmLoc, wmPrevLoc));
    PetscCall(CopyFieldLocal(disc.dmVec, workVec_, 0, disc.dmAux, disc.auxLoc, kernels::AUX_WM));
    PetscCall(VecAXPBYPCZ(workVec_, b.a1 / b.a0, -b.a2 / b.a0, 0.0, etaLoc, etaPrevLoc));
    PetscCall(CopyFieldLocal(disc.dmVec, workVec_, 0, disc.dmAux, disc.auxLoc, kernels::AUX_ETA));
    PetscCall(VecAXPBYPCZ(workFsi_, 2.0, -1.0, 0.0, wLoc, wPrevLoc));
    PetscCall(CopyFieldLocal(disc.dm, workFsi_, 0, disc.dmAux, disc.auxLoc, kernels::AUX_UC));
    PetscCall(VecAXPBYPCZ(workFsi_, b.a1 / b.a0, -b.a2 / b.a0, 0.0, wLoc, wPrevLoc));
    PetscCall(CopyFieldLocal(disc.dm, workFsi_, 0, disc.dmAux, disc.auxLoc, kernels::AUX_U));
    return PetscErrorCode(0);
  }));
  if (pc) PetscCall(WindkesselHistory(b, disc.bcs.pcHist));
  PetscFunctionReturn(0);
}

// P_c,hist = (a1 P_c^n − a2 P_c^{n−1})/a0 of every Windkessel outlet
PetscErrorCode FsiState::WindkesselHistory(const Physics::Bdf &b, std::vector<PetscReal> &hist) const
{
  std::vector<PetscReal> p, pp;
  PetscFunctionBeginUser;
  PetscCall(Replicated(pc, p));
  PetscCall(Replicated(pcPrev, pp));
  hist.resize(p.size());
  for (size_t i = 0; i < p.size(); ++i) hist[i] = (b.a1 * p[i] - b.a2 * pp[i]) / b.a0;
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::Commit(Discretization &disc, const StepSystem &sys, AleExtension &ale, const Physics &ph, PetscInt n, bool homogeneous, const std::vector<PetscReal> *dQgeom)
{
  const Physics::Bdf b = ph.StepBdf(n);
  PetscFunctionBeginUser;
  if (pc) { // the Windkessels first: Q^{n+1} from w with the step's flux functionals
    std::vector<PetscReal> Q, hist;
    PetscCall(sys.OutletFluxes(w, Q));
    PetscCall(WindkesselHistory(b, hist));
    for (size_t i = 0; i < Q.size(); ++i) hist[i] = wk_[i]->Update(ph.dt / b.a0, hist[i], Q[i] + (dQgeom ? (*dQgeom)[i] : 0.0), homogeneous);
    PetscCall(VecCopy(pc, pcPrev));
    PetscCall(SetReplicated(pc, hist));
  }
  // shift the histories: (·)^{n−1} ← (·)^n
  PetscCall(VecCopy(wLoc, wPrevLoc));
  PetscCall(DMLocalToGlobal(disc.dm, wPrevLoc, INSERT_VALUES, wPrev));
  PetscCall(VecCopy(eta, etaPrev));
  PetscCall(VecCopy(dPrev, dPrev2));
  PetscCall(VecCopy(dLoc, dPrevLoc));
  PetscCall(VecCopy(wm, wmPrev));
  PetscCall(VecCopy(wmLoc, wmPrevLoc));
  if (homogeneous) {
    PetscCall(VecZeroEntries(wLoc));
    PetscCall(DMGlobalToLocal(disc.dm, w, INSERT_VALUES, wLoc));
  } else PetscCall(sys.ToLocal(w, wLoc));
  PetscCall(CopyFieldLocal(disc.dm, wLoc, 0, disc.dmVec, wVecLoc, 0));
  PetscCall(VecPointwiseMult(wVecLoc, wVecLoc, disc.wallMaskLoc));
  // η^{n+1} = η_hist + (Δt/a0) w
  if (b.second) {
    PetscCall(VecAXPBYPCZ(workVec_, b.a1 / b.a0, -b.a2 / b.a0, 0.0, etaLoc, etaPrevLoc));
    PetscCall(VecAXPY(workVec_, ph.dt / b.a0, wVecLoc));
    PetscCall(VecCopy(etaLoc, etaPrevLoc));
    PetscCall(VecCopy(workVec_, etaLoc));
  } else { // a1 = a0 (1 for backward Euler, Δt/steady_dt for a pseudo-time step)
    PetscCall(VecCopy(etaLoc, etaPrevLoc));
    PetscCall(VecAXPY(etaLoc, ph.dt / b.a0, wVecLoc));
  }
  PetscCall(DMLocalToGlobal(disc.dmVec, etaLoc, INSERT_VALUES, eta));
  PetscCall(VecCopy(d, dPrev));
  if (ph.moving_mesh) PetscCall(ale.Extend(eta, d));
  // w_mesh^{n+1} = (a0 d^{n+1} − a1 d^n + a2 d^{n−1})/Δt: on the interface (d = η) exactly the
  // wall velocity w, so the relative convective velocity vanishes there
  if (b.second) {
    PetscCall(VecAXPBYPCZ(wm, b.a0 / ph.dt, -b.a1 / ph.dt, 0.0, d, dPrev));
    PetscCall(VecAXPY(wm, b.a2 / ph.dt, dPrev2));
  } else {
    PetscCall(VecWAXPY(wm, -1.0, dPrev, d));
    PetscCall(VecScale(wm, b.a0 / ph.dt));
  }
  PetscCall(DMGlobalToLocal(disc.dmVec, d, INSERT_VALUES, dLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, wm, INSERT_VALUES, wmLoc));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::SettleSteady()
{
  PetscFunctionBeginUser;
  PetscCall(VecCopy(wLoc, wPrevLoc)); // the boundary data of t ≤ 0 are those of t = 0
  PetscCall(VecCopy(w, wPrev));
  PetscCall(VecCopy(eta, etaPrev));
  PetscCall(VecCopy(etaLoc, etaPrevLoc));
  PetscCall(VecCopy(d, dPrev));
  PetscCall(VecCopy(d, dPrev2));
  PetscCall(VecCopy(dLoc, dPrevLoc));
  for (Vec v : {wm.get(), wmPrev.get(), wmLoc.get(), wmPrevLoc.get()}) PetscCall(VecZeroEntries(v));
  if (pc) PetscCall(VecCopy(pc, pcPrev));
  PetscFunctionReturn(0);
}

PetscErrorCode PrintWindkessels(MPI_Comm comm, const Discretization &disc, const StepSystem &sys, const FsiState &st, PetscInt step, PetscReal t)
{
  PetscFunctionBeginUser;
  if (!disc.bcs.numRcr) PetscFunctionReturn(0);
  std::vector<PetscReal> Q, pcn;
  PetscCall(sys.OutletFluxes(st.w, Q));
  PetscCall(st.WindkesselPressures(pcn));
  for (const PressureBC &pb : disc.bcs.pressure)
    if (pb.rcr >= 0)
      PetscCall(PetscPrintf(comm, "rcr %4d  t = %.8e  %s  Q = %.10e  P_c = %.10e  P = %.10e\n", (int)step, (double)t, pb.name.c_str(), (double)Q[pb.rcr], (double)pcn[pb.rcr], (double)(pb.wk.Rp * Q[pb.rcr] + pcn[pb.rcr])));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::CopyFrom(const FsiState &o)
{
  PetscFunctionBeginUser;
  const std::vector<Vec> from = o.All(), to = All();
  for (size_t i = 0; i < to.size(); ++i) PetscCall(VecCopy(from[i], to[i]));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::SetLocalsCombination(const FsiState &a, PetscReal s, const FsiState &b)
{
  PetscFunctionBeginUser;
  PetscCall(VecWAXPY(wLoc, s, b.wLoc, a.wLoc));
  PetscCall(VecWAXPY(etaLoc, s, b.etaLoc, a.etaLoc));
  PetscCall(VecWAXPY(dLoc, s, b.dLoc, a.dLoc));
  PetscCall(VecWAXPY(wmLoc, s, b.wmLoc, a.wmLoc));
  PetscCall(VecWAXPY(wPrevLoc, s, b.wPrevLoc, a.wPrevLoc));
  PetscCall(VecWAXPY(etaPrevLoc, s, b.etaPrevLoc, a.etaPrevLoc));
  PetscCall(VecWAXPY(dPrevLoc, s, b.dPrevLoc, a.dPrevLoc));
  PetscCall(VecWAXPY(wmPrevLoc, s, b.wmPrevLoc, a.wmPrevLoc));
  if (pc) {
    PetscCall(VecWAXPY(pc, s, b.pc, a.pc));
    PetscCall(VecWAXPY(pcPrev, s, b.pcPrev, a.pcPrev));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode FsiState::MaxAbs(PetscReal *m) const
{
  PetscReal v;
  PetscFunctionBeginUser;
  *m = 0;
  for (Vec x : {eta.get(), d.get(), w.get()}) {
    PetscCall(VecNorm(x, NORM_INFINITY, &v));
    *m = PetscMax(*m, v);
  }
  PetscFunctionReturn(0);
}

std::vector<std::pair<std::string, Vec>> FsiState::Named() const
{
  std::vector<std::pair<std::string, Vec>> v = {{"w", w}, {"eta", eta}, {"d", d}, {"d_prev", dPrev}, {"w_mesh", wm}, {"w_prev", wPrev}, {"eta_prev", etaPrev}, {"d_prev2", dPrev2}, {"w_mesh_prev", wmPrev}};
  if (pc) v.insert(v.end(), {{"windkessel_pc", pc.get()}, {"windkessel_pc_prev", pcPrev.get()}});
  return v;
}

PetscErrorCode FsiState::RestoreLocals(Discretization &disc, PetscReal t)
{
  PetscFunctionBeginUser;
  PetscCall(DMGlobalToLocal(disc.dm, w, INSERT_VALUES, wLoc));
  PetscCall(DMPlexInsertBoundaryValues(disc.dm, PETSC_TRUE, wLoc, t, NULL, NULL, NULL));
  PetscCall(DMGlobalToLocal(disc.dm, wPrev, INSERT_VALUES, wPrevLoc));
  PetscCall(DMPlexInsertBoundaryValues(disc.dm, PETSC_TRUE, wPrevLoc, t - ph_.dt, NULL, NULL, NULL));
  PetscCall(DMGlobalToLocal(disc.dmVec, eta, INSERT_VALUES, etaLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, d, INSERT_VALUES, dLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, wm, INSERT_VALUES, wmLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, etaPrev, INSERT_VALUES, etaPrevLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, dPrev, INSERT_VALUES, dPrevLoc));
  PetscCall(DMGlobalToLocal(disc.dmVec, wmPrev, INSERT_VALUES, wmPrevLoc));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiCase::Create(MPI_Comm comm)
{
  PetscFunctionBeginUser;
  PetscCall(ReadMeshOptions(comm, mo));
  PetscCall(ReadPhysics(comm, ph));
  PetscCall(ReadLabels(comm, lb));
  PetscCall(CreateMesh(comm, mo, mesh.out()));
  disc.membrane     = ph.membrane();
  disc.axisymmetric = ph.axisymmetric;
  disc.kinematicViscosity = ph.rho_f > 0 ? ph.mu / ph.rho_f : 0;
  PetscCall(CreateDiscretization(mesh, lb, disc, SetupEffectBoundaries));
  if (disc.membrane) PetscCall(SetMembraneCurvature(disc, ph));
  PetscFunctionReturn(0);
}

PetscErrorCode FsiStepper::Setup(FsiCase &c)
{
  PetscFunctionBeginUser;
  PetscCall(CreateParameterization(c.disc, &par));
  std::vector<std::string> names;
  PetscCall(ReadEffectList(PetscObjectComm((PetscObject)c.disc.dm.get()), &names));
  PetscCheck(!c.ph.wall_geometric || par.kind != "cells", PetscObjectComm((PetscObject)c.disc.dm.get()), PETSC_ERR_USER_INPUT, "-wall_geometric_stiffness cannot be combined with -E_param cells (its cell-wise gradient has no geometric term)");
  PetscCheck(names.empty() || par.kind != "cells", PetscObjectComm((PetscObject)c.disc.dm.get()), PETSC_ERR_SUP, "-effects cannot be combined with -E_param cells");
  effects.resize(names.size());
  for (size_t i = 0; i < names.size(); ++i) PetscCall(CreateEffect(c.disc, names[i], &effects[i]));
  if (par.kind == "cells") PetscCall(sys.SetupCells(c.disc, c.ph, par.size(), par.cellIndex));
  else {
    std::vector<AffinePiece> pieces;
    for (const StiffnessBasis &phi : par.basis) pieces.push_back(StiffnessPiece(phi));
    for (const Effect &e : effects) pieces.insert(pieces.end(), e.pieces.begin(), e.pieces.end());
    PetscCall(sys.Setup(c.disc, c.ph, pieces));
  }
  PetscCall(ale.Setup(c.disc));
  PetscCall(st.Setup(c.disc, c.ph));
  PetscFunctionReturn(0);
}

std::vector<std::string> FsiStepper::ParameterNames() const
{
  std::vector<std::string> n(par.names);
  for (const Effect &e : effects) n.insert(n.end(), e.names.begin(), e.names.end());
  return n;
}

} // namespace ifsi
