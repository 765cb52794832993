#pragma once
// Window mode of `ifsi estimate` (DESIGN.md §3): one parameter set θ for a window of
// measurement instants, fitted by projected Gauss–Newton on all their residuals
//   J(θ) = ½ Σ_k (Bη(τ_k; θ) − d_k)ᵀ W_k (Bη(τ_k; θ) − d_k)  (+ Tikhonov),
// with the Jacobian S_k = B ∂η(τ_k)/∂θ from forward sensitivities. Differentiating the step
// F(w^{n+1}; s^n, θ) = M(θ; s^n) w^{n+1} + r(θ; s^n) = 0 (s^n: the carried state w^n, η^n, d^n,
// w_mesh^n and, for BDF2, their previous values) gives, per parameter i,
//   M ∂w^{n+1}/∂θ_i = −(M_i w^{n+1} + r_i) − D_s F(w^{n+1}; s^n)[∂s^n/∂θ_i],
// one back-substitution with the step's own factors. The state derivative D_s F is taken by a
// central difference of the assembled residual along ∂s^n/∂θ_i: exact for the parts that are
// linear in s (w^n, η^n, w_mesh), second-order accurate in the geometry d^n. ∂s^{n+1}/∂θ_i then
// follows from the same (linear) update as the state with homogeneous boundary data. Nothing
// is stored per step: a Gauss–Newton evaluation is one forward run plus n_θ sensitivities.
// Shared by `ifsi estimate -estimate_mode window`, its stepped per-instant mode and `ifsi diagnose`
// (one least-squares problem: J, its gradient and Gauss–Newton matrix over a window).
// Beyond the step system's parameters θ_1..θ_P the problem may carry combined parameters, each a
// direction c in θ-space (θ = θ_pieces + Σ_e x_e c_e): a run of stiffness patches with one value
// (diagnose's located effect). Its sensitivity is one solve, with ∂F/∂x_e = Σ_p c_ep ∂F/∂θ_p.
#include "ifsi/checkpoint.hpp"
#include "ifsi/fsi_state.hpp"
#include "ifsi/log.hpp"
#include "ifsi/lsq/observed.hpp"
#include "ifsi/progress.hpp"

#include <cmath>
#include <functional>
#include <vector>

namespace ifsi::lsq {

// a combined parameter: the pieces it moves and by how much
using Direction = std::vector<std::pair<PetscInt, PetscReal>>;

struct WindowEval {
  PetscReal              J = 0;        // misfit part
  std::vector<PetscReal> g, H;         // dJ/dθ, SᵀWS (θ-space)
  PetscInt               nObs = 0;
  std::vector<double>    fit;          // B η at the window's instants (rank 0)
  std::vector<double>    sFit;         // ∂(B η)/∂θ_0 there, the layout of fit (a linearised step moves fit along it)
  std::vector<double>    fitTimes;
  std::vector<PetscReal> theta;
  std::vector<PetscReal> gInst, hInst; // per instant: its part of g_0 and H_00 (the first parameter)
  std::vector<double>    sAll;         // (WindowProblem::KeepSensitivities) per instant, per parameter: ∂(B η)/∂θ_i there (rank 0)
  // with an inherited tangent (WindowProblem::KeepTangent): R = ∂Bη/∂(the tangent's direction)
  // through the window's start state, θ held; Σ_k S_0ᵀ W_k R_k and Σ_k R_kᵀ W_k R_k
  bool                   inherited = false;
  PetscReal              crossInherited = 0, hInherited = 0;
};

// a window's start: the stepper's state and the model's Bη history (WindowProblem::Snapshot)
struct WindowStart {
  FsiState             st;
  ObservedDisplacement bEta;
};

class WindowProblem {
public:
  WindowProblem(FsiCase &fc, FsiStepper &fs, Mat Bw, const Measurements &meas, const InstantMap &instants, std::vector<Direction> combined = {})
    : fc_(fc), fs_(fs), Bw_(Bw), meas_(meas), instants_(instants), combined_(std::move(combined)) {}

  // the step system's parameters, then the combined ones
  PetscInt NumParameters() const { return fs_.sys.numParameters() + (PetscInt)combined_.size(); }

  PetscErrorCode Setup(Vec obsTemplate)
  {
    const PetscInt m = NumParameters(), P = fs_.sys.numParameters();
    PetscFunctionBeginUser;
    for (const Direction &d : combined_)
      for (const auto &[p, c] : d) PetscCheck(p >= 0 && p < P && !fs_.sys.cellwise(), PETSC_COMM_SELF, PETSC_ERR_PLIB, "combined parameter: piece %d of %d", (int)p, (int)P);
    PetscCall(start_.Setup(fc_.disc, fc_.ph));
    PetscCall(pert_.Setup(fc_.disc, fc_.ph));
    sens_.resize(m);
    dQgeom_.resize(m);
    bsEta_.resize(m);
    Sk_.resize(m);
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(sens_[i].Setup(fc_.disc, fc_.ph));
      PetscCall(bsEta_[i].Setup(obsTemplate, fc_.ph));
      PetscCall(VecDuplicate(obsTemplate, Sk_[i].out()));
    }
    for (Vec *v : {base_.out(), res_.out(), wres_.out(), inc_.out(), dataK_.out(), weightK_.out()}) PetscCall(VecDuplicate(obsTemplate, v));
    PetscCall(bEta_.Setup(obsTemplate, fc_.ph)); // Bη = 0 at rest
    PetscCall(bEtaStart_.Setup(obsTemplate, fc_.ph));
    if (m > 0) {
      PetscCall(inh_.Setup(fc_.disc, fc_.ph));
      PetscCall(inhStart_.Setup(fc_.disc, fc_.ph));
      PetscCall(bInh_.Setup(obsTemplate, fc_.ph));
      PetscCall(bInhStart_.Setup(obsTemplate, fc_.ph));
      PetscCall(VecDuplicate(obsTemplate, Rk_.out()));
    }
    PetscCall(VecDuplicate(fs_.st.w, rhs_.out()));
    PetscCall(VecDuplicate(fs_.st.w, dF_.out()));
    PetscCall(VecDuplicate(fs_.st.w, Fp_.out()));
    PetscCall(VecDuplicate(fs_.st.w, Fm_.out()));
    PetscCall(VecDuplicate(fs_.st.wLoc, wNewLoc_.out()));
    if (scales_.empty()) { // (SetScales not called) the stiffness's parameters by their value, each effect's by its scale
      scales_.assign(fs_.par.size(), 0.0);
      for (const Effect &e : fs_.effects) scales_.insert(scales_.end(), e.names.size(), e.info.scale);
    }
    PetscBool warm = steadyWarm_ ? PETSC_TRUE : PETSC_FALSE;
    PetscCall(PetscOptionsGetBool(NULL, NULL, "-estimate_steady_warm", &warm, NULL));
    steadyWarm_ = warm;
    PetscCall(PetscOptionsGetReal(NULL, NULL, "-window_progress", &progressEvery_, NULL));
    PetscFunctionReturn(0);
  }

  // the current state becomes the start of the next window (steps n0 → ...)
  PetscErrorCode BeginWindow(PetscInt n0)
  {
    PetscFunctionBeginUser;
    n0_ = n0;
    PetscCall(start_.CopyFrom(fs_.st));
    PetscCall(bEtaStart_.CopyFrom(bEta_));
    PetscFunctionReturn(0);
  }

  // the current state (the stepper's, after an Evaluate: at its n1) into s, for a later
  // BeginWindowFrom (a moving horizon restarts from an older instant's state)
  PetscErrorCode Snapshot(WindowStart &s) { return CopyStart(fs_.st, bEta_, s); }
  // the next window (steps n0 → ...) starts from a snapshot taken at n0
  PetscErrorCode BeginWindowFrom(const WindowStart &s, PetscInt n0)
  {
    PetscFunctionBeginUser;
    n0_ = n0;
    PetscCall(start_.CopyFrom(s.st));
    PetscCall(bEtaStart_.CopyFrom(s.bEta));
    PetscFunctionReturn(0);
  }

  // A snapshot on the way: every Evaluate that passes step nAt keeps the state there (and
  // ∂s/∂θ_0), so a moving horizon takes its next start from its accepted evaluation instead of
  // re-running the steps to it (the same operations: the same numbers). nAt < 0: none.
  void SnapshotAt(PetscInt nAt) { snapAt_ = nAt, snapTaken_ = false; }
  // A linearised step θ0 → θ (one parameter): the stepper's state, its Bη history and the
  // snapshot of the last Evaluate (at θ0) move along their sensitivities, s(θ) ≈ s(θ0) + Δθ ∂s/∂θ
  // (first order, as the step itself); so does ev, that evaluation (its fit by ∂Bη/∂θ, its misfit,
  // gradient and per-instant parts by the Gauss–Newton model, exact for the linearised trajectory;
  // H, the std and the inherited cross terms stay θ0's, the same to first order)
  PetscErrorCode ShiftLinearised(const std::vector<PetscReal> &theta, WindowEval *ev = nullptr)
  {
    PetscFunctionBeginUser;
    PetscCheck(NumParameters() == 1 && theta.size() == 1 && lastTheta_.size() == 1, PETSC_COMM_SELF, PETSC_ERR_SUP, "a linearised step moves one parameter");
    PetscCheck(schedule_.empty() && spans_.empty(), PETSC_COMM_SELF, PETSC_ERR_SUP, "a linearised step moves one θ: not a schedule's");
    const PetscReal dth = theta[0] - lastTheta_[0];
    if (ev) {
      PetscCheck(ev->theta == lastTheta_ && ev->sFit.size() == ev->fit.size() && ev->gInst.size() == ev->hInst.size(), PETSC_COMM_SELF, PETSC_ERR_PLIB, "a linearised step moves the last evaluation only");
      ev->J += dth * ev->g[0] + 0.5 * dth * dth * ev->H[0];
      ev->g[0] += dth * ev->H[0];
      for (size_t k = 0; k < ev->gInst.size(); ++k) ev->gInst[k] += dth * ev->hInst[k];
      for (size_t j = 0; j < ev->fit.size(); ++j) ev->fit[j] += dth * ev->sFit[j];
      ev->theta = theta;
    }
    PetscCall(fs_.st.AXPY(dth, sens_[0]));
    PetscCall(bEta_.AXPY(dth, bsEta_[0]));
    if (snapTaken_ && snapTheta_ == lastTheta_) {
      PetscCall(snap_.st.AXPY(dth, snapTangent_.st));
      PetscCall(snap_.bEta.AXPY(dth, snapTangent_.bEta));
      snapTheta_ = theta;
    }
    lastTheta_ = theta;
    PetscFunctionReturn(0);
  }

  // the snapshot of the last Evaluate, if it passed nAt at θ: into s and, keepTangent, as the
  // inherited tangent of the next window's start (KeepTangent(false) at that step); false: none
  PetscErrorCode TakeSnapshot(const std::vector<PetscReal> &theta, WindowStart &s, bool keepTangent, bool *taken)
  {
    PetscFunctionBeginUser;
    *taken = snapTaken_ && snapTheta_ == theta && (!keepTangent || NumParameters() > 0);
    if (!*taken) PetscFunctionReturn(0);
    PetscCall(CopyStart(snap_.st, snap_.bEta, s));
    if (keepTangent) PetscCall(InheritTangent(snapTangent_.st, snapTangent_.bEta));
    PetscFunctionReturn(0);
  }

  // The inherited tangent (the per-instant mode's honest std): after an Evaluate, the state's
  // derivative at its end along the first parameter, ∂s^{n1}/∂θ_0 (plus, total = true, the
  // inherited tangent carried through it: the derivative of a trajectory whose every window ran
  // with θ_0) becomes the tangent of the next window's start state; each Evaluate then also
  // propagates it (θ held: one more back-substitution per step) and reports how the instants'
  // Bη respond to it (WindowEval::crossInherited, hInherited). DropTangent: none.
  PetscErrorCode KeepTangent(bool total)
  {
    PetscFunctionBeginUser;
    PetscCheck(NumParameters() > 0, PETSC_COMM_SELF, PETSC_ERR_PLIB, "no parameter to take a tangent along");
    PetscCall(InheritTangent(sens_[0], bsEta_[0]));
    if (total && usedTangent_) {
      PetscCall(inhStart_.AXPY(1.0, inh_));
      PetscCall(bInhStart_.AXPY(1.0, bInh_));
    }
    PetscFunctionReturn(0);
  }
  void DropTangent() { inherit_ = false; }
  // whether the window's start has an inherited tangent (KeepTangent since the last DropTangent)
  bool HasTangent() const { return inherit_; }
  // whether Evaluate propagates the inherited tangent (off: the tangent waits for an evaluation
  // that needs it; KeepTangent(true) after an evaluation without it keeps only ∂s/∂θ_0)
  void SetTangentActive(bool on) { tangentOn_ = on; }
  // each parameter's typical size (the fit's variable scales: E_ref, an effect's scale), for the
  // steady start's convergence measure and warm start; by default (Setup) 0 for the stiffness's
  // parameters and the combined ones (|θ_i| alone) and each effect's scale for its own
  void SetScales(std::vector<PetscReal> s) { scales_ = std::move(s); }
  // every parameter's sensitivity of B η at each instant kept in WindowEval::sAll (-error_check's
  // linearised refits: the defect of a refined model through them); off by default
  void KeepSensitivities(bool on) { keepAll_ = on; }
  // run once, after the next Evaluate's first step (its first factorisation and ALE solve: when
  // every solver option has been queried), e.g. the unknown-option check, without an evaluation
  // of its own
  void AfterFirstStep(std::function<PetscErrorCode()> f) { afterFirstStep_ = std::move(f); }

  // Checkpoints inside an evaluation (window mode with -restart: one evaluation of a 3D window
  // takes hours, and a session's end must not cost it). With a prefix set, an evaluation writes
  // what it has reached to <prefix>-<j>.h5 — its identity (θ, the window's start, the data and
  // observation operator, the active parameters, Δt), the step, the state and every sensitivity
  // there with their Bη, the misfit's sums so far and the warm steady start — after a step (or
  // its steady start) once `interval` seconds [600] have passed since its start or its last
  // write, and once more at its end if it ran that long (interval < 0: never). An Evaluate
  // whose identity a file holds, at a step up to its n1, goes on from there (at n1: nothing to
  // step), with the same numbers as the evaluation from the start: this run's files (a longer
  // stage of the window from the last one's θ, the fit's final return to its accepted iterate)
  // and, resume, those an earlier run left. KeepEvaluationOf(θ) (an accepted iterate) removes
  // every file but θ's: a resumed fit re-evaluates its accepted iterate, then the trials after
  // it, each from its file. Not used with the per-instant mode's schedules, spans, snapshots and
  // inherited tangents.
  PetscErrorCode SetEvaluationCheckpoints(const std::string &prefix, PetscReal interval, bool resume);
  // called before each checkpoint is written (the estimate's partial summary: a fit whose first
  // evaluation runs for hours is resumable from it), with whether the run's options have been
  // checked (the first step taken: until then nothing of an earlier run may be overwritten)
  void           BeforeCheckpoint(std::function<PetscErrorCode(bool)> f) { beforeCheckpoint_ = std::move(f); }
  PetscErrorCode KeepEvaluationOf(const std::vector<PetscReal> &theta);

  // Run steps n0 → n1 from the window's start state at θ: misfit, gradient and Gauss–Newton
  // matrix over the instants in (n0, n1]. Leaves the stepper at t^{n1}.
  // parameters without sensitivities (held at their value: zero rows of g and H); all by default
  void SetActive(std::vector<bool> active) { active_ = std::move(active); }
  bool Active(PetscInt i) const { return active_.empty() || active_[i]; }

  // A schedule: from step `first` on (the step n → n+1 with n >= first, up to the next entry's),
  // the window runs with these parameter values instead of Evaluate's θ (the chain of per-instant
  // estimates, replayed in one run). Empty: none.
  struct Scheduled {
    PetscInt               first;
    std::vector<PetscReal> x;
  };
  void SetSchedule(std::vector<Scheduled> s) { schedule_ = std::move(s); }
  // Where parameter i acts: its ∂F/∂x_i only on the steps n ∈ [from, to), its sensitivity carried
  // on to step `until` and then dropped (a parameter of one interval of a schedule: the tangent of
  // that interval's value). Default (none given): every step.
  struct Span {
    PetscInt from, to, until;
  };
  void SetSpans(std::vector<Span> spans) { spans_ = std::move(spans); }

  PetscErrorCode Evaluate(const std::vector<PetscReal> &thetaIn, PetscInt n1, WindowEval &ev)
  {
    const std::vector<PetscReal> x(thetaIn); // thetaIn may be ev.theta, reset below
    std::vector<PetscReal>       theta(PieceValues(thetaIn));
    const PetscInt m  = NumParameters();
    const Physics &ph = fc_.ph;
    FsiState      &st = fs_.st;
    PetscFunctionBeginUser;
    PetscCheck(spans_.empty() || (PetscInt)spans_.size() == m, PETSC_COMM_SELF, PETSC_ERR_PLIB, "%d spans for %d parameters", (int)spans_.size(), (int)m);
    auto fromWindowStart = [&]() -> PetscErrorCode { // (again after a checkpoint that could not be read)
      PetscFunctionBeginUser;
      ev       = WindowEval();
      ev.theta = x;
      ev.g.assign(m, 0.0);
      ev.H.assign(m * m, 0.0);
      PetscCall(st.CopyFrom(start_));
      PetscCall(bEta_.CopyFrom(bEtaStart_));
      for (PetscInt i = 0; i < m; ++i) { // θ acts from the window's start: zero sensitivities (and histories) there
        PetscCall(sens_[i].Zero());
        PetscCall(bsEta_[i].Zero());
      }
      PetscFunctionReturn(0);
    };
    PetscCall(fromWindowStart());
    lastTheta_ = x, snapTaken_ = false;
    const bool useTangent = inherit_ && tangentOn_;
    ev.inherited = usedTangent_ = useTangent;
    if (useTangent) {
      PetscCall(inh_.CopyFrom(inhStart_));
      PetscCall(bInh_.CopyFrom(bInhStart_));
    }
    PetscCall(PetscTime(&lastLine_));
    // SetEvaluationCheckpoints: this evaluation's identity, and where an earlier run left it
    const bool          ckpt = !ckptPrefix_.empty() && schedule_.empty() && spans_.empty() && !useTangent && snapAt_ < 0;
    std::vector<double> key;
    PetscInt            nFrom = n0_, steadyFrom = 0; // (steadyFrom: resumed inside the steady start, after its pseudo-steps 1..steadyFrom)
    bool                resumed = false;
    if (ckpt) {
      PetscCall(EvaluationKey(x, key));
      PetscCall(PetscTime(&evalStart_));
      lastWrite_ = evalStart_, curPath_.clear();
      bool tried = false;
      PetscCall(ResumeEvaluation(key, n1, ev, &nFrom, &resumed, &steadyFrom, &tried)); // (this run's files, and with resume an earlier run's)
      if (tried && !resumed) PetscCall(fromWindowStart());
    }
    if ((!resumed || steadyFrom > 0) && n0_ == 0 && ph.steadyStart()) { // the run's start: s*(θ) and ∂s*/∂θ
      PetscCall(SteadyStart(x, useTangent, ckpt ? &key : nullptr, n1, &ev, steadyFrom));
      if (ckpt) PetscCall(CheckpointIfDue(false, key, n0_, n1, ev));
    }
    Progress progress(n1 - nFrom);
    for (PetscInt n = nFrom; n < n1; ++n) {
      const Scheduled *now = nullptr; // (the schedule's entries in the order of their steps)
      for (const Scheduled &sc : schedule_)
        if (sc.first <= n) now = &sc;
      if (now) theta = PieceValues(now->x);
      PetscCall(SolveStep(n, (n + 1) * ph.dt, theta, useTangent));
      auto it = instants_.find(n + 1);
      if (it != instants_.end()) PetscCall(AddInstant(it->second, n, ev));
      PetscCall(CommitStep(n, useTangent));
      if (afterFirstStep_) {
        const std::function<PetscErrorCode()> f = std::move(afterFirstStep_);
        afterFirstStep_ = nullptr;
        PetscCall(f());
      }
      if (n + 1 == snapAt_) PetscCall(KeepSnapshot(x));
      if (ckpt && n + 1 < n1) PetscCall(CheckpointIfDue(false, key, n + 1, n1, ev));
      if (ProgressDue()) {
        PetscBool direct;
        char      its[48] = "";
        PetscCall(PetscObjectTypeCompare((PetscObject)fs_.sys.ksp(), KSPPREONLY, &direct));
        if (!direct) PetscCall(PetscSNPrintf(its, sizeof(its), ", state solve %d outer its", (int)fs_.sys.lastIterations()));
        PetscCall(PetscPrintf(PetscObjectComm((PetscObject)st.w.get()), "  evaluation: step %d of %d (t = %.5f), %d sensitivities%s, %s\n", (int)(n + 1 - n0_), (int)(n1 - n0_), (double)((n + 1) * ph.dt),
                              (int)NumActiveSensitivities(n), its, progress.Eta(n + 1 - nFrom).c_str()));
      }
    }
    if (ckpt && nFrom < n1) PetscCall(CheckpointIfDue(true, key, n1, n1, ev)); // (its end, if it ran long)
    PetscFunctionReturn(0);
  }

  PetscInt stateSolves = 0, sensitivitySolves = 0;

private:
  // One step n (t^n → t^{n+1}; n < 0: a pseudo-step of the steady start, at t = 0) at θ: the
  // state's solve, then each carried sensitivity's
  //   M ∂w/∂θ_i = −(M_i w + r_i) − D_s F[∂s/∂θ_i]
  // and, useTangent, the inherited tangent's (θ held). The state stays uncommitted (CommitStep).
  PetscErrorCode SolveStep(PetscInt n, PetscReal t, const std::vector<PetscReal> &theta, bool useTangent)
  {
    const PetscInt m   = NumParameters();
    StepSystem    &sys = fs_.sys;
    FsiState      &st  = fs_.st;
    const LogStages *stages;
    PetscFunctionBeginUser;
    PetscCall(GetLogStages(&stages));
    PetscCall(st.LoadAux(fc_.disc, n));
    PetscCall(sys.Assemble(t));
    PetscCall(sys.Solve(theta, st.w, st.wPrev));
    ++stateSolves;
    PetscCall(sys.ToLocal(st.w, wNewLoc_));
    PetscReal stateMax;
    PetscCall(st.MaxAbs(&stateMax));
    PetscCall(PetscLogStagePush(stages->sensitivities));
    // D_s F[δ] (times scale, added to rhs_) by differences of the step residual at the new state with
    // the aux fields moved along δ (a relative perturbation 1e-6 of the state), and the
    // Windkessel fluxes' geometric part (∂b[δ])ᵀ w: central (two residuals per direction), or,
    // -fwd_sens_dsf_difference forward, one per direction from F at the state itself, assembled once
    // per step for all directions (first order in ε: an error ≈ 1e-6 relative, for the
    // sensitivities of an iterative solve at -fwd_sens_rtol)
    const bool             forward = sys.ForwardDsF();
    bool                   haveF0  = false;
    std::vector<PetscReal> Q0;
    auto geometricPart = [&](const FsiState &dir, PetscReal eps, PetscReal scale, std::vector<PetscReal> &dQ) -> PetscErrorCode {
      PetscFunctionBeginUser;
      if (forward && !haveF0) { // F(s) into Fm_, kept for the step's other directions
        PetscCall(st.LoadAux(fc_.disc, n));
        PetscCall(sys.Residual(theta, wNewLoc_, Fm_));
        Q0 = sys.ResidualFluxes(), haveF0 = true;
      }
      PetscCall(pert_.SetLocalsCombination(st, eps, dir));
      PetscCall(pert_.LoadAux(fc_.disc, n));
      PetscCall(sys.Residual(theta, wNewLoc_, Fp_));
      const std::vector<PetscReal> Qp = sys.ResidualFluxes();
      if (!forward) {
        PetscCall(pert_.SetLocalsCombination(st, -eps, dir));
        PetscCall(pert_.LoadAux(fc_.disc, n));
        PetscCall(sys.Residual(theta, wNewLoc_, Fm_));
      }
      const std::vector<PetscReal> &Qm = forward ? Q0 : sys.ResidualFluxes();
      const PetscReal               h  = forward ? eps : 2 * eps;
      PetscCall(VecAXPY(Fp_, -1.0, Fm_));
      PetscCall(VecAXPY(rhs_, scale / h, Fp_));
      for (size_t r = 0; r < Qp.size(); ++r) dQ[r] = (Qp[r] - Qm[r]) / h;
      PetscFunctionReturn(0);
    };
    for (PetscInt i = 0; i < m; ++i) {
      if (!Active(i)) continue;
      if (!Carries(i, n)) { // not yet, or no longer carried
        if (n == spans_[i].until) {
          PetscCall(sens_[i].Zero());
          PetscCall(bsEta_[i].Zero());
        }
        continue;
      }
      // rhs = −(M_i w + r_i) − D_s F[∂s/∂θ_i]
      if (Acts(i, n)) PetscCall(ParameterDerivative(i, st.w, rhs_));
      else PetscCall(VecZeroEntries(rhs_));
      PetscReal sensMax;
      PetscCall(sens_[i].MaxAbs(&sensMax));
      dQgeom_[i].assign(fc_.disc.bcs.numRcr, 0.0);
      if (sensMax > 0) { // (zero at a window's start, unless a steady start made it)
        const PetscReal eps = 1e-6 * PetscMax(stateMax, PETSC_SMALL) / sensMax; // relative perturbation 1e-6 of the state
        PetscCall(geometricPart(sens_[i], eps, 1.0, dQgeom_[i]));
      }
      PetscCall(VecScale(rhs_, -1.0));
      PetscCall(sys.SolveSensitivity(rhs_, sens_[i].w, "sensitivity", sens_[i].wPrev));
      ++sensitivitySolves;
    }
    if (useTangent) { // the inherited tangent, θ held: M ∂w/∂s·t = −D_s F[t]
      PetscReal inhMax;
      PetscCall(inh_.MaxAbs(&inhMax));
      PetscCall(VecZeroEntries(rhs_));
      dQgeomInh_.assign(fc_.disc.bcs.numRcr, 0.0);
      if (inhMax > 0) {
        const PetscReal eps = 1e-6 * PetscMax(stateMax, PETSC_SMALL) / inhMax;
        PetscCall(geometricPart(inh_, eps, -1.0, dQgeomInh_));
      }
      PetscCall(sys.SolveSensitivity(rhs_, inh_.w, "inherited-tangent", inh_.wPrev));
      ++sensitivitySolves;
    }
    PetscCall(PetscLogStagePop());
    if (m > 0) PetscCall(st.LoadAux(fc_.disc, n)); // the perturbations changed the aux fields
    PetscFunctionReturn(0);
  }

  // a progress line is due: -window_progress S seconds (default 30) since the last one or since
  // the evaluation began (0: every step; < 0: never). Only long evaluations print (a 3D window:
  // tens of seconds per step); a 2D fit's evaluations take seconds and print nothing
  bool ProgressDue()
  {
    PetscLogDouble now;
    if (progressEvery_ < 0) return false;
    PetscTime(&now);
    if (now - lastLine_ < progressEvery_) return false;
    lastLine_ = now;
    return true;
  }
  PetscInt NumActiveSensitivities(PetscInt n) const
  {
    PetscInt k = 0;
    for (PetscInt i = 0; i < NumParameters(); ++i) k += Active(i) && Carries(i, n);
    return k;
  }

  // the solved step n committed: Bη and its sensitivities advanced, the state's and each
  // sensitivity's η, ALE and histories updated (a sensitivity's with homogeneous boundary data)
  PetscErrorCode CommitStep(PetscInt n, bool useTangent)
  {
    const PetscInt m   = NumParameters();
    StepSystem    &sys = fs_.sys;
    const LogStages *stages;
    PetscFunctionBeginUser;
    PetscCall(GetLogStages(&stages));
    PetscCall(MatMult(Bw_, fs_.st.w, inc_));
    PetscCall(bEta_.Advance(inc_, n));
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(MatMult(Bw_, sens_[i].w, inc_));
      PetscCall(bsEta_[i].Advance(inc_, n));
    }
    if (useTangent) {
      PetscCall(MatMult(Bw_, inh_.w, inc_));
      PetscCall(bInh_.Advance(inc_, n));
    }
    PetscCall(fs_.st.Commit(fc_.disc, sys, fs_.ale, fc_.ph, n));
    PetscCall(PetscLogStagePush(stages->sensitivities));
    for (PetscInt i = 0; i < m; ++i)
      if (Active(i) && Carries(i, n)) PetscCall(sens_[i].Commit(fc_.disc, sys, fs_.ale, fc_.ph, n, true, &dQgeom_[i]));
    if (useTangent) PetscCall(inh_.Commit(fc_.disc, sys, fs_.ale, fc_.ph, n, true, &dQgeomInh_));
    PetscCall(PetscLogStagePop());
    PetscFunctionReturn(0);
  }

  // -initial_state steady in the run's first window: the start state is the steady state at θ,
  // s*(θ), the fixed point of the pseudo-steps (src/fsi/steady_start.cpp); its sensitivity
  // ∂s*/∂θ_i is the fixed point of the same pseudo-steps' sensitivity recursion (the linearised
  // fixed-point equation, solved by the iteration that solves the state's). The pseudo-steps run
  // until the relative change of w, and of every active ∂w/∂θ_i times the parameter's size
  // relative to w, is below max(1e-2 × -steady_rtol, 1e-11) (below); then the histories of the
  // state, the sensitivities and their Bη are settled (steady for all t ≤ 0).
  // Warm (-estimate_steady_warm, default on): the pseudo-steps start from the last evaluation's
  // steady state moved along its sensitivities, and from its sensitivities, instead of from rest
  // (the same fixed point to -steady_rtol).
  // key (checkpoints on: Evaluate's): the pseudo-steps are checkpointed too, and kFrom > 0
  // resumes after pseudo-step kFrom (the state and sensitivities restored from its file)
  PetscErrorCode SteadyStart(const std::vector<PetscReal> &x, bool useTangent, const std::vector<double> *key = nullptr, PetscInt n1 = 0, const WindowEval *ev = nullptr, PetscInt kFrom = 0)
  {
    const PetscInt m  = NumParameters();
    const Physics &ph = fc_.ph;
    MPI_Comm       comm = PetscObjectComm((PetscObject)fs_.st.w.get());
    PetscFunctionBeginUser;
    PetscCheck(spans_.empty() && !useTangent, comm, PETSC_ERR_SUP, "-initial_state steady: the steady start's sensitivity is built for window mode (one θ from t = 0), not for a chain of per-instant values");
    std::vector<PetscReal> theta(PieceValues(x));
    for (const Scheduled &sc : schedule_)
      if (sc.first <= 0) theta = PieceValues(sc.x); // the schedule's value at t = 0
    std::vector<VecHandle> old(m + 1);
    for (PetscInt i = 0; i <= m; ++i) PetscCall(VecDuplicate(fs_.st.w, old[i].out()));
    // a parameter's size, to measure its sensitivity's change as a change of the state: |x_i|,
    // at least its scale (SetScales: an effect whose null value 0 is its start)
    auto size = [&](PetscInt i, const std::vector<PetscReal> &at) { return PetscMax((size_t)i < at.size() ? PetscAbsReal(at[i]) : 0.0, (size_t)i < scales_.size() ? scales_[i] : 0.0); };
    const bool warm = steadyWarm_ && steadyCached_ && steadyX_.size() == x.size() && (PetscInt)x.size() >= m;
    bool       move = warm; // a large step (the first Gauss–Newton steps) is not moved: a first-order move of a 1/E response would overshoot
    for (PetscInt i = 0; move && i < m; ++i)
      if (steadyActive_[i] && PetscAbsReal(x[i] - steadyX_[i]) > 0.2 * size(i, steadyX_)) move = false;
    if (warm && kFrom == 0) {
      // from the last steady start s*(x0), moved to first order, s*(x0) + Σ_i (x_i − x0_i) ∂s*/∂x_i:
      // the same fixed point in fewer pseudo-steps, and a start error of second order in x − x0
      // (a start at s*(x0) would leave an error ∝ x − x0 after a pseudo-step or two, which a
      // Taylor test sees as a first-order remainder). Each kept ∂s*/∂x_i moves the start; the
      // sensitivities start from the kept ones (zero where none was kept, as from rest). A large
      // step starts at s*(x0) itself: the slow part of the pseudo-steps is the flow's (the
      // carotid's cold starts at E = 3e6 and at its first trial step: the same relative changes to
      // three digits), which s*(x0) already holds; until Dec 25 2026 it started from rest
      PetscCall(fs_.st.CopyFrom(steady_.st));
      PetscCall(bEta_.CopyFrom(steady_.bEta));
      for (PetscInt i = 0; i < m; ++i) {
        if (!steadyActive_[i]) continue; // (zero, from Evaluate)
        if (move) {
          PetscCall(fs_.st.AXPY(x[i] - steadyX_[i], steadySens_[i].st));
          PetscCall(bEta_.AXPY(x[i] - steadyX_[i], steadySens_[i].bEta));
        }
        if (!Active(i)) continue;
        PetscCall(sens_[i].CopyFrom(steadySens_[i].st));
        PetscCall(bsEta_[i].CopyFrom(steadySens_[i].bEta));
      }
    }
    // The pseudo-steps stop at 1e-2 of -steady_rtol. A cold start's sensitivity is the exact
    // derivative of its truncated iteration, but a warm one's state is the fixed point's (its
    // truncation error depends on where it started): the gradient then has to be the fixed
    // point's derivative too, to better than the truncation. At -steady_rtol itself a Taylor test
    // of (E, c_s) shows the difference at its smallest step (rate 1.90 against 2.00). Not below
    // 1e-11: the central difference of D_sF (a relative perturbation of 1e-6) leaves the
    // sensitivities a round-off floor of about 1e-12
    const PetscReal rtol = PetscMax(1e-2 * ph.steady_rtol, 1e-11);
    PetscReal       change = 1;
    PetscInt        k      = kFrom;
    while (change >= rtol && k < ph.steady_max_steps) {
      ++k;
      for (PetscInt i = 0; i <= m; ++i) PetscCall(VecCopy(i == 0 ? fs_.st.w.get() : sens_[i - 1].w.get(), old[i]));
      PetscCall(SolveStep(-1, 0.0, theta, false));
      PetscCall(CommitStep(-1, false));
      // the change of w relative to w, and of each ∂w/∂x_i times the parameter's size relative to
      // w (a sensitivity whose fixed point is 0, e.g. of a damping at the steady state, where the
      // wall is at rest, converges in this measure, not relative to itself)
      PetscReal wn;
      PetscCall(VecNorm(fs_.st.w, NORM_2, &wn));
      change = 0;
      for (PetscInt i = 0; i <= m; ++i) {
        if (i > 0 && !Active(i - 1)) continue;
        PetscReal dv, vn = wn;
        PetscCall(VecAXPY(old[i], -1.0, i == 0 ? fs_.st.w.get() : sens_[i - 1].w.get()));
        PetscCall(VecNorm(old[i], NORM_2, &dv));
        if (i > 0) {
          const PetscReal xs = size(i - 1, x);
          if (xs > 0) dv *= xs;
          else PetscCall(VecNorm(sens_[i - 1].w, NORM_2, &vn)); // (no size: relative to itself)
        }
        change = PetscMax(change, vn > 0 ? dv / vn : dv);
      }
      PetscCheck(std::isfinite(change), comm, PETSC_ERR_NOT_CONVERGED, "-initial_state steady: the pseudo-time steps diverged (relative change %g at pseudo-step %d)", (double)change, (int)k);
      if (ProgressDue()) PetscCall(PetscPrintf(comm, "  evaluation: steady start, pseudo-step %d, relative change %.2e (tolerance %.1e)%s\n", (int)k, (double)change, (double)rtol, warm ? (move ? ", warm" : ", warm (not moved: a large step)") : ""));
      if (key && change >= rtol) PetscCall(CheckpointIfDue(false, *key, n0_, n1, *ev, k)); // (a cold steady start of a 3D window's state and sensitivities takes hours)
    }
    PetscCheck(change < rtol, comm, PETSC_ERR_NOT_CONVERGED, "-initial_state steady: the state and its sensitivities not steady within %d pseudo-steps of %g (relative change %.2e, tolerance %.1e from -steady_rtol): raise -steady_max_steps or -steady_dt", (int)ph.steady_max_steps, (double)ph.steady_dt, (double)change, (double)rtol);
    PetscCall(fs_.st.SettleSteady());
    PetscCall(bEta_.Settle());
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(sens_[i].SettleSteady());
      PetscCall(bsEta_[i].Settle());
    }
    if (steadyWarm_) { // kept for the next evaluation's start (each a window start and its Bη)
      steadySens_.resize(m);
      PetscCall(CopyStart(fs_.st, bEta_, steady_));
      for (PetscInt i = 0; i < m; ++i) PetscCall(CopyStart(sens_[i], bsEta_[i], steadySens_[i]));
      steadyX_ = x, steadyCached_ = true;
      steadyActive_.assign(m, false);
      for (PetscInt i = 0; i < m; ++i) steadyActive_[i] = Active(i);
    }
    PetscFunctionReturn(0);
  }

  // SetEvaluationCheckpoints: an evaluation's identity (θ, its window's start, the active
  // parameters, then runKey_; compared exactly), and its checkpoint at `step` if one is due
  // (rank 0's clock decides for all; atEnd: an evaluation that ran `interval` since its start;
  // n1: where the evaluation goes; steadyK > 0: inside its steady start, after pseudo-step steadyK)
  PetscErrorCode EvaluationKey(const std::vector<PetscReal> &x, std::vector<double> &key);
  PetscErrorCode RunKey(MPI_Comm comm, std::vector<double> &key); // (runKey_, once)
  PetscErrorCode CheckpointIfDue(bool atEnd, const std::vector<double> &key, PetscInt step, PetscInt n1, const WindowEval &ev, PetscInt steadyK = 0);
  PetscErrorCode WriteEvaluation(const std::vector<double> &key, PetscInt step, PetscInt n1, const WindowEval &ev, PetscInt steadyK);
  // saved_ without the files keep() refuses (removed from the disk by rank 0)
  struct SavedEvaluation;
  PetscErrorCode PruneSaved(const std::function<bool(const SavedEvaluation &)> &keep);
  // (tried: a file was read, perhaps part-way: without resumed, the caller starts afresh)
  PetscErrorCode ResumeEvaluation(const std::vector<double> &key, PetscInt n1, WindowEval &ev, PetscInt *nFrom, bool *resumed, PetscInt *steadyFrom, bool *tried);
  // what an evaluation's checkpoint holds beside its identity (for reading and writing alike)
  NamedArrays    EvaluationArrays(WindowEval &ev, std::vector<double> &scalars, std::vector<double> &steadyX, std::vector<double> &steadyActive, bool withSteady);

  // θ of the step system's pieces from the problem's parameters (the pieces' own, plus the combined ones)
  std::vector<PetscReal> PieceValues(const std::vector<PetscReal> &x) const
  {
    const PetscInt         P = fs_.sys.numParameters();
    std::vector<PetscReal> theta(x.begin(), x.begin() + std::min<size_t>(x.size(), P));
    for (size_t e = 0; e < combined_.size() && P + e < x.size(); ++e)
      for (const auto &[p, c] : combined_[e]) theta[p] += c * x[P + e];
    return theta;
  }
  // SetSpans: whether parameter i's ∂F/∂x_i acts at step n, and whether its sensitivity is carried there
  bool Acts(PetscInt i, PetscInt n) const { return spans_.empty() || (n >= spans_[i].from && n < spans_[i].to); }
  bool Carries(PetscInt i, PetscInt n) const { return spans_.empty() || (n >= spans_[i].from && n < spans_[i].until); }
  // ∂F/∂x_i at the state w of the last Assemble (a piece's, or Σ_p c_p ∂F/∂θ_p)
  PetscErrorCode ParameterDerivative(PetscInt i, Vec w, Vec out)
  {
    const PetscInt P = fs_.sys.numParameters();
    PetscFunctionBeginUser;
    if (i < P) PetscCall(fs_.sys.ParameterDerivative(i, w, out));
    else {
      PetscCall(VecZeroEntries(out));
      for (const auto &[p, c] : combined_[i - P]) {
        PetscCall(fs_.sys.ParameterDerivative(p, w, dF_));
        PetscCall(VecAXPY(out, c, dF_));
      }
    }
    PetscFunctionReturn(0);
  }

  // a window start's vectors, made on first use
  PetscErrorCode SetUpStart(WindowStart &s)
  {
    PetscFunctionBeginUser;
    if (!s.st.w) {
      PetscCall(s.st.Setup(fc_.disc, fc_.ph));
      PetscCall(s.bEta.Setup(base_, fc_.ph));
    }
    PetscFunctionReturn(0);
  }
  // a window start (state and Bη history) into s
  PetscErrorCode CopyStart(const FsiState &st, const ObservedDisplacement &b, WindowStart &s)
  {
    PetscFunctionBeginUser;
    PetscCall(SetUpStart(s));
    PetscCall(s.st.CopyFrom(st));
    PetscCall(s.bEta.CopyFrom(b));
    PetscFunctionReturn(0);
  }
  // the next window's start carries the tangent t (and its Bη)
  PetscErrorCode InheritTangent(const FsiState &t, const ObservedDisplacement &bt)
  {
    PetscFunctionBeginUser;
    PetscCall(inhStart_.CopyFrom(t));
    PetscCall(bInhStart_.CopyFrom(bt));
    inherit_ = true;
    PetscFunctionReturn(0);
  }
  // SnapshotAt's step reached: the state, its Bη and ∂s/∂θ_0 there (a start and its tangent)
  PetscErrorCode KeepSnapshot(const std::vector<PetscReal> &x)
  {
    PetscFunctionBeginUser;
    PetscCall(Snapshot(snap_));
    if (NumParameters() > 0) PetscCall(CopyStart(sens_[0], bsEta_[0], snapTangent_));
    snapTheta_ = x, snapTaken_ = true;
    PetscFunctionReturn(0);
  }

  // v's local entries appended to out (an instant's block of WindowEval::fit, sFit)
  static PetscErrorCode AppendLocal(Vec v, std::vector<double> &out)
  {
    const PetscScalar *b;
    PetscInt           nb;
    PetscFunctionBeginUser;
    PetscCall(VecGetLocalSize(v, &nb));
    PetscCall(VecGetArrayRead(v, &b));
    for (PetscInt j = 0; j < nb; ++j) out.push_back(PetscRealPart(b[j]));
    PetscCall(VecRestoreArrayRead(v, &b));
    PetscFunctionReturn(0);
  }

  // residual and sensitivity rows of one instant: Bη = Base(α) + Coefficient(α) B_w w, S_i likewise
  PetscErrorCode AddInstant(const Instant &ins, PetscInt n, WindowEval &ev)
  {
    const PetscInt  m  = NumParameters();
    const PetscReal ad = bEta_.Coefficient(ins.alpha, n);
    std::vector<double> dk, wk;
    PetscFunctionBeginUser;
    InstantData(meas_, ins.k, dk, wk);
    PetscCall(VecFromArray(dataK_, dk.data()));
    PetscCall(VecFromArray(weightK_, wk.data()));
    PetscCall(MatMult(Bw_, fs_.st.w, res_));
    PetscCall(bEta_.Base(ins.alpha, n, base_));
    PetscCall(VecAYPX(res_, ad, base_));
    PetscCall(AppendLocal(res_, ev.fit));
    ev.fitTimes.push_back(meas_.times[ins.k]);
    PetscCall(VecAXPY(res_, -1.0, dataK_));
    PetscCall(VecPointwiseMult(wres_, weightK_, res_));
    PetscScalar j;
    PetscCall(VecDot(res_, wres_, &j));
    ev.J += 0.5 * PetscRealPart(j);
    for (PetscInt i = 0; i < meas_.np; ++i) ev.nObs += meas_.weight[ins.k * meas_.np + i] > 0 ? meas_.ncomp : 0;
    for (PetscInt i = 0; i < m; ++i) {
      if (!Active(i)) {
        PetscCall(VecZeroEntries(Sk_[i]));
        continue;
      }
      PetscCall(MatMult(Bw_, sens_[i].w, Sk_[i]));
      PetscCall(bsEta_[i].Base(ins.alpha, n, base_));
      PetscCall(VecAYPX(Sk_[i], ad, base_));
      PetscCall(VecDot(Sk_[i], wres_, &j));
      ev.g[i] += PetscRealPart(j);
    }
    if (keepAll_)
      for (PetscInt i = 0; i < m; ++i) PetscCall(AppendLocal(Sk_[i], ev.sAll));
    for (PetscInt i = 0; i < m; ++i) {
      PetscCall(VecPointwiseMult(inc_, weightK_, Sk_[i]));
      for (PetscInt l = 0; l < m; ++l) {
        PetscCall(VecDot(Sk_[l], inc_, &j));
        ev.H[i * m + l] += PetscRealPart(j);
      }
    }
    if (m > 0) { // the first parameter's share from this instant (the drift of a per-instant E)
      PetscCall(AppendLocal(Sk_[0], ev.sFit));
      PetscCall(VecDot(Sk_[0], wres_, &j));
      ev.gInst.push_back(PetscRealPart(j));
      PetscCall(VecPointwiseMult(inc_, weightK_, Sk_[0]));
      PetscCall(VecDot(Sk_[0], inc_, &j));
      ev.hInst.push_back(PetscRealPart(j));
      if (ev.inherited) { // R_k = Base(α) of the tangent's Bη + Coefficient(α) B_w ∂w/∂t; inc_ = W S_0 here
        PetscCall(MatMult(Bw_, inh_.w, Rk_));
        PetscCall(bInh_.Base(ins.alpha, n, base_));
        PetscCall(VecAYPX(Rk_, ad, base_));
        PetscCall(VecDot(Rk_, inc_, &j));
        ev.crossInherited += PetscRealPart(j);
        PetscCall(VecPointwiseMult(inc_, weightK_, Rk_));
        PetscCall(VecDot(Rk_, inc_, &j));
        ev.hInherited += PetscRealPart(j);
      }
    }
    PetscFunctionReturn(0);
  }

  FsiCase                &fc_;
  FsiStepper             &fs_;
  Mat                     Bw_;
  const Measurements     &meas_;
  const InstantMap       &instants_;
  std::vector<Direction>  combined_;
  PetscInt                n0_ = 0;
  FsiState                start_, pert_;
  std::vector<FsiState>   sens_;
  std::vector<std::vector<PetscReal>> dQgeom_; // per parameter: D_s Q[∂s/∂θ_i] of each Windkessel outlet (this step)
  std::vector<PetscReal>  dQgeomInh_;           // the same for the inherited tangent
  ObservedDisplacement    bEta_, bEtaStart_;
  bool                    inherit_ = false, tangentOn_ = true, usedTangent_ = false; // KeepTangent: an inherited tangent at the window's start
  bool                    keepAll_ = false; // KeepSensitivities
  std::function<PetscErrorCode()> afterFirstStep_;  // AfterFirstStep
  std::vector<Scheduled>  schedule_;        // SetSchedule
  std::vector<Span>       spans_;           // SetSpans (one per parameter, or none)
  FsiState                inh_, inhStart_;
  PetscInt                snapAt_ = -1; // SnapshotAt: the step, the state and ∂s/∂θ_0 there, at θ
  bool                    snapTaken_ = false;
  WindowStart             snap_, snapTangent_; // snapTangent_: ∂s/∂θ_0 and its Bη there
  std::vector<PetscReal>  snapTheta_;
  std::vector<PetscReal>  lastTheta_; // θ of the last Evaluate (ShiftLinearised moves it)
  bool                    steadyWarm_ = true, steadyCached_ = false; // SteadyStart's warm start, and whether it has one
  WindowStart             steady_;     // the kept steady state and its Bη
  std::vector<WindowStart> steadySens_; // its ∂s*/∂x_i and their Bη
  std::vector<PetscReal>  steadyX_;       // x of the kept steady start
  std::vector<bool>       steadyActive_;  // whose ∂s*/∂x_i it holds
  std::vector<PetscReal>  scales_;        // SetScales
  struct SavedEvaluation { // SetEvaluationCheckpoints: a file, its evaluation's identity and step
    std::string         path;
    std::vector<double> key;
    PetscInt            step;
    bool                steady;  // it holds a warm steady start
    PetscInt            steadyK; // > 0: written inside the steady start, after pseudo-step steadyK
  };
  std::string             ckptPrefix_;          // none: no checkpoints
  std::vector<double>     runKey_;              // the identity's part fixed for the run: Δt, the data, the observation operator, the options, the partition
  PetscReal               ckptInterval_ = 600;  // [s]
  std::vector<SavedEvaluation> saved_;
  std::function<PetscErrorCode(bool)> beforeCheckpoint_;
  bool                    dirMade_ = false, announce_ = false; // announce_: -restart's first evaluation says why no file matches
  PetscInt                nextSeq_ = 0;
  std::string             curPath_;             // the running evaluation's file (none yet)
  PetscLogDouble          evalStart_ = 0, lastWrite_ = 0;
  PetscReal               progressEvery_ = 30; // -window_progress [s]
  PetscLogDouble          lastLine_ = 0;
  ObservedDisplacement    bInh_, bInhStart_;
  VecHandle               Rk_;
  std::vector<ObservedDisplacement> bsEta_;
  std::vector<VecHandle>  Sk_;
  std::vector<bool>       active_;
  VecHandle               base_, res_, wres_, inc_, dataK_, weightK_, rhs_, dF_, Fp_, Fm_, wNewLoc_;
};

// SetEvaluationCheckpoints's files of an estimation (<output_dir>/evaluation-<j>.h5), and their
// removal once its results are written (rank 0; collective)
std::string    EvaluationCheckpointPrefix(const std::string &dir);
PetscErrorCode RemoveEvaluationCheckpoints(MPI_Comm comm, const std::string &prefix);

// Taylor remainders of the window misfit along a direction from θ (J0 = J(θ), gd = ∇J·dir):
// J(θ + h dir) − J0 − h gd = O(h²) when the gradient is right
PetscErrorCode WindowTaylorTest(MPI_Comm comm, WindowProblem &prob, const std::vector<PetscReal> &theta, PetscInt n1, PetscReal J0, const std::vector<PetscReal> &dir, PetscReal gd);

} // namespace ifsi::lsq
