#include "ifsi/forward.hpp"

#include "ifsi/ale.hpp"
#include "ifsi/checkpoint.hpp"
#include "ifsi/fsi_state.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/discretization.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/observation.hpp"
#include "ifsi/output.hpp"
#include "ifsi/progress.hpp"
#include "ifsi/steady_start.hpp"
#include "ifsi/step_system.hpp"

#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace ifsi {

namespace {

struct RunOptions {
  std::string dir        = "ifsi-out";
  PetscInt    every      = 1;
  PetscBool   fields     = PETSC_TRUE;
  PetscInt    checkpointEvery = 10;
  PetscBool   restart    = PETSC_FALSE;
  PetscInt    maxSteps   = -1; // stop after this many steps of this invocation (batch time limits)
};

PetscErrorCode ReadRunOptions(MPI_Comm comm, RunOptions &ro)
{
  char buf[PETSC_MAX_PATH_LEN];
  PetscFunctionBeginUser;
  PetscCall(PetscStrncpy(buf, ro.dir.c_str(), sizeof(buf)));
  PetscOptionsBegin(comm, "", "Output options", "ifsi");
  PetscCall(PetscOptionsString("-output_dir", "directory for results", "", buf, buf, sizeof(buf), NULL));
  PetscCall(PetscOptionsInt("-output_every", "write fields every k steps", "", ro.every, &ro.every, NULL));
  PetscCall(PetscOptionsBool("-output_fields", "write HDF5/XDMF fields", "", ro.fields, &ro.fields, NULL));
  PetscCall(PetscOptionsInt("-checkpoint_every", "write a restart file every k steps (0 = never)", "", ro.checkpointEvery, &ro.checkpointEvery, NULL));
  PetscCall(PetscOptionsBool("-restart", "resume from <output_dir>/checkpoint.h5", "", ro.restart, &ro.restart, NULL));
  PetscCall(PetscOptionsInt("-max_steps", "stop after k steps of this invocation, with a checkpoint to -restart from", "", ro.maxSteps, &ro.maxSteps, NULL));
  PetscOptionsEnd();
  ro.dir = buf;
  PetscCheck(ro.every > 0, comm, PETSC_ERR_USER_INPUT, "-output_every must be positive");
  PetscCheck(ro.checkpointEvery >= 0, comm, PETSC_ERR_USER_INPUT, "-checkpoint_every must be >= 0");
  PetscFunctionReturn(0);
}


} // namespace

PetscErrorCode RunForward(MPI_Comm comm)
{
  RunOptions ro;
  FsiCase    fc;
  PetscFunctionBeginUser;
  PetscCall(fc.Create(comm));
  PetscCall(ReadRunOptions(comm, ro));
  SyntheticOptions syn;
  PetscCall(ReadSyntheticOptions(comm, syn));
  FsiStepper fs;
  PetscCall(fs.Setup(fc));
  std::vector<PetscReal> theta;
  PetscCall(ReadParameterValues(comm, fs.par, fc.ph.E, &theta));
  for (const Effect &e : fs.effects) { // the effects switched on, after the stiffness parameters
    std::vector<PetscReal> v;
    PetscCall(ReadEffectValues(comm, e, &v));
    theta.insert(theta.end(), v.begin(), v.end());
    for (size_t i = 0; i < v.size(); ++i) PetscCall(PetscPrintf(comm, "effect %s: %s = %g %s\n", e.info.name.c_str(), e.names[i].c_str(), (double)v[i], e.info.unit.c_str()));
  }
  const MeshOptions &mo   = fc.mo;
  const Physics     &ph   = fc.ph;
  Discretization    &disc = fc.disc;
  StepSystem        &sys  = fs.sys;
  AleExtension      &ale  = fs.ale;
  FsiState          &st   = fs.st;
  InterfaceRecorder rec;
  PetscCall(rec.Setup(disc));
  PetscBool checkJac = PETSC_FALSE, checkAsm = PETSC_FALSE, monitorGeo = PETSC_FALSE;
  PetscCall(PetscOptionsGetBool(NULL, NULL, "-monitor_geometry", &monitorGeo, NULL));
  // the monitor's identity uses d^{n+1} − d^n = Δt w on the interface, which holds for backward Euler only
  PetscCheck(!(monitorGeo && fc.ph.bdf2()), comm, PETSC_ERR_SUP, "-monitor_geometry checks the backward-Euler identity d^{n+1} - d^n = dt w: use it with -time_scheme be");
  GeometryMonitor geo;
  if (monitorGeo) PetscCall(geo.Setup(disc));
  PetscCall(PetscOptionsGetBool(NULL, NULL, "-check_jacobian", &checkJac, NULL));
  PetscCall(PetscOptionsGetBool(NULL, NULL, "-check_assembly", &checkAsm, NULL));
  FieldWriter fw;

  PetscInt nDofs;
  PetscCall(VecGetSize(st.w, &nDofs));
  PetscCall(PetscPrintf(comm, "ifsi forward: %s, %d-D, %d unknowns per step, %d interface nodes, E = %g, dt = %g, %d steps\n", mo.file.c_str(), (int)disc.dim, (int)nDofs, (int)rec.numPoints(), (double)ph.E,
                        (double)ph.dt, (int)ph.numSteps()));
  const std::string            obsPath = ro.dir + "/interface.h5";
  const std::vector<std::pair<std::string, double>> attrs = {{"E", ph.E}, {"nu", ph.nu}, {"dt", ph.dt}, {"rho_f", ph.rho_f}, {"rho_s", ph.rho_s}, {"mu", ph.mu}};
  const PetscInt                                     N        = ph.numSteps();
  const std::string                                  ckptPath = ro.dir + "/checkpoint.h5";
  const std::vector<std::pair<std::string, Vec>>     state    = st.Named();
  PetscInt                                           n0       = 0;
  if (ro.restart) {
    CheckpointHeader hdr;
    PetscCall(ReadCheckpoint(comm, ckptPath, &hdr, state));
    n0 = hdr.step;
    PetscCheck(std::abs(hdr.time - n0 * ph.dt) <= 1e-9 * ph.dt, comm, PETSC_ERR_USER_INPUT, "checkpoint %s is at t = %g, step %d: written with another -dt", ckptPath.c_str(), (double)hdr.time, (int)n0);
    PetscCheck(n0 < N, comm, PETSC_ERR_USER_INPUT, "checkpoint is at step %d, the run has %d steps (raise -T)", (int)n0, (int)N);
    PetscCall(st.RestoreLocals(disc, n0 * ph.dt));
    if (!syn.path.empty() && n0 > 0) PetscCall(rec.Restore(obsPath + ".partial.ckpt", n0 * ph.dt)); // synthetic data need the whole history in memory (none at the steady start's checkpoint)
    PetscCall(PetscPrintf(comm, "ifsi forward: resuming at step %d (t = %g) from %s\n", (int)n0, (double)(n0 * ph.dt), ckptPath.c_str()));
  }
  if (ph.steadyStart() && !ro.restart) {
    PetscCall(SteadyStart(fc, fs, theta)); // the state at t = 0 (a restart has it in its checkpoint)
    // (a 3D steady start takes tens of minutes: a kill before the first step's checkpoint does not
    // repeat it; written before the first step's unknown-option check, so never over an earlier
    // run's checkpoint)
    if (ro.checkpointEvery > 0 && !FileExists(comm, ckptPath)) {
      PetscCall(MakeOutputDirectory(comm, ro.dir));
      PetscCall(WriteCheckpoint(comm, ckptPath, {0, 0.0}, state));
    }
  }
  const bool writeInitial = ph.steadyStart() && n0 == 0; // fields at t = 0: the steady state (from rest: zero)
  // the history is streamed to interface.h5.partial (renamed at the end); in memory too only when
  // synthetic data are written from it
  const bool keepHistory = !syn.path.empty();
  if (keepHistory) PetscCall(rec.Reserve(N));
  Progress progress(N - n0);
  for (PetscInt n = n0; n < N; ++n) {
    const PetscReal tNext = (n + 1) * ph.dt;
    PetscCall(st.LoadAux(disc, n)); // aux state at t^n
    PetscCall(sys.Assemble(tNext));
    if (checkJac) {
      PetscReal err;
      PetscCall(sys.ConsistencyError(theta, &err));
      PetscCall(PetscPrintf(comm, "step %4d  residual/Jacobian consistency %.3e\n", (int)(n + 1), (double)err));
    }
    if (checkAsm) {
      PetscReal em, ev, ea;
      PetscCall(sys.AssemblyDifference(&em, &ev));
      if (n == n0) {
        PetscCall(ale.AssemblyDifference(disc, &ea));
        em = PetscMax(em, ea); // the ALE operator (assembled once) among the matrices
      }
      PetscCall(PetscPrintf(comm, "step %4d  assembly cell/petscfe relative difference: matrices %.3e  vectors %.3e\n", (int)(n + 1), (double)em, (double)ev));
    }
    PetscCall(sys.Solve(theta, st.w, st.wPrev));
    if (n == n0) {
      // every option has been queried once the first step is solved (solver options are read at
      // the first factorisation): unused ones are typos and stop the run before anything is written
      PetscCall(CheckUnusedOptions(comm));
      PetscReal mx, sum;
      PetscCall(DirectSolverMemory(sys.ksp(), &mx, &sum));
      if (sum >= 0) PetscCall(PetscPrintf(comm, "ifsi forward: MUMPS factorisation memory %.0f MB in all ranks (largest rank %.0f MB)\n", (double)sum, (double)mx));
      PetscCall(MakeOutputDirectory(comm, ro.dir));
      if (ro.fields) PetscCall(fw.Setup(disc, ro.dir, ph.mu));
      if (ro.fields && writeInitial) PetscCall(fw.Write(0, 0.0, st.wLoc, st.etaLoc, st.dLoc)); // the state is still that of t^n = 0
      PetscCall(rec.StreamTo(obsPath + ".partial", attrs, n0, keepHistory));
    }
    PetscCall(st.Commit(disc, sys, ale, ph, n));
    PetscCall(rec.Record(tNext, st.etaLoc));
    PetscCall(PrintWindkessels(comm, disc, sys, st, n + 1, tNext));
    if (monitorGeo) {
      GeometryReport g;
      PetscCall(geo.Evaluate(st.dPrev, st.d, st.wLoc, ph.dt, &g));
      PetscCall(PetscPrintf(comm, "geometry %4d  V = %.12e  dV = %.6e  interface flux = %.6e  mismatch = %.3e  inverted = %.3e\n", (int)(n + 1), (double)g.volumeNew, (double)(g.volumeNew - g.volumeOld),
                            (double)g.interfaceFlux, (double)g.mismatch(), (double)g.inverted));
    }
    PetscReal etaMax;
    PetscCall(VecNorm(st.eta, NORM_INFINITY, &etaMax));
    PetscCall(PetscPrintf(comm, "step %4d  t = %.5f  ksp its %d  rel. residual %.2e  max|eta| = %.4e  %s\n", (int)(n + 1), (double)tNext, (int)sys.lastIterations(), (double)sys.lastRelResidual(), (double)etaMax, progress.Eta(n + 1 - n0).c_str()));
    if (ro.fields && ((n + 1) % ro.every == 0 || n + 1 == N)) PetscCall(fw.Write(n + 1, tNext, st.wLoc, st.etaLoc, st.dLoc));
    // restart point: state + observations so far (the result replaces earlier ones only at the end)
    const bool stopHere = ro.maxSteps > 0 && n + 1 - n0 == ro.maxSteps && n + 1 < N;
    if ((ro.checkpointEvery && (n + 1) % ro.checkpointEvery == 0 && n + 1 < N) || stopHere) {
      PetscCall(rec.Snapshot(obsPath + ".partial.ckpt")); // the streamed history's consistent copy, for -restart
      PetscCall(WriteCheckpoint(comm, ckptPath, {n + 1, tNext}, state));
    }
    if (stopHere) {
      PetscCall(rec.EndStream("")); // closed, kept as interface.h5.partial for -restart
      PetscCall(PetscPrintf(comm, "ifsi forward: stopped after %d steps (-max_steps); resume with -restart\n", (int)ro.maxSteps));
      PetscFunctionReturn(0);
    }
  }
  PetscCall(rec.EndStream(obsPath)); // interface.h5.partial → interface.h5 (a rename: atomic)
  if (!syn.path.empty()) PetscCall(rec.WriteSynthetic(syn, attrs));
  {
    PetscMPIInt rank;
    PetscCallMPI(MPI_Comm_rank(comm, &rank));
    if (!rank) std::remove(ckptPath.c_str());
  }
  if (ro.fields) PetscCall(fw.Finish());
  PetscCall(PetscPrintf(comm, "ifsi forward: wrote %s%s\n", obsPath.c_str(), ro.fields ? (" and " + ro.dir + "/fields.h5/.xmf").c_str() : ""));
  PetscFunctionReturn(0);
}

} // namespace ifsi
