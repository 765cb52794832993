#include "ifsi/estimate.hpp"

#include "estimate_internal.hpp"
#include "ifsi/progress.hpp"

#include "ifsi/lsq/statistics.hpp"
#include "ifsi/lsq/taylor.hpp"

#include "ifsi/ale.hpp"
#include "ifsi/io/files.hpp"
#include "ifsi/fsi_state.hpp"
#include "ifsi/measurement.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/observation.hpp"
#include "ifsi/parameterization.hpp"
#include "ifsi/richardson.hpp"
#include "ifsi/step_system.hpp"

#include <nlohmann/json.hpp>
#include <petsctao.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <unistd.h>

namespace ifsi {

// the parameter vector lives on rank 0; every rank needs θ
PetscErrorCode GatherParameters(Vec X, PetscInt n, std::vector<PetscReal> &x)
{
  const PetscScalar *a;
  PetscMPIInt        rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(PetscObjectComm((PetscObject)X), &rank));
  x.assign(n, 0.0);
  PetscCall(VecGetArrayRead(X, &a));
  if (!rank)
    for (PetscInt i = 0; i < n; ++i) x[i] = PetscRealPart(a[i]);
  PetscCall(VecRestoreArrayRead(X, &a));
  PetscCallMPI(MPI_Bcast(x.data(), (int)n, MPIU_REAL, 0, PetscObjectComm((PetscObject)X)));
  PetscFunctionReturn(0);
}

PetscErrorCode SetX(Vec X, const std::vector<PetscReal> &x)
{
  PetscScalar *a;
  PetscInt     nl;
  PetscFunctionBeginUser;
  PetscCall(VecGetLocalSize(X, &nl));
  PetscCall(VecGetArray(X, &a));
  for (PetscInt i = 0; i < nl; ++i) a[i] = x[i];
  PetscCall(VecRestoreArray(X, &a));
  PetscFunctionReturn(0);
}

PetscErrorCode InstantConvergenceTest(Tao tao, void *ctx)
{
  auto              *s = static_cast<InstantStop *>(ctx);
  TaoConvergedReason reason;
  PetscInt           its, n;
  PetscReal          f, gnorm, cnorm, xdiff;
  Vec                X;
  PetscFunctionBeginUser;
  PetscCall(TaoDefaultConvergenceTest(tao, NULL)); // gatol, NaN, iteration and evaluation limits
  PetscCall(TaoGetSolutionStatus(tao, &its, &f, &gnorm, &cnorm, &xdiff, &reason));
  if (reason != TAO_CONTINUE_ITERATING && reason != TAO_DIVERGED_MAXITS) PetscFunctionReturn(0);
  PetscCall(TaoGetSolution(tao, &X));
  PetscCall(VecGetSize(X, &n));
  std::vector<PetscReal> x, theta;
  PetscCall(GatherParameters(X, n, x));
  for (PetscReal v : x) theta.push_back(s->eo->Theta(v));
  if (its > 0 && s->thetaPrev.size() == theta.size()) {
    PetscReal step = 0;
    for (size_t i = 0; i < theta.size(); ++i) step = PetscMax(step, PetscAbsReal(std::log(theta[i] / s->thetaPrev[i])));
    const PetscReal decrease = (s->fPrev - f) / PetscMax(PetscAbsReal(s->fPrev), PETSC_MIN_REAL);
    if (step <= s->eo->xtol) {
      s->why = "step in log E below -estimate_xtol";
      PetscCall(TaoSetConvergedReason(tao, TAO_CONVERGED_STEPTOL));
    } else if (decrease >= 0 && decrease <= s->eo->ftol) {
      s->why = "relative decrease of J below -estimate_ftol";
      PetscCall(TaoSetConvergedReason(tao, TAO_CONVERGED_USER));
    }
  }
  s->thetaPrev = theta, s->fPrev = f;
  PetscFunctionReturn(0);
}

PetscErrorCode InstantResult(Tao tao, const InstantStop &stop, const std::vector<PetscReal> &solution, InstantOutcome *out)
{
  TaoConvergedReason reason;
  PetscFunctionBeginUser;
  PetscCall(TaoGetConvergedReason(tao, &reason));
  out->converged = reason > 0;
  out->stop      = !stop.why.empty() && reason > 0 ? stop.why : TaoConvergedReasons[reason];
  out->theta     = solution;
  if (!out->converged && !stop.bestTheta.empty()) out->theta = stop.bestTheta; // TAO may stop away from it (a failed line search)
  PetscFunctionReturn(0);
}

PetscErrorCode CreateInstantTao(MPI_Comm comm, PetscInt n, const EstimateOptions &eo, PetscErrorCode (*fg)(Tao, Vec, PetscReal *, Vec, void *), void *ctx, InstantStop *stop, Tao *tao, Vec *x)
{
  PetscMPIInt rank;
  VecHandle   lo, hi;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(VecCreateMPI(comm, rank ? 0 : n, n, x));
  PetscCall(VecDuplicate(*x, lo.out()));
  PetscCall(VecDuplicate(*x, hi.out()));
  PetscCall(VecSet(lo, eo.ToX(eo.Emin)));
  PetscCall(VecSet(hi, eo.ToX(eo.Emax)));
  PetscCall(TaoCreate(comm, tao));
  PetscCall(TaoSetOptionsPrefix(*tao, "inv_"));
  PetscCall(TaoSetType(*tao, TAOBLMVM));
  PetscCall(TaoSetSolution(*tao, *x));
  PetscCall(TaoSetVariableBounds(*tao, lo, hi));
  PetscCall(TaoSetObjectiveAndGradient(*tao, NULL, fg, ctx));
  PetscCall(TaoSetMaximumIterations(*tao, 50));
  PetscCall(TaoSetTolerances(*tao, PETSC_DEFAULT, 0.0, 0.0));
  stop->eo = &eo;
  PetscCall(TaoSetConvergenceTest(*tao, InstantConvergenceTest, stop));
  PetscFunctionReturn(0);
}

namespace {

// BLMVM's starting quasi-Newton matrix diag(d): a shell with the MatMult and MatSolve that the
// LMVM matrix asks of a user J0
PetscErrorCode DiagMult(Mat J0, Vec x, Vec y)
{
  Vec d;
  PetscFunctionBeginUser;
  PetscCall(MatShellGetContext(J0, &d));
  PetscCall(VecPointwiseMult(y, d, x));
  PetscFunctionReturn(0);
}
PetscErrorCode DiagSolve(Mat J0, Vec x, Vec y)
{
  Vec d;
  PetscFunctionBeginUser;
  PetscCall(MatShellGetContext(J0, &d));
  PetscCall(VecPointwiseDivide(y, x, d));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode AttachDiagonalH0(Tao tao, Vec x, PetscBool *lmvm, Vec *d, Mat *H0)
{
  PetscInt nl, n;
  PetscFunctionBeginUser;
  *d = NULL, *H0 = NULL;
  PetscCall(PetscObjectTypeCompareAny((PetscObject)tao, lmvm, TAOBLMVM, TAOLMVM, ""));
  if (!*lmvm) PetscFunctionReturn(0);
  PetscCall(VecDuplicate(x, d));
  PetscCall(VecSet(*d, 1.0));
  PetscCall(VecGetLocalSize(x, &nl));
  PetscCall(VecGetSize(x, &n));
  PetscCall(MatCreateShell(PetscObjectComm((PetscObject)x), nl, nl, n, n, *d, H0));
  PetscCall(MatShellSetOperation(*H0, MATOP_MULT, (void (*)(void))DiagMult));
  PetscCall(MatShellSetOperation(*H0, MATOP_SOLVE, (void (*)(void))DiagSolve));
  PetscCall(TaoLMVMSetH0(tao, *H0));
  PetscFunctionReturn(0);
}

std::vector<PetscReal> GaussNewtonDiagonal(const EstimateOptions &eo, const std::vector<PetscReal> &H, const std::vector<PetscReal> &g, PetscReal J, const std::vector<PetscReal> &x0)
{
  const size_t           m = x0.size();
  std::vector<PetscReal> diag(m);
  PetscReal              g2 = 0;
  for (size_t i = 0; i < m; ++i) g2 += std::pow(g[i] * eo.dThetadx(x0[i]), 2);
  for (size_t i = 0; i < m; ++i) {
    const PetscReal s = eo.dThetadx(x0[i]);
    diag[i]           = H[i * m + i] * s * s;
    if (!(diag[i] > 0) || !std::isfinite(diag[i])) diag[i] = J > 0 && g2 > 0 ? g2 / (2 * J) : 1.0;
  }
  return diag;
}

namespace {


PetscErrorCode ReadEstimateOptions(MPI_Comm comm, EstimateOptions &eo)
{
  char      data[PETSC_MAX_PATH_LEN] = "", dir[PETSC_MAX_PATH_LEN], var[32];
  PetscBool set;
  PetscFunctionBeginUser;
  PetscCall(PetscStrncpy(dir, eo.dir.c_str(), sizeof(dir)));
  PetscCall(PetscStrncpy(var, eo.variable.c_str(), sizeof(var)));
  PetscOptionsBegin(comm, "", "Estimation options", "ifsi");
  PetscCall(PetscOptionsString("-data", "measurement file (HDF5: points, times, displacement[, mask, sigma])", "", data, data, sizeof(data), &set));
  PetscCall(PetscOptionsString("-output_dir", "directory for results", "", dir, dir, sizeof(dir), NULL));
  {
    char mode[32];
    PetscCall(PetscStrncpy(mode, eo.mode.c_str(), sizeof(mode)));
    PetscCall(PetscOptionsString("-estimate_mode", "per-instant (paper Problem 2, TAO per instant) or window (one estimate per window of instants, Gauss-Newton with forward sensitivities)", "", mode, mode, sizeof(mode), NULL));
    eo.mode = mode;
    PetscCheck(eo.mode == "per-instant" || eo.mode == "window", comm, PETSC_ERR_USER_INPUT, "unknown -estimate_mode %s (per-instant, window)", mode);
  }
  PetscCall(PetscOptionsInt("-window_instants", "window mode: measurement instants per window (0: all in one)", "", eo.windowInstants, &eo.windowInstants, NULL));
  PetscCall(PetscOptionsInt("-window_max_it", "window mode: Gauss-Newton iterations per window", "", eo.gnMaxIt, &eo.gnMaxIt, NULL));
  PetscCall(PetscOptionsBool("-window_continuation", "window mode: fit the first 1, 2, 4, ... instants of a window before all (robust far from the optimum)", "", eo.continuation, &eo.continuation, NULL));
  PetscCall(PetscOptionsReal("-window_xtol", "window mode: stop when the relative Gauss-Newton step is below this", "", eo.gnXtol, &eo.gnXtol, NULL));
  PetscCall(PetscOptionsReal("-E0", "initial guess of E at the first instant", "", eo.E0, &eo.E0, NULL));
  PetscCall(PetscOptionsReal("-E_min", "lower bound of E", "", eo.Emin, &eo.Emin, NULL));
  PetscCall(PetscOptionsReal("-E_max", "upper bound of E", "", eo.Emax, &eo.Emax, NULL));
  PetscCall(PetscOptionsReal("-E_ref", "scale of E seen by the optimiser (default E0)", "", eo.Eref, &eo.Eref, NULL));
  {
    // named methods of the paper, as TAO configurations (explicit -inv_tao_* options still win)
    char method[32] = "blmvm";
    PetscCall(PetscOptionsString("-estimate_method", "blmvm (default), sd (steepest descent, Algorithm 1) or bfgs-log (BFGS on log E, Remark 3)", "", method, method, sizeof(method), NULL));
    const std::string m = method;
    PetscCheck(m == "blmvm" || m == "sd" || m == "bfgs-log", comm, PETSC_ERR_USER_INPUT, "unknown -estimate_method %s (blmvm, sd, bfgs-log)", method);
    auto def = [](const char *name, const char *value) {
      PetscBool has;
      PetscFunctionBeginUser;
      PetscCall(PetscOptionsHasName(NULL, NULL, name, &has));
      if (!has) PetscCall(PetscOptionsSetValue(NULL, name, value));
      PetscFunctionReturn(0);
    };
    PetscCheck(m == "blmvm" || eo.mode == "per-instant", comm, PETSC_ERR_USER_INPUT, "-estimate_method %s is a per-instant optimiser (window mode uses Gauss-Newton)", method);
    if (m == "sd") {
      PetscCall(def("-inv_tao_type", "bncg"));
      PetscCall(def("-inv_tao_bncg_type", "gd"));
      PetscCall(def("-inv_tao_max_it", "1000")); // gradient descent needs many iterations
      PetscCall(PetscStrncpy(var, "scaled", sizeof(var))); // Algorithm 1 descends in E
    } else if (m == "bfgs-log") {
      PetscCall(def("-inv_tao_type", "lmvm"));
      PetscCall(PetscStrncpy(var, "log", sizeof(var)));
    }
    eo.method = m;
  }
  PetscCall(PetscOptionsString("-estimate_variable", "log (log(E/E_ref), paper Remark 3) or scaled (E/E_ref)", "", var, var, sizeof(var), NULL));
  PetscCall(PetscOptionsReal("-estimate_gatol", "stop when |dJ/dx| <= this times the data norm 1/2|d|_W^2", "", eo.gatolRel, &eo.gatolRel, NULL));
  PetscCall(PetscOptionsReal("-estimate_xtol", "per-instant: also stop when the step in log E is below this", "", eo.xtol, &eo.xtol, NULL));
  PetscCall(PetscOptionsReal("-estimate_ftol", "per-instant: also stop when the relative decrease of J is below this", "", eo.ftol, &eo.ftol, NULL));
  PetscCall(PetscOptionsReal("-reg_tikhonov", "Tikhonov weight xi: J + xi/2 sum((E_i - E_reg)/E_reg)^2", "", eo.xi, &eo.xi, NULL));
  PetscCall(PetscOptionsReal("-reg_log", "log-norm weight xi_L (paper Prop. 6): J + xi_L/2 max_i log^2(E_i/E_reg)", "", eo.xiLog, &eo.xiLog, NULL));
  PetscCall(PetscOptionsReal("-reg_log_w1inf", "log-W^{1,inf} weight xi_W (paper Prop. 5; -E_param hat): J + xi_W/2 (max u_i + max |u_{i+1} - u_i|/dx), u = log^2(E/E_reg) at the nodes", "", eo.xiW, &eo.xiW, NULL));
  PetscCall(PetscOptionsReal("-reg_E_ref", "reference modulus E_reg of the regularisation (default E0)", "", eo.Ereg, &eo.Ereg, NULL));
  PetscCall(PetscOptionsReal("-reg_morozov", "tau > 0: scale the regularisation weights at each instant so that 2J = tau n_obs (Morozov's discrepancy principle; data with sigma)", "", eo.morozovTau, &eo.morozovTau, NULL));
  PetscCall(PetscOptionsInt("-gradient_check", "diagnostic: compare K components of the adjoint gradient with central differences at the first instant, time both, and stop", "", eo.gradientCheck, &eo.gradientCheck, NULL));
  PetscCall(PetscOptionsBool("-error_check", "refit with dt/2 (and h/2, see -error_check_h) from the estimate and report the change of E beside the noise std: the discretisation error bar", "", eo.errorCheck, &eo.errorCheck, NULL));
  PetscCall(PetscOptionsBool("-error_check_h", "with -error_check: also refit on the mesh refined once (-dm_refine + 1; 4x the unknowns in 2D, 8x in 3D) and, when the mesh is itself refined (-dm_refine >= 1), on the coarser level: an observed order in h and a Richardson estimate", "", eo.errorCheckH, &eo.errorCheckH, NULL));
  PetscCall(PetscOptionsBool("-taylor_test", "check the adjoint gradient at the first instant (Taylor remainders)", "", eo.taylor, &eo.taylor, NULL));
  PetscOptionsEnd();
  PetscCheck(set && data[0], comm, PETSC_ERR_USER_INPUT, "no measurements given: use -data FILE.h5");
  eo.data = data, eo.dir = dir, eo.variable = var;
  if (eo.Eref <= 0) eo.Eref = eo.E0;
  PetscCheck(std::isfinite(eo.Eref) && eo.Eref > 0, comm, PETSC_ERR_USER_INPUT, "-E_ref must be positive");
  if (eo.Ereg <= 0) eo.Ereg = eo.E0;
  PetscCheck(std::isfinite(eo.xi) && eo.xi >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_tikhonov must be >= 0");
  PetscCheck(std::isfinite(eo.xiLog) && eo.xiLog >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_log must be >= 0");
  PetscCheck(std::isfinite(eo.xiW) && eo.xiW >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_log_w1inf must be >= 0");
  PetscCheck(std::isfinite(eo.morozovTau) && eo.morozovTau >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_morozov must be >= 0");
  if (eo.morozovTau > 0 && eo.xi == 0 && eo.xiLog == 0 && eo.xiW == 0) eo.xi = 1; // Morozov scales Tikhonov unless a weight is given
  PetscCheck(std::isfinite(eo.Ereg) && eo.Ereg > 0, comm, PETSC_ERR_USER_INPUT, "-reg_E_ref must be positive");
  PetscCheck(std::isfinite(eo.gatolRel) && eo.gatolRel >= 0, comm, PETSC_ERR_USER_INPUT, "-estimate_gatol must be >= 0");
  PetscCheck(std::isfinite(eo.xtol) && eo.xtol >= 0 && std::isfinite(eo.ftol) && eo.ftol >= 0, comm, PETSC_ERR_USER_INPUT, "-estimate_xtol and -estimate_ftol must be >= 0");
  PetscCheck(std::isfinite(eo.Emin) && std::isfinite(eo.Emax) && eo.Emin > 0 && eo.Emin < eo.Emax, comm, PETSC_ERR_USER_INPUT, "bounds must satisfy 0 < -E_min < -E_max (got %g, %g)", (double)eo.Emin, (double)eo.Emax);
  PetscCheck(eo.E0 >= eo.Emin && eo.E0 <= eo.Emax, comm, PETSC_ERR_USER_INPUT, "-E0 %g lies outside [-E_min, -E_max] = [%g, %g]", (double)eo.E0, (double)eo.Emin, (double)eo.Emax);
  if (eo.mode == "per-instant")
    for (const char *w : {"-window_instants", "-window_max_it", "-window_xtol", "-window_continuation"}) {
      PetscBool has;
      PetscCall(PetscOptionsHasName(NULL, NULL, w, &has));
      PetscCheck(!has, comm, PETSC_ERR_USER_INPUT, "%s applies to -estimate_mode window only", w);
    }
  PetscCheck(eo.windowInstants >= 0 && eo.gnMaxIt >= 1 && eo.gnXtol > 0, comm, PETSC_ERR_USER_INPUT, "-window_instants must be >= 0, -window_max_it >= 1 and -window_xtol > 0");
  PetscCheck(eo.variable == "scaled" || eo.variable == "log", comm, PETSC_ERR_USER_INPUT, "-estimate_variable must be scaled or log (got %s)", var);
  PetscFunctionReturn(0);
}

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
  *f += P->reg.Add(theta, g);
  P->stop.Offer(*f, theta);
  for (PetscInt i = 0; i < P->n(); ++i) g[i] *= P->dThetadx(x[i]);
  PetscCall(SetX(G, g));
  PetscFunctionReturn(0);
}

// What one estimation run produced: enough to write (and rewrite) its summary.
struct EstimateOutcome {
  EstimateOptions                     eo;
  std::string                         kind, timeScheme = "be";
  std::vector<std::string>            names;
  std::vector<EstimateRecord>         results;
  std::vector<std::vector<PetscReal>> history;
  PetscReal                           dt = 0;
  PetscInt                            refine = 0;
  PetscInt                            dim = 0;
  bool                                haveSigma = false;
  nlohmann::ordered_json                      errorCheck; // null until -error_check adds it
  std::vector<PetscReal>              ThetaMean() const
  {
    std::vector<PetscReal> mean(names.size(), 0.0);
    for (const auto &r : results)
      for (size_t i = 0; i < mean.size(); ++i) mean[i] += r.theta[i] / results.size();
    return mean;
  }
};

// null where a value is not available (a non-finite std): JSON has no NaN or infinity
nlohmann::ordered_json Number(PetscReal v) { return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr); }
nlohmann::ordered_json NumberList(const std::vector<PetscReal> &v)
{
  nlohmann::ordered_json a = nlohmann::ordered_json::array();
  for (PetscReal x : v) a.push_back(Number(x));
  return a;
}

// estimate.json: one record per instant (per-instant mode) or per window (window mode), the
// misfit against the noise level, and (with -error_check) the discretisation error bar
nlohmann::ordered_json SummaryJson(const EstimateOutcome &o)
{
  const EstimateOptions &eo     = o.eo;
  const bool             window = eo.mode == "window";
  const size_t           m      = o.names.size();
  const auto            &res    = o.results;
  std::vector<PetscReal> mean(m, 0.0), var(m, 0.0);
  for (const auto &r : res)
    for (size_t i = 0; i < m; ++i) mean[i] += r.theta[i] / res.size();
  for (const auto &r : res)
    for (size_t i = 0; i < m; ++i) var[i] += (r.theta[i] - mean[i]) * (r.theta[i] - mean[i]) / std::max<size_t>(1, res.size() - 1);
  for (auto &v : var) v = std::sqrt(v);
  const std::string over = window ? "windows" : "instants";
  nlohmann::ordered_json    j;
  j["data"] = eo.data, j["mode"] = eo.mode, j["parameterization"] = o.kind, j["parameters"] = o.names;
  j["time_scheme"] = o.timeScheme, j["dt"] = o.dt, j["dm_refine"] = o.refine;
  j["E0"] = eo.E0, j["E_min"] = eo.Emin, j["E_max"] = eo.Emax, j["variable"] = eo.variable;
  j["reg_tikhonov"] = eo.xi, j["reg_log"] = eo.xiLog, j["reg_log_w1inf"] = eo.xiW, j["reg_E_ref"] = eo.Ereg, j["reg_morozov"] = eo.morozovTau;
  if (window) j["window_instants"] = eo.windowInstants;
  j["E_mean"] = Number(mean[0]), j["E_std_over_" + over] = Number(var[0]);
  j["theta_mean"] = NumberList(mean), j["theta_std_over_" + over] = NumberList(var);
  nlohmann::ordered_json hist = nlohmann::ordered_json::array();
  for (const auto &h : o.history) hist.push_back(m == 1 ? Number(h[0]) : NumberList(h));
  j[std::string("first_") + (window ? "window" : "instant") + "_history"] = hist;
  // misfit against the noise level: χ² per datum = 2J/n_obs with W = 1/σ² from the data (≈ 1
  // when the model explains the data to the noise)
  PetscReal J = 0;
  PetscInt  nObs = 0;
  for (const auto &r : res) J += r.J, nObs += r.nObs;
  j["sigma_from_data"] = o.haveSigma;
  j["chi2_per_datum"]  = o.haveSigma && nObs > 0 ? Number(2 * J / nObs) : nlohmann::ordered_json(nullptr);
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (const auto &r : res) {
    nlohmann::ordered_json e;
    e["t"] = r.t;
    if (window) e["t_first"] = r.tFirst, e["n_instants"] = r.nInstants;
    e["converged"] = r.converged, e["stop"] = r.stop;
    e["E"] = Number(r.theta[0]), e["laplace_std"] = Number(r.std[0]), e["theta"] = NumberList(r.theta), e["theta_std"] = NumberList(r.std);
    e["J"] = r.J, e["n_obs"] = r.nObs, e["chi2_per_datum"] = o.haveSigma && r.nObs > 0 ? Number(2 * r.J / r.nObs) : nlohmann::ordered_json(nullptr);
    e["gradient_norm"] = r.gnorm, e["iterations"] = r.its, e["state_solves"] = r.stateSolves, e["adjoint_solves"] = r.adjointSolves, e["sensitivity_solves"] = r.sensitivitySolves, e["reg_scale"] = r.regScale;
    list.push_back(e);
  }
  j[over] = list;
  if (!o.errorCheck.is_null()) j["error_check"] = o.errorCheck;
  return j;
}

// rank 0 writes, atomically (an earlier result survives a failed write)
PetscErrorCode WriteSummary(MPI_Comm comm, const std::string &path, const EstimateOutcome &o)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) PetscCall(io::WriteTextFile(path, SummaryJson(o).dump(2) + "\n"));
  PetscFunctionReturn(0);
}

// estimate.h5: the same records as estimate.json as arrays (n_est estimates × m parameters),
// plus the parameter centroids of a cell-wise field. Rank 0, atomically.
PetscErrorCode WriteEstimateTable(const std::string &path, const Parameterization &par, PetscInt dim, const std::vector<EstimateRecord> &res)
{
  const unsigned long long ne = res.size(), m = par.size();
  io::Hdf5Writer           h5;
  PetscFunctionBeginUser;
  PetscCall(h5.Open(path));
  auto column = [&](const char *name, auto get) {
    std::vector<double> v;
    for (const auto &r : res) v.push_back(get(r));
    h5.Dataset(name, {ne}, v.data());
  };
  column("t", [](const EstimateRecord &r) { return r.t; });
  column("t_first", [](const EstimateRecord &r) { return r.tFirst; });
  column("J", [](const EstimateRecord &r) { return r.J; });
  column("gradient_norm", [](const EstimateRecord &r) { return r.gnorm; });
  column("iterations", [](const EstimateRecord &r) { return (double)r.its; });
  column("state_solves", [](const EstimateRecord &r) { return (double)r.stateSolves; });
  column("adjoint_solves", [](const EstimateRecord &r) { return (double)r.adjointSolves; });
  column("sensitivity_solves", [](const EstimateRecord &r) { return (double)r.sensitivitySolves; });
  column("reg_scale", [](const EstimateRecord &r) { return r.regScale; });
  column("converged", [](const EstimateRecord &r) { return r.converged ? 1.0 : 0.0; });
  std::vector<double> th, sd;
  for (const auto &r : res)
    for (unsigned long long i = 0; i < m; ++i) th.push_back(r.theta[i]), sd.push_back(std::isfinite(r.std[i]) ? r.std[i] : -1.0);
  h5.Dataset("theta", {ne, m}, th.data());
  h5.Dataset("theta_std", {ne, m}, sd.data()); // −1: not available
  if (!par.centroids.empty()) h5.Dataset("parameter_centroids", {m, (unsigned long long)dim}, par.centroids.data());
  PetscCall(h5.Close());
  PetscFunctionReturn(0);
}

// Per-instant mode (paper Problem 2) with one step per instant: TAO at each instant on the
// instant's own step (one-step adjoint), warm start. (Instants several steps apart:
// RunPerInstantStepped.)
PetscErrorCode RunPerInstantMode(FsiCase &fc, FsiStepper &fs, ObservationOperator &obs, const Measurements &meas, const InstantMap &instantOfStep, const EstimateOptions &eo, std::vector<EstimateRecord> &results, std::vector<double> &fit,
                                 std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history)
{
  MPI_Comm                comm = PetscObjectComm((PetscObject)obs.Bw());
  PetscMPIInt             rank;
  const Physics          &ph     = fc.ph;
  Discretization         &disc   = fc.disc;
  const Parameterization &par    = fs.par;
  const PetscInt          nTheta = (PetscInt)par.size();
  StepSystem             &sys    = fs.sys;
  AleExtension           &ale    = fs.ale;
  FsiState               &st     = fs.st;
  const PetscInt          N      = instantOfStep.rbegin()->first;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  // observation-space vectors (rank 0 holds all entries)
  VecHandle            base, dataK, weightK;
  ObservedDisplacement bEta; // Bη^n, Bη^{n−1}
  PetscCall(obs.CreateObservationVec(base.out()));
  PetscCall(VecDuplicate(base, dataK.out()));
  PetscCall(VecDuplicate(base, weightK.out()));
  PetscCall(bEta.Setup(base, ph));
  InstantProblem prob;
  prob.sys = &sys, prob.Bw = obs.Bw(), prob.Eref = eo.Eref, prob.logVar = eo.variable == "log";
  prob.reg = eo.Reg();
  prob.w = st.w, prob.base = base, prob.data = dataK, prob.weight = weightK;
  PetscCall(prob.Setup());

  Tao       tao;
  VecHandle x;
  PetscCall(CreateInstantTao(comm, nTheta, eo, FormObjectiveGradient, &prob, &prob.stop, &tao, x.out()));
  History hist;
  hist.prob = &prob;
  PetscCall(TaoSetMonitor(tao, HistoryMonitor, &hist, NULL));
  PetscCall(TaoSetFromOptions(tao)); // the user's -inv_tao_* options, once
  // BLMVM's first step from the Gauss–Newton Hessian of each instant's start (AttachDiagonalH0)
  MatHandle H0;
  VecHandle h0diag;
  PetscBool lmvm;
  PetscCall(AttachDiagonalH0(tao, x, &lmvm, h0diag.out(), H0.out()));
  PetscBool userGatol;
  PetscCall(PetscOptionsHasName(NULL, "inv_", "-tao_gatol", &userGatol));

  std::vector<PetscReal>     theta(nTheta, eo.E0);
  Progress                   progress(N);
  for (PetscInt n = 0; n < N; ++n) {
    const PetscReal tNext = (n + 1) * ph.dt;
    PetscCall(st.LoadAux(disc, n));
    PetscCall(sys.Assemble(tNext));
    auto it = instantOfStep.find(n + 1);
    PetscCheck(it != instantOfStep.end(), comm, PETSC_ERR_PLIB, "step %d has no instant: the stepped per-instant mode handles such data", (int)(n + 1));
    {
      const PetscInt k = it->second.k;
      prob.coef        = bEta.Coefficient(it->second.alpha, n);
      PetscCall(bEta.Base(it->second.alpha, n, base));
      std::vector<double> dk, wk;
      InstantData(meas, k, dk, wk);
      PetscCall(VecFromArray(dataK, dk.data()));
      PetscCall(VecFromArray(weightK, wk.data()));
      if (eo.taylor && results.empty()) {
        // J(θ + h δ) − J(θ) − h ∇J·δ = O(h²) along a fixed direction δ (relative to θ)
        PetscReal              J0;
        std::vector<PetscReal> g0, dir(nTheta);
        for (PetscInt i = 0; i < nTheta; ++i) dir[i] = theta[i] * (1.0 + 0.37 * i) / (1.0 + 0.37 * (nTheta - 1));
        PetscCall(prob.Misfit(theta, &J0));
        PetscCall(prob.Gradient(g0));
        PetscReal gd = 0;
        for (PetscInt i = 0; i < nTheta; ++i) gd += g0[i] * dir[i];
        PetscCall(PetscPrintf(comm, "taylor test at E0 = %g (%d parameters): J = %.10e, dJ/dh along the test direction = %.10e\n", (double)eo.E0, (int)nTheta, (double)J0, (double)gd));
        PetscCall(lsq::TaylorTest(comm, J0, gd, [&](PetscReal h, PetscReal *Jh) {
          std::vector<PetscReal> th(theta);
          for (PetscInt i = 0; i < nTheta; ++i) th[i] += h * dir[i];
          return prob.Misfit(th, Jh);
        }));
      }
      if (eo.gradientCheck > 0 && results.empty()) {
        // adjoint gradient against central finite differences, component by component, and the
        // cost of both (a one-sided FD gradient costs n + 1 state solves)
        PetscReal              J0, Jp, Jm;
        std::vector<PetscReal> g0;
        PetscLogDouble         t0, t1, t2;
        PetscCall(PetscTime(&t0));
        PetscCall(prob.Misfit(theta, &J0));
        PetscCall(PetscTime(&t1));
        PetscCall(prob.Gradient(g0));
        PetscCall(PetscTime(&t2));
        const PetscInt K = PetscMin(eo.gradientCheck, nTheta);
        PetscReal      worst = 0;
        for (PetscInt j = 0; j < K; ++j) {
          const PetscInt         i = K > 1 ? j * (nTheta - 1) / (K - 1) : 0;
          const PetscReal        h = 1e-3 * theta[i];
          std::vector<PetscReal> th(theta);
          th[i] = theta[i] + h;
          PetscCall(prob.Misfit(th, &Jp));
          th[i] = theta[i] - h;
          PetscCall(prob.Misfit(th, &Jm));
          const PetscReal fd = (Jp - Jm) / (2 * h), rel = PetscAbsReal(fd - g0[i]) / PetscMax(PetscAbsReal(fd), 1e-300);
          worst = PetscMax(worst, rel);
          PetscCall(PetscPrintf(comm, "gradient check  %s  adjoint %.10e  central FD %.10e  rel. difference %.2e\n", par.names[i].c_str(), (double)g0[i], (double)fd, (double)rel));
        }
        PetscCall(PetscPrintf(comm, "gradient check: max rel. difference %.2e over %d components\n", (double)worst, (int)K));
        PetscCall(PetscPrintf(comm, "gradient cost: state solve %.4f s, adjoint solve + gradient (%d components) %.4f s; finite differences need %d state solves = %.2f s, %.1f times the adjoint gradient\n", (double)(t1 - t0), (int)nTheta, (double)(t2 - t1),
                              (int)(nTheta + 1), (double)((nTheta + 1) * (t1 - t0)), (double)((nTheta + 1) * (t1 - t0) / (t2 - t0))));
        PetscCall(TaoDestroy(&tao));
        PetscFunctionReturn(0); // a diagnostic: no estimate
      }
      prob.stateSolves = prob.adjointSolves = 0;
      PetscInt nObs = 0;
      for (PetscInt i = 0; i < meas.np; ++i) nObs += meas.weight[k * meas.np + i] > 0 ? meas.dim : 0;
      PetscReal dataScale;
      {
        PetscScalar dn;
        VecHandle   wd;
        PetscCall(VecDuplicate(dataK, wd.out()));
        PetscCall(VecPointwiseMult(wd, weightK, dataK));
        PetscCall(VecDot(dataK, wd, &dn));
        dataScale = 0.5 * PetscRealPart(dn);
      }
      // one TAO solve from the instant's warm start with the regularisation scaled by s; leaves
      // θ and the state at the accepted estimate
      const std::vector<PetscReal> theta0 = theta;
      TaoConvergedReason           reason;
      PetscInt                     its;
      PetscReal                    J, gnorm, cnorm, xdiff;
      InstantOutcome               outcome;
      auto                         fitInstant = [&](PetscReal s) {
        PetscFunctionBeginUser;
        prob.reg.scale = s;
        PetscReal ga, gr, gt;
        PetscCall(TaoGetTolerances(tao, &ga, &gr, &gt));
        if (!userGatol) PetscCall(TaoSetTolerances(tao, eo.gatolRel * (dataScale + prob.reg.weight()), gr, gt)); // the objective's scale at this instant
        std::vector<PetscReal> x0;
        for (PetscReal t : theta0) x0.push_back(prob.ToX(t));
        PetscCall(SetX(x, x0));
        prob.stop.Reset();
        if (lmvm && !prob.sys->cellwise()) PetscCall(prob.PrimeAt(eo, theta0, h0diag));
        PetscCall(TaoSolve(tao));
        PetscCall(TaoGetSolutionStatus(tao, &its, &J, &gnorm, &cnorm, &xdiff, &reason));
        std::vector<PetscReal> xs, sol;
        PetscCall(GatherX(x, prob, xs));
        for (PetscInt i = 0; i < nTheta; ++i) sol.push_back(prob.Theta(xs[i]));
        PetscCall(InstantResult(tao, prob.stop, sol, &outcome));
        if (!outcome.converged)
          PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: the fit at t = %g stopped without converging (%s): its best iterate is kept (estimate.json: converged false)\n", (double)tNext, outcome.stop.c_str()));
        theta = outcome.theta;
        if (prob.lastTheta != theta) PetscCall(prob.Misfit(theta, &J)); // state at the accepted estimate
        PetscFunctionReturn(0);
      };
      hist.active = results.empty();
      PetscReal scale = 1;
      if (eo.morozovTau > 0) {
        // Morozov: the largest weight whose fit still explains the data to the noise level,
        // 2J(s) = τ n_obs (J weighted by 1/σ²); J grows with s. Bracket by factors of 10,
        // then bisect in log s; s = 0 when even the unregularised fit (or s = 1e-10) exceeds the level.
        PetscCheck(meas.hasSigma, comm, PETSC_ERR_USER_INPUT, "-reg_morozov needs the noise level: the data file must carry sigma");
        const PetscReal target = eo.morozovTau * nObs;
        PetscCall(fitInstant(0.0));
        hist.active = false;
        PetscReal lo = 0, hi = 0;
        if (2 * prob.lastJ < target) {
          for (PetscReal s = 1e-10; s <= 1e12; s *= 10) {
            PetscCall(fitInstant(s));
            if (2 * prob.lastJ > target) {
              hi = s;
              break;
            }
            lo = s;
          }
          if (hi > 0 && lo > 0)
            for (int b = 0; b < 8; ++b) {
              const PetscReal mid = std::sqrt(lo * hi);
              PetscCall(fitInstant(mid));
              (2 * prob.lastJ > target ? hi : lo) = mid;
            }
        }
        scale = lo; // the largest weight found within the level (0: none)
        if (prob.reg.scale != scale) PetscCall(fitInstant(scale));
      } else PetscCall(fitInstant(1.0));
      std::vector<PetscReal> std;
      PetscCall(prob.LaplaceStd(meas.hasSigma, nObs, std));
      results.push_back({meas.times[k], meas.times[k], prob.lastJ, gnorm, theta, std, its, prob.stateSolves, prob.adjointSolves, 0, 1, scale, nObs, outcome.converged, outcome.stop});
      std::ostringstream est;
      est.precision(8);
      if (nTheta <= 8)
        for (PetscInt i = 0; i < nTheta; ++i) est << (i ? ", " : "") << par.names[i] << " = " << std::scientific << theta[i] << " +- " << std::setprecision(2) << std[i] << std::setprecision(8);
      else { // a field: its range
        const auto mm = std::minmax_element(theta.begin(), theta.end());
        est << nTheta << " parameters in [" << std::scientific << *mm.first << ", " << *mm.second << "]";
      }
      if (eo.morozovTau > 0) est << "  (Morozov: weight x " << std::setprecision(3) << scale << ", 2J/n_obs = " << 2 * prob.lastJ / PetscMax(1, nObs) << ")";
      PetscCall(PetscPrintf(comm, "instant t = %.5f  %s  J = %.4e  |g| = %.2e  iterations %d  state solves %d  adjoint solves %d  (%s)  %s\n", (double)meas.times[k], est.str().c_str(), (double)prob.lastJ, (double)gnorm, (int)its,
                            (int)prob.stateSolves, (int)prob.adjointSolves, outcome.stop.c_str(), progress.Eta(n + 1).c_str()));
    }
    if (n == 0) {
      PetscCall(CheckUnusedOptions(comm));
      PetscCall(MakeOutputDirectory(comm, eo.dir));
    }
    // B η^{n+1} from B_w w^{n+1}, then advance the state
    {
      VecHandle inc;
      PetscCall(VecDuplicate(base, inc.out()));
      PetscCall(MatMult(obs.Bw(), st.w, inc));
      if (it != instantOfStep.end()) { // the model's displacement at the instant, for fit.h5
        const PetscScalar *b, *di;
        PetscInt           nb;
        PetscCall(VecGetLocalSize(base, &nb));
        PetscCall(VecGetArrayRead(base, &b));
        PetscCall(VecGetArrayRead(inc, &di));
        for (PetscInt i = 0; i < nb; ++i) fit.push_back(PetscRealPart(b[i] + prob.coef * di[i]));
        PetscCall(VecRestoreArrayRead(inc, &di));
        PetscCall(VecRestoreArrayRead(base, &b));
        fitTimes.push_back(meas.times[it->second.k]);
      }
      PetscCall(bEta.Advance(inc, n));
    }
    PetscCall(st.Commit(disc, sys, ale, ph, n));
  }
  PetscCall(TaoDestroy(&tao));
  history = hist.theta;
  PetscFunctionReturn(0);
}

} // namespace

namespace {

// One estimation from the options database: fit, then fit.h5, estimate.json and estimate.h5.
PetscErrorCode RunEstimateCase(MPI_Comm comm, EstimateOutcome &out)
{
  FsiCase          fc;
  EstimateOptions &eo = out.eo;
  PetscMPIInt     rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(fc.Create(comm));
  PetscCall(ReadEstimateOptions(comm, eo));
  const Physics  &ph   = fc.ph;
  Discretization &disc = fc.disc;
  Measurements    meas; // validated before the costlier set-up below
  PetscCall(ReadMeasurements(comm, eo.data, disc.dim, ph.T, &meas));
  ObservationOperator obs;
  PetscCall(obs.Setup(disc, meas));
  FsiStepper fs;
  PetscCall(fs.Setup(fc));
  const Parameterization &par    = fs.par;
  const PetscInt          nTheta = (PetscInt)par.size();
  PetscCheck(fs.effects.empty(), comm, PETSC_ERR_USER_INPUT, "ifsi estimate fits the wall stiffness: -effects are for ifsi forward (making data) and ifsi diagnose (finding and fitting them)");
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
  std::vector<EstimateRecord>         results;
  std::vector<double>                 fit, fitTimes; // B η at the measurement instants (rank 0)
  std::vector<std::vector<PetscReal>> history;
  // per-instant mode: the one-step adjoint when every instant is one step after the previous
  // one (from t = 0), else every step since the previous instant belongs to the instant's problem
  bool     oneStepInstants = true;
  PetscInt nPrev           = 0;
  for (const auto &kv : instantOfStep) oneStepInstants = oneStepInstants && kv.first == nPrev + 1, nPrev = kv.first;
  out.kind = par.kind, out.names = par.names;
  out.dt = ph.dt, out.dim = disc.dim, out.haveSigma = meas.hasSigma, out.timeScheme = ph.time_scheme;
  {
    PetscBool set;
    PetscCall(PetscOptionsGetInt(NULL, NULL, "-dm_refine", &out.refine, &set));
    if (!set) out.refine = 0;
  }
  const std::string partial = eo.dir + "/estimate.partial.json";
  PetscErrorCode    ierr;
  if (eo.mode == "window" || !oneStepInstants) {
    VecHandle obsTemplate;
    PetscCall(obs.CreateObservationVec(obsTemplate.out()));
    if (eo.mode == "window") ierr = RunWindowMode(fc, fs, obs.Bw(), obsTemplate, meas, instantOfStep, eo, results, fit, fitTimes, history);
    else ierr = RunPerInstantStepped(fc, fs, obs.Bw(), obsTemplate, meas, instantOfStep, eo, results, fit, fitTimes, history);
  } else ierr = RunPerInstantMode(fc, fs, obs, meas, instantOfStep, eo, results, fit, fitTimes, history);
  if (ierr && !results.empty()) { // what was fitted before the failure stays on disk
    out.results = results, out.history = history;
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
    const PetscErrorCode werr = WriteSummary(comm, partial, out);
    PetscCall(PetscPopErrorHandler());
    if (!werr) PetscCall(PetscPrintf(comm, "ifsi estimate: the %d estimate(s) made before the failure are in %s\n", (int)results.size(), partial.c_str()));
  }
  PetscCall(ierr);
  if (eo.gradientCheck > 0) {
    PetscCall(PetscPrintf(comm, "ifsi estimate: gradient check done (-gradient_check is a diagnostic: no estimate is made)\n"));
    PetscFunctionReturn(0);
  }
  double mean = 0;
  for (const auto &r : results) mean += r.theta[0] / results.size();
  // the fitted displacement at the data points, in the observation format (normals from the data)
  {
    int failed = 0;
    if (!rank) {
      PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL)); // reported once, below
      failed = WriteObservationFile(eo.dir + "/fit.h5", disc.dim, meas.points, meas.normals, fitTimes, fit, {{"E_mean", mean}}) != 0;
      PetscCall(PetscPopErrorHandler());
    }
    PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
    PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot write %s/fit.h5", eo.dir.c_str());
  }
  {
    int failed = 0;
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
    out.results = results, out.history = history;
    failed = WriteSummary(comm, eo.dir + "/estimate.json", out) != 0;
    if (!rank && !failed) unlink(partial.c_str()); // a failed earlier run's partial results
    if (!rank && !failed) failed = 2 * (WriteEstimateTable(eo.dir + "/estimate.h5", par, disc.dim, results) != 0);
    PetscCall(PetscPopErrorHandler());
    PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
    PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot write %s/%s", eo.dir.c_str(), failed == 2 ? "estimate.h5" : "estimate.json");
  }
  PetscCall(PetscPrintf(comm, "ifsi estimate: mean %s over %d estimates = %.8e; wrote %s/estimate.json, estimate.h5\n", par.names[0].c_str(), (int)results.size(), mean, eo.dir.c_str()));
  PetscFunctionReturn(0);
}


// Temporary values in the (global) options database, put back by Restore.


std::string Format(const char *fmt, double v)
{
  char b[64];
  std::snprintf(b, sizeof(b), fmt, v);
  return b;
}

// One -error_check refit: the same case with one option changed, from the estimate.
struct Refit {
  std::string            key, what;
  EstimateOutcome        r;
  std::vector<PetscReal> perRecord; // relative change of each record (instant or window); empty if the records differ
  Refit(std::string k, std::string w) : key(std::move(k)), what(std::move(w)) { }
};

PetscErrorCode RefitWith(MPI_Comm comm, const EstimateOutcome &o, const std::string &option, const std::string &value, Refit &f)
{
  const PetscReal   E   = o.ThetaMean()[0];
  const std::string dir = o.eo.dir + "/error_check_" + f.key;
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(comm, "ifsi estimate: error check, refit with %s from E = %.6e into %s\n", f.what.c_str(), (double)E, dir.c_str()));
  OptionOverrides ov;
  PetscCall(ov.Set(option, value));
  PetscCall(ov.Set("-output_dir", dir));
  PetscCall(ov.Set("-E0", Format("%.17g", PetscMin(o.eo.Emax, PetscMax(o.eo.Emin, E)))));
  PetscCall(ov.Set("-error_check", "0"));
  PetscCall(ov.Set("-taylor_test", "0"));
  const PetscErrorCode ierr = RunEstimateCase(comm, f.r);
  PetscCall(ov.Restore());
  PetscCall(ierr);
  // per record: a per-instant E carries far more time error than the mean (verification §11)
  bool same = f.r.results.size() == o.results.size() && o.results.size() > 1;
  for (size_t k = 0; same && k < o.results.size(); ++k) same = PetscAbsReal(f.r.results[k].t - o.results[k].t) <= 1e-9 * PetscMax(1.0, PetscAbsReal(o.results[k].t));
  for (size_t k = 0; same && k < o.results.size(); ++k) f.perRecord.push_back((f.r.results[k].theta[0] - o.results[k].theta[0]) / o.results[k].theta[0]);
  PetscFunctionReturn(0);
}

// the JSON block of a refit and its part of the summary line
nlohmann::ordered_json RefitJson(const EstimateOutcome &o, const Refit &f, std::string &line)
{
  const PetscReal        E = o.ThetaMean()[0], Ef = f.r.ThetaMean()[0];
  nlohmann::ordered_json j = {{"refit", f.what}, {"dt", f.r.dt}, {"dm_refine", f.r.refine}, {"E_mean", Number(Ef)}, {"theta_mean", NumberList(f.r.ThetaMean())}, {"change", Number(Ef - E)}, {"relative_change", Number((Ef - E) / E)}, {"output_dir", o.eo.dir + "/error_check_" + f.key}};
  line += "  " + f.what + ": " + Format("%+.3f %%", 100 * (Ef - E) / E);
  if (!f.perRecord.empty()) {
    size_t w = 0;
    for (size_t k = 0; k < f.perRecord.size(); ++k)
      if (PetscAbsReal(f.perRecord[k]) > PetscAbsReal(f.perRecord[w])) w = k;
    j["relative_change_per_record"] = NumberList(f.perRecord);
    j["worst_record"]               = {{"t", o.results[w].t}, {"relative_change", Number(f.perRecord[w])}};
    line += std::string(" (per ") + (o.eo.mode == "window" ? "window" : "instant") + ": worst " + Format("%+.2f %%", 100 * f.perRecord[w]) + " at t = " + Format("%g", o.results[w].t) + ")";
  }
  return j;
}

// The h part of the error bar. With the coarser level of the mesh hierarchy (the base mesh
// refined at least once) the three fits 2h, h, h/2 give an observed order and a Richardson
// estimate of E's spatial error (include/ifsi/richardson.hpp); without it, or where the changes
// do not shrink monotonically, the order is not established and the larger change is the bar.
nlohmann::ordered_json SpatialOrder(const EstimateOutcome &o, const Refit &fine, const Refit *coarse, PetscReal &bar, std::string &line)
{
  const PetscReal        E = o.ThetaMean()[0], Ef = fine.r.ThetaMean()[0];
  nlohmann::ordered_json j;
  if (!coarse) {
    bar = PetscAbsReal(Ef - E);
    j   = {{"established", false}, {"why", "no coarser mesh: the base mesh is not a refinement (give it as -dm_refine >= 1 of a coarser one for an order)"}};
    line += "  h order: not established (no coarser level)";
    return j;
  }
  const PetscReal     Ec = coarse->r.ThetaMean()[0];
  const ObservedOrder p  = ObserveOrder(Ec, E, Ef);
  bar                    = p.established ? PetscAbsReal(p.error) : PetscMax(PetscAbsReal(Ef - E), PetscAbsReal(E - Ec));
  j                      = {{"established", p.established}, {"order", Number(p.order)}, {"richardson_limit", Number(p.limit)}, {"error_estimate", Number(p.error)}, {"relative_error_estimate", Number(p.error / E)}};
  if (!p.established) j["why"] = p.why;
  line += p.established ? "  h order " + Format("%.2f", p.order) + ", Richardson error of E " + Format("%+.3f %%", 100 * p.error / E) : "  h order: not established (" + p.why + ")";
  if (!fine.perRecord.empty() && coarse->perRecord.size() == fine.perRecord.size()) {
    std::vector<PetscReal> orders, errors;
    for (size_t k = 0; k < fine.perRecord.size(); ++k) { // relative to each record's E: q = 1 + change
      const ObservedOrder pk = ObserveOrder(1 + coarse->perRecord[k], 1.0, 1 + fine.perRecord[k]);
      orders.push_back(pk.order), errors.push_back(pk.error);
    }
    j["order_per_record"] = NumberList(orders), j["relative_error_estimate_per_record"] = NumberList(errors);
  }
  return j;
}

// -error_check: the discretisation error bar of the estimate. Refit from the estimate with Δt/2
// and on the mesh refined once (and, when the mesh is itself a refinement, on the coarser level):
// the changes of E are what the fit's own discretisation moves it by; the Δt part is taken at the
// change (the scheme's order is known: verification §11), the h part at its Richardson estimate
// when an order is observed. Reported beside the noise std (Laplace) and χ² per datum.
PetscErrorCode DiscretisationCheck(MPI_Comm comm, EstimateOutcome &o)
{
  const PetscReal E     = o.ThetaMean()[0];
  PetscReal       noise = 0, worst = 0;
  PetscInt        nNoise = 0;
  std::string     line;
  PetscFunctionBeginUser;
  for (const auto &r : o.results)
    if (std::isfinite(r.std[0])) noise += r.std[0], ++nNoise;
  noise = nNoise ? noise / nNoise : INFINITY;
  nlohmann::ordered_json check;
  Refit                  dtHalf("dt_half", "dt/2");
  PetscCall(RefitWith(comm, o, "-dt", Format("%.17g", o.dt / 2), dtHalf));
  check["dt_half"] = RefitJson(o, dtHalf, line);
  worst            = PetscAbsReal(dtHalf.r.ThetaMean()[0] - E);
  if (o.eo.errorCheckH) {
    Refit hHalf("h_half", "h/2 (-dm_refine " + std::to_string(o.refine + 1) + ")"), hDouble("h_double", "2h (-dm_refine " + std::to_string(o.refine - 1) + ")");
    PetscCall(RefitWith(comm, o, "-dm_refine", std::to_string(o.refine + 1), hHalf));
    check["h_half"] = RefitJson(o, hHalf, line);
    if (o.refine >= 1) {
      PetscCall(RefitWith(comm, o, "-dm_refine", std::to_string(o.refine - 1), hDouble));
      check["h_double"] = RefitJson(o, hDouble, line);
    }
    PetscReal hBar = 0;
    check["h_order"] = SpatialOrder(o, hHalf, o.refine >= 1 ? &hDouble : nullptr, hBar, line);
    worst            = PetscMax(worst, hBar);
  }
  const bool discLimited = worst > noise;
  check["noise_std"]            = Number(noise);
  check["discretisation_error"] = Number(worst);
  check["limited_by"]           = discLimited ? "discretisation" : "noise";
  o.errorCheck                  = check;
  const nlohmann::ordered_json chi2 = SummaryJson(o)["chi2_per_datum"];
  PetscCall(PetscPrintf(comm, "ifsi estimate: E = %.6e; noise std (Laplace) %.3f %%; discretisation (change on refitting)%s; chi2 per datum %s: %s limits this estimate\n", (double)E, (double)(100 * noise / E), line.c_str(),
                        chi2.is_null() ? "n/a (no sigma in the data)" : Format("%.3g", chi2.get<double>()).c_str(), discLimited ? "discretisation, not noise," : "noise"));
  PetscCall(WriteSummary(comm, o.eo.dir + "/estimate.json", o));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode RunEstimate(MPI_Comm comm)
{
  EstimateOutcome o;
  PetscFunctionBeginUser;
  PetscCall(RunEstimateCase(comm, o));
  if (o.eo.errorCheck && o.eo.gradientCheck == 0) PetscCall(DiscretisationCheck(comm, o));
  PetscFunctionReturn(0);
}

} // namespace ifsi
