#pragma once
// Pieces shared by the two estimation modes of `ifsi estimate` (src/estimation/estimate.cpp: per-instant
// with TAO; src/estimation/window_estimate.cpp: one parameter set per window, Gauss–Newton with forward
// sensitivities). Not a public interface.
#include "ifsi/fsi_state.hpp"
#include "ifsi/lsq/bounded_fit.hpp"
#include "ifsi/lsq/observed.hpp"
#include "ifsi/lsq/regularization.hpp"
#include "ifsi/io/json.hpp"
#include "ifsi/measurement.hpp"
#include "ifsi/observation.hpp"
#include "ifsi/parameterization.hpp"

#include <petsctao.h>

#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ifsi {

// the least-squares layer's data side (include/ifsi/lsq/observed.hpp)
using lsq::BuildInstantMap;
using lsq::Instant;
using lsq::InstantData;
using lsq::InstantMap;
using lsq::ObservedDisplacement;
using lsq::VecFromArray;
using lsq::Regularization;

struct EstimateOptions {
  std::string data, dir = "ifsi-out";
  std::string mode = "per-instant"; // per-instant (paper Problem 2) | window
  PetscInt    windowInstants = 0;   // window mode: instants per window (0: all in one window)
  PetscInt    gnMaxIt = 20;         // window mode: Gauss–Newton iterations per window
  PetscReal   gnXtol  = 1e-9;       // window mode: stop when the step in x is below this
  PetscBool   continuation = PETSC_TRUE; // window mode: fit the window's first instant(s) before all of it (stages below)
  std::string stages = "first";        // -window_continuation_stages: first (1, all) | doubling (1, 2, 4, ..., all)
  PetscBool   coldStart = PETSC_FALSE;   // every instant (window) fitted from E0, not from the previous estimate
  // per-instant: the state each instant's fit starts from. carried: the one the previous
  // instants' estimates left (paper Problem 2: their errors feed forward); window: the
  // trajectory of a window fit over all instants (one E), made first; stateE > 0: the
  // trajectory of that fixed E (a study: the true E)
  std::string instantState = "carried";
  PetscReal   stateE       = 0;
  PetscReal   penalty      = 0; // per-instant: c > 0 adds c/2 ((E_k − E_{k−1})/s_{k−1})² (s: the previous estimate's Laplace std)
  PetscBool   inheritedStd = PETSC_TRUE; // -per_instant_inherited_std: carry the inherited tangent for the total std (one parameter; the -error_check refits need E only)
  PetscInt    horizon      = 3; // per-instant: instants per fit (a moving horizon from the state horizon instants back; 1: the paper's; 3 the default, docs/inverse.md "Per-instant mode under model error")
  PetscBool   horizonSet   = PETSC_FALSE; // given on the command line (else the one-step features fall back to 1)
  PetscReal   sequenceChi2Warn = 4; // warn when the sequence's χ² per instant exceeds this (spread > 2 stds)
  PetscReal   E0 = 1e5, Emin = 1e3, Emax = 1e9, Eref = -1;
  PetscBool              linearisedStep = PETSC_TRUE; // -estimate_linearised_step: per-instant GN, a step below the stop rule's second-order bound unevaluated (the state moved along its sensitivity); on by default there
  PetscBool              linearisedStepSet = PETSC_FALSE;
  std::vector<PetscReal> warmTheta; // -E0_per_instant: θ to start each instant's (window's) fit from, K·m values (-error_check's refits: the fit's own)
  std::string variable = "log"; // log: x = log(E/E_ref) (paper Remark 3); scaled: x = E/E_ref
  std::string method   = "gn"; // gn: Gauss–Newton (the least-squares layer) per instant; blmvm, sd, bfgs-log: TAO
  bool        methodSet = false; // -estimate_method given (else the one-step path keeps TAO's BLMVM)
  PetscBool   taylor = PETSC_FALSE;
  PetscInt    gradientCheck = 0; // components of the adjoint gradient checked against finite differences
  PetscReal   gatolRel = 1e-9; // stop when |dJ/dx| <= gatolRel * ½|d|²_W (J's natural scale)
  PetscReal   xtol     = 1e-10; // per-instant: stop when the step in log θ is below this ...
  PetscReal   ftol     = 1e-12; // ... or the relative decrease of J is (both scale-free, unlike gatol)
  PetscReal   stopStd  = 0.1;   // every mode: stop when the Gauss–Newton step is below this fraction of the Laplace std (0: off)
  PetscReal   xi = 0, xiLog = 0, xiW = 0, Ereg = -1; // Tikhonov, log-L∞, log-W^{1,∞} weights, reference E_reg
  PetscReal   pLog = 0;                          // log-L∞ term: 0 the max (Prop. 6), >= 2 its smooth p-norm
  std::vector<double> hatNodes;                      // for the W^{1,∞} term (set from the parameterisation)
  PetscReal   morozovTau = 0;               // > 0: per-instant weights scaled so that 2J = τ·n_obs (Morozov)
  PetscBool   errorCheck  = PETSC_FALSE;    // refit at Δt/2 (and h/2) and report the change of E
  PetscBool   errorCheckH = PETSC_TRUE;     // ... including h/2 (-dm_refine + 1)
  PetscBool   errorCheckIterate = PETSC_FALSE; // -error_check_iterate: per-instant refits iterate to the stop rule (default: one linearised Gauss–Newton step)
  std::string errorCheckRefit = "linearised"; // -error_check_refit: linearised (one forward run of the refined model along the fit, through the fit's sensitivities) | full (a refit)
  PetscBool   restart = PETSC_FALSE;        // resume from <dir>/estimate.partial.json (Resume)
  PetscInt    checkpointEvery = 10;         // write it every k estimates (0: only on a failure)
  PetscReal   evaluationCheckpointInterval = 600; // window mode, k > 0: an evaluation's checkpoint every S seconds (WindowProblem::SetEvaluationCheckpoints; < 0: none)
  Regularization Reg() const { return {xi, xiLog, Ereg, 1.0, xiW, hatNodes, pLog}; }

  PetscReal ToX(PetscReal e) const { return variable == "log" ? std::log(e / Eref) : e / Eref; }
  PetscReal Theta(PetscReal x) const { return variable == "log" ? Eref * std::exp(x) : Eref * x; }
  PetscReal dThetadx(PetscReal x) const { return variable == "log" ? Eref * std::exp(x) : Eref; }
};

// Parameter vectors of the optimiser live on rank 0: every rank gets θ (n entries); SetX fills
// the locally owned entries.
PetscErrorCode GatherParameters(Vec X, PetscInt n, std::vector<PetscReal> &x);
PetscErrorCode SetX(Vec X, const std::vector<PetscReal> &x);
// The per-instant stopping rule and the best iterate. TAO's gradient tolerance is scaled by each
// instant's data (gatol), which round-off can make unreachable where the data are tiny (the first
// instants); the rule below holds at every scale: converged when the step in log θ (max over the
// parameters) or the relative decrease of J falls below -estimate_xtol / -estimate_ftol. Offer()
// sees every evaluation, so that a solve stopped on a limit still yields its best iterate.
// The statistical rule (-estimate_stop_std f, every mode): converged when the Gauss–Newton step
// from the iterate, Δθ = −H⁻¹g (of J + R), is below f times the misfit's Laplace std in every
// parameter; Model() gives the evaluation's g, H (θ-space) for it.
struct InstantStop {
  const EstimateOptions *eo = nullptr; // the optimiser's variable (θ from x) and the tolerances
  bool                   haveSigma = true; // the Laplace std with W = 1/σ² (else scaled by the residual variance)
  std::vector<PetscReal> thetaPrev, bestTheta;
  PetscReal              fPrev = 0, bestF = INFINITY;
  PetscReal              bestGnorm = NAN; // TAO's gradient norm at the best point when it was an iterate (NaN: a line-search trial)
  std::string            why; // set when this rule (not TAO's own) stopped the solve
  std::vector<PetscReal> modelTheta, modelG, modelH, misfitH; // the last evaluation's (empty: no model)
  PetscReal              misfitJ = 0;
  PetscInt               nObs    = 0;
  void                   Reset() { thetaPrev.clear(), bestTheta.clear(), bestF = INFINITY, bestGnorm = NAN, why.clear(), modelTheta.clear(); } // before each TaoSolve
  void                   Offer(PetscReal f, const std::vector<PetscReal> &theta)
  {
    if (f < bestF) bestF = f, bestTheta = theta, bestGnorm = NAN;
  }
  void Model(const std::vector<PetscReal> &theta, const std::vector<PetscReal> &g, const std::vector<PetscReal> &H, const std::vector<PetscReal> &Hmisfit, PetscReal J, PetscInt n)
  {
    modelTheta = theta, modelG = g, modelH = H, misfitH = Hmisfit, misfitJ = J, nObs = n;
  }
};
// max_i |Δθ_i|/σ_i of the Gauss–Newton step Δθ = −H⁻¹g (g, H of J + R; σ from the misfit's Hmisfit,
// J, nObs); INFINITY where H is singular or a σ is zero or infinite (then the rule does not stop)
PetscReal StepOverStd(const std::vector<PetscReal> &g, const std::vector<PetscReal> &H, const std::vector<PetscReal> &Hmisfit, PetscReal J, PetscInt nObs, bool haveSigma);
// TAO's convergence test for an InstantStop (ctx): TAO's default test first, then the rule above
PetscErrorCode InstantConvergenceTest(Tao tao, void *ctx);
// After a TaoSolve: whether it converged, why it stopped (TAO's reason or the rule's), and θ to
// keep: the solution, or the best iterate offered when TAO stopped on a limit or a failure.
struct InstantOutcome {
  bool                   converged;
  std::string            stop;
  std::vector<PetscReal> theta;
  PetscReal              gnorm; // at theta: TAO's last, or the best iterate's (NaN when that was not an iterate)
};
PetscErrorCode InstantResult(Tao tao, const InstantStop &stop, const std::vector<PetscReal> &solution, InstantOutcome *out);

// The per-instant optimiser: TAO (prefix inv_, default BLMVM) on n parameters owned by rank 0,
// bounds E_min..E_max in the optimiser's variable, 50 iterations, the stopping rule of `stop`
// (its tolerances set from eo); the caller applies TaoSetFromOptions once.
PetscErrorCode CreateInstantTao(MPI_Comm comm, PetscInt n, const EstimateOptions &eo, PetscErrorCode (*fg)(Tao, Vec, PetscReal *, Vec, void *), void *ctx, InstantStop *stop, Tao *tao, Vec *x);
// BLMVM scales its first step for a zero-residual problem (2J/|g|², PETSc 3.18): under noise that
// step overshoots, often to a bound, and the line search spends state solves coming back. Its
// quasi-Newton model starts instead from diag(d) (d set by the caller before each solve: the
// Gauss–Newton Hessian's diagonal, GaussNewtonDiagonal). *lmvm: whether the TAO type has such a
// model (BLMVM, LMVM); if not, nothing is attached. After TaoSetFromOptions.
PetscErrorCode AttachDiagonalH0(Tao tao, Vec x, PetscBool *lmvm, Vec *d, Mat *H0);
// d_i = H_ii (dθ_i/dx_i)² of an m×m Gauss–Newton Hessian H in θ at x0; where it has no
// curvature, BLMVM's own scaling |g_x|²/(2J) (g given in θ, g_x = g dθ/dx)
std::vector<PetscReal> GaussNewtonDiagonal(const EstimateOptions &eo, const std::vector<PetscReal> &H, const std::vector<PetscReal> &g, PetscReal J, const std::vector<PetscReal> &x0);

// One estimate (an instant, or a window of instants) for the summary.
struct EstimateRecord {
  PetscReal              t, tFirst; // last and first measurement time it fits
  PetscReal              J, gnorm;
  std::vector<PetscReal> theta, std;
  PetscInt               its, stateSolves, adjointSolves, sensitivitySolves, nInstants;
  PetscReal              regScale = 1; // the Morozov factor on the regularisation weights (1 without)
  PetscInt               nObs     = 0; // observations fitted (for χ² = 2J/n_obs with σ from the data)
  bool                   converged = true; // false when the fit stopped on a limit or a failure (the best iterate is kept)
  std::string            stop;             // why the fit stopped
  // per-instant, first parameter: the std with the uncertainty inherited from the start state
  // (the earlier instants' estimates, or the reference trajectory's E), and the gain dE_k/dE_start
  // of the linearised fit (NaN: not computed, e.g. the one-step path)
  PetscReal              stdTotal = NAN, gain = NAN;
  // a linearised Gauss–Newton step (-estimate_linearised_step): the θ the state was evaluated at and
  // moved from along its sensitivity (a resumed run replays it so); empty: evaluated at θ
  std::vector<PetscReal> thetaEvaluated = {};
  // the accepted evaluation's sensitivities at the instants the record fitted (its horizon, oldest
  // first, or its window), per instant ∂(B η)/∂θ_i of each parameter (per instant: the first
  // only), the layout of fit (rank 0); for -error_check's linearised refits, in memory only
  std::vector<double>    sFit = {};
};

// A window's Gauss–Newton fit in progress (window mode): its continuation stage and last accepted
// iterate, kept in the partial summary (estimate.partial.json, "fit_in_progress") at every
// accepted step, so -restart resumes inside a fit of hours (a 3D window), not from its start
struct FitInProgress {
  PetscInt               window = 0;               // the window's index (the estimates before it are done)
  PetscInt               stage = 0, stageSize = 0; // the continuation stage and its instants
  std::vector<PetscReal> theta;                    // its last accepted iterate (or the stage's start)
  double                 lambda = 1e-3;            // the damping for its next step
  PetscInt               stageIts = 0, itsBefore = 0; // iterations made in this stage, and in the stages before
  PetscInt               stateSolves = 0, sensitivitySolves = 0; // the window's so far
};

// Restart of a long estimation (-restart, -checkpoint_every k): every k-th estimate the records
// so far go to <output_dir>/estimate.partial.json (atomically; as on a failure). A resumed run
// reads them back and replays their θ through the state — one state solve per step (with the
// window's sensitivities in the stepped and window paths), no fitting — to where the run
// stopped, then fits on. The replayed state is the interrupted run's up to the direct solver's
// round-off (a fresh factorisation), so the resumed estimates agree to that level.
struct Resume {
  size_t                          done = 0; // estimates restored: replayed, not refitted
  PetscInt                        every = 0;
  std::function<PetscErrorCode()> save; // writes the partial summary
  const FitInProgress            *inFit = nullptr; // -restart: the fit the interrupted run was in (window done), or none
  // the window fit in progress (null: none, its window recorded); with checkpoints on
  // (-checkpoint_every > 0) the partial summary is rewritten with it
  std::function<PetscErrorCode(const FitInProgress *)> progress;
  bool passStart = false; // a re-linearised pass: its start is checkpointed (its first evaluation may take hours)
  // after an estimate has been recorded (count: the records now)
  PetscErrorCode Recorded(size_t count) const { return every > 0 && count % (size_t)every == 0 && save ? save() : 0; }
};
// a restored record belongs to the instant (or window ending) at t: else the data or -dt differ
PetscErrorCode CheckReplayed(MPI_Comm comm, const EstimateRecord &r, PetscReal t);

// the least-squares layer's view of θ: x = log(θ/E_ref) or θ/E_ref within E_min..E_max for the
// stiffness, each effect linear within its own bounds and scale (src/estimation/window_estimate.cpp)
lsq::Variables OptimiserVariables(const EstimateOptions &eo, const FsiStepper &fs);
// -E0_per_instant: each value within its parameter's bounds (E's, or an effect's own)
PetscErrorCode CheckWarmTheta(MPI_Comm comm, const EstimateOptions &eo, const lsq::Variables &vars);
// whether a fit keeps each record's sensitivities (EstimateRecord::sFit): for -error_check's
// linearised refits only (one window, or a chain of up to 40 instants)
inline bool KeepsSensitivities(const EstimateOptions &eo, size_t records, size_t instants)
{
  return eo.errorCheck && eo.errorCheckRefit == "linearised" && ((eo.mode == "window" && records == 1) || instants <= 40);
}

// Window mode's windows: consecutive groups of K instants (K = 0: all in one), as the steps
// n + 1 of their instants
std::vector<std::vector<PetscInt>> GroupWindows(const InstantMap &instants, PetscInt K);

// Window mode: march the measurement instants in windows of eo.windowInstants; in each, fit
// one θ by projected Gauss–Newton. Fills the records (one per window), the model's B η at
// every instant (fit, fitTimes) and θ per iteration of the first window.
PetscErrorCode RunWindowMode(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, const Resume &rs, std::vector<EstimateRecord> &records,
                             std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history);

// Per-instant mode when some instant lies more than one step after the previous one (or the
// first instant after step 1): every step since the previous instant belongs to the instant's
// problem J_k(θ) and uses its θ, so the gradient runs through several steps — the forward
// sensitivities of the window problem holding that one instant — and TAO fits it as in the
// one-step case. Same outputs as RunWindowMode, one record per instant.
PetscErrorCode RunPerInstantStepped(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, const Resume &rs,
                                    std::vector<EstimateRecord> &records, std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history);

// The options of `ifsi estimate` from the database, checked (src/estimation/estimate_options.cpp).
PetscErrorCode ReadEstimateOptions(MPI_Comm comm, EstimateOptions &eo);

// Per-instant mode with one step per instant (src/estimation/per_instant.cpp): TAO at each
// instant on its own step (one-step adjoint), warm start; same outputs as RunWindowMode.
PetscErrorCode RunPerInstantMode(FsiCase &fc, FsiStepper &fs, ObservationOperator &obs, const Measurements &meas, const InstantMap &instantOfStep, const EstimateOptions &eo, const Resume &rs,
                                 std::vector<EstimateRecord> &results, std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history);

// Morozov's discrepancy principle (src/estimation/morozov.cpp): the largest weight s of the
// regularisation whose fit still explains the data to the noise level, 2J(s) <= target (2J grows
// with s); fit(s, &twoJ) fits with weight s. Brackets by factors of 10 from 1e-10, then bisects
// in log s (8 steps); 0 when even the unregularised fit exceeds the level. Ends with a fit at the
// returned weight.
PetscErrorCode MorozovWeight(PetscReal target, const std::function<PetscErrorCode(PetscReal, PetscReal *)> &fit, PetscReal *scale);

// What one estimation run produced: enough to write (and rewrite) its summary.
struct EstimateOutcome {
  EstimateOptions                     eo;
  std::string                         kind, timeScheme = "be";
  std::vector<std::string>            names;        // the stiffness's parameters, then the effects'
  size_t                              nStiffness = 0; // of them the stiffness's (bounded by E_min, E_max)
  std::vector<EstimateRecord>         results;
  std::vector<std::vector<PetscReal>> history;
  std::vector<double>                 fit, fitTimes; // B η at the measurement instants (rank 0)
  PetscReal                           dt = 0;
  PetscInt                            refine = 0;
  PetscInt                            skipped = 0; // data instants not fitted (several in one step): then a refit's instants may differ
  bool                                steadyStart = false; // -initial_state steady (the first window's start depends on θ)
  PetscInt                            dim = 0;
  bool                                haveSigma = false;
  io::Json                            errorCheck; // null until -error_check adds it
  std::vector<double>                 shift;      // surface data: the tangential motion the fit was re-linearised with (-obs_relinearise)
  std::vector<PetscReal>              lower, upper; // each parameter's bounds (OptimiserVariables)
  // -obs_relinearise: the pass the records belong to (0: the first fit) and the fit it
  // re-linearised about; the window fit in progress (partial summaries only)
  PetscInt                            pass = 0;
  std::vector<PetscReal>              passTheta;
  std::optional<FitInProgress>        inFit;
  std::vector<PetscReal>              ThetaMean() const
  {
    std::vector<PetscReal> mean(names.size(), 0.0);
    for (const auto &r : results)
      for (size_t i = 0; i < mean.size(); ++i) mean[i] += r.theta[i] / results.size();
    return mean;
  }
};


// estimate.json / estimate.h5 (src/estimation/summary.cpp)
io::Json       SummaryJson(const EstimateOutcome &o);
PetscErrorCode WriteSummary(MPI_Comm comm, const std::string &path, const EstimateOutcome &o, bool collective = true);
// the records and first history of a summary written by WriteSummary (a partial one, for
// -restart) into o, on every rank; errors if it is not this run's (a setting of the fit differs:
// mode, data, parameters, E0, bounds, variable, Δt, h, scheme, regularisation, cold start, window)
PetscErrorCode ReadPartialSummary(MPI_Comm comm, const std::string &path, EstimateOutcome &o);
// (nParameters values of θ per record: the stiffness's, then the effects')
PetscErrorCode WriteEstimateTable(const std::string &path, const Parameterization &par, PetscInt dim, const std::vector<EstimateRecord> &res, size_t nParameters);

// The spread of a per-instant sequence against its stds (first parameter; the total std where
// known, else the Laplace one): χ² per degree of freedom about the inverse-variance weighted
// mean, Σ (E_k − Ē)²/s_k² / (K − 1); NaN with fewer than 2 finite stds
struct SequenceSpread {
  PetscReal chi2 = NAN, weightedMean = NAN, weightedMeanStd = NAN;
  PetscInt  n = 0;
};
// With disc (one absolute bar per record, -error_check's), s_k² = std_k² + disc_k²: whether the
// spread is within the noise and the discretisation bars together.
SequenceSpread SequenceChi2(const std::vector<EstimateRecord> &res, const std::vector<PetscReal> *disc = nullptr);
// The one-line warning that a sequence's spread exceeds its noise stds (`note` inside its parenthesis).
PetscErrorCode WarnSequenceSpread(MPI_Comm comm, const std::string &name, const SequenceSpread &sp, const char *note);

// One estimation from the options database (src/estimation/estimate.cpp): fit, then fit.h5,
// estimate.json and estimate.h5.
PetscErrorCode RunEstimateCase(MPI_Comm comm, EstimateOutcome &out);

// -error_check (src/estimation/error_check.cpp): refits at Δt/2, h/2 (and 2h) from the estimate,
// the observed order in h, and the error bar beside the noise std and χ²; rewrites estimate.json.
PetscErrorCode DiscretisationCheck(MPI_Comm comm, EstimateOutcome &o);

} // namespace ifsi
