// The options of `ifsi estimate` (every one listed by -help with its default).
#include "estimate_internal.hpp"

#include <petscsys.h>

#include <cmath>
#include <cstdio>

namespace ifsi {

namespace {

// -estimate_method (inside ReadEstimateOptions' PetscOptionsBegin): the paper's named methods as TAO configurations (explicit -inv_tao_* options
// still win); may set the variable (var)
PetscErrorCode ReadMethod(PetscOptionItems *PetscOptionsObject, MPI_Comm comm, EstimateOptions &eo, char *var, size_t len)
{
  PetscFunctionBeginUser;
  char      method[32] = "gn";
  PetscBool set;
  PetscCall(PetscOptionsString("-estimate_method", "per-instant optimiser: gn (default: Gauss-Newton of the least-squares layer; where every step is an instant the default stays blmvm), blmvm (TAO), sd (steepest descent, Algorithm 1) or bfgs-log (BFGS on log E, Remark 3)", "", method, method, sizeof(method), &set));
  const std::string m = method;
  PetscCheck(m == "gn" || m == "blmvm" || m == "sd" || m == "bfgs-log", comm, PETSC_ERR_USER_INPUT, "unknown -estimate_method %s (gn, blmvm, sd, bfgs-log)", method);
  eo.methodSet = set;
  auto def = [](const char *name, const char *value) {
    PetscBool has;
    PetscFunctionBeginUser;
    PetscCall(PetscOptionsHasName(NULL, NULL, name, &has));
    if (!has) PetscCall(PetscOptionsSetValue(NULL, name, value));
    PetscFunctionReturn(0);
  };
  PetscCheck(m == "blmvm" || m == "gn" || eo.mode == "per-instant", comm, PETSC_ERR_USER_INPUT, "-estimate_method %s is a per-instant optimiser (window mode uses the bounded least-squares fit)", method);
  if (m == "sd") {
    PetscCall(def("-inv_tao_type", "bncg"));
    PetscCall(def("-inv_tao_bncg_type", "gd"));
    PetscCall(def("-inv_tao_max_it", "1000")); // gradient descent needs many iterations
    PetscCall(PetscStrncpy(var, "scaled", len)); // Algorithm 1 descends in E
  } else if (m == "bfgs-log") {
    PetscCall(def("-inv_tao_type", "lmvm"));
    PetscCall(PetscStrncpy(var, "log", len));
  }
  eo.method = m;
  PetscFunctionReturn(0);
}

// consistency of the values read (one clear error each)
PetscErrorCode CheckEstimateOptions(MPI_Comm comm, EstimateOptions &eo)
{
  PetscFunctionBeginUser;
  if (eo.Eref <= 0) eo.Eref = eo.E0;
  PetscCheck(std::isfinite(eo.Eref) && eo.Eref > 0, comm, PETSC_ERR_USER_INPUT, "-E_ref must be positive");
  if (eo.Ereg <= 0) eo.Ereg = eo.E0;
  PetscCheck(std::isfinite(eo.xi) && eo.xi >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_tikhonov must be >= 0");
  PetscCheck(std::isfinite(eo.xiLog) && eo.xiLog >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_log must be >= 0");
  PetscCheck(std::isfinite(eo.xiW) && eo.xiW >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_log_w1inf must be >= 0");
  PetscCheck(eo.pLog == 0 || (std::isfinite(eo.pLog) && eo.pLog >= 2), comm, PETSC_ERR_USER_INPUT, "-reg_log_p must be 0 (the max) or >= 2 (got %g)", (double)eo.pLog);
  PetscCheck(std::isfinite(eo.morozovTau) && eo.morozovTau >= 0, comm, PETSC_ERR_USER_INPUT, "-reg_morozov must be >= 0");
  if (eo.morozovTau > 0 && eo.xi == 0 && eo.xiLog == 0 && eo.xiW == 0) eo.xi = 1; // Morozov scales Tikhonov unless a weight is given
  PetscCheck(std::isfinite(eo.Ereg) && eo.Ereg > 0, comm, PETSC_ERR_USER_INPUT, "-reg_E_ref must be positive");
  PetscCheck(std::isfinite(eo.gatolRel) && eo.gatolRel >= 0, comm, PETSC_ERR_USER_INPUT, "-estimate_gatol must be >= 0");
  PetscCheck(std::isfinite(eo.xtol) && eo.xtol >= 0 && std::isfinite(eo.ftol) && eo.ftol >= 0, comm, PETSC_ERR_USER_INPUT, "-estimate_xtol and -estimate_ftol must be >= 0");
  PetscCheck(std::isfinite(eo.stopStd) && eo.stopStd >= 0, comm, PETSC_ERR_USER_INPUT, "-estimate_stop_std must be >= 0");
  PetscCheck(!(eo.linearisedStep && eo.linearisedStepSet) || eo.mode == "window" || eo.method == "gn", comm, PETSC_ERR_USER_INPUT, "-estimate_linearised_step is for the per-instant Gauss-Newton fit (-estimate_method gn) and window mode's continuation stages");
  if (eo.mode != "window" && eo.method != "gn") eo.linearisedStep = PETSC_FALSE; // (TAO's per-instant fits evaluate every step)
  PetscCheck(std::isfinite(eo.Emin) && std::isfinite(eo.Emax) && eo.Emin > 0 && eo.Emin < eo.Emax, comm, PETSC_ERR_USER_INPUT, "bounds must satisfy 0 < -E_min < -E_max (got %g, %g)", (double)eo.Emin, (double)eo.Emax);
  PetscCheck(eo.E0 >= eo.Emin && eo.E0 <= eo.Emax, comm, PETSC_ERR_USER_INPUT, "-E0 %g lies outside [-E_min, -E_max] = [%g, %g]", (double)eo.E0, (double)eo.Emin, (double)eo.Emax);
  if (eo.mode == "per-instant")
    for (const char *w : {"-window_instants", "-window_max_it", "-window_xtol", "-window_continuation", "-window_continuation_stages"}) {
      PetscBool has;
      PetscCall(PetscOptionsHasName(NULL, NULL, w, &has));
      PetscCheck(!has, comm, PETSC_ERR_USER_INPUT, "%s applies to -estimate_mode window only", w);
    }
  PetscCheck(eo.windowInstants >= 0 && eo.gnMaxIt >= 1 && eo.gnXtol > 0, comm, PETSC_ERR_USER_INPUT, "-window_instants must be >= 0, -window_max_it >= 1 and -window_xtol > 0");
  PetscCheck(std::isfinite(eo.stateE) && eo.stateE >= 0, comm, PETSC_ERR_USER_INPUT, "-per_instant_state_E must be >= 0");
  if (eo.mode == "window")
    for (const char *w : {"-per_instant_state", "-per_instant_state_E", "-per_instant_horizon", "-per_instant_penalty"}) {
      PetscBool has;
      PetscCall(PetscOptionsHasName(NULL, NULL, w, &has));
      PetscCheck(!has, comm, PETSC_ERR_USER_INPUT, "%s applies to -estimate_mode per-instant only", w);
    }
  PetscCheck(std::isfinite(eo.penalty) && eo.penalty >= 0, comm, PETSC_ERR_USER_INPUT, "-per_instant_penalty must be >= 0");
  PetscCheck(eo.penalty == 0 || (eo.xi == 0 && eo.xiLog == 0 && eo.xiW == 0 && eo.morozovTau == 0), comm, PETSC_ERR_USER_INPUT, "-per_instant_penalty is a Tikhonov term about the previous estimate: not with -reg_*");
  // the features of the one-step path (the paper's Problem 2 with one step per instant) take the
  // instant alone unless a horizon is asked for (then they refuse it, below)
  if (!eo.horizonSet && (eo.morozovTau > 0 || eo.gradientCheck > 0 || eo.penalty > 0 || eo.instantState != "carried" || eo.stateE > 0)) eo.horizon = 1;
  PetscCheck(eo.horizon == 1 || (eo.morozovTau == 0 && eo.gradientCheck == 0), comm, PETSC_ERR_USER_INPUT, "-reg_morozov and -gradient_check fit one instant alone: -per_instant_horizon 1");
  PetscCheck(eo.horizon == 1 || eo.penalty == 0, comm, PETSC_ERR_USER_INPUT, "-per_instant_penalty is a candidate for the instant alone: -per_instant_horizon 1");
  PetscCheck(eo.horizon >= 1, comm, PETSC_ERR_USER_INPUT, "-per_instant_horizon must be >= 1");
  PetscCheck(eo.horizon == 1 || (eo.instantState == "carried" && eo.stateE == 0), comm, PETSC_ERR_USER_INPUT, "-per_instant_horizon > 1 restarts from the carried state: not with a reference trajectory (-per_instant_state window, -per_instant_state_E)");
  PetscCheck(eo.stateE == 0 || eo.instantState == "carried", comm, PETSC_ERR_USER_INPUT, "-per_instant_state_E gives the reference trajectory itself: not with -per_instant_state window");
  PetscCheck(eo.checkpointEvery >= 0, comm, PETSC_ERR_USER_INPUT, "-checkpoint_every must be >= 0");
  PetscCheck(!eo.restart || eo.gradientCheck == 0, comm, PETSC_ERR_USER_INPUT, "-restart resumes an estimation: -gradient_check makes none");
  PetscCheck(eo.variable == "scaled" || eo.variable == "log", comm, PETSC_ERR_USER_INPUT, "-estimate_variable must be scaled or log (got %s)", eo.variable.c_str());
  PetscFunctionReturn(0);
}

} // namespace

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
  PetscCall(PetscOptionsBool("-window_continuation", "window mode: fit the first instant(s) of a window before all of it (robust far from the optimum; -window_continuation_stages)", "", eo.continuation, &eo.continuation, NULL));
  {
    char st[32];
    PetscCall(PetscStrncpy(st, eo.stages.c_str(), sizeof(st)));
    PetscCall(PetscOptionsString("-window_continuation_stages", "window mode's continuation: first (the first instant, then all) or doubling (the first 1, 2, 4, ... instants, then all)", "", st, st, sizeof(st), NULL));
    eo.stages = st;
    PetscCheck(eo.stages == "doubling" || eo.stages == "first", comm, PETSC_ERR_USER_INPUT, "unknown -window_continuation_stages %s (doubling, first)", st);
  }
  PetscCall(PetscOptionsReal("-window_xtol", "window mode: stop when the relative Gauss-Newton step is below this", "", eo.gnXtol, &eo.gnXtol, NULL));
  PetscCall(PetscOptionsReal("-E0", "initial guess of E at the first instant", "", eo.E0, &eo.E0, NULL));
  PetscCall(PetscOptionsBool("-estimate_cold_start", "fit every instant (window) from -E0 instead of the previous estimate (the paper's Table 6.1 counts); the state still advances with the estimates", "", eo.coldStart, &eo.coldStart, NULL));
  {
    // a case file's -E_values are its forward run's parameter values (the data's truth): estimate
    // starts from -E0 and does not read them, but they are not a mistake in the case file
    PetscBool has;
    PetscCall(PetscOptionsHasName(NULL, NULL, "-E_values", &has));
  }
  {
    char state[32];
    PetscCall(PetscStrncpy(state, eo.instantState.c_str(), sizeof(state)));
    PetscCall(PetscOptionsString("-per_instant_state", "per-instant mode: the state each instant's fit starts from: carried (the previous estimates' state, paper Problem 2) or window (the trajectory of a window fit over all instants, made first)", "", state, state, sizeof(state), NULL));
    eo.instantState = state;
    PetscCheck(eo.instantState == "carried" || eo.instantState == "window", comm, PETSC_ERR_USER_INPUT, "unknown -per_instant_state %s (carried, window)", state);
  }
  PetscCall(PetscOptionsReal("-per_instant_state_E", "per-instant mode, a study: each instant's fit starts from the trajectory of this fixed E (e.g. the true one; 0: off)", "", eo.stateE, &eo.stateE, NULL));
  PetscCall(PetscOptionsInt("-per_instant_horizon", "per-instant mode: each instant's E is fitted to the last m instants, from the state m instants back (a moving horizon, 3 by default; 1: the instant alone, the paper's Problem 2)", "", eo.horizon, &eo.horizon, &eo.horizonSet));
  PetscCall(PetscOptionsReal("-per_instant_penalty", "per-instant mode: c > 0 adds c/2 ((E_k - E_{k-1})/s_{k-1})^2 to each instant's misfit (s: the previous estimate's Laplace std; one parameter, no other regularisation)", "", eo.penalty, &eo.penalty, NULL));
  PetscCall(PetscOptionsBool("-per_instant_inherited_std", "per-instant mode, one parameter, instants several steps apart: the std with the uncertainty inherited from the start state (carries a tangent: one more back-substitution and two residuals per step; 0: the Laplace std only, as the -error_check refits, whose E alone enters the bar)", "", eo.inheritedStd, &eo.inheritedStd, NULL));
  PetscCall(PetscOptionsReal("-per_instant_chi2_warn", "per-instant mode: warn when the chi^2 per instant of the sequence's spread against its stds exceeds this (<= 0: no warning)", "", eo.sequenceChi2Warn, &eo.sequenceChi2Warn, NULL));
  PetscCall(PetscOptionsReal("-E_min", "lower bound of E", "", eo.Emin, &eo.Emin, NULL));
  PetscCall(PetscOptionsReal("-E_max", "upper bound of E", "", eo.Emax, &eo.Emax, NULL));
  PetscCall(PetscOptionsReal("-E_ref", "scale of E seen by the optimiser (default E0)", "", eo.Eref, &eo.Eref, NULL));
  PetscCall(ReadMethod(PetscOptionsObject, comm, eo, var, sizeof(var)));
  PetscCall(PetscOptionsString("-estimate_variable", "log (log(E/E_ref), paper Remark 3) or scaled (E/E_ref)", "", var, var, sizeof(var), NULL));
  PetscCall(PetscOptionsReal("-estimate_gatol", "stop when |dJ/dx| <= this times the data norm 1/2|d|_W^2", "", eo.gatolRel, &eo.gatolRel, NULL));
  PetscCall(PetscOptionsReal("-estimate_xtol", "per-instant: also stop when the step in log E is below this", "", eo.xtol, &eo.xtol, NULL));
  PetscCall(PetscOptionsReal("-estimate_ftol", "per-instant: also stop when the relative decrease of J is below this", "", eo.ftol, &eo.ftol, NULL));
  PetscCall(PetscOptionsBool("-estimate_linearised_step", "per-instant Gauss-Newton, and window mode's continuation stages before the last: a step whose estimated second-order error is below the stop rule is not evaluated; per instant the state, the fit and the misfit move along their sensitivities (0: every step evaluated)", "", eo.linearisedStep, &eo.linearisedStep, &eo.linearisedStepSet));
  PetscCall(PetscOptionsReal("-estimate_stop_std", "every mode: stop when the Gauss-Newton step is below this fraction of the Laplace std in every parameter (0: off)", "", eo.stopStd, &eo.stopStd, NULL));
  {
    std::vector<PetscReal> w(1 << 16);
    PetscInt               nw = (PetscInt)w.size();
    PetscBool              has;
    PetscCall(PetscOptionsRealArray("-E0_per_instant", "start each instant's (window's) fit from its own value (K x parameters, instant-major; -error_check's refits: the fit's estimates)", "", w.data(), &nw, &has));
    if (has) eo.warmTheta.assign(w.begin(), w.begin() + nw);
  }
  PetscCall(PetscOptionsReal("-reg_tikhonov", "Tikhonov weight xi: J + xi/2 sum((E_i - E_reg)/E_reg)^2", "", eo.xi, &eo.xi, NULL));
  PetscCall(PetscOptionsReal("-reg_log", "log-norm weight xi_L (paper Prop. 6): J + xi_L/2 max_i log^2(E_i/E_reg)", "", eo.xiLog, &eo.xiLog, NULL));
  PetscCall(PetscOptionsReal("-reg_log_p", "p >= 2: -reg_log's max_i |log(E_i/E_reg)| replaced by the p-norm (sum_i |log(E_i/E_reg)|^p)^(1/p), smooth where the max switches (0: the max)", "", eo.pLog, &eo.pLog, NULL));
  PetscCall(PetscOptionsReal("-reg_log_w1inf", "log-W^{1,inf} weight xi_W (paper Prop. 5; -E_param hat): J + xi_W/2 (max u_i + max |u_{i+1} - u_i|/dx), u = log^2(E/E_reg) at the nodes", "", eo.xiW, &eo.xiW, NULL));
  PetscCall(PetscOptionsReal("-reg_E_ref", "reference modulus E_reg of the regularisation (default E0)", "", eo.Ereg, &eo.Ereg, NULL));
  PetscCall(PetscOptionsReal("-reg_morozov", "tau > 0: scale the regularisation weights at each instant so that 2J = tau n_obs (Morozov's discrepancy principle; data with sigma)", "", eo.morozovTau, &eo.morozovTau, NULL));
  PetscCall(PetscOptionsInt("-gradient_check", "diagnostic: compare K components of the adjoint gradient with central differences at the first instant, time both, and stop", "", eo.gradientCheck, &eo.gradientCheck, NULL));
  PetscCall(PetscOptionsBool("-error_check", "refit with dt/2 (and h/2, see -error_check_h) from the estimate and report the change of E beside the noise std: the discretisation error bar", "", eo.errorCheck, &eo.errorCheck, NULL));
  PetscCall(PetscOptionsBool("-error_check_iterate", "with -error_check: the per-instant Gauss-Newton refits evaluate every step (default: a step below the stop rule's second-order bound is linearised: -estimate_linearised_step)", "", eo.errorCheckIterate, &eo.errorCheckIterate, NULL));
  {
    char refit[32];
    std::snprintf(refit, sizeof(refit), "%s", eo.errorCheckRefit.c_str());
    PetscCall(PetscOptionsString("-error_check_refit", "with -error_check: linearised (one forward run of each refined model along the fit's estimates; E's change from its defect through the fit's sensitivities) or full (each refit a fit, from the estimate)", "", refit, refit, sizeof(refit), NULL));
    eo.errorCheckRefit = refit;
    PetscCheck(eo.errorCheckRefit == "linearised" || eo.errorCheckRefit == "full", comm, PETSC_ERR_USER_INPUT, "unknown -error_check_refit %s (linearised, full)", refit);
  }
  PetscCall(PetscOptionsBool("-error_check_h", "with -error_check: also refit on the mesh refined once (-dm_refine + 1; 4x the unknowns in 2D, 8x in 3D) and, when the mesh is itself refined (-dm_refine >= 1), on the coarser level: an observed order in h and a Richardson estimate", "", eo.errorCheckH, &eo.errorCheckH, NULL));
  PetscCall(PetscOptionsBool("-restart", "resume an interrupted estimation from <output_dir>/estimate.partial.json (its estimates are replayed, not refitted)", "", eo.restart, &eo.restart, NULL));
  PetscCall(PetscOptionsInt("-checkpoint_every", "write <output_dir>/estimate.partial.json every k estimates, for -restart (0: only on a failure)", "", eo.checkpointEvery, &eo.checkpointEvery, NULL));
  PetscCall(PetscOptionsReal("-window_checkpoint_interval", "window mode with -checkpoint_every > 0: inside an evaluation that runs long, its state and sensitivities to <output_dir>/evaluation-<j>.h5 every S seconds, for -restart (< 0: none)", "", eo.evaluationCheckpointInterval, &eo.evaluationCheckpointInterval, NULL));
  PetscCall(PetscOptionsBool("-taylor_test", "check the adjoint gradient at the first instant (Taylor remainders)", "", eo.taylor, &eo.taylor, NULL));
  PetscOptionsEnd();
  PetscCheck(set && data[0], comm, PETSC_ERR_USER_INPUT, "no measurements given: use -data FILE.h5");
  eo.data = data, eo.dir = dir, eo.variable = var;
  PetscCall(CheckEstimateOptions(comm, eo));
  PetscFunctionReturn(0);
}


} // namespace ifsi
