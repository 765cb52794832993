// Window mode of `ifsi estimate` (DESIGN.md §3): one parameter set θ for a window of
// measurement instants, fitted by the least-squares layer's bounded solver (lsq::BoundedFit,
// Levenberg–Marquardt, the same as `ifsi diagnose`) on the window's problem (lsq::WindowProblem:
// misfit, gradient and Gauss–Newton matrix from forward sensitivities); and the stepped
// per-instant mode (TAO per instant on the same window problem).
#include "estimate_internal.hpp"
#include "ifsi/lsq/bounded_fit.hpp"
#include "ifsi/lsq/statistics.hpp"
#include "ifsi/lsq/window_problem.hpp"
#include "ifsi/progress.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <iomanip>
#include <sstream>

namespace ifsi {

using lsq::WindowEval;
using lsq::WindowProblem;
using lsq::WindowTaylorTest;

namespace {

// the sensitivity gradient SᵀW(Bη − d) against J over the steps up to n1: J(θ + hδ) − J(θ) −
// h ∇J·δ = O(h²) along a fixed direction δ (relative to θ)
// (a parameter at 0, an effect's null value, moves by its scale)
PetscErrorCode SensitivityTaylorTest(MPI_Comm comm, WindowProblem &prob, const std::vector<PetscReal> &theta, PetscInt n1, PetscInt nInstants, PetscReal E0, const std::vector<PetscReal> &scale)
{
  const PetscInt         m = (PetscInt)theta.size();
  WindowEval             ev;
  std::vector<PetscReal> dir(m);
  PetscReal              gd = 0;
  PetscFunctionBeginUser;
  PetscCall(prob.Evaluate(theta, n1, ev));
  for (PetscInt i = 0; i < m; ++i) dir[i] = (theta[i] != 0 ? theta[i] : scale[i]) * (1.0 + 0.37 * i) / (1.0 + 0.37 * (m - 1)), gd += ev.g[i] * dir[i];
  PetscCall(PetscPrintf(comm, "taylor test at E0 = %g (%d parameters, window of %d instants): J = %.10e, dJ/dh along the test direction = %.10e\n", (double)E0, (int)m, (int)nInstants, (double)ev.J, (double)gd));
  PetscCall(WindowTaylorTest(comm, prob, theta, n1, ev.J, dir, gd));
  PetscFunctionReturn(0);
}

// TAO's view of one instant of the stepped per-instant mode: x ↦ J_k(θ(x)) + R(θ) and its
// gradient, θ from the instant's window start; the last evaluation stays in `ev`
struct SteppedInstant {
  WindowProblem                       *prob = nullptr;
  const EstimateOptions               *eo   = nullptr;
  Regularization                       reg;
  PetscInt                             m = 0, nEnd = 0;
  WindowEval                           ev;
  bool                                 primed = false; // ev holds this instant's window at the start θ
  InstantStop                          stop;
  std::vector<std::vector<PetscReal>> *history = nullptr; // θ per evaluation (first instant)
};

// the model's B η at the evaluation's instants, after the run's so far (fit.h5)
void AppendFit(const WindowEval &ev, std::vector<double> &fit, std::vector<double> &fitTimes)
{
  fit.insert(fit.end(), ev.fit.begin(), ev.fit.end());
  fitTimes.insert(fitTimes.end(), ev.fitTimes.begin(), ev.fitTimes.end());
}

PetscErrorCode SteppedObjectiveGradient(Tao, Vec X, PetscReal *f, Vec G, void *ctx)
{
  auto                  *P = static_cast<SteppedInstant *>(ctx);
  std::vector<PetscReal> x, theta;
  PetscFunctionBeginUser;
  PetscCall(GatherParameters(X, P->m, x));
  for (PetscReal v : x) theta.push_back(P->eo->Theta(v));
  if (!(P->primed && P->ev.theta == theta)) PetscCall(P->prob->Evaluate(theta, P->nEnd, P->ev));
  P->primed = false;
  std::vector<PetscReal> g(P->ev.g), H(P->ev.H);
  *f = P->ev.J + P->reg.Add(theta, g, &H);
  P->stop.Offer(*f, theta);
  P->stop.Model(theta, g, H, P->ev.H, P->ev.J, P->ev.nObs);
  for (size_t i = 0; i < x.size(); ++i) g[i] *= P->eo->dThetadx(x[i]);
  if (P->history) P->history->push_back(theta);
  PetscCall(SetX(G, g));
  PetscFunctionReturn(0);
}

// the first θ: E0 for the stiffness, each effect from -<name>_0 v; else, for a one-valued effect,
// from the case's own -<name> v (the value forward runs with: an options file written for forward,
// as options/carotid3d.opts with its k_s, starts the fit there); else 0 (the plain model)
PetscErrorCode InitialTheta(MPI_Comm comm, const EstimateOptions &eo, const FsiStepper &fs, const lsq::Variables &vars, std::vector<PetscReal> *theta)
{
  PetscFunctionBeginUser;
  theta->assign(fs.par.size(), eo.E0);
  for (const Effect &e : fs.effects) {
    PetscReal v = 0, vCase = 0;
    PetscBool set = PETSC_FALSE, caseSet = PETSC_FALSE;
    if (e.names.size() == 1) PetscCall(PetscOptionsGetReal(NULL, NULL, ("-" + e.info.name).c_str(), &vCase, &caseSet));
    PetscCall(PetscOptionsGetReal(NULL, NULL, ("-" + e.info.name + "_0").c_str(), &v, &set)); // (overrides the case's value)
    for (size_t i = 0; i < e.names.size(); ++i) {
      const size_t j = theta->size();
      if (!set && caseSet) v = PetscMin(PetscMax(vCase, vars.lo[j]), vars.hi[j]); // the case's value is a start only: into the bounds
      PetscCheck(v >= vars.lo[j] && v <= vars.hi[j], comm, PETSC_ERR_USER_INPUT, "-%s_0 %g lies outside the effect's bounds [%g, %g]", e.info.name.c_str(), (double)v, (double)vars.lo[j], (double)vars.hi[j]);
      theta->push_back(v);
    }
  }
  PetscFunctionReturn(0);
}

// A replayed record's evaluation: at its θ, or (a linearised step) where the fit evaluated it and
// moved from there, as the interrupted run did
PetscErrorCode ReplayEvaluate(WindowProblem &prob, const EstimateRecord &r, PetscInt n1, WindowEval &ev)
{
  PetscFunctionBeginUser;
  if (r.thetaEvaluated.empty()) PetscCall(prob.Evaluate(r.theta, n1, ev));
  else {
    PetscCall(prob.Evaluate(r.thetaEvaluated, n1, ev));
    PetscCall(prob.ShiftLinearised(r.theta, &ev));
  }
  PetscFunctionReturn(0);
}

// A moving horizon's next start: the state at step nAt with the accepted θ (and, honest, its
// ∂/∂E as the tangent the next fit inherits). The fit's last evaluation, at θ from this
// horizon's start, passed nAt and kept it (WindowProblem::SnapshotAt); else it is re-run to nAt.
PetscErrorCode NextHorizonStart(WindowProblem &prob, const std::vector<PetscReal> &theta, PetscInt nAt, bool honest, lsq::WindowStart &start)
{
  bool taken;
  PetscFunctionBeginUser;
  PetscCall(prob.TakeSnapshot(theta, start, honest, &taken));
  if (!taken) {
    WindowEval evC;
    prob.SetTangentActive(false);
    PetscCall(prob.Evaluate(theta, nAt, evC));
    PetscCall(prob.Snapshot(start));
    if (honest) PetscCall(prob.KeepTangent(false)); // ∂(that state)/∂E_i: what the next fit inherits
  }
  prob.SnapshotAt(-1);
  PetscFunctionReturn(0);
}

} // namespace

lsq::Variables OptimiserVariables(const EstimateOptions &eo, const FsiStepper &fs)
{
  lsq::Variables v;
  for (const std::string &n : fs.par.names) v.names.push_back(n), v.scale.push_back(eo.Eref), v.lo.push_back(eo.Emin), v.hi.push_back(eo.Emax), v.logScale.push_back(eo.variable == "log");
  for (const Effect &e : fs.effects) // an effect's own bounds and scale (docs/diagnose.md), linear: its null value 0 may be a bound
    for (const std::string &n : e.names) {
      v.names.push_back(n), v.scale.push_back(e.info.scale), v.logScale.push_back(false);
      v.lo.push_back(e.info.relativeToE ? -0.9 * eo.E0 : e.info.lower), v.hi.push_back(e.info.relativeToE ? 10 * eo.E0 : e.info.upper);
    }
  return v;
}

PetscErrorCode CheckWarmTheta(MPI_Comm comm, const EstimateOptions &eo, const lsq::Variables &vars)
{
  PetscFunctionBeginUser;
  const size_t m = vars.lo.size();
  for (size_t i = 0; i < eo.warmTheta.size(); ++i)
    PetscCheck(eo.warmTheta[i] >= vars.lo[i % m] && eo.warmTheta[i] <= vars.hi[i % m], comm, PETSC_ERR_USER_INPUT, "-E0_per_instant: %g (%s) lies outside its bounds [%g, %g]", (double)eo.warmTheta[i], vars.names[i % m].c_str(), (double)vars.lo[i % m], (double)vars.hi[i % m]);
  PetscFunctionReturn(0);
}

PetscErrorCode RunPerInstantStepped(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, const Resume &rs,
                                    std::vector<EstimateRecord> &records, std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)Bw);
  const PetscInt m    = fs.sys.numParameters();
  WindowProblem  prob(fc, fs, Bw, meas, instants);
  SteppedInstant si;
  TaoHandle      tao; // destroyed on every path
  VecHandle      x;
  PetscFunctionBeginUser;
  PetscCheck(!fs.sys.cellwise(), comm, PETSC_ERR_SUP, "-E_param cells in per-instant mode needs one time step per measurement instant (the one-step adjoint); here instants lie several steps apart");
  PetscCheck(eo.morozovTau <= 0 && eo.gradientCheck == 0, comm, PETSC_ERR_SUP, "-reg_morozov and -gradient_check need one time step per measurement instant in per-instant mode");
  PetscCall(prob.Setup(obsTemplate));
  si.prob = &prob, si.eo = &eo, si.reg = eo.Reg(), si.m = m;
  PetscCall(CreateInstantTao(comm, m, eo, SteppedObjectiveGradient, &si, &si.stop, tao.out(), x.out()));
  si.stop.haveSigma = meas.hasSigma;
  const bool gn     = eo.method == "gn"; // Gauss–Newton (lsq::BoundedFit) instead of TAO
  const lsq::Variables vars = OptimiserVariables(eo, fs);
  PetscCheck(eo.warmTheta.empty() || eo.warmTheta.size() == instants.size() * (size_t)m, comm, PETSC_ERR_USER_INPUT, "-E0_per_instant has %d values for %d instants x %d parameters", (int)eo.warmTheta.size(), (int)instants.size(), (int)m);
  PetscCall(CheckWarmTheta(comm, eo, vars));
  PetscCall(TaoSetFromOptions(tao));
  // BLMVM's first step from the Gauss–Newton Hessian of each instant's starting point (the README
  // job's dt/2 refit, warm-started at the fitted E, stopped on a bound at t = 1 ms without it)
  MatHandle H0;
  VecHandle h0diag;
  PetscBool lmvm;
  PetscCall(AttachDiagonalH0(tao, x, &lmvm, h0diag.out(), H0.out()));
  PetscBool userGatol;
  PetscCall(PetscOptionsHasName(NULL, "inv_", "-tao_gatol", &userGatol));
  // -per_instant_state window (or -per_instant_state_E): every instant's fit starts from the
  // reference trajectory (the window fit's E, or the given one), not from the state the previous
  // estimates left, so an instant's error does not enter the next one's start
  const bool             reference = eo.instantState == "window" || eo.stateE > 0;
  std::vector<PetscReal> thetaRef;
  PetscReal              refStd = 0; // of the reference E (first parameter)
  if (reference) {
    if (eo.stateE > 0) thetaRef.assign(m, eo.stateE);
    else {
      FsiState init; // the state at t = 0, restored after the window fit
      PetscCall(init.Setup(fc.disc, fc.ph));
      PetscCall(init.CopyFrom(fs.st));
      EstimateOptions weo = eo;
      weo.mode = "window", weo.windowInstants = 0, weo.instantState = "carried";
      weo.warmTheta.clear(), weo.linearisedStep = PETSC_FALSE; // (per-instant starts are not the window's)
      std::vector<EstimateRecord>         wrec;
      std::vector<double>                 wfit, wtimes;
      std::vector<std::vector<PetscReal>> whist;
      PetscCall(PetscPrintf(comm, "ifsi estimate: -per_instant_state window: first one E over all %d instants (window fit), whose trajectory every instant's fit starts from\n", (int)instants.size()));
      PetscCall(RunWindowMode(fc, fs, Bw, obsTemplate, meas, instants, weo, Resume(), wrec, wfit, wtimes, whist));
      thetaRef = wrec.at(0).theta, refStd = wrec.at(0).std.at(0);
      PetscCall(fs.st.CopyFrom(init));
    }
  }
  const bool     honest = m == 1 && eo.inheritedStd; // the inherited std along the one parameter (not for several; off: -per_instant_inherited_std 0)
  const bool     keepS  = KeepsSensitivities(eo, instants.size(), instants.size()); // each record's, for -error_check's linearised refits
  PetscReal      varPrev = NAN;   // carried: the total variance of the previous estimate
  WindowEval     evRef;
  // after instant k's fit: the tangent and variance the next instant inherits, and this instant's
  // total std and gain (from ev: carried, the accepted fit's evaluation; reference, the reference one)
  auto inherit = [&](const WindowEval &ev, PetscReal lstd, PetscReal *stdTotal, PetscReal *gain) -> PetscErrorCode {
    PetscFunctionBeginUser;
    *stdTotal = lstd, *gain = NAN;
    if (!honest) PetscFunctionReturn(0);
    const PetscReal varIn = reference ? refStd * refStd : varPrev;
    // -per_instant_penalty: curvature a = ξ/E_reg² about E_{k−1}, which pulls E_k towards it
    // (gain (a − C)/(H + a)) and shrinks the noise part (by H/(H + a))
    const PetscReal a = eo.penalty > 0 && si.reg.xiT > 0 ? si.reg.xiT / (si.reg.Ereg * si.reg.Ereg) : 0;
    if (ev.inherited && ev.H[0] > 0) {
      const PetscReal H0 = ev.H[0], shrink = H0 / (H0 + a);
      *gain = (a - ev.crossInherited) / (H0 + a);
      if (std::isfinite(varIn)) *stdTotal = std::sqrt(lstd * lstd * shrink * shrink + *gain * *gain * varIn);
    }
    varPrev = *stdTotal * *stdTotal;
    if (eo.horizon == 1) PetscCall(prob.KeepTangent(reference)); // reference: the trajectory's total tangent in E_ref (a horizon: where its start state is made)
    PetscFunctionReturn(0);
  };
  // -per_instant_horizon Hz > 1: instant i's E is fitted to instants i−Hz+1..i from the state at
  // instant i−Hz (rest before the first), which the fit of instant i−1 made: starts[j] is the
  // state at instant j (j = −1: t = 0), advanced from starts[j−1] with E_{j+Hz−1}
  const PetscInt                     Hz = eo.horizon;
  std::map<PetscInt, lsq::WindowStart> starts;
  std::vector<PetscInt>               nOf; // the step of each instant
  if (Hz > 1) PetscCall(prob.Snapshot(starts[-1]));
  std::vector<PetscReal> theta(m, eo.E0);
  PetscInt               n0 = 0;
  const PetscInt         total = instants.empty() ? 0 : instants.rbegin()->first;
  Progress               progress(total); // in steps
  PetscInt               nFit0 = 0;       // the step where fitting starts (after a replay)
  size_t index = 0; // of the instant
  for (const auto &kv : instants) {
    const PetscInt  n1 = kv.first, k = kv.second.k;
    const bool      first = index == 0, replay = index < rs.done;
    nOf.push_back(n1);
    const PetscInt  j0     = std::max<PetscInt>(-1, (PetscInt)index - Hz); // a horizon's start instant
    const PetscInt  nStart = Hz > 1 ? (j0 < 0 ? 0 : nOf[j0]) : n0;
    if (Hz > 1) PetscCall(prob.BeginWindowFrom(starts.at(j0), nStart));
    else PetscCall(prob.BeginWindow(n0));
    // the next horizon's start (instant index − Hz + 1), kept on the way by the evaluations
    const PetscInt jNext = Hz > 1 ? (PetscInt)index - Hz + 1 : -1;
    prob.SnapshotAt(jNext >= 0 ? nOf[jNext] : -1);
    const PetscInt s0 = prob.stateSolves, q0 = prob.sensitivitySolves;
    si.nEnd = n1, si.history = first && !replay ? &history : nullptr;
    if (!replay && !eo.warmTheta.empty()) theta.assign(eo.warmTheta.begin() + index * m, eo.warmTheta.begin() + (index + 1) * m);
    if (replay) { // an estimate of the interrupted run: its θ through the instant's steps
      PetscCall(CheckReplayed(comm, records[index], meas.times[k]));
      theta = records[index].theta;
    }
    if (first) {
      PetscCall(prob.Evaluate(theta, n1, si.ev)); // every option is queried by now
      PetscCall(CheckUnusedOptions(comm));
      PetscCall(MakeOutputDirectory(comm, eo.dir));
      if (eo.taylor && !replay) PetscCall(SensitivityTaylorTest(comm, prob, theta, n1, 1, eo.E0, vars.scale));
    }
    if (replay && Hz > 1) { // its θ over the horizon from its start (fit.h5), then the next start made with it
      prob.SetTangentActive(false);
      PetscCall(ReplayEvaluate(prob, records[index], n1, si.ev));
      if (keepS) records[index].sFit = si.ev.sFit;
      const size_t block = si.ev.fit.size() / si.ev.fitTimes.size();
      fit.insert(fit.end(), si.ev.fit.end() - block, si.ev.fit.end());
      fitTimes.push_back(si.ev.fitTimes.back());
      if (jNext >= 0) {
        PetscCall(NextHorizonStart(prob, theta, nOf[jNext], honest, starts[jNext]));
        starts.erase(starts.begin(), starts.find(jNext));
      }
      varPrev = records[index].stdTotal * records[index].stdTotal;
      n0 = n1, ++index;
      progress.Reset(total - n1), nFit0 = n1;
      continue;
    }
    if (replay) {
      prob.SetTangentActive(!reference);
      if (!first || honest || !records[index].thetaEvaluated.empty()) PetscCall(ReplayEvaluate(prob, records[index], n1, si.ev));
      if (keepS) records[index].sFit = si.ev.sFit;
      AppendFit(si.ev, fit, fitTimes);
      if (reference) {
        prob.SetTangentActive(true);
        PetscCall(prob.Evaluate(thetaRef, n1, evRef));
      }
      if (honest) {
        PetscReal st, gn;
        varPrev = records[index].stdTotal * records[index].stdTotal;
        PetscCall(inherit(reference ? evRef : si.ev, records[index].std[0], &st, &gn));
        varPrev = records[index].stdTotal * records[index].stdTotal; // the record's (as fitted)
      }
      n0 = n1, ++index;
      progress.Reset(total - n1), nFit0 = n1; // the time left from the fitted steps only
      continue;
    }
    if (eo.coldStart && !first) theta.assign(m, eo.E0);
    if (eo.penalty > 0 && !first) { // about the previous estimate, in units of its std
      PetscCheck(m == 1, comm, PETSC_ERR_SUP, "-per_instant_penalty is for one parameter");
      const EstimateRecord &pr = records.back();
      const PetscReal       sp = pr.std[0]; // the conditional (Laplace) std: the total one grows with the feedback and would release the penalty
      si.reg.Ereg = pr.theta[0], si.reg.xiT = std::isfinite(sp) && sp > 0 ? eo.penalty * (pr.theta[0] / sp) * (pr.theta[0] / sp) : 0;
    }
    PetscReal dataNorm = 0; // J's natural scale for the stopping test (of the horizon's instants)
    for (PetscInt j = std::max<PetscInt>(0, j0 + 1); j <= (PetscInt)index; ++j) dataNorm += lsq::DataNorm(meas, instants.at(nOf[j]).k);
    if (!userGatol) {
      PetscReal ga, gr, gt;
      PetscCall(TaoGetTolerances(tao, &ga, &gr, &gt));
      PetscCall(TaoSetTolerances(tao, eo.gatolRel * (dataNorm + si.reg.weight()), gr, gt));
    }
    PetscInt       its;
    InstantOutcome outcome;
    bool           linearised = false; // -estimate_linearised_step: the state was moved, not re-run
    std::vector<PetscReal> thetaEvaluated; // a linearised step's θ0, where the state was evaluated (the record's, for a replay)
    // the inherited tangent is needed at the accepted θ only; the fit's last evaluation is mostly
    // there (Gauss–Newton's always, TAO's unless its line search tried a point after it), so
    // every evaluation carries it (a back-substitution per step) instead of a re-evaluation
    const bool tangentInFit = honest && !reference && !first;
    if (gn) {
      lsq::FitControl ctl;
      lsq::FitResult  res;
      std::ostringstream label;
      label << "  Gauss-Newton at t = " << std::fixed << std::setprecision(5) << meas.times[k]; // (not "instant t =": the record's line)
      ctl.maxIt = 50, ctl.gatol = userGatol ? 0 : eo.gatolRel * (dataNorm + si.reg.weight()), ctl.xtol = eo.xtol, ctl.stdFraction = eo.stopStd, ctl.haveSigma = meas.hasSigma;
      ctl.reg = &si.reg, ctl.label = label.str(), ctl.history = si.history, ctl.start = first && !eo.taylor && si.ev.theta == theta ? &si.ev : nullptr; // (a Taylor test left the stepper off θ)
      ctl.linearisedStep = eo.linearisedStep && m == 1;
      prob.SetTangentActive(tangentInFit);
      PetscCall(lsq::BoundedFit(comm, prob, n1, vars, std::vector<bool>(m, true), theta, ctl, res));
      its = res.its, si.ev = res.ev;
      outcome = {res.converged, res.why, res.theta, res.pgnorm};
      if ((linearised = res.linearised)) { // the state, its evaluation's fit and misfit move to θ along the linearisation; the std stays θ0's
        thetaEvaluated = si.ev.theta;
        PetscCall(prob.ShiftLinearised(res.theta, &si.ev));
      }
    } else {
      std::vector<PetscReal> x0;
      for (PetscReal t : theta) x0.push_back(eo.ToX(t));
      PetscCall(SetX(x, x0));
      prob.SetTangentActive(tangentInFit);
      if (lmvm) { // J0 from the window at the start (TAO's first evaluation reuses it)
        if (!first) PetscCall(prob.Evaluate(theta, n1, si.ev)); // (the first instant's was evaluated above)
        si.primed = true;
        PetscCall(SetX(h0diag, GaussNewtonDiagonal(eo, si.ev.H, si.ev.g, si.ev.J, x0)));
      }
      si.stop.Reset();
      PetscCall(TaoSolve(tao));
      PetscCall(TaoGetSolutionStatus(tao, &its, NULL, NULL, NULL, NULL, NULL));
      std::vector<PetscReal> xs, sol;
      PetscCall(GatherParameters(x, m, xs));
      for (PetscInt i = 0; i < m; ++i) sol.push_back(eo.Theta(xs[i]));
      PetscCall(InstantResult(tao, si.stop, sol, &outcome));
    }
    if (!outcome.converged)
      PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: the fit at t = %g stopped without converging (%s): its best iterate is kept (estimate.json: converged false)\n", (double)meas.times[k], outcome.stop.c_str()));
    theta = outcome.theta;
    // the stepper ends at the accepted θ (carried: with the inherited tangent, for the honest std)
    prob.SetTangentActive(!reference);
    if (!linearised && (si.ev.theta != theta || (honest && !reference && !first && prob.HasTangent() && !si.ev.inherited))) PetscCall(prob.Evaluate(theta, n1, si.ev));
    const WindowEval            &ev   = si.ev;
    const std::vector<PetscReal> stdv = lsq::LaplaceStd(ev.H, m, ev.J, ev.nObs, meas.hasSigma);
    if (Hz == 1) AppendFit(ev, fit, fitTimes);
    else { // the horizon's last instant only
      const size_t block = ev.fit.size() / ev.fitTimes.size();
      fit.insert(fit.end(), ev.fit.end() - block, ev.fit.end());
      fitTimes.push_back(ev.fitTimes.back());
    }
    const PetscReal Jk = ev.J, gnk = outcome.gnorm;
    const PetscInt  nObsk = ev.nObs;
    if (reference) { // the next instant starts from the reference trajectory
      prob.SetTangentActive(true);
      PetscCall(prob.Evaluate(thetaRef, n1, evRef));
    }
    PetscReal stdTotal, gain;
    PetscCall(inherit(reference ? evRef : si.ev, stdv[0], &stdTotal, &gain));
    if (jNext >= 0) { // the state at the next horizon's start, with this E
      PetscCall(NextHorizonStart(prob, theta, nOf[jNext], honest, starts[jNext]));
      starts.erase(starts.begin(), starts.find(jNext)); // older starts are no longer needed
    }
    records.push_back({meas.times[k], meas.times[k], Jk, gnk, theta, stdv, its, prob.stateSolves - s0, 0, prob.sensitivitySolves - q0, 1, 1.0, nObsk, outcome.converged, outcome.stop});
    records.back().stdTotal = stdTotal, records.back().gain = gain, records.back().thetaEvaluated = thetaEvaluated;
    if (keepS) records.back().sFit = ev.sFit;
    std::ostringstream est;
    est.precision(8);
    for (PetscInt i = 0; i < m; ++i) est << (i ? ", " : "") << fs.par.names[i] << " = " << std::scientific << theta[i] << " +- " << std::setprecision(2) << stdv[i] << std::setprecision(8);
    if (std::isfinite(gain)) est << " (with the inherited: +- " << std::setprecision(2) << stdTotal << ", gain " << std::fixed << std::setprecision(3) << gain << std::scientific << std::setprecision(8) << ")";
    PetscCall(PetscPrintf(comm, "instant t = %.5f  %s  J = %.4e  |g| = %.2e  iterations %d  steps %d  state solves %d  sensitivity solves %d  (%s)  %s\n", (double)meas.times[k], est.str().c_str(), (double)Jk, (double)gnk, (int)its,
                          (int)(n1 - nStart), (int)(prob.stateSolves - s0), (int)(prob.sensitivitySolves - q0), outcome.stop.c_str(), progress.Eta(n1 - nFit0).c_str()));
    PetscCall(rs.Recorded(records.size()));
    n0 = n1, ++index;
  }
  PetscFunctionReturn(0);
}

std::vector<std::vector<PetscInt>> GroupWindows(const InstantMap &instants, PetscInt K)
{
  std::vector<std::vector<PetscInt>> windows;
  for (const auto &kv : instants) {
    if (windows.empty() || (K > 0 && (PetscInt)windows.back().size() >= K)) windows.emplace_back();
    windows.back().push_back(kv.first);
  }
  return windows;
}

PetscErrorCode RunWindowMode(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, const Resume &rs, std::vector<EstimateRecord> &records,
                             std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)Bw);
  const PetscInt m    = fs.sys.numParameters();
  WindowProblem  prob(fc, fs, Bw, meas, instants);
  PetscFunctionBeginUser;
  PetscCheck(eo.morozovTau <= 0, comm, PETSC_ERR_SUP, "-reg_morozov is implemented for per-instant mode only");
  PetscCheck(eo.gradientCheck == 0, comm, PETSC_ERR_SUP, "-gradient_check is for per-instant mode (window mode has -taylor_test)");
  PetscCheck(!fs.sys.cellwise(), comm, PETSC_ERR_SUP, "window mode needs the affine parameterisations (constant, groups, hat): one sensitivity per parameter and step is too many for -E_param cells");
  PetscCall(prob.Setup(obsTemplate));
  prob.SetScales(OptimiserVariables(eo, fs).scale); // (the steady start's convergence measure)
  if (eo.checkpointEvery > 0) PetscCall(prob.SetEvaluationCheckpoints(lsq::EvaluationCheckpointPrefix(eo.dir), eo.evaluationCheckpointInterval, eo.restart)); // (a 3D window's evaluation takes hours)
  const std::vector<std::vector<PetscInt>> windows = GroupWindows(instants, eo.windowInstants);
  prob.KeepSensitivities(KeepsSensitivities(eo, windows.size(), instants.size())); // each window's record keeps them (linearised refits)
  const std::vector<std::string>           names   = fs.ParameterNames();
  const lsq::Variables                     vars    = OptimiserVariables(eo, fs);
  std::vector<PetscReal>                   theta, theta0;
  PetscCall(InitialTheta(comm, eo, fs, vars, &theta0));
  theta = theta0;
  PetscCheck(eo.warmTheta.empty() || eo.warmTheta.size() == windows.size() * (size_t)m, comm, PETSC_ERR_USER_INPUT, "-E0_per_instant has %d values for %d windows x %d parameters", (int)eo.warmTheta.size(), (int)windows.size(), (int)m);
  PetscCall(CheckWarmTheta(comm, eo, vars));
  PetscInt               n0 = 0;
  for (size_t wi = 0; wi < windows.size(); ++wi) {
    const std::vector<PetscInt> &win = windows[wi];
    const PetscInt               n1  = win.back();
    const bool                   first = wi == 0;
    const bool                   replay = wi < rs.done;
    PetscCall(prob.BeginWindow(n0));
    const PetscInt s0 = prob.stateSolves, q0 = prob.sensitivitySolves;
    if (first) { // unused options are known after the first factorisation: checked there, in whichever evaluation comes first
      prob.AfterFirstStep([&]() -> PetscErrorCode {
        PetscFunctionBeginUser;
        PetscCall(CheckUnusedOptions(comm));
        PetscCall(MakeOutputDirectory(comm, eo.dir));
        PetscFunctionReturn(0);
      });
      if (eo.taylor && !replay && !(rs.inFit && rs.inFit->window == 0)) PetscCall(SensitivityTaylorTest(comm, prob, theta, n1, (PetscInt)win.size(), eo.E0, vars.scale));
    }
    if (replay) { // a window of the interrupted run: its θ through the window's steps
      WindowEval ev;
      PetscCall(CheckReplayed(comm, records[wi], meas.times[instants.at(n1).k]));
      theta = records[wi].theta;
      PetscCall(prob.Evaluate(theta, n1, ev));
      records[wi].sFit = ev.sAll;
      AppendFit(ev, fit, fitTimes);
      n0 = n1;
      continue;
    }
    if (eo.coldStart) theta = theta0;
    if (!eo.warmTheta.empty()) theta.assign(eo.warmTheta.begin() + wi * m, eo.warmTheta.begin() + (wi + 1) * m);
    const FitInProgress *resumed = rs.inFit && (size_t)rs.inFit->window == wi ? rs.inFit : nullptr; // -restart inside this window's fit
    // continuation in the window length (the first instant, then all; or 1, 2, 4, ... instants,
    // then all): the misfit of a long window is not convex far from the optimum (a soft initial
    // wall swings out of phase with the data), that of its first instant is; each stage starts
    // from the previous optimum (docs/inverse.md: the stages between cost 15-45 % more solves)
    std::vector<size_t> stages;
    if (eo.continuation)
      for (size_t s = 1; s < win.size(); s *= 2) {
        stages.push_back(s);
        if (eo.stages == "first") break;
      }
    stages.push_back(win.size());
    lsq::FitResult  gn;
    PetscInt        its = 0;
    const Regularization reg  = eo.Reg();
    size_t               si0 = 0; // the first stage fitted
    PetscInt             sSaved = 0, qSaved = 0; // the interrupted fit's solves (this window's counts go on from them)
    if (resumed) {
      PetscCheck((size_t)resumed->stage < stages.size() && (size_t)resumed->stageSize == stages[resumed->stage], comm, PETSC_ERR_USER_INPUT, "-restart: the interrupted fit was in a continuation stage of %d instants, which this run does not make (other -window_continuation or -window_stages?)", (int)resumed->stageSize);
      si0 = resumed->stage, theta = resumed->theta, its = resumed->itsBefore, sSaved = resumed->stateSolves, qSaved = resumed->sensitivitySolves;
    }
    FitInProgress progress; // this window's fit, for a checkpoint at every accepted step
    progress.window = (PetscInt)wi;
    bool   progressSaved = resumed || rs.passStart; // (a partial summary holds this fit)
    size_t stageNow      = si0;
    auto saveProgress = [&](size_t si, const std::vector<PetscReal> &th, double lambda, PetscInt stageIts) -> PetscErrorCode {
      progress.stage = (PetscInt)si, progress.stageSize = (PetscInt)stages[si], progress.theta = th, progress.lambda = lambda;
      progress.stageIts = stageIts, progress.itsBefore = its;
      progress.stateSolves = sSaved + prob.stateSolves - s0, progress.sensitivitySolves = qSaved + prob.sensitivitySolves - q0;
      PetscFunctionBeginUser;
      if (rs.progress) PetscCall(rs.progress(&progress));
      progressSaved = true;
      PetscCall(prob.KeepEvaluationOf(th)); // (after the summary that names th: a resumed fit evaluates th first, from its file if it ran long)
      PetscFunctionReturn(0);
    };
    // an evaluation's checkpoint before the fit's first accepted step (a 3D window's first
    // evaluation, its steady start from rest, takes hours): the stage's start is saved first, so
    // that -restart resumes it (and then the evaluation from its file)
    prob.BeforeCheckpoint([&](bool optionsChecked) -> PetscErrorCode {
      PetscFunctionBeginUser;
      if (!progressSaved && (optionsChecked || !FileExists(comm, eo.dir + "/estimate.partial.json"))) PetscCall(saveProgress(stageNow, theta, lsq::FitControl().lambda0, 0)); // (an earlier run's summary not overwritten by a run whose options are unchecked)
      PetscFunctionReturn(0);
    });
    // a re-linearised pass's start (a kill before its first accepted step resumes here; a first
    // pass has nothing to resume before its first step, a resumed fit is on disk as it was)
    if (!resumed && rs.passStart) PetscCall(saveProgress(si0, theta, lsq::FitControl().lambda0, 0));
    for (size_t si = si0; si < stages.size(); ++si) {
      const size_t stage = stages[si];
      stageNow           = si;
      PetscReal dataNorm = 0; // J's natural scale for the stopping test: ½ Σ_k |d_k|²_W
      for (size_t j = 0; j < stage; ++j) dataNorm += lsq::DataNorm(meas, instants.at(win[j]).k);
      std::ostringstream label;
      label << "window " << wi + 1 << "/" << windows.size() << " (t " << std::fixed << std::setprecision(5) << meas.times[instants.at(win.front()).k] << ".." << meas.times[instants.at(win[stage - 1]).k] << ")";
      lsq::FitControl ctl;
      ctl.maxIt = eo.gnMaxIt, ctl.gatol = eo.gatolRel * (dataNorm + reg.weight()), ctl.xtol = eo.gnXtol, ctl.stdFraction = eo.stopStd, ctl.haveSigma = meas.hasSigma;
      ctl.reg = &reg, ctl.label = label.str(), ctl.history = first ? &history : nullptr;
      // a continuation stage before the last only hands its θ to the next, which evaluates it:
      // a step whose second-order error is below the stop rule is taken unevaluated there (the
      // last stage's evaluation is the estimate's, its fit, misfit and std)
      const bool last = stage == win.size();
      ctl.linearisedStep = eo.linearisedStep && m == 1 && !last;
      if (resumed && si == si0) ctl.lambda0 = resumed->lambda, ctl.its0 = resumed->stageIts, ctl.startInHistory = first && resumed->stageIts > 0; // (a stage's start is pushed again, as in the uninterrupted fit)
      ctl.accepted = [&, si](const std::vector<PetscReal> &th, double lambda, PetscInt stageIts) { return saveProgress(si, th, lambda, stageIts); };
      PetscCall(lsq::BoundedFit(comm, prob, win[stage - 1], vars, std::vector<bool>(m, true), theta, ctl, gn));
      // accepted steps only decrease f: the last accepted iterate is the best; a large-residual fit
      // (a model that misses an effect) may stop on a limit, and then still reports it
      if (!gn.converged) PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: %s did not converge (%s, see -window_max_it): the best iterate is reported (estimate.json: converged false)\n", label.str().c_str(), gn.why.c_str()));
      theta = gn.linearised ? gn.theta : gn.ev.theta;
      its += gn.its;
      if (!last) PetscCall(saveProgress(si + 1, theta, lsq::FitControl().lambda0, 0)); // the next stage starts here
    }
    prob.BeforeCheckpoint(nullptr); // (it refers to this window's fit)
    const WindowEval &ev = gn.ev;
    // Laplace: covariance σ² (SᵀWS)⁻¹ at the optimum (misfit part), σ² = 1 with σ from the data
    const std::vector<PetscReal> stdv = lsq::LaplaceStd(ev.H, m, ev.J, ev.nObs, meas.hasSigma);
    const PetscInt kFirst = instants.at(win.front()).k, kLast = instants.at(n1).k;
    records.push_back({meas.times[kLast], meas.times[kFirst], ev.J, gn.pgnorm, theta, stdv, its, sSaved + prob.stateSolves - s0, 0, qSaved + prob.sensitivitySolves - q0, (PetscInt)win.size(), 1.0, ev.nObs, gn.converged, gn.why});
    if (rs.progress) PetscCall(rs.progress(nullptr)); // (recorded: no fit in progress)
    records.back().sFit = ev.sAll;
    AppendFit(ev, fit, fitTimes);
    std::ostringstream est;
    est.precision(8);
    for (PetscInt i = 0; i < m; ++i) est << (i ? ", " : "") << names[i] << " = " << std::scientific << theta[i] << " +- " << std::setprecision(2) << stdv[i] << std::setprecision(8);
    PetscCall(PetscPrintf(comm, "window %d/%d: %d instants  %s  J = %.4e  iterations %d  state solves %d  sensitivity solves %d  (%s)\n", (int)wi + 1, (int)windows.size(), (int)win.size(), est.str().c_str(), (double)ev.J, (int)its,
                          (int)records.back().stateSolves, (int)records.back().sensitivitySolves, gn.why.c_str()));
    PetscCall(rs.Recorded(records.size()));
    n0 = n1;
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
