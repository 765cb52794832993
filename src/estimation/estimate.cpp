// `ifsi estimate` (include/ifsi/estimate.hpp): read the case and the data, fit in the mode asked
// for (per_instant.cpp, window_estimate.cpp), write the results (summary.cpp) and, with
// -error_check, the discretisation error bar (error_check.cpp).
#include "ifsi/estimate.hpp"

#include "estimate_internal.hpp"

#include "ifsi/fsi_state.hpp"
#include "ifsi/lsq/window_problem.hpp"
#include "ifsi/measurement.hpp"
#include "ifsi/observation.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/steady_start.hpp"

#include <unistd.h>

namespace ifsi {

namespace {

// What a summary says of the fit besides its records (names, bounds, Δt, h, ...)
PetscErrorCode DescribeFit(const FsiCase &fc, const FsiStepper &fs, const Measurements &meas, EstimateOutcome &out)
{
  const Physics &ph = fc.ph;
  PetscBool      set;
  PetscFunctionBeginUser;
  out.kind = fs.par.kind, out.names = fs.ParameterNames(), out.nStiffness = fs.par.size();
  const lsq::Variables v = OptimiserVariables(out.eo, fs);
  out.lower = v.lo, out.upper = v.hi;
  out.dt = ph.dt, out.dim = fc.disc.dim, out.haveSigma = meas.hasSigma, out.timeScheme = ph.time_scheme;
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-dm_refine", &out.refine, &set));
  if (!set) out.refine = 0;
  PetscFunctionReturn(0);
}

// The summary -restart resumes from: the partial one, or a finished run's (killed in its
// -error_check refits; then all is replayed)
std::string RestartSummary(MPI_Comm comm, const std::string &dir)
{
  const std::string partial = dir + "/estimate.partial.json";
  return FileExists(comm, partial) || !FileExists(comm, dir + "/estimate.json") ? partial : dir + "/estimate.json";
}

// The fit in the mode the options and the instants ask for: records, fit and history into out.
// What was fitted before a failure is kept on disk (estimate.partial.json). resume: first restore
// the records (and a fit in progress) of the interrupted run's summary
PetscErrorCode FitAll(MPI_Comm comm, FsiCase &fc, FsiStepper &fs, ObservationOperator &obs, const Measurements &meas, const InstantMap &instantOfStep, EstimateOutcome &out, bool resume)
{
  const EstimateOptions &eo = out.eo;
  PetscFunctionBeginUser;
  // per-instant mode: the one-step adjoint when every instant is one step after the previous
  // one (from t = 0), else every step since the previous instant belongs to the instant's problem
  bool     oneStepInstants = true;
  PetscInt nPrev           = 0;
  for (const auto &kv : instantOfStep) oneStepInstants = oneStepInstants && kv.first == nPrev + 1, nPrev = kv.first;
  PetscCall(DescribeFit(fc, fs, meas, out));
  // -restart: the estimates of the interrupted run, replayed by the mode's loop; -checkpoint_every:
  // the records so far rewritten every k estimates
  const std::string partial = eo.dir + "/estimate.partial.json";
  Resume            rs;
  rs.every = eo.checkpointEvery;
  rs.save  = [&]() { return WriteSummary(comm, partial, out); };
  rs.progress = [&](const FitInProgress *f) -> PetscErrorCode {
    PetscFunctionBeginUser;
    if (f) out.inFit = *f;
    else out.inFit.reset();
    // with the window's record when it ends (a restart then replays it, not refits its last
    // stage); not before the run has made its output directory (after its first step)
    if (eo.checkpointEvery > 0 && FileExists(comm, eo.dir)) PetscCall(WriteSummary(comm, partial, out));
    PetscFunctionReturn(0);
  };
  out.inFit.reset();
  rs.passStart = out.pass > 0;
  FitInProgress inFit;
  if (resume) {
    const std::string from = RestartSummary(comm, eo.dir);
    const PetscInt    pass = out.pass;
    PetscCall(ReadPartialSummary(comm, from, out));
    PetscCheck(out.pass == pass, comm, PETSC_ERR_PLIB, "-restart: %s is of re-linearisation pass %d, expected %d", from.c_str(), (int)out.pass, (int)pass);
    rs.done = out.results.size();
    const size_t nEst = eo.mode == "window" ? GroupWindows(instantOfStep, eo.windowInstants).size() : instantOfStep.size();
    PetscCheck(rs.done <= nEst, comm, PETSC_ERR_USER_INPUT, "-restart: %s holds %d estimates, this run makes %d (another -T or sampling?)", from.c_str(), (int)rs.done, (int)nEst);
    PetscCall(PetscPrintf(comm, "ifsi estimate: resuming after %d estimate(s) from %s (replayed, not refitted)\n", (int)rs.done, from.c_str()));
    if (out.inFit && (size_t)out.inFit->window == rs.done && rs.done < nEst) {
      inFit = *out.inFit, rs.inFit = &inFit;
      PetscCall(PetscPrintf(comm, "ifsi estimate: resuming window %d's fit from its last checkpoint (stage %d, %d iterations made)\n", (int)inFit.window + 1, (int)inFit.stage + 1, (int)(inFit.itsBefore + inFit.stageIts)));
    } else if (out.inFit) PetscCall(PetscPrintf(comm, "ifsi estimate: the fit in progress in %s (window %d) is not the next window's: not used\n", from.c_str(), (int)out.inFit->window + 1));
    out.inFit.reset();
  }
  // Gauss–Newton per instant needs the window problem's sensitivities (the stepped path); where
  // every step is an instant TAO's one-step adjoint path stays the default (the paper's tables)
  if (eo.mode == "per-instant" && eo.method == "gn" && oneStepInstants && !eo.methodSet) out.eo.method = "blmvm";
  PetscErrorCode ierr;
  if (eo.mode == "window" || !oneStepInstants || eo.method == "gn" || eo.instantState != "carried" || eo.stateE > 0 || eo.horizon > 1 || eo.penalty > 0) { // (a reference trajectory: the stepped path)
    VecHandle obsTemplate;
    PetscCall(obs.CreateObservationVec(obsTemplate.out()));
    if (eo.mode == "window") ierr = RunWindowMode(fc, fs, obs.Bw(), obsTemplate, meas, instantOfStep, eo, rs, out.results, out.fit, out.fitTimes, out.history);
    else ierr = RunPerInstantStepped(fc, fs, obs.Bw(), obsTemplate, meas, instantOfStep, eo, rs, out.results, out.fit, out.fitTimes, out.history);
  } else ierr = RunPerInstantMode(fc, fs, obs, meas, instantOfStep, eo, rs, out.results, out.fit, out.fitTimes, out.history);
  if (ierr && (!out.results.empty() || out.inFit)) { // what was fitted before the failure stays on disk
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
    const PetscErrorCode werr = WriteSummary(comm, partial, out, false);
    PetscCall(PetscPopErrorHandler());
    if (!werr) PetscCall(PetscPrintf(comm, "ifsi estimate: the %d estimate(s) made before the failure are in %s\n", (int)out.results.size(), partial.c_str()));
  }
  PetscCall(ierr);
  PetscFunctionReturn(0);
}

// The residual d − Bη at the fit's instants, in the data's kind and shape (for surfaces the
// signed distance, for diameters the width, of the final linearisation), NaN where a datum is
// masked or absent (a surface point off its frame); and, with σ in the data, in units of σ (r √W)
NamedValues FitResiduals(const Measurements &meas, const std::vector<double> &fit, const std::vector<double> &fitTimes)
{
  const size_t np = (size_t)meas.np, per = meas.kind == "displacement" ? (size_t)meas.dim : 1, block = np * per;
  std::vector<double> r(fit.size(), NAN), rs(meas.hasSigma ? fit.size() : 0, NAN);
  for (size_t j = 0; j < fitTimes.size() && (j + 1) * block <= fit.size(); ++j) {
    size_t k = 0; // the data's instant at this time
    for (size_t i = 1; i < meas.times.size(); ++i)
      if (std::abs(meas.times[i] - fitTimes[j]) < std::abs(meas.times[k] - fitTimes[j])) k = i;
    if (meas.times.empty() || std::abs(meas.times[k] - fitTimes[j]) > 1e-9 * std::max(1.0, std::abs(fitTimes[j]))) continue;
    for (size_t p = 0; p < np; ++p) {
      const double w = meas.weight[k * np + p];
      if (!(w > 0)) continue;
      for (size_t c = 0; c < per; ++c) {
        r[j * block + p * per + c] = meas.disp[k * block + p * per + c] - fit[j * block + p * per + c];
        if (meas.hasSigma) rs[j * block + p * per + c] = r[j * block + p * per + c] * std::sqrt(w);
      }
    }
  }
  NamedValues v{{"residual", r}};
  if (meas.hasSigma) v.push_back({"residual_over_sigma", rs});
  return v;
}

// fit.h5 (the fitted displacement at the data points, in the observation format, normals from the
// data, and the residual), estimate.json and estimate.h5; one error on every rank if a write fails
PetscErrorCode WriteResults(MPI_Comm comm, FsiCase &fc, const Measurements &meas, const Parameterization &par, const EstimateOutcome &out)
{
  const EstimateOptions &eo = out.eo;
  PetscMPIInt            rank;
  int                    failed = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL)); // reported once, below
  if (!rank) failed = WriteObservationFile(eo.dir + "/fit.h5", fc.disc.dim, meas.points, meas.normals, out.fitTimes, out.fit, {{"E_mean", out.ThetaMean()[0]}}, nullptr, meas.kind, FitResiduals(meas, out.fit, out.fitTimes)) != 0;
  if (!failed) failed = 2 * (WriteSummary(comm, eo.dir + "/estimate.json", out, false) != 0);
  if (!rank && !failed) unlink((eo.dir + "/estimate.partial.json").c_str()); // the partial results (checkpoints, a failed earlier run's)
  if (!rank && !failed) failed = 3 * (WriteEstimateTable(eo.dir + "/estimate.h5", par, fc.disc.dim, out.results, out.names.size()) != 0);
  PetscCall(PetscPopErrorHandler());
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot write %s/%s", eo.dir.c_str(), failed == 1 ? "fit.h5" : failed == 2 ? "estimate.json" : "estimate.h5");
  PetscFunctionReturn(0);
}

// -obs_relinearise: the fitted model's tangential motion at each surface point's foot, at the
// point's frame (rank 0 evaluates, every rank gets it). A surface point is not a material point:
// its foot on the wall at rest is the material point that moved there shifted by the wall's
// tangential motion, which the linearised distance ignores (first order in the motion: docs/
// inverse.md); undoing the fitted motion's tangential part before the foot is sought removes it.
PetscErrorCode TangentialMotionAtFeet(MPI_Comm comm, FsiCase &fc, FsiStepper &fs, const ObservationOperator &obs, const Measurements &meas, const InstantMap &instants, const std::vector<PetscReal> &theta, std::vector<double> &shift)
{
  const PetscInt np = meas.np, dim = meas.dim;
  PetscMPIInt    rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  Measurements mv; // the displacement vector at the feet, observed at each point's frame
  mv.kind = "displacement", mv.dim = dim, mv.np = np, mv.nt = meas.nt, mv.ncomp = dim, mv.path = meas.path + " (the surface points' feet)";
  mv.points.assign(obs.Feet().begin(), obs.Feet().end()), mv.times = meas.times, mv.weight = meas.weight, mv.hasSigma = meas.hasSigma;
  mv.disp.assign((size_t)meas.nt * np * dim, 0.0);
  ObservationOperator ov;
  VecHandle           tmpl;
  lsq::WindowEval     ev;
  PetscCall(ov.Setup(fc.disc, mv));
  PetscCall(ov.CreateObservationVec(tmpl.out()));
  lsq::WindowProblem wp(fc, fs, ov.Bw(), mv, instants);
  PetscCall(wp.Setup(tmpl));
  PetscCall(wp.BeginWindow(0));
  wp.SetActive(std::vector<bool>(theta.size(), false));
  PetscCall(wp.Evaluate(theta, instants.rbegin()->first, ev));
  shift.assign((size_t)np * dim, 0.0);
  if (!rank) {
    const std::vector<PetscReal> &nrm = obs.Directions();
    for (size_t k = 0; k < ev.fitTimes.size(); ++k) {
      PetscInt kd = 0;
      while (kd < meas.nt && std::abs(meas.times[kd] - ev.fitTimes[k]) > 1e-12 * std::max(1.0, std::abs(meas.times[kd]))) ++kd;
      for (PetscInt j = 0; j < np && kd < meas.nt; ++j) {
        if (meas.frame[j] != kd) continue;
        const double *eta = &ev.fit[(k * np + j) * dim];
        double        en  = 0;
        for (PetscInt c = 0; c < dim; ++c) en += eta[c] * nrm[j * dim + c];
        for (PetscInt c = 0; c < dim; ++c) shift[j * dim + c] = eta[c] - en * nrm[j * dim + c];
      }
    }
  }
  PetscCallMPI(MPI_Bcast(shift.data(), (int)shift.size(), MPI_DOUBLE, 0, comm));
  PetscFunctionReturn(0);
}

} // namespace

// One estimation from the options database: fit, then fit.h5, estimate.json and estimate.h5.
PetscErrorCode RunEstimateCase(MPI_Comm comm, EstimateOutcome &out)
{
  FsiCase          fc;
  EstimateOptions &eo = out.eo;
  PetscFunctionBeginUser;
  PetscCall(fc.Create(comm));
  PetscCall(ReadEstimateOptions(comm, eo));
  // -initial_state steady: the start state s*(θ) and its sensitivity are built into the window
  // problem (its first window); the per-instant paths differentiate a run from rest only
  if (eo.mode != "window") PetscCall(RefuseSteadyStart(comm, fc.ph, "estimate (per-instant mode)"));
  const Physics  &ph   = fc.ph;
  Discretization &disc = fc.disc;
  Measurements    meas; // validated before the costlier set-up below
  PetscCall(ReadMeasurements(comm, eo.data, disc.dim, ph.T, &meas));
  ObservationOperator obs;
  PetscCall(obs.Setup(disc, meas));
  FsiStepper fs;
  PetscCall(fs.Setup(fc));
  const Parameterization &par    = fs.par;
  const PetscInt          nTheta = fs.sys.numParameters(); // the stiffness's, then the effects' (-effects)
  // effects fitted with E (tissue support, wall viscosity, ...): one value for the whole window, as
  // diagnose fits them; per instant they would swing with each instant's few data
  PetscCheck(fs.effects.empty() || eo.mode == "window", comm, PETSC_ERR_USER_INPUT, "ifsi estimate fits -effects with E in window mode (-estimate_mode window): one value of each for the window");
  if (par.kind == "cells" && eo.mode == "per-instant") { // the one-step adjoint only: the instant alone
    PetscCheck(!eo.horizonSet || eo.horizon == 1, comm, PETSC_ERR_USER_INPUT, "-E_param cells fits one instant alone (the one-step adjoint): -per_instant_horizon 1");
    eo.horizon = 1;
  }
  PetscCheck(!eo.errorCheck || par.kind != "cells", comm, PETSC_ERR_USER_INPUT, "-error_check refits at dt/2, where per-instant mode needs forward sensitivities: not available for -E_param cells");
  PetscCheck(eo.xiW == 0 || par.kind == "hat", comm, PETSC_ERR_USER_INPUT, "-reg_log_w1inf (Prop. 5) needs -E_param hat (a gradient along the nodes)");
  eo.hatNodes = par.hatNodes;

  // measurement instants: τ = (n + α)Δt with α ∈ (0, 1] is fitted at step n+1, the model's η
  // interpolated linearly in time between t^n and t^{n+1} (α = 1: on the grid); of several
  // instants inside one step only the last is used (counted in the first output line)
  InstantMap instantOfStep;
  PetscInt   offGrid = 0, skipped = 0;
  BuildInstantMap(meas, ph, &instantOfStep, &offGrid, &skipped);
  PetscCheck(!instantOfStep.empty(), comm, PETSC_ERR_USER_INPUT, "%s: no measurement instant", eo.data.c_str());

  PetscInt nDofs;
  PetscCall(VecGetSize(fs.st.w, &nDofs));
  PetscCall(PetscPrintf(comm, "ifsi estimate: %s, %d unknowns per step, %d parameter(s) (%s), %d points x %d instants (%d between steps, interpolated; %d skipped: several in one step), E0 = %g, bounds [%g, %g], %s variable, %s mode\n",
                        eo.data.c_str(), (int)nDofs, (int)nTheta, par.kind.c_str(), (int)meas.np, (int)instantOfStep.size(), (int)offGrid, (int)skipped, (double)eo.E0, (double)eo.Emin, (double)eo.Emax, eo.variable.c_str(), eo.mode.c_str()));
  out.skipped = skipped;
  out.steadyStart = ph.steadyStart();
  // surfaces in one window: re-linearised once by default (the tangential motion's first-order
  // error removed: docs/inverse.md); elsewhere only when asked, and refused where not available
  const bool oneWindow   = eo.mode == "window" && eo.windowInstants == 0;
  PetscInt   relinearise = meas.kind == "surface" && oneWindow ? 1 : 0;
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-obs_relinearise", &relinearise, NULL));
  PetscCheck(relinearise >= 0, comm, PETSC_ERR_USER_INPUT, "-obs_relinearise must be >= 0 (passes), got %d", (int)relinearise);
  PetscCheck(relinearise == 0 || meas.kind == "surface", comm, PETSC_ERR_USER_INPUT, "-obs_relinearise re-linearises the distance of surface data; %s holds %s data", eo.data.c_str(), meas.kind.c_str());
  PetscCheck(relinearise == 0 || oneWindow, comm, PETSC_ERR_USER_INPUT, "-obs_relinearise needs window mode with one window (-window_instants 0)");
  FsiState atRest; // the state every window starts from (a fit leaves the stepper at its last step)
  if (relinearise > 0) {
    PetscCall(atRest.Setup(disc, ph));
    PetscCall(atRest.CopyFrom(fs.st));
  }
  // -restart: the pass the interrupted run was in (its summary's records are that pass's); the
  // passes before it are not redone, its fit resumes about the θ it was re-linearised about
  PetscInt               startPass = 0;
  std::vector<PetscReal> startTheta;
  if (eo.restart) {
    EstimateOutcome peek = out;
    PetscCall(DescribeFit(fc, fs, meas, peek));
    PetscCall(ReadPartialSummary(comm, RestartSummary(comm, eo.dir), peek));
    startPass = peek.pass, startTheta = peek.passTheta;
    PetscCheck(startPass <= relinearise, comm, PETSC_ERR_USER_INPUT, "-restart: the interrupted run was in re-linearisation pass %d, this run makes %d (-obs_relinearise)", (int)startPass, (int)relinearise);
  }
  if (startPass == 0) PetscCall(FitAll(comm, fc, fs, obs, meas, instantOfStep, out, eo.restart));
  for (PetscInt pass = startPass > 0 ? startPass - 1 : 0; pass < relinearise && eo.gradientCheck == 0; ++pass) { // re-linearised about the fit, refitted from it
    const bool                   resumed = startPass > 0 && pass + 1 == startPass;
    const std::vector<PetscReal> theta   = resumed ? startTheta : out.results.at(0).theta;
    if (resumed) PetscCall(PetscPrintf(comm, "ifsi estimate: resuming in re-linearisation pass %d of %d, about %s = %.8e (the passes before it are not redone)\n", (int)startPass, (int)relinearise, par.names[0].c_str(), (double)theta[0]));
    std::vector<double>          shift;
    PetscCall(fs.st.CopyFrom(atRest));
    PetscCall(TangentialMotionAtFeet(comm, fc, fs, obs, meas, instantOfStep, theta, shift));
    PetscCall(fs.st.CopyFrom(atRest));
    double s2 = 0, smax = 0;
    for (PetscInt j = 0; j < meas.np; ++j) {
      double a = 0;
      for (PetscInt c = 0; c < meas.dim; ++c) a += shift[j * meas.dim + c] * shift[j * meas.dim + c];
      s2 += a, smax = std::max(smax, std::sqrt(a));
    }
    PetscCall(PetscPrintf(comm, "ifsi estimate: re-linearised the surfaces' distance about the fit (pass %d of %d): each point's foot moved by the fitted tangential motion, rms %.3g, largest %.3g\n", (int)pass + 1, (int)relinearise, std::sqrt(s2 / std::max<PetscInt>(1, meas.np)), smax));
    meas.shift = shift;
    PetscCall(obs.Setup(disc, meas));
    out.eo.warmTheta = theta, out.eo.continuation = PETSC_FALSE;
    out.results.clear(), out.fit.clear(), out.fitTimes.clear(), out.history.clear();
    out.pass = pass + 1, out.passTheta = theta;
    PetscCall(FitAll(comm, fc, fs, obs, meas, instantOfStep, out, resumed));
  }
  out.shift = meas.shift;
  if (eo.gradientCheck > 0) {
    PetscCall(PetscPrintf(comm, "ifsi estimate: gradient check done (-gradient_check is a diagnostic: no estimate is made)\n"));
    PetscFunctionReturn(0);
  }
  PetscCall(WriteResults(comm, fc, meas, fs.par, out));
  if (!eo.errorCheck) PetscCall(lsq::RemoveEvaluationCheckpoints(comm, lsq::EvaluationCheckpointPrefix(eo.dir))); // (the results are written; with -error_check after the refits: a -restart in them replays the fit's last window from its file)
  PetscCall(PetscPrintf(comm, "ifsi estimate: mean %s over %d estimates = %.8e; wrote %s/estimate.json, estimate.h5\n", par.names[0].c_str(), (int)out.results.size(), out.ThetaMean()[0], eo.dir.c_str()));
  // the sequence's spread against its stds: one line when they do not explain it (with
  // -error_check, after the refits, against the noise and discretisation bars together)
  if (eo.mode == "per-instant" && meas.hasSigma && !eo.errorCheck && eo.sequenceChi2Warn > 0) {
    const SequenceSpread sp = SequenceChi2(out.results);
    if (std::isfinite(sp.chi2) && sp.chi2 > eo.sequenceChi2Warn) PetscCall(WarnSequenceSpread(comm, par.names[0], sp, ", estimate.json: sequence"));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode RunEstimate(MPI_Comm comm)
{
  EstimateOutcome o;
  PetscFunctionBeginUser;
  PetscCall(RunEstimateCase(comm, o));
  if (o.eo.errorCheck && o.eo.gradientCheck == 0) PetscCall(DiscretisationCheck(comm, o));
  if (o.eo.errorCheck) PetscCall(lsq::RemoveEvaluationCheckpoints(comm, lsq::EvaluationCheckpointPrefix(o.eo.dir)));
  PetscFunctionReturn(0);
}


} // namespace ifsi
