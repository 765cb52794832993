// Per-instant mode (paper Problem 2) with one step per instant: at each instant TAO minimises
// the instant's misfit over θ on its own step (the one-step adjoint), from the previous instant's
// estimate; between instants the state advances with it. (Instants several steps apart:
// RunPerInstantStepped in window_estimate.cpp.)
#include "estimate_internal.hpp"

#include "ifsi/lsq/statistics.hpp"
#include "ifsi/lsq/taylor.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/progress.hpp"
#include "ifsi/step_system.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

namespace ifsi {

namespace {

// One instant's misfit and its adjoint gradient in the n parameters θ, as seen by TAO.
struct InstantProblem {
  StepSystem            *sys = nullptr;
  Mat                    Bw  = nullptr;
  PetscReal              Eref = 1;
  PetscReal              coef = 0; // the instant's Bη = base + coef B_w w (ObservedDisplacement::Base/Coefficient)
  Regularization         reg; // added by FormObjectiveGradient
  bool                   logVar = false;
  Vec                    w = nullptr, base = nullptr, data = nullptr, weight = nullptr; // obs-space vectors
  VecHandle              res, wres, rhs, lambda, tmp;
  PetscInt               stateSolves = 0, adjointSolves = 0;
  std::vector<PetscReal> lastTheta;
  PetscReal              lastJ = 0;
  bool                   primed = false; // the state and gradient at lastTheta are current (PrimeAt)
  std::vector<PetscReal> lastGradient;   // dJ/dθ at lastTheta (misfit only) when primed
  InstantStop            stop;           // the stopping rule and the best iterate of the current solve
  PetscInt               nObs = 0;       // of the instant (the statistical stop's Laplace std)

  PetscInt  n() const { return sys->numParameters(); }
  PetscReal Theta(PetscReal x) const { return logVar ? Eref * std::exp(x) : Eref * x; }
  PetscReal dThetadx(PetscReal x) const { return logVar ? Eref * std::exp(x) : Eref; }
  PetscReal ToX(PetscReal e) const { return logVar ? std::log(e / Eref) : e / Eref; }

  PetscErrorCode Setup()
  {
    PetscFunctionBeginUser;
    PetscCall(VecDuplicate(data, res.out()));
    PetscCall(VecDuplicate(data, wres.out()));
    PetscCall(VecDuplicate(w, rhs.out()));
    PetscCall(VecDuplicate(w, lambda.out()));
    PetscCall(VecDuplicate(w, tmp.out()));
    PetscFunctionReturn(0);
  }
  // state solve at θ, misfit J
  PetscErrorCode Misfit(const std::vector<PetscReal> &theta, PetscReal *J)
  {
    PetscScalar j;
    PetscFunctionBeginUser;
    PetscCall(sys->Solve(theta, w));
    ++stateSolves;
    PetscCall(MatMult(Bw, w, res));
    PetscCall(VecAYPX(res, coef, base)); // res = base + coef B_w w − d
    PetscCall(VecAXPY(res, -1.0, data));
    PetscCall(VecPointwiseMult(wres, weight, res));
    PetscCall(VecDot(res, wres, &j));
    *J        = 0.5 * PetscRealPart(j);
    lastTheta = theta;
    lastJ     = *J;
    PetscFunctionReturn(0);
  }
  // adjoint gradient dJ/dθ_i = −λᵀ(M_i w + r_i), Mᵀλ = coef B_wᵀ W res (same factors, transpose solve)
  PetscErrorCode Gradient(std::vector<PetscReal> &g)
  {
    PetscFunctionBeginUser;
    PetscCall(MatMultTranspose(Bw, wres, rhs));
    PetscCall(VecScale(rhs, coef));
    PetscCall(sys->SolveTranspose(rhs, lambda));
    ++adjointSolves;
    PetscCall(sys->ParameterGradient(w, lambda, g)); // λᵀ(M_i w + r_i): dot products or an element loop
    for (PetscReal &v : g) v = -v;
    lastGradient = g;
    PetscFunctionReturn(0);
  }
  // Gauss–Newton Hessian H = SᵀWS (m × m) at the last state: S_i = coef B_w ∂w/∂θ_i with
  // M ∂w/∂θ_i = −(M_i w + r_i) (m back-substitutions with the step's factors)
  PetscErrorCode GaussNewtonMatrix(std::vector<PetscReal> &H)
  {
    const PetscInt         m = n();
    std::vector<VecHandle> S(m);
    VecHandle              WS;
    PetscFunctionBeginUser;
    PetscCall(VecDuplicate(res, WS.out()));
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(sys->ParameterDerivative(i, w, tmp));
      PetscCall(VecScale(tmp, -1.0));
      PetscCall(KSPSolve(sys->ksp(), tmp, lambda));
      {
        KSPConvergedReason reason;
        PetscCall(KSPGetConvergedReason(sys->ksp(), &reason));
        PetscCheck(reason >= 0, PetscObjectComm((PetscObject)w), PETSC_ERR_NOT_CONVERGED, "sensitivity solve failed: %s", KSPConvergedReasons[reason]);
      }
      PetscCall(VecDuplicate(res, S[i].out()));
      PetscCall(MatMult(Bw, lambda, S[i]));
      PetscCall(VecScale(S[i], coef));
    }
    H.assign(m * m, 0.0);
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(VecPointwiseMult(WS, weight, S[i]));
      for (PetscInt j = 0; j < m; ++j) {
        PetscScalar v;
        PetscCall(VecDot(S[j], WS, &v));
        H[i * m + j] = PetscRealPart(v);
      }
    }
    PetscFunctionReturn(0);
  }
  // Laplace standard deviations at the last state: covariance σ² H⁻¹, σ² = 1 when W holds 1/σ²
  // from the data, else the residual variance.
  PetscErrorCode LaplaceStd(bool haveSigma, PetscInt nObs, std::vector<PetscReal> &std)
  {
    std::vector<PetscReal> H;
    PetscFunctionBeginUser;
    std.assign(n(), INFINITY);
    if (sys->cellwise()) PetscFunctionReturn(0); // n back-substitutions per instant for a field: not done (reported as -1)
    PetscCall(GaussNewtonMatrix(H));
    std = lsq::LaplaceStd(H, n(), lastJ, nObs, haveSigma);
    PetscFunctionReturn(0);
  }
  // BLMVM's starting model at θ: the state there (kept for TAO's first evaluation, `primed`) and
  // the diagonal of the Gauss–Newton Hessian of J + R in the optimiser's variable
  PetscErrorCode PrimeAt(const EstimateOptions &eo, const std::vector<PetscReal> &theta, Vec d)
  {
    PetscReal              J;
    std::vector<PetscReal> H, g, x0;
    PetscFunctionBeginUser;
    std::vector<PetscReal> th; // θ as TAO will see it: θ(x(θ)) (log ∘ exp may move the last bit)
    for (PetscReal t : theta) x0.push_back(ToX(t)), th.push_back(Theta(x0.back()));
    PetscCall(Misfit(th, &J));
    PetscCall(Gradient(g));
    PetscCall(GaussNewtonMatrix(H));
    J += reg.Add(th, g, &H);
    PetscCall(SetX(d, GaussNewtonDiagonal(eo, H, g, J, x0)));
    primed = true;
    PetscFunctionReturn(0);
  }
};

PetscErrorCode GatherX(Vec X, const InstantProblem &P, std::vector<PetscReal> &x) { return GatherParameters(X, P.n(), x); }

// θ after each optimiser iteration (for the convergence-history figure, paper Fig. 5.1)
struct History {
  InstantProblem                     *prob = nullptr;
  bool                                active = false;
  std::vector<std::vector<PetscReal>> theta;
};

PetscErrorCode HistoryMonitor(Tao tao, void *ctx)
{
  auto                  *h = static_cast<History *>(ctx);
  Vec                    X;
  std::vector<PetscReal> x;
  PetscFunctionBeginUser;
  if (!h->active) PetscFunctionReturn(0);
  PetscCall(TaoGetSolution(tao, &X));
  PetscCall(GatherX(X, *h->prob, x));
  for (auto &v : x) v = h->prob->Theta(v);
  h->theta.push_back(x);
  PetscFunctionReturn(0);
}

PetscErrorCode FormObjectiveGradient(Tao tao, Vec X, PetscReal *f, Vec G, void *ctx)
{
  auto                  *P = static_cast<InstantProblem *>(ctx);
  std::vector<PetscReal> x, theta, g;
  PetscFunctionBeginUser;
  PetscCall(GatherX(X, *P, x));
  for (PetscReal v : x) theta.push_back(P->Theta(v));
  if (P->primed && theta == P->lastTheta) *f = P->lastJ, g = P->lastGradient; // TAO's first evaluation: PrimeAt's
  else {
    PetscCall(P->Misfit(theta, f));
    PetscCall(P->Gradient(g));
  }
  P->primed = false;
  // the statistical stop's model: SᵀWS at this state (n back-substitutions; not for a field)
  const bool             model = P->stop.eo && P->stop.eo->stopStd > 0 && !P->sys->cellwise();
  std::vector<PetscReal> Hm, H;
  if (model) PetscCall(P->GaussNewtonMatrix(Hm));
  H = Hm;
  const PetscReal Jm = *f;
  *f += P->reg.Add(theta, g, model ? &H : nullptr);
  P->stop.Offer(*f, theta);
  if (model) P->stop.Model(theta, g, H, Hm, Jm, P->nObs);
  for (PetscInt i = 0; i < P->n(); ++i) g[i] *= P->dThetadx(x[i]);
  PetscCall(SetX(G, g));
  PetscFunctionReturn(0);
}


// Everything one per-instant run needs across instants: the instant's problem, TAO with its
// Gauss–Newton start, the observation-space vectors and the displacement history.
struct PerInstantRun {
  const EstimateOptions &eo;
  const Measurements    &meas;
  MPI_Comm               comm;
  ObservationOperator   &obs;
  InstantProblem         prob;
  History                hist;
  Tao                    tao = nullptr;
  VecHandle              x, base, dataK, weightK, h0diag;
  MatHandle              H0;
  PetscBool              lmvm = PETSC_FALSE, userGatol = PETSC_FALSE;
  ObservedDisplacement   bEta; // Bη^n, Bη^{n−1}
  PetscReal              dataScale = 0; // ½|d_k|²_W of the current instant
  PetscInt               nObs = 0;
  PetscInt               its = 0;
  PetscReal              gnorm = 0;
  InstantOutcome         outcome;

  PerInstantRun(const EstimateOptions &e, const Measurements &m, ObservationOperator &o) : eo(e), meas(m), comm(PetscObjectComm((PetscObject)o.Bw())), obs(o) { }
  ~PerInstantRun() { TaoDestroy(&tao); }

  PetscErrorCode Setup(FsiStepper &fs, const Physics &ph)
  {
    PetscFunctionBeginUser;
    PetscCall(obs.CreateObservationVec(base.out()));
    PetscCall(VecDuplicate(base, dataK.out()));
    PetscCall(VecDuplicate(base, weightK.out()));
    PetscCall(bEta.Setup(base, ph));
    prob.sys = &fs.sys, prob.Bw = obs.Bw(), prob.Eref = eo.Eref, prob.logVar = eo.variable == "log";
    prob.reg = eo.Reg();
    prob.w = fs.st.w, prob.base = base, prob.data = dataK, prob.weight = weightK;
    PetscCall(prob.Setup());
    PetscCall(CreateInstantTao(comm, prob.n(), eo, FormObjectiveGradient, &prob, &prob.stop, &tao, x.out()));
    prob.stop.haveSigma = meas.hasSigma;
    hist.prob = &prob;
    PetscCall(TaoSetMonitor(tao, HistoryMonitor, &hist, NULL));
    PetscCall(TaoSetFromOptions(tao)); // the user's -inv_tao_* options, once
    // BLMVM's first step from the Gauss–Newton Hessian of each instant's start (AttachDiagonalH0)
    PetscCall(AttachDiagonalH0(tao, x, &lmvm, h0diag.out(), H0.out()));
    PetscCall(PetscOptionsHasName(NULL, "inv_", "-tao_gatol", &userGatol));
    PetscFunctionReturn(0);
  }

  // the instant fitted at step n: its data, weights and scales, Bη = base + coef B_w w
  PetscErrorCode LoadInstant(const Instant &ins, PetscInt n)
  {
    std::vector<double> dk, wk;
    PetscFunctionBeginUser;
    prob.coef = bEta.Coefficient(ins.alpha, n);
    PetscCall(bEta.Base(ins.alpha, n, base));
    InstantData(meas, ins.k, dk, wk);
    PetscCall(VecFromArray(dataK, dk.data()));
    PetscCall(VecFromArray(weightK, wk.data()));
    nObs = 0;
    for (PetscInt i = 0; i < meas.np; ++i) nObs += meas.weight[ins.k * meas.np + i] > 0 ? meas.ncomp : 0;
    prob.nObs = nObs;
    dataScale = lsq::DataNorm(meas, ins.k);
    PetscFunctionReturn(0);
  }

  // -taylor_test: J(θ + h δ) − J(θ) − h ∇J·δ = O(h²) along a fixed direction δ (relative to θ)
  PetscErrorCode TaylorTest(const std::vector<PetscReal> &theta)
  {
    const PetscInt         m = prob.n();
    PetscReal              J0, gd = 0;
    std::vector<PetscReal> g0, dir(m);
    PetscFunctionBeginUser;
    for (PetscInt i = 0; i < m; ++i) dir[i] = theta[i] * (1.0 + 0.37 * i) / (1.0 + 0.37 * (m - 1));
    PetscCall(prob.Misfit(theta, &J0));
    PetscCall(prob.Gradient(g0));
    for (PetscInt i = 0; i < m; ++i) gd += g0[i] * dir[i];
    PetscCall(PetscPrintf(comm, "taylor test at E0 = %g (%d parameters): J = %.10e, dJ/dh along the test direction = %.10e\n", (double)eo.E0, (int)m, (double)J0, (double)gd));
    PetscCall(lsq::TaylorTest(comm, J0, gd, [&](PetscReal h, PetscReal *Jh) {
      std::vector<PetscReal> th(theta);
      for (PetscInt i = 0; i < m; ++i) th[i] += h * dir[i];
      return prob.Misfit(th, Jh);
    }));
    PetscFunctionReturn(0);
  }

  // -gradient_check K: the adjoint gradient against central finite differences for K components
  // (a field has too many for TAO's -inv_tao_test_gradient), and the cost of both
  PetscErrorCode GradientCheck(const std::vector<PetscReal> &theta, const std::vector<std::string> &names)
  {
    const PetscInt         m = prob.n(), K = PetscMin(eo.gradientCheck, m);
    PetscReal              J0, Jp, Jm, worst = 0;
    std::vector<PetscReal> g0;
    PetscLogDouble         t0, t1, t2;
    PetscFunctionBeginUser;
    PetscCall(PetscTime(&t0));
    PetscCall(prob.Misfit(theta, &J0));
    PetscCall(PetscTime(&t1));
    PetscCall(prob.Gradient(g0));
    PetscCall(PetscTime(&t2));
    for (PetscInt j = 0; j < K; ++j) {
      const PetscInt         i = K > 1 ? j * (m - 1) / (K - 1) : 0;
      const PetscReal        h = 1e-3 * theta[i];
      std::vector<PetscReal> th(theta);
      th[i] = theta[i] + h;
      PetscCall(prob.Misfit(th, &Jp));
      th[i] = theta[i] - h;
      PetscCall(prob.Misfit(th, &Jm));
      const PetscReal fd = (Jp - Jm) / (2 * h), rel = PetscAbsReal(fd - g0[i]) / PetscMax(PetscAbsReal(fd), 1e-300);
      worst              = PetscMax(worst, rel);
      PetscCall(PetscPrintf(comm, "gradient check  %s  adjoint %.10e  central FD %.10e  rel. difference %.2e\n", names[i].c_str(), (double)g0[i], (double)fd, (double)rel));
    }
    PetscCall(PetscPrintf(comm, "gradient check: max rel. difference %.2e over %d components\n", (double)worst, (int)K));
    PetscCall(PetscPrintf(comm, "gradient cost: state solve %.4f s, adjoint solve + gradient (%d components) %.4f s; finite differences need %d state solves = %.2f s, %.1f times the adjoint gradient\n", (double)(t1 - t0), (int)m, (double)(t2 - t1),
                          (int)(m + 1), (double)((m + 1) * (t1 - t0)), (double)((m + 1) * (t1 - t0) / (t2 - t0))));
    PetscFunctionReturn(0);
  }

  // one TAO solve from theta0 with the regularisation weighted by s; θ and the state end at the
  // accepted estimate (the best iterate when TAO stops on a limit)
  PetscErrorCode Fit(const std::vector<PetscReal> &theta0, PetscReal s, PetscReal t, std::vector<PetscReal> &theta)
  {
    PetscReal              ga, gr, gt, J, cnorm, xdiff;
    TaoConvergedReason     reason;
    std::vector<PetscReal> x0, xs, sol;
    PetscFunctionBeginUser;
    prob.reg.scale = s;
    PetscCall(TaoGetTolerances(tao, &ga, &gr, &gt));
    if (!userGatol) PetscCall(TaoSetTolerances(tao, eo.gatolRel * (dataScale + prob.reg.weight()), gr, gt)); // the objective's scale at this instant
    for (PetscReal th : theta0) x0.push_back(prob.ToX(th));
    PetscCall(SetX(x, x0));
    prob.stop.Reset();
    if (lmvm && !prob.sys->cellwise()) PetscCall(prob.PrimeAt(eo, theta0, h0diag));
    PetscCall(TaoSolve(tao));
    PetscCall(TaoGetSolutionStatus(tao, &its, &J, &gnorm, &cnorm, &xdiff, &reason));
    PetscCall(GatherX(x, prob, xs));
    for (PetscReal v : xs) sol.push_back(prob.Theta(v));
    PetscCall(InstantResult(tao, prob.stop, sol, &outcome));
    if (!outcome.converged) PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: the fit at t = %g stopped without converging (%s): its best iterate is kept (estimate.json: converged false)\n", (double)t, outcome.stop.c_str()));
    theta = outcome.theta;
    gnorm = outcome.gnorm; // the record's: at the accepted estimate
    if (prob.lastTheta != theta) PetscCall(prob.Misfit(theta, &J)); // state at the accepted estimate
    PetscFunctionReturn(0);
  }

  // the instant's estimate: one fit, or Morozov's weight search (each fit from the same start)
  PetscErrorCode FitInstant(PetscReal t, std::vector<PetscReal> &theta, PetscReal *scale)
  {
    const std::vector<PetscReal> theta0 = theta;
    PetscFunctionBeginUser;
    *scale = 1;
    if (eo.morozovTau <= 0) {
      PetscCall(Fit(theta0, 1.0, t, theta));
      PetscFunctionReturn(0);
    }
    PetscCheck(meas.hasSigma, comm, PETSC_ERR_USER_INPUT, "-reg_morozov needs the noise level: the data file must carry sigma");
    PetscCall(MorozovWeight(eo.morozovTau * nObs, [&](PetscReal s, PetscReal *twoJ) {
      PetscFunctionBeginUser;
      PetscCall(Fit(theta0, s, t, theta));
      hist.active = false; // the history is that of the first fit
      *twoJ       = 2 * prob.lastJ;
      PetscFunctionReturn(0);
    }, scale));
    PetscFunctionReturn(0);
  }

  // the record and its progress line
  PetscErrorCode Record(PetscReal t, const std::vector<PetscReal> &theta, PetscReal scale, const std::vector<std::string> &names, const std::string &eta, std::vector<EstimateRecord> &results)
  {
    const PetscInt         m = prob.n();
    std::vector<PetscReal> std;
    std::ostringstream     est;
    PetscFunctionBeginUser;
    PetscCall(prob.LaplaceStd(meas.hasSigma, nObs, std));
    results.push_back({t, t, prob.lastJ, gnorm, theta, std, its, prob.stateSolves, prob.adjointSolves, 0, 1, scale, nObs, outcome.converged, outcome.stop});
    est.precision(8);
    if (m <= 8)
      for (PetscInt i = 0; i < m; ++i) est << (i ? ", " : "") << names[i] << " = " << std::scientific << theta[i] << " +- " << std::setprecision(2) << std[i] << std::setprecision(8);
    else { // a field: its range
      const auto mm = std::minmax_element(theta.begin(), theta.end());
      est << m << " parameters in [" << std::scientific << *mm.first << ", " << *mm.second << "]";
    }
    if (eo.morozovTau > 0) est << "  (Morozov: weight x " << std::setprecision(3) << scale << ", 2J/n_obs = " << 2 * prob.lastJ / PetscMax(1, nObs) << ")";
    PetscCall(PetscPrintf(comm, "instant t = %.5f  %s  J = %.4e  |g| = %.2e  iterations %d  state solves %d  adjoint solves %d  (%s)  %s\n", (double)t, est.str().c_str(), (double)prob.lastJ, (double)gnorm, (int)its, (int)prob.stateSolves,
                          (int)prob.adjointSolves, outcome.stop.c_str(), eta.c_str()));
    PetscFunctionReturn(0);
  }

  // B η^{n+1} from B_w w^{n+1} (the model's displacement at the instant into fit, fitTimes)
  PetscErrorCode Advance(Vec w, PetscInt n, PetscReal tInstant, std::vector<double> &fit, std::vector<double> &fitTimes)
  {
    VecHandle          inc;
    const PetscScalar *b, *di;
    PetscInt           nb;
    PetscFunctionBeginUser;
    PetscCall(VecDuplicate(base, inc.out()));
    PetscCall(MatMult(obs.Bw(), w, inc));
    PetscCall(VecGetLocalSize(base, &nb));
    PetscCall(VecGetArrayRead(base, &b));
    PetscCall(VecGetArrayRead(inc, &di));
    for (PetscInt i = 0; i < nb; ++i) fit.push_back(PetscRealPart(b[i] + prob.coef * di[i]));
    PetscCall(VecRestoreArrayRead(inc, &di));
    PetscCall(VecRestoreArrayRead(base, &b));
    fitTimes.push_back(tInstant);
    PetscCall(bEta.Advance(inc, n));
    PetscFunctionReturn(0);
  }
};

} // namespace

PetscErrorCode RunPerInstantMode(FsiCase &fc, FsiStepper &fs, ObservationOperator &obs, const Measurements &meas, const InstantMap &instantOfStep, const EstimateOptions &eo, const Resume &rs,
                                 std::vector<EstimateRecord> &results, std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history)
{
  const Physics &ph = fc.ph;
  const PetscInt N  = instantOfStep.rbegin()->first;
  PerInstantRun  run(eo, meas, obs);
  PetscFunctionBeginUser;
  PetscCall(run.Setup(fs, ph));
  std::vector<PetscReal> theta(fs.par.size(), eo.E0);
  PetscCheck(eo.warmTheta.empty() || eo.warmTheta.size() == (size_t)N * theta.size(), run.comm, PETSC_ERR_USER_INPUT, "-E0_per_instant has %d values for %d instants x %d parameters", (int)eo.warmTheta.size(), (int)N, (int)theta.size());
  for (PetscReal v : eo.warmTheta) PetscCheck(v >= eo.Emin && v <= eo.Emax, run.comm, PETSC_ERR_USER_INPUT, "-E0_per_instant: %g lies outside [-E_min, -E_max] = [%g, %g]", (double)v, (double)eo.Emin, (double)eo.Emax);
  Progress               progress(N);
  PetscInt               nFit0 = 0; // the step where fitting starts (after a replay)
  for (PetscInt n = 0; n < N; ++n) {
    PetscCall(fs.st.LoadAux(fc.disc, n));
    PetscCall(fs.sys.Assemble((n + 1) * ph.dt));
    auto it = instantOfStep.find(n + 1);
    PetscCheck(it != instantOfStep.end(), run.comm, PETSC_ERR_PLIB, "step %d has no instant: the stepped per-instant mode handles such data", (int)(n + 1));
    const PetscReal t = meas.times[it->second.k];
    PetscCall(run.LoadInstant(it->second, n));
    if ((size_t)n < rs.done) { // an estimate of the interrupted run: its θ through the step
      PetscReal J;
      PetscCall(CheckReplayed(run.comm, results[n], t));
      theta = results[n].theta;
      PetscCall(run.prob.Misfit(theta, &J));
      PetscCall(run.Advance(fs.st.w, n, t, fit, fitTimes));
      PetscCall(fs.st.Commit(fc.disc, fs.sys, fs.ale, ph, n));
      progress.Reset(N - n - 1), nFit0 = n + 1; // the time left from the fitted steps only
      continue;
    }
    if (eo.taylor && n == 0) PetscCall(run.TaylorTest(theta));
    if (eo.gradientCheck > 0) {
      PetscCall(run.GradientCheck(theta, fs.par.names));
      PetscFunctionReturn(0); // a diagnostic: no estimate
    }
    run.hist.active = n == 0;
    run.prob.stateSolves = run.prob.adjointSolves = 0; // the fit's own (not the Taylor test's)
    PetscReal scale;
    if (eo.coldStart) theta.assign(theta.size(), eo.E0);
    if (!eo.warmTheta.empty()) theta.assign(eo.warmTheta.begin() + n * theta.size(), eo.warmTheta.begin() + (n + 1) * theta.size());
    PetscCall(run.FitInstant(t, theta, &scale));
    if (n == 0) history = run.hist.theta; // (before the first checkpoint; after a restart, the restored one)
    PetscCall(run.Record(t, theta, scale, fs.par.names, progress.Eta(n + 1 - nFit0), results));
    if (n == (PetscInt)rs.done) { // every option has been queried by the first fit (TAO's at its solve)
      PetscCall(CheckUnusedOptions(run.comm));
      PetscCall(MakeOutputDirectory(run.comm, eo.dir));
    }
    PetscCall(rs.Recorded(results.size()));
    PetscCall(run.Advance(fs.st.w, n, t, fit, fitTimes));
    PetscCall(fs.st.Commit(fc.disc, fs.sys, fs.ale, ph, n));
  }
  if (rs.done >= (size_t)N) PetscCall(CheckUnusedOptions(run.comm)); // (all replayed: no fit queried TAO's)
  PetscFunctionReturn(0);
}

} // namespace ifsi
