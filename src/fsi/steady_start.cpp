#include "ifsi/steady_start.hpp"

#include "ifsi/petsc_handle.hpp"

#include <cmath>

namespace ifsi {

PetscErrorCode SteadyStart(FsiCase &fc, FsiStepper &fs, const std::vector<PetscReal> &theta)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)fc.disc.dm.get());
  const Physics &ph   = fc.ph;
  FsiState      &st   = fs.st;
  const PetscReal rtol = ph.steady_rtol; // options read with the physics (ReadPhysics), so a restart, which skips the start, uses them too
  const PetscInt  maxSteps = ph.steady_max_steps;
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(comm, "ifsi forward: steady start at t = 0, pseudo-time steps of %g (-steady_dt), until the relative change is below %g\n", (double)ph.steady_dt, (double)rtol));
  VecHandle wOld;
  PetscCall(VecDuplicate(st.w, wOld.out()));
  PetscReal change = 1;
  PetscInt  k      = 0;
  while (change >= rtol && k < maxSteps) {
    ++k;
    PetscCall(VecCopy(st.w, wOld));
    PetscCall(st.LoadAux(fc.disc, -1)); // n < 0: the pseudo-step's coefficients (Physics::StepBdf)
    PetscCall(fs.sys.Assemble(0.0));    // the boundary data of t = 0
    PetscCall(fs.sys.Solve(theta, st.w, st.wPrev));
    PetscReal dw, wn;
    PetscCall(VecAXPY(wOld, -1.0, st.w));
    PetscCall(VecNorm(wOld, NORM_2, &dw));
    PetscCall(VecNorm(st.w, NORM_2, &wn));
    change = wn > 0 ? dw / wn : dw;
    PetscCall(st.Commit(fc.disc, fs.sys, fs.ale, ph, -1));
    PetscReal etaMax;
    PetscCall(VecNorm(st.eta, NORM_INFINITY, &etaMax));
    PetscCall(PetscPrintf(comm, "steady %3d  ksp its %d  rel. residual %.2e  rel. change %.3e  max|eta| = %.6e\n", (int)k, (int)fs.sys.lastIterations(), (double)fs.sys.lastRelResidual(), (double)change, (double)etaMax));
    PetscCheck(std::isfinite(change), comm, PETSC_ERR_NOT_CONVERGED, "-initial_state steady: the pseudo-time steps diverged (relative change %g at pseudo-step %d)", (double)change, (int)k);
  }
  PetscCheck(change < rtol, comm, PETSC_ERR_NOT_CONVERGED, "-initial_state steady: no steady state within %d pseudo-steps of %g (relative change %.2e, -steady_rtol %.1e): raise -steady_max_steps or -steady_dt", (int)maxSteps, (double)ph.steady_dt, (double)change, (double)rtol);
  PetscCall(st.SettleSteady());
  PetscCall(PrintWindkessels(comm, fc.disc, fs.sys, st, 0, 0.0));
  PetscCall(PetscPrintf(comm, "ifsi forward: steady state after %d pseudo-steps\n", (int)k));
  PetscFunctionReturn(0);
}

PetscErrorCode RefuseSteadyStart(MPI_Comm comm, const Physics &ph, const char *command)
{
  PetscFunctionBeginUser;
  PetscCheck(!ph.steadyStart(), comm, PETSC_ERR_SUP, "ifsi %s: -initial_state steady: the steady start's sensitivity is built for window fits only (ifsi estimate -estimate_mode window, ifsi diagnose): fit there, or with -initial_state rest", command);
  PetscFunctionReturn(0);
}

} // namespace ifsi
