// -error_check of `ifsi estimate`: the discretisation error bar of an estimate (docs/inverse.md,
// "Three error measures").
#include "estimate_internal.hpp"

#include "ifsi/io/files.hpp"
#include "ifsi/io/json.hpp"
#include "ifsi/lsq/dense.hpp"
#include "ifsi/lsq/window_problem.hpp"
#include "ifsi/options.hpp"
#include "ifsi/richardson.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <unistd.h>

namespace ifsi {

namespace {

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
  io::Json               linearised; // a linearised refit's record (linearised_refit.json), written once all are accepted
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
  // each instant (window) from its own estimate: the refit's optimum is a discretisation change
  // away, one or two Gauss–Newton steps (with skipped data instants the refit's may differ: the mean)
  if (o.skipped == 0 && !o.results.empty()) {
    std::string warm;
    for (const auto &r : o.results)
      for (size_t i = 0; i < r.theta.size(); ++i) // (an effect's value is within its own bounds already)
        warm += (warm.empty() ? "" : ",") + Format("%.17g", i < o.nStiffness ? PetscMin(o.eo.Emax, PetscMax(o.eo.Emin, r.theta[i])) : r.theta[i]);
    PetscCall(ov.Set("-E0_per_instant", warm));
    if (o.eo.mode == "window") PetscCall(ov.Set("-window_continuation", "0")); // the stages are for a far start
  }
  // per instant: a step whose second-order error is below the stop rule is taken unevaluated, when
  // the refit starts from the fit's own E per instant with the fit's Gauss–Newton (set either way:
  // a refit from a mean E, or where the fit's method was BLMVM, evaluates every step;
  // -error_check_iterate: always)
  if (o.eo.mode != "window") {
    const bool linearised = o.skipped == 0 && !o.results.empty() && o.eo.method == "gn" && !o.eo.errorCheckIterate;
    PetscCall(ov.Set("-estimate_linearised_step", linearised ? "1" : "0"));
  }
  PetscCall(ov.Set("-error_check", "0"));
  PetscCall(ov.Set("-per_instant_chi2_warn", "0")); // the check judges the fit's spread, below
  PetscCall(ov.Set("-per_instant_inherited_std", "0")); // only the refits' E enter the bar (their total stds would cost a tangent per step)
  PetscCall(ov.Set("-taylor_test", "0"));
  // a resumed run resumes its refits too, where they left something (else they start afresh)
  PetscCall(ov.Set("-restart", o.eo.restart && (FileExists(comm, dir + "/estimate.partial.json") || FileExists(comm, dir + "/estimate.json")) ? "1" : "0"));
  const PetscErrorCode ierr = RunEstimateCase(comm, f.r);
  PetscCall(ov.Restore());
  PetscCall(ierr);
  // per record: a per-instant E carries far more time error than the mean (verification §11)
  bool same = f.r.results.size() == o.results.size() && o.results.size() > 1;
  for (size_t k = 0; same && k < o.results.size(); ++k) same = PetscAbsReal(f.r.results[k].t - o.results[k].t) <= 1e-9 * PetscMax(1.0, PetscAbsReal(o.results[k].t));
  for (size_t k = 0; same && k < o.results.size(); ++k) f.perRecord.push_back((f.r.results[k].theta[0] - o.results[k].theta[0]) / o.results[k].theta[0]);
  PetscFunctionReturn(0);
}

// Linearised refits (-error_check_refit linearised, the default where it applies). A refit's
// change of θ is first order in the refined model's defect: with the residuals r(θ) = Bη(θ) − d of
// the fit's model and r⁺ of the refined one, the refit minimises |r⁺|²_W, the fit |r|²_W, so
//   S_kᵀ W S_k δθ_k = S_kᵀ W (r − r⁺) − Σ_j S_kᵀ W T_j δθ_(j),
// S_k the fit's sensitivities over record k's instants (a horizon, or the window), T_j the
// tangent of chain interval j (per instant, the state the record starts from was made by earlier
// estimates: each interval j before it with the estimate δθ_(j) that ran it). The defect r − r⁺
// is taken along one trajectory, the fit's chain of estimates, on both models: one forward run of
// each (the fit's with its chain tangents), instead of refits whose every instant re-solves its
// horizon. Exact to first order for one window; per instant the horizon's own intervals ran with
// its E where the chain ran the later estimates (the sequence's spread times the defect's change
// with E: second order). docs/inverse.md "Linearised refits".

// whether the fit is a chain of estimates whose later records start from the states the earlier
// ones made (per instant, or several windows); one window is none
bool HasChain(const EstimateOutcome &o) { return o.eo.mode != "window" || o.results.size() > 1; }

// Whether the linearised refit applies to this estimate; why not in *why
bool LinearisedRefitApplies(MPI_Comm comm, const EstimateOutcome &o, std::string *why)
{
  const EstimateOptions &eo = o.eo;
  PetscMPIInt            rank;
  MPI_Comm_rank(comm, &rank);
  int sens = 1; // every record carries its sensitivities (rank 0 holds them)
  if (!rank)
    for (const auto &r : o.results) sens = sens && !r.sFit.empty();
  MPI_Bcast(&sens, 1, MPI_INT, 0, comm);
  const bool window = eo.mode == "window";
  bool bound = false, converged = true; // an estimate at a bound (held there by the fit: its refit too), a fit stopped on a limit
  for (const auto &r : o.results) {
    converged = converged && r.converged;
    for (size_t i = 0; i < r.theta.size() && i < o.lower.size(); ++i) {
      const PetscReal tol = 1e-9 * PetscMax(PetscAbsReal(o.lower[i]), PetscAbsReal(o.upper[i]));
      bound = bound || r.theta[i] <= o.lower[i] + tol || r.theta[i] >= o.upper[i] - tol;
    }
  }
  if (eo.errorCheckRefit != "linearised") *why = "-error_check_refit full";
  else if (!window && eo.errorCheckIterate) *why = "-error_check_iterate";
  else if (o.results.empty()) *why = "no estimate";
  else if (o.skipped > 0) *why = "instants skipped (several in one step): the refits' instants may differ";
  else if (bound) *why = "an estimate at its bound";
  else if (!converged) *why = "a fit stopped without converging (its own step is not a discretisation change)";
  else if (o.names.size() != 1) *why = "more than one parameter (correlated parameters amplify the first order's error: (E, k_s) in one window 7.3 % against 12.2 % at dt/2)";
  else if (!sens) *why = "the fit kept no sensitivities (the one-step adjoint path)";
  else if (eo.instantState != "carried" || eo.stateE > 0) *why = "a reference trajectory (-per_instant_state)";
  else if (eo.xi > 0 || eo.xiLog > 0 || eo.xiW > 0 || eo.penalty > 0 || eo.morozovTau > 0) *why = "a regularisation or penalty";
  else if (o.steadyStart && HasChain(o)) *why = "a steady start along a chain (the chain's interval tangents start at t = 0, after the steady start)";
  else if (HasChain(o) && (window ? o.fitTimes.size() : o.results.size()) > 40) *why = "more than 40 instants along a chain (a tangent per instant: the cost grows with their square)";
  else return true;
  return false;
}

// The fit's chain of estimates: which record ran each interval (to instant j, in time order):
// per instant the estimate whose fit made that state, record j + m − 1 with a horizon of m
// instants (the last record for the final intervals); in window mode the window holding instant
// j. And each record's last instant; the instants' times.
struct Chain {
  std::vector<size_t>    runner, last;
  std::vector<PetscReal> times;
};

Chain ChainOf(const EstimateOutcome &o)
{
  const size_t K = o.results.size(), Hz = (size_t)std::max<PetscInt>(1, o.eo.horizon);
  Chain        c;
  if (o.eo.mode == "window") { // the windows' instants, times from the fit
    c.times.assign(o.fitTimes.begin(), o.fitTimes.end());
    size_t k = 0;
    for (size_t j = 0; j < c.times.size(); ++j) {
      while (k + 1 < K && c.times[j] > o.results[k].t * (1 + 1e-12)) ++k;
      c.runner.push_back(k);
      if (c.last.size() <= k) c.last.resize(k + 1);
      c.last[k] = j;
    }
    return c;
  }
  for (size_t j = 0; j < K; ++j) c.runner.push_back(std::min(j + Hz - 1, K - 1)), c.last.push_back(j), c.times.push_back(o.results[j].t);
  return c;
}

// The residual r = Bη − d at every fitted instant along the fit's chain of estimates (ChainOf),
// on the case the options database describes now (the fit's, or a refit's -dt or -dm_refine):
// one forward run, the chain's values as the window's schedule. res and wts (rank 0): one block of
// values per instant, in time order. tangents: also the chain's tangent of each interval's value
// (a parameter of its own that acts on that interval's steps only, carried to the end) at every
// instant, into T (rank 0: per instant, per interval, its block of values); no sensitivities else.
PetscErrorCode ChainRun(MPI_Comm comm, const EstimateOutcome &o, bool tangents, std::vector<double> &res, std::vector<double> &wts, std::vector<double> &T)
{
  FsiCase             fc;
  FsiStepper          fs;
  Measurements        meas;
  ObservationOperator obs;
  InstantMap          instants;
  PetscInt            offGrid, skipped;
  VecHandle           tmpl;
  lsq::WindowEval     ev;
  const Chain         chain = ChainOf(o);
  const std::vector<PetscReal> &times = chain.times;
  std::vector<std::vector<PetscReal>> theta;
  PetscMPIInt                         rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  for (size_t r : chain.runner) theta.push_back(o.results.at(r).theta);
  res.clear(), wts.clear(), T.clear();
  PetscCall(fc.Create(comm));
  PetscCall(ReadMeasurements(comm, o.eo.data, fc.disc.dim, fc.ph.T, &meas));
  meas.shift = o.shift; // surfaces: the fit's re-linearisation, kept (a refit's own differs by the defect's tangential motion: neglected, docs/inverse.md)
  PetscCall(obs.Setup(fc.disc, meas)); // (the values that depend on the geometry, on this mesh)
  PetscCall(fs.Setup(fc));
  BuildInstantMap(meas, fc.ph, &instants, &offGrid, &skipped);
  const size_t K = theta.size();
  PetscCheck(skipped == 0 && instants.size() == K, comm, PETSC_ERR_PLIB, "linearised refit: %d instants (%d skipped) where the fit had %d", (int)instants.size(), (int)skipped, (int)K);
  PetscCall(obs.CreateObservationVec(tmpl.out()));
  const PetscInt              P = fs.sys.numParameters();
  std::vector<lsq::Direction> combined(tangents ? K : 0, lsq::Direction{{0, 1.0}}); // each interval's stiffness (one piece)
  lsq::WindowProblem          prob(fc, fs, obs.Bw(), meas, instants, combined);
  PetscCall(prob.Setup(tmpl));
  std::vector<bool>                       active(P + combined.size(), false);
  std::vector<lsq::WindowProblem::Scheduled> schedule;
  std::vector<lsq::WindowProblem::Span>      spans(P, {0, 0, 0});
  PetscInt                                n0 = 0, j = 0;
  for (const auto &kv : instants) {
    PetscCheck(PetscAbsReal(times[j] - meas.times[kv.second.k]) <= 1e-9 * PetscMax(1.0, PetscAbsReal(times[j])), comm, PETSC_ERR_PLIB, "linearised refit: instant %d at t = %g, the fit's at %g", (int)j, (double)meas.times[kv.second.k], (double)times[j]);
    std::vector<PetscReal> x(theta[j]);
    x.resize(P + combined.size(), 0.0);
    schedule.push_back({n0, x});
    if (tangents) active[P + j] = true, spans.push_back({n0, kv.first, instants.rbegin()->first});
    n0 = kv.first, ++j;
  }
  prob.SetActive(active);
  prob.SetSchedule(schedule);
  if (tangents) prob.SetSpans(spans);
  prob.KeepSensitivities(tangents);
  PetscCall(prob.BeginWindow(0));
  PetscCall(prob.Evaluate(schedule.at(0).x, n0, ev));
  j = 0;
  for (const auto &kv : instants) { // (rank 0 holds the values; the others have none)
    std::vector<double> d, w;
    InstantData(meas, kv.second.k, d, w);
    const size_t nv = rank ? 0 : d.size(), m = P + combined.size();
    for (size_t l = 0; l < nv; ++l) res.push_back(ev.fit[j * nv + l] - d[l]), wts.push_back(w[l]);
    for (size_t e = 0; e < combined.size(); ++e) T.insert(T.end(), ev.sAll.begin() + (j * m + P + e) * nv, ev.sAll.begin() + (j * m + P + e + 1) * nv);
    ++j;
  }
  PetscFunctionReturn(0);
}

// beyond this relative change of an estimate the first-order change is not trusted: every
// refit is made in full (measured: docs/inverse.md "Linearised refits")
constexpr PetscReal kLinearisedMaxChange = 0.25;

// the fit's own chain run (ChainRun on the fit's case, with its chain tangents)
struct ChainFit {
  std::vector<double> res, wts, T; // rank 0
};

// A linearised refit with one option changed: the refined model's chain residuals against the
// fit's own, each record's change as above
// (largest: raised to the largest change relative to its estimate, |δθ/θ| for the stiffness and
// |δθ|/max(|θ|, its Laplace std) for an effect; infinite where a change is not finite or leaves
// its bounds; failed: why the linearisation does not apply, where it does not)
PetscErrorCode LinearisedRefitWith(MPI_Comm comm, const EstimateOutcome &o, const ChainFit &cf, const std::string &option, const std::string &value, Refit &f, PetscReal *largest, std::string *failed)
{
  const std::string dir = o.eo.dir + "/error_check_" + f.key;
  const size_t      K   = o.results.size();
  PetscMPIInt       rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(PetscPrintf(comm, "ifsi estimate: error check, %s linearised: one forward run along the fit's estimates, its defect through the fit's sensitivities (-error_check_refit full: a refit)\n", f.what.c_str()));
  OptionOverrides ov;
  PetscCall(ov.Set(option, value));
  const bool           perInstant = o.eo.mode != "window", tangents = !cf.T.empty() || perInstant;
  const Chain          chain      = ChainOf(o);
  std::vector<double>  resRef, wRef, none;
  const PetscErrorCode ierr = ChainRun(comm, o, false, resRef, wRef, none);
  PetscCall(ov.Restore());
  PetscCall(ierr);
  // per record (rank 0): H δθ = b − Σ_j C_j δθ_(j), H = Σ Sᵀ W S and b = Σ Sᵀ W (r − r⁺) over its
  // instants (the last nb of the chain up to its own: a horizon's, or the window's), C_j = Σ Sᵀ W
  // T_j of each chain interval j before them, whose state the refit's change δθ_(j) of the
  // estimate that ran it moved (per instant; the fit's chain tangents T)
  const size_t           m = o.names.size(), nInst = chain.times.size(), Hz = (size_t)std::max<PetscInt>(1, o.eo.horizon);
  const std::vector<double> &resFit = cf.res, &wts = cf.wts;
  std::vector<PetscReal> own(K * m, 0.0), delta(K * m, 0.0), gainChain(K, NAN);
  io::Json               coupling = io::Json::array(); // per record, C_j/H of each chain interval before it (rank 0)
  int                    bad = 0;
  if (!rank) {
    const size_t nv = nInst ? resFit.size() / nInst : 0;
    bad             = resRef.size() != resFit.size() || nv * nInst != resFit.size() || nv == 0 || (tangents && cf.T.size() != nInst * nInst * nv) || chain.last.size() != K;
    for (size_t l = 0; !bad && l < resRef.size(); ++l) bad = 3 * !std::isfinite(resRef[l]);
    for (size_t k = 0; !bad && k < K; ++k) {
      const std::vector<double> &s    = o.results[k].sFit;
      const size_t               nb   = s.size() / (m * nv); // instants of the record, ending at its own
      const size_t               last = chain.last[k];
      if ((bad = nb * m * nv != s.size() || nb == 0 || nb > last + 1)) break;
      std::vector<double> H(m * m, 0.0), b(m, 0.0), C(tangents ? last + 1 - nb : 0, 0.0); // C: per chain interval before the record's start (one parameter)
      for (size_t q = 0; q < nb; ++q)
        for (size_t l = 0; l < nv; ++l) {
          const size_t at = (last + 1 - nb + q) * nv + l;
          for (size_t i = 0; i < m; ++i) {
            const double si = s[(q * m + i) * nv + l] * wts[at];
            b[i] += si * (resFit[at] - resRef[at]);
            for (size_t p = 0; p < m; ++p) H[i * m + p] += si * s[(q * m + p) * nv + l];
          }
          for (size_t jc = 0; jc < C.size(); ++jc) C[jc] += s[q * nv + l] * wts[at] * cf.T[((last + 1 - nb + q) * nInst + jc) * nv + l];
        }
      if ((bad = 2 * !lsq::Solve(H, (int)m, b))) break; // b ← H⁻¹ b (H is kept)
      for (size_t i = 0; i < m; ++i) own[k * m + i] = delta[k * m + i] = b[i];
      std::vector<double> c;
      for (size_t jc = 0; jc < C.size(); ++jc) c.push_back(C[jc] / H[0]), delta[k] -= c.back() * delta[chain.runner[jc]]; // (a record before k: causal)
      if (!C.empty()) gainChain[k] = -C.back() / H[0];
      coupling.push_back(io::NumberList(c));
    }
  }
  PetscCallMPI(MPI_Bcast(&bad, 1, MPI_INT, 0, comm));
  PetscCheck(bad == 0 || bad >= 2, comm, PETSC_ERR_PLIB, "linearised refit %s: the refined model's residuals (%d values) or the sensitivities do not match the fit's (%d values, %d instants)", f.what.c_str(), (int)resRef.size(), (int)resFit.size(), (int)nInst);
  if (bad) { // the linearisation does not hold: the caller refits in full
    *failed = bad == 2 ? "the fit's Gauss-Newton matrix is singular at a record (a parameter its data do not see)" : "the refined model gave non-finite values along the fit";
    PetscFunctionReturn(0);
  }
  PetscCallMPI(MPI_Bcast(own.data(), (int)own.size(), MPIU_REAL, 0, comm));
  PetscCallMPI(MPI_Bcast(delta.data(), (int)delta.size(), MPIU_REAL, 0, comm));
  PetscCallMPI(MPI_Bcast(gainChain.data(), (int)gainChain.size(), MPIU_REAL, 0, comm));
  f.r = o, f.r.errorCheck = io::Json(), f.r.eo.dir = dir;
  for (auto &r : f.r.results) std::vector<double>().swap(r.sFit); // (the fit's: not the refit's)
  if (option == "-dt") f.r.dt = o.dt / 2;
  if (option == "-dm_refine") f.r.refine = std::stoi(value);
  std::vector<PetscReal> E, t;
  for (size_t k = 0; k < K; ++k) {
    EstimateRecord &r = f.r.results[k];
    for (size_t i = 0; i < m; ++i) {
      const PetscReal d = delta[k * m + i], th = r.theta[i] + d;
      const PetscReal rel = i < o.nStiffness ? d / r.theta[i] : d / PetscMax(PetscAbsReal(r.theta[i]), i < r.std.size() && std::isfinite(r.std[i]) ? r.std[i] : 0);
      const bool      inside = i >= o.lower.size() || (th >= o.lower[i] && th <= o.upper[i]);
      *largest = std::isfinite(rel) && inside ? PetscMax(*largest, PetscAbsReal(rel)) : INFINITY;
      r.theta[i] = th;
      E.push_back(th);
    }
    f.perRecord.push_back((r.theta[0] - o.results[k].theta[0]) / o.results[k].theta[0]);
    t.push_back(r.t);
  }
  if (K < 2) f.perRecord.clear();
  // what it did, for the refit's own directory (written once every refit is accepted)
  f.linearised = {{"refit", f.what}, {"method", "linearised"}, {"option", option}, {"value", value}, {"parameters", o.names}, {"t", io::NumberList(t)}, {"theta", io::NumberList(E)},
                  {"change", io::NumberList(delta)}, {"own_change", io::NumberList(own)}, {"inherited_gain_chain", io::NumberList(gainChain)},
                  {"chain_coupling", coupling}, {"horizon", perInstant ? (PetscInt)Hz : 0},
                  {"note", "per record its parameters' values; change_k = own_change_k - sum_j chain_coupling_k[j] change_(j + horizon - 1) over the chain intervals j before record k (per instant, through the fit's chain tangents; inherited_gain_chain: minus the last interval's coupling); own_change from the defect along the fit's chain (docs/inverse.md, Linearised refits)"}};
  PetscFunctionReturn(0);
}

// A refit's directory holds what its method made: a linearised refit's record, or (removed here
// before a linearised one is written) a full refit's summary; the other's files from an earlier
// run in the same directory are removed
PetscErrorCode WriteRefitRecord(MPI_Comm comm, const std::string &dir, const Refit &f, bool linearised)
{
  PetscMPIInt rank;
  int         failed = 0; // one error on every rank
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (linearised) PetscCall(MakeOutputDirectory(comm, dir));
  PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
  if (!rank) {
    if (linearised) {
      for (const char *stale : {"estimate.json", "estimate.h5", "fit.h5", "estimate.partial.json"}) unlink((dir + "/" + stale).c_str());
      failed = io::WriteTextFile(dir + "/linearised_refit.json", f.linearised.dump(2) + "\n") != 0;
    } else unlink((dir + "/linearised_refit.json").c_str());
  }
  PetscCall(PetscPopErrorHandler());
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot write %s/linearised_refit.json", dir.c_str());
  PetscFunctionReturn(0);
}

// the JSON block of a refit and its part of the summary line
io::Json RefitJson(const EstimateOutcome &o, const Refit &f, std::string &line)
{
  const PetscReal        E = o.ThetaMean()[0], Ef = f.r.ThetaMean()[0];
  io::Json j = {{"refit", f.what}, {"dt", f.r.dt}, {"dm_refine", f.r.refine}, {"E_mean", io::Number(Ef)}, {"theta_mean", io::NumberList(f.r.ThetaMean())}, {"change", io::Number(Ef - E)}, {"relative_change", io::Number((Ef - E) / E)}, {"output_dir", o.eo.dir + "/error_check_" + f.key}};
  line += "  " + f.what + ": " + Format("%+.3f %%", 100 * (Ef - E) / E);
  { // the effects fitted with E (-effects): their changes too, in their units
    const std::vector<PetscReal> th = o.ThetaMean(), thf = f.r.ThetaMean();
    std::string eff;
    for (size_t i = o.nStiffness; i < th.size() && i < thf.size(); ++i) eff += (eff.empty() ? "" : ", ") + o.names[i] + " " + Format("%+.4g", thf[i] - th[i]);
    if (!eff.empty()) line += " [" + eff + "]";
  }
  if (!f.perRecord.empty()) {
    size_t w = 0;
    for (size_t k = 0; k < f.perRecord.size(); ++k)
      if (PetscAbsReal(f.perRecord[k]) > PetscAbsReal(f.perRecord[w])) w = k;
    j["relative_change_per_record"] = io::NumberList(f.perRecord);
    j["worst_record"]               = {{"t", o.results[w].t}, {"relative_change", io::Number(f.perRecord[w])}};
    line += std::string(" (per ") + (o.eo.mode == "window" ? "window" : "instant") + ": worst " + Format("%+.2f %%", 100 * f.perRecord[w]) + " at t = " + Format("%g", o.results[w].t) + ")";
  }
  return j;
}

// The h part of the error bar. With the coarser level of the mesh hierarchy (the base mesh
// refined at least once) the three fits 2h, h, h/2 give an observed order and a Richardson
// estimate of E's spatial error (include/ifsi/richardson.hpp); without it, or where the changes
// do not shrink monotonically, the order is not established and the larger change is the bar.
// The same rule per record into barPerRecord (relative; empty when the refits' records differ).
io::Json SpatialOrder(const EstimateOutcome &o, const Refit &fine, const Refit *coarse, PetscReal &bar, std::vector<PetscReal> &barPerRecord, std::string &line)
{
  const PetscReal        E = o.ThetaMean()[0], Ef = fine.r.ThetaMean()[0];
  io::Json j;
  barPerRecord.clear();
  if (!coarse) {
    for (PetscReal c : fine.perRecord) barPerRecord.push_back(PetscAbsReal(c));
    bar = PetscAbsReal(Ef - E);
    j   = {{"established", false}, {"why", "no coarser mesh: the base mesh is not a refinement (give it as -dm_refine >= 1 of a coarser one for an order)"}};
    line += "  h order: not established (no coarser level)";
    return j;
  }
  const PetscReal     Ec = coarse->r.ThetaMean()[0];
  const ObservedOrder p  = ObserveOrder(Ec, E, Ef);
  bar                    = p.established ? PetscAbsReal(p.error) : PetscMax(PetscAbsReal(Ef - E), PetscAbsReal(E - Ec));
  j                      = {{"established", p.established}, {"order", io::Number(p.order)}, {"richardson_limit", io::Number(p.limit)}, {"error_estimate", io::Number(p.error)}, {"relative_error_estimate", io::Number(p.error / E)}};
  if (!p.established) j["why"] = p.why;
  line += p.established ? "  h order " + Format("%.2f", p.order) + ", Richardson error of E " + Format("%+.3f %%", 100 * p.error / E) : "  h order: not established (" + p.why + ")";
  if (!fine.perRecord.empty() && coarse->perRecord.size() == fine.perRecord.size()) {
    std::vector<PetscReal> orders, errors;
    for (size_t k = 0; k < fine.perRecord.size(); ++k) { // relative to each record's E: q = 1 + change
      const ObservedOrder pk = ObserveOrder(1 + coarse->perRecord[k], 1.0, 1 + fine.perRecord[k]);
      orders.push_back(pk.order), errors.push_back(pk.error);
      barPerRecord.push_back(pk.established ? PetscAbsReal(pk.error) : PetscMax(PetscAbsReal(fine.perRecord[k]), PetscAbsReal(coarse->perRecord[k])));
    }
    j["order_per_record"] = io::NumberList(orders), j["relative_error_estimate_per_record"] = io::NumberList(errors);
  }
  return j;
}

// Per-instant mode: is the sequence's spread within its noise stds and each instant's own
// discretisation bar together? The bar of record k is its Δt/2 change (dtRel) or its h bar (hRel,
// SpatialOrder's per record; null without -error_check_h), whichever is larger: the rule of the
// estimate's own bar, per record. A discretisation error is
// a smooth bias, not noise, but it is what the refits say each E may be off by; a spread beyond
// both is a model error no refinement removes (ifsi diagnose names such effects).
PetscErrorCode SequenceVerdict(MPI_Comm comm, const EstimateOutcome &o, const std::vector<PetscReal> &dtRel, const std::vector<PetscReal> *hRel, io::Json &check)
{
  const auto &res = o.results;
  PetscFunctionBeginUser;
  if (o.eo.mode != "per-instant" || !o.haveSigma || o.eo.sequenceChi2Warn <= 0) PetscFunctionReturn(0);
  const SequenceSpread noiseOnly = SequenceChi2(res);
  if (!std::isfinite(noiseOnly.chi2)) PetscFunctionReturn(0);
  if (dtRel.size() != res.size() || (hRel && hRel->size() != res.size())) { // the refits' records differ (skipped instants): the noise stds alone
    if (noiseOnly.chi2 > o.eo.sequenceChi2Warn) PetscCall(WarnSequenceSpread(comm, o.names[0], noiseOnly, "; the refits' instants differ, so no per-instant discretisation bar"));
    PetscFunctionReturn(0);
  }
  std::vector<PetscReal> bar(res.size());
  for (size_t k = 0; k < res.size(); ++k) bar[k] = PetscMax(PetscAbsReal(dtRel[k]), hRel ? (*hRel)[k] : 0) * PetscAbsReal(res[k].theta[0]);
  const SequenceSpread both = SequenceChi2(res, &bar);
  if (!std::isfinite(both.chi2)) PetscFunctionReturn(0); // fewer than two finite bars: nothing to judge
  const bool ok = both.chi2 <= o.eo.sequenceChi2Warn;
  check["sequence_with_discretisation"] = {{"chi2_per_instant", io::Number(both.chi2)}, {"spread_over_bars", io::Number(std::sqrt(both.chi2))}, {"chi2_per_instant_noise_only", io::Number(noiseOnly.chi2)},
                                           {"discretisation_bar_per_record", io::NumberList(bar)}, {"weighted_mean", io::Number(both.weightedMean)}, {"weighted_mean_std", io::Number(both.weightedMeanStd)},
                                           {"warn_above", o.eo.sequenceChi2Warn}, {"consistent", ok}};
  if (ok)
    PetscCall(PetscPrintf(comm, "ifsi estimate: the per-instant %s spread is within its noise and discretisation bars (chi^2 per instant %.3g; %.3g against the noise stds alone: the rest is each instant's discretisation error, measured by the refits)\n",
                          o.names[0].c_str(), (double)both.chi2, (double)noiseOnly.chi2));
  else
    PetscCall(PetscPrintf(comm, "ifsi estimate: WARNING: the per-instant %s spread is %.3g times its noise and discretisation bars (chi^2 per instant %.3g; %.3g against the noise stds alone): a model error the refits do not hold (ifsi diagnose); one %s per window: -estimate_mode window\n",
                          o.names[0].c_str(), (double)std::sqrt(both.chi2), (double)both.chi2, (double)noiseOnly.chi2, o.names[0].c_str()));
  PetscFunctionReturn(0);
}

// -error_check: the discretisation error bar of the estimate. Refit from the estimate with Δt/2
// and on the mesh refined once (and, when the mesh is itself a refinement, on the coarser level):
// the changes of E are what the fit's own discretisation moves it by; the Δt part is taken at the
// change (the scheme's order is known: verification §11), the h part at its Richardson estimate
// when an order is observed. Reported beside the noise std (Laplace) and χ² per datum.
} // namespace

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
  io::Json               check;
  std::vector<PetscReal> hBarPerRecord; // relative, per record (SpatialOrder)
  const bool             coarser = o.eo.errorCheckH && o.refine >= 1;
  const std::string      dtValue = Format("%.17g", o.dt / 2), hHalfValue = std::to_string(o.refine + 1), hDoubleValue = std::to_string(o.refine - 1);
  Refit                  dtHalf("dt_half", "dt/2"), hHalf("h_half", "h/2 (-dm_refine " + hHalfValue + ")"), hDouble("h_double", "2h (-dm_refine " + hDoubleValue + ")");
  // every refit the same way (the observed order compares them): linearised where it applies and
  // where every change it finds is within its range, else all of them in full
  std::string why;
  bool        linearised = LinearisedRefitApplies(comm, o, &why);
  if (linearised) {
    ChainFit  cf; // the fit's own chain residuals and tangents
    PetscReal largest = 0;
    PetscCall(ChainRun(comm, o, HasChain(o), cf.res, cf.wts, cf.T)); // (one window: no chain tangents)
    const auto within = [&]() { return why.empty() && largest <= kLinearisedMaxChange; };
    PetscCall(LinearisedRefitWith(comm, o, cf, "-dt", dtValue, dtHalf, &largest, &why));
    if (o.eo.errorCheckH && within()) PetscCall(LinearisedRefitWith(comm, o, cf, "-dm_refine", hHalfValue, hHalf, &largest, &why));
    if (coarser && within()) PetscCall(LinearisedRefitWith(comm, o, cf, "-dm_refine", hDoubleValue, hDouble, &largest, &why));
    if (!within()) {
      if (why.empty()) why = std::isfinite(largest) ? "a linearised change of " + Format("%.3g", 100 * largest) + " % of an estimate, beyond the first order's range (" + Format("%g", 100 * kLinearisedMaxChange) + " %)" : "a linearised change not finite or beyond its parameter's bounds";
      linearised = false, dtHalf = Refit("dt_half", "dt/2"), hHalf = Refit("h_half", hHalf.what), hDouble = Refit("h_double", hDouble.what);
    }
  }
  if (!linearised) {
    if (o.eo.errorCheckRefit == "linearised") PetscCall(PetscPrintf(comm, "ifsi estimate: error check by full refits (%s)\n", why.c_str()));
    PetscCall(RefitWith(comm, o, "-dt", dtValue, dtHalf));
    if (o.eo.errorCheckH) PetscCall(RefitWith(comm, o, "-dm_refine", hHalfValue, hHalf));
    if (coarser) PetscCall(RefitWith(comm, o, "-dm_refine", hDoubleValue, hDouble));
  }
  for (const Refit *f : {&dtHalf, &hHalf, &hDouble})
    if (f == &dtHalf || (f == &hHalf && o.eo.errorCheckH) || (f == &hDouble && coarser)) PetscCall(WriteRefitRecord(comm, o.eo.dir + "/error_check_" + f->key, *f, linearised));
  check["refit_method"] = linearised ? "linearised" : "full";
  check["dt_half"]      = RefitJson(o, dtHalf, line);
  worst                 = PetscAbsReal(dtHalf.r.ThetaMean()[0] - E);
  if (o.eo.errorCheckH) {
    check["h_half"] = RefitJson(o, hHalf, line);
    if (coarser) check["h_double"] = RefitJson(o, hDouble, line);
    PetscReal hBar = 0;
    check["h_order"] = SpatialOrder(o, hHalf, coarser ? &hDouble : nullptr, hBar, hBarPerRecord, line);
    worst            = PetscMax(worst, hBar);
  }
  const bool discLimited = worst > noise;
  check["noise_std"]            = io::Number(noise);
  check["discretisation_error"] = io::Number(worst);
  check["limited_by"]           = discLimited ? "discretisation" : "noise";
  o.errorCheck                  = check;
  const io::Json chi2 = SummaryJson(o)["chi2_per_datum"];
  PetscCall(PetscPrintf(comm, "ifsi estimate: E = %.6e; noise std (Laplace) %.3f %%; discretisation (change on refitting)%s; chi2 per datum %s: %s limits this estimate\n", (double)E, (double)(100 * noise / E), line.c_str(),
                        chi2.is_null() ? "n/a (no sigma in the data)" : Format("%.3g", chi2.get<double>()).c_str(), discLimited ? "discretisation, not noise," : "noise"));
  PetscCall(SequenceVerdict(comm, o, dtHalf.perRecord, o.eo.errorCheckH ? &hBarPerRecord : nullptr, check));
  o.errorCheck = check;
  PetscCall(WriteSummary(comm, o.eo.dir + "/estimate.json", o));
  PetscFunctionReturn(0);
}


} // namespace ifsi
