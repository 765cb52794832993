// `ifsi diagnose` (DESIGN.md §5, docs/diagnose.md): fit the current model over the whole
// measurement window, compare the misfit with the noise, map the residual, test every candidate
// effect of the library at the fit (score test with the fitted parameters refitted), add the
// winner if it is significant, refit jointly, repeat. Writes report.json, report.md and the
// residual maps (residual_round<r>.h5); scripts/plot_diagnose.py draws the PNGs.
#include "ifsi/diagnose.hpp"

#include "fit.hpp"
#include "noise.hpp"
#include "report.hpp"

#include "ifsi/observation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <sstream>

namespace ifsi {

namespace {

using namespace diagnose;

struct DiagnoseOptions {
  std::string              data, dir = "ifsi-diagnose";
  PetscReal                E0 = -1, Emin = 1e3, Emax = 1e9, alpha = 0.01, noiseStd = -1, confound = 0.95, identifiable = 0.01, minShare = 0.25, locationLevel = 0.95;
  PetscInt                 maxRounds = 3, maxIt = 30;
  bool                     defectH = true, defectDt = true; // -diagnose_defect h,dt
  PetscBool                plots = PETSC_TRUE;              // -diagnose_plots
  PetscBool                taylor = PETSC_FALSE;            // -diagnose_taylor_test
};

PetscErrorCode ReadDiagnoseOptions(MPI_Comm comm, PetscReal Edefault, DiagnoseOptions &o)
{
  char      data[PETSC_MAX_PATH_LEN] = "", dir[PETSC_MAX_PATH_LEN], defect[64] = "h,dt";
  PetscBool set, noiseSet;
  PetscFunctionBeginUser;
  o.E0 = Edefault;
  PetscCall(PetscStrncpy(dir, o.dir.c_str(), sizeof(dir)));
  PetscOptionsBegin(comm, "", "Diagnosis options", "ifsi");
  PetscCall(PetscOptionsString("-data", "measured displacement (HDF5, as for ifsi estimate)", "", data, data, sizeof(data), &set));
  PetscCall(PetscOptionsString("-output_dir", "directory for report.json, report.md and the residual files", "", dir, dir, sizeof(dir), NULL));
  PetscCall(PetscOptionsReal("-E0", "initial E (default: -E of the case)", "", o.E0, &o.E0, NULL));
  PetscCall(PetscOptionsReal("-E_min", "lower bound of E", "", o.Emin, &o.Emin, NULL));
  PetscCall(PetscOptionsReal("-E_max", "upper bound of E", "", o.Emax, &o.Emax, NULL));
  PetscCall(PetscOptionsReal("-diagnose_alpha", "significance level of the score tests (Bonferroni over the candidates of a round)", "", o.alpha, &o.alpha, NULL));
  PetscCall(PetscOptionsReal("-noise_std", "noise std of the data (default: sigma from the data file, else estimated from the data)", "", o.noiseStd, &o.noiseStd, &noiseSet));
  PetscCall(PetscOptionsReal("-diagnose_confounding_cosine", "projected cosine above which two candidates count as confounded", "", o.confound, &o.confound, NULL));
  PetscCall(PetscOptionsReal("-diagnose_identifiable_share", "least share of a candidate's sensitivity not explained by the fitted ones", "", o.identifiable, &o.identifiable, NULL));
  PetscCall(PetscOptionsReal("-diagnose_min_share", "least predicted share of the misfit above the noise for a candidate to be added", "", o.minShare, &o.minShare, NULL));
  PetscCall(PetscOptionsReal("-diagnose_location_level", "confidence level of a located effect's set of plausible runs", "", o.locationLevel, &o.locationLevel, NULL));
  PetscCall(PetscOptionsInt("-diagnose_max_rounds", "rounds of add-and-refit", "", o.maxRounds, &o.maxRounds, NULL));
  PetscCall(PetscOptionsInt("-diagnose_max_it", "iterations per fit (the bounded least-squares solver)", "", o.maxIt, &o.maxIt, NULL));
  PetscCall(PetscOptionsBool("-diagnose_plots", "draw the round figures (scripts/plot_diagnose.py)", "", o.plots, &o.plots, NULL));
  PetscCall(PetscOptionsBool("-diagnose_taylor_test", "check the window sensitivities of every parameter (Taylor remainders) and stop", "", o.taylor, &o.taylor, NULL));
  PetscCall(PetscOptionsString("-diagnose_defect", "discretisation defect check: h, dt, h,dt or none", "", defect, defect, sizeof(defect), NULL));
  PetscOptionsEnd();
  PetscCheck(set && data[0], comm, PETSC_ERR_USER_INPUT, "ifsi diagnose needs -data FILE.h5 (the measured displacement)");
  o.data = data, o.dir = dir;
  PetscCheck(o.minShare >= 0 && o.minShare <= 1, comm, PETSC_ERR_USER_INPUT, "-diagnose_min_share must be in [0, 1]");
  PetscCheck(o.Emin > 0 && o.Emin < o.Emax, comm, PETSC_ERR_USER_INPUT, "need 0 < E_min < E_max (got %g, %g)", (double)o.Emin, (double)o.Emax);
  PetscCheck(o.E0 >= o.Emin && o.E0 <= o.Emax, comm, PETSC_ERR_USER_INPUT, "-E0 %g is outside [E_min, E_max]", (double)o.E0);
  PetscCheck(o.alpha > 0 && o.alpha < 1, comm, PETSC_ERR_USER_INPUT, "-diagnose_alpha must be in (0, 1)");
  PetscCheck(o.locationLevel > 0 && o.locationLevel < 1, comm, PETSC_ERR_USER_INPUT, "-diagnose_location_level must be in (0, 1)");
  PetscCheck(!noiseSet || (std::isfinite(o.noiseStd) && o.noiseStd > 0), comm, PETSC_ERR_USER_INPUT, "-noise_std must be positive");
  PetscCheck(o.confound > 0 && o.confound < 1, comm, PETSC_ERR_USER_INPUT, "-diagnose_confounding_cosine must be in (0, 1)");
  PetscCheck(o.maxRounds >= 0 && o.maxIt > 0, comm, PETSC_ERR_USER_INPUT, "-diagnose_max_rounds must be >= 0 and -diagnose_max_it > 0");
  o.defectH = o.defectDt = false;
  for (const std::string &k : SplitList(defect)) {
    PetscCheck(k == "h" || k == "dt" || k == "none", comm, PETSC_ERR_USER_INPUT, "-diagnose_defect takes h, dt, h,dt or none (got '%s')", k.c_str());
    o.defectH |= k == "h", o.defectDt |= k == "dt";
  }
  PetscFunctionReturn(0);
}

// -effects: the candidates (all of the library by default). The stepper reads the same option
// to build their affine pieces, so the default is written into the options database first.
PetscErrorCode SetCandidateList(MPI_Comm comm, std::vector<std::string> *names)
{
  PetscBool set;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsHasName(NULL, NULL, "-effects", &set));
  if (!set) {
    std::string all;
    std::vector<std::string> library;
    PetscCall(EffectLibrary(&library));
    // on the membrane (paper eq. 6.1) a tissue support on Σ is the wall's own Robin term: k_s n·η
    // is E β η̂ and c_s n·∂_tη is E_v β ∂_tη̂ for constant β (projected cosine 1): left out of the
    // default list (listed in -effects, they are tested, on -tissue_boundary interface)
    char      wall[64] = "";
    PetscBool wset;
    PetscCall(PetscOptionsGetString(NULL, NULL, "-wall_model", wall, sizeof(wall), &wset));
    const bool membrane = wset && std::string(wall) == "membrane";
    for (const std::string &n : library) {
      bool        ok;
      std::string why;
      PetscCall(EffectApplies(comm, n, &ok, &why));
      if (!ok) PetscCall(PetscPrintf(comm, "ifsi diagnose: candidate %s left out: %s\n", n.c_str(), why.c_str()));
      if (ok && !(membrane && n.rfind("tissue_", 0) == 0)) all += (all.empty() ? "" : ",") + n;
    }
    PetscCall(PetscOptionsSetValue(NULL, "-effects", all.c_str()));
  }
  PetscCall(ReadEffectList(comm, names));
  PetscCheck(!names->empty(), comm, PETSC_ERR_USER_INPUT, "-effects is empty: ifsi diagnose needs at least one candidate effect");
  PetscFunctionReturn(0);
}

ParameterSpace MakeSpace(const FsiStepper &fs, const DiagnoseOptions &o)
{
  ParameterSpace ps;
  for (const std::string &n : fs.par.names) ps.names.push_back(n), ps.scale.push_back(o.E0), ps.lo.push_back(o.Emin), ps.hi.push_back(o.Emax), ps.nullAtBound.push_back(false), ps.group.push_back(-1);
  for (size_t e = 0; e < fs.effects.size(); ++e) {
    const EffectInfo &in = fs.effects[e].info;
    for (const std::string &n : fs.effects[e].names) {
      const bool relToE = in.relativeToE; // E + δE_j stays positive
      ps.names.push_back(n), ps.scale.push_back(in.scale), ps.nullAtBound.push_back(in.nullAtBound), ps.group.push_back((int)e);
      ps.lo.push_back(relToE ? -0.9 * o.E0 : in.lower), ps.hi.push_back(relToE ? 10 * o.E0 : in.upper);
    }
  }
  return ps;
}

std::vector<int> IndicesOf(const ParameterSpace &ps, int group)
{
  std::vector<int> idx;
  for (size_t i = 0; i < ps.group.size(); ++i)
    if (ps.group[i] == group) idx.push_back((int)i);
  return idx;
}

// the linearised per-instant estimate of the first parameter at the window fit:
// E_k = E − g_k/H_k ± 1/√H_k, and its drift (weighted slope in time, z-score) and scatter
Drift PerInstantDrift(const WindowEval &ev, PetscReal E)
{
  Drift  d;
  double sw = 0, st = 0, sE = 0;
  for (size_t k = 0; k < ev.hInst.size() && k < ev.fitTimes.size(); ++k) {
    if (!(ev.hInst[k] > 0)) continue;
    d.t.push_back(ev.fitTimes[k]), d.E.push_back(E - ev.gInst[k] / ev.hInst[k]), d.std.push_back(1 / std::sqrt(ev.hInst[k]));
  }
  for (size_t k = 0; k < d.t.size(); ++k) {
    const double w = 1 / (d.std[k] * d.std[k]);
    sw += w, st += w * d.t[k], sE += w * d.E[k];
  }
  if (d.t.size() < 3) return d;
  const double tm = st / sw, Em = sE / sw;
  double       stt = 0, stE = 0;
  for (size_t k = 0; k < d.t.size(); ++k) {
    const double w = 1 / (d.std[k] * d.std[k]);
    stt += w * (d.t[k] - tm) * (d.t[k] - tm), stE += w * (d.t[k] - tm) * (d.E[k] - Em);
    d.scatter += w * (d.E[k] - Em) * (d.E[k] - Em) / (d.t.size() - 1);
  }
  d.slope = stE / stt, d.slopeStd = 1 / std::sqrt(stt);
  return d;
}

// the data instant of a fitted time (nt if none)
PetscInt DataInstant(const Measurements &meas, PetscReal t)
{
  PetscInt k = 0;
  while (k < meas.nt && std::abs(meas.times[k] - t) > 1e-12 * std::max(1.0, std::abs(meas.times[k]))) ++k;
  return k;
}

// the normalised residual (Bη − d)/σ at every datum of the window, where and when it concentrates
PetscErrorCode ResidualMap(MPI_Comm comm, const Measurements &meas, const WindowEval &ev, const std::string &path, ResidualSummary &rs)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  rs.file = path.substr(path.find_last_of('/') + 1);
  if (rank) PetscFunctionReturn(0);
  const PetscInt      np = meas.np, dim = meas.ncomp, nk = (PetscInt)ev.fitTimes.size(); // dim: values per point
  std::vector<double> r(nk * np * dim, 0.0), perT(nk, 0.0), perP(np, 0.0);
  for (PetscInt k = 0; k < nk; ++k) {
    const PetscInt kd = DataInstant(meas, ev.fitTimes[k]);
    for (PetscInt i = 0; i < np && kd < meas.nt; ++i) {
      const double w = meas.weight[kd * np + i];
      for (PetscInt c = 0; c < dim; ++c) {
        const double v = (ev.fit[(k * np + i) * dim + c] - meas.disp[(kd * np + i) * dim + c]) * std::sqrt(w);
        r[(k * np + i) * dim + c] = v;
        perT[k] += v * v, perP[i] += v * v;
      }
    }
  }
  double total = 0;
  for (double v : perT) total += v;
  const size_t kMax = std::max_element(perT.begin(), perT.end()) - perT.begin(), iMax = std::max_element(perP.begin(), perP.end()) - perP.begin();
  rs.worstTime = nk ? ev.fitTimes[kMax] : 0, rs.worstTimeShare = total > 0 ? perT[kMax] / total : 0;
  rs.worstPoint.assign(meas.points.begin() + iMax * meas.dim, meas.points.begin() + (iMax + 1) * meas.dim);
  rs.timeProfile.assign(perT.begin(), perT.end());
  for (double &v : rs.timeProfile) v /= std::max<PetscInt>(1, np * dim);
  // the share of the misfit in the worst tenth of the points (1/10 for a uniform residual)
  std::vector<double> sorted(perP);
  std::sort(sorted.rbegin(), sorted.rend());
  double top = 0;
  for (size_t i = 0; i < std::max<size_t>(1, sorted.size() / 10); ++i) top += sorted[i];
  rs.worstTenthShare = total > 0 ? top / total : 0;
  PetscCall(WriteObservationFile(path, meas.dim, meas.points, meas.normals, ev.fitTimes, r, {{"normalised_residual", 1.0}}, nullptr, meas.kind));
  PetscFunctionReturn(0);
}

// The model's discretisation defect at θ, B η(θ) on the refined case (-dm_refine + 1: refineH, or
// Δt/2: halveDt) minus B η(θ) on the case itself, at the fitted instants (rank 0). Subtracted from
// the data, it leaves what the case's own discretisation would see: the candidates then compete
// for the physics, not for the discretisation error (which a score test on a coarse model readily
// takes for an effect: docs/diagnose.md).
PetscErrorCode DiscretisationDefect(MPI_Comm comm, const Physics &ph, const Measurements &meas, const std::vector<PetscReal> &theta, const std::vector<Direction> &combined, const WindowEval &coarse, bool refineH, bool halveDt, std::vector<double> &defect)
{
  OptionOverrides ov;
  PetscFunctionBeginUser;
  defect.assign(coarse.fit.size(), 0.0);
  if (!refineH && !halveDt) PetscFunctionReturn(0);
  if (refineH) {
    PetscInt  refine = 0;
    PetscBool set;
    PetscCall(PetscOptionsGetInt(NULL, NULL, "-dm_refine", &refine, &set));
    PetscCall(ov.Set("-dm_refine", std::to_string(refine + 1)));
  }
  if (halveDt) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.17g", (double)(ph.dt / 2));
    PetscCall(ov.Set("-dt", buf));
  }
  PetscErrorCode ierr = 0;
  {
    FsiCase             fc;
    FsiStepper          fs;
    ObservationOperator obs;
    Measurements        fm(meas); // its values on the refined model's geometry (surface, diameter)
    InstantMap          instants;
    PetscInt            offGrid, skipped;
    VecHandle           tmpl;
    WindowEval          ev;
    ierr = [&]() -> PetscErrorCode {
      PetscFunctionBeginUser;
      PetscCall(fc.Create(comm));
      PetscCall(fs.Setup(fc));
      PetscCall(obs.Setup(fc.disc, fm));
      BuildInstantMap(meas, fc.ph, &instants, &offGrid, &skipped);
      // the coarse fit's instants only (at Δt/2 data sampled finer than Δt give more of them)
      for (auto it = instants.begin(); it != instants.end();)
        it = std::find(coarse.fitTimes.begin(), coarse.fitTimes.end(), meas.times[it->second.k]) == coarse.fitTimes.end() ? instants.erase(it) : std::next(it);
      PetscCheck(!instants.empty(), comm, PETSC_ERR_PLIB, "refined model: none of the fitted instants");
      PetscCall(obs.CreateObservationVec(tmpl.out()));
      WindowProblem fine(fc, fs, obs.Bw(), fm, instants, combined); // the same pieces (effects, patches by position)
      PetscCall(fine.Setup(tmpl));
      PetscCall(fine.BeginWindow(0));
      fine.SetActive(std::vector<bool>(theta.size(), false));
      PetscCall(fine.Evaluate(theta, instants.rbegin()->first, ev));
      PetscFunctionReturn(0);
    }();
    { // every rank reaches this (an error on one rank, or fitted values that live on rank 0 only, must not leave the others waiting)
      int bad = ierr != 0 || ev.fit.size() != coarse.fit.size() || ev.fitTimes != coarse.fitTimes, anyBad = 0;
      if (MPI_Allreduce(&bad, &anyBad, 1, MPI_INT, MPI_MAX, comm)) ierr = ierr ? ierr : PETSC_ERR_MPI;
      if (!ierr && anyBad) ierr = PetscError(comm, __LINE__, PETSC_FUNCTION_NAME, __FILE__, PETSC_ERR_PLIB, PETSC_ERROR_INITIAL, "refined model: %d fitted values at %d instants, expected %d at %d (or it failed on another rank)", (int)ev.fit.size(), (int)ev.fitTimes.size(), (int)coarse.fit.size(), (int)coarse.fitTimes.size());
      for (size_t i = 0; !ierr && i < defect.size(); ++i) defect[i] = ev.fit[i] - coarse.fit[i];
      // where the values depend on the geometry, the refined model sees other data: its residual,
      // not only its prediction, is what the coarse data are corrected to
      const size_t nv = (size_t)meas.np * meas.ncomp;
      for (size_t k = 0; !ierr && meas.meshDependent() && k < coarse.fitTimes.size(); ++k) {
        const PetscInt kd = DataInstant(meas, coarse.fitTimes[k]);
        for (size_t j = 0; kd < meas.nt && j < nv && (k + 1) * nv <= defect.size(); ++j) defect[k * nv + j] -= fm.disp[kd * nv + j] - meas.disp[kd * nv + j];
      }
    }
  }
  PetscCall(ov.Restore());
  PetscCall(ierr);
  PetscFunctionReturn(0);
}

// data minus the defect (rank 0 holds the fitted values, in the instants' order)
Measurements CorrectedData(const Measurements &meas, const WindowEval &ev, const std::vector<double> &defect)
{
  Measurements   c(meas);
  const PetscInt np = meas.np, dim = meas.ncomp; // values per point
  for (size_t k = 0; k < ev.fitTimes.size(); ++k) {
    const PetscInt kd = DataInstant(meas, ev.fitTimes[k]);
    for (PetscInt j = 0; j < np * dim && kd < meas.nt && (k + 1) * np * dim <= defect.size(); ++j) c.disp[kd * np * dim + j] -= defect[k * np * dim + j];
  }
  return c;
}

// A located effect (stiffness patches): the scan over the contiguous runs of its patches along
// each side and along all sides together, each run one combined parameter (ScanRuns); the best
// identifiable run is the candidate, its p Bonferroni-corrected over the runs scanned, and the runs
// within the χ²₂ quantile of its T (a likelihood-ratio set for the run's two ends) say how well
// the data place it.
CandidateResult ScanLocated(const Effect &eff, const std::vector<int> &C, const Projected &pr, double chi2, const DiagnoseOptions &o)
{
  const PatchLayout &lay = eff.patches;
  CandidateResult    c;
  c.located = true;
  // lanes: each side's bins in axial order, then every group's sides at once (a group with several
  // sides: the mesh's axis, or one region of -stiffness_patches_regions with its own axis)
  const size_t     S = lay.sides.size(), G = lay.groups.size();
  std::vector<int> K(G, 0), nSides(G, 0), laneGroup, groupLane(G, -1);
  for (size_t j = 0; j < C.size(); ++j) K[lay.group[lay.side[j]]] = std::max(K[lay.group[lay.side[j]]], lay.bin[j] + 1);
  std::vector<std::vector<double>> bx0(G), bx1(G); // each group's bin extents along its coordinate
  for (size_t g = 0; g < G; ++g) bx0[g].assign(K[g], INFINITY), bx1[g].assign(K[g], -INFINITY);
  for (size_t j = 0; j < C.size(); ++j) {
    const int g = lay.group[lay.side[j]];
    bx0[g][lay.bin[j]] = std::min(bx0[g][lay.bin[j]], lay.x0[j]), bx1[g][lay.bin[j]] = std::max(bx1[g][lay.bin[j]], lay.x1[j]);
  }
  std::vector<std::string> laneNames(lay.sides);
  for (size_t s = 0; s < S; ++s) laneGroup.push_back(lay.group[s]), ++nSides[lay.group[s]];
  for (size_t g = 0; g < G; ++g)
    if (nSides[g] > 1) groupLane[g] = (int)laneNames.size(), laneNames.push_back(lay.AllSides((int)g)), laneGroup.push_back((int)g);
  std::vector<std::vector<std::vector<int>>> lanes(laneNames.size());
  for (size_t l = 0; l < lanes.size(); ++l) lanes[l].resize(K[laneGroup[l]]);
  for (size_t j = 0; j < C.size(); ++j) {
    const int g = lay.group[lay.side[j]];
    lanes[lay.side[j]][lay.bin[j]].push_back((int)j);
    if (groupLane[g] >= 0) lanes[groupLane[g]][lay.bin[j]].push_back((int)j);
  }
  std::vector<RunScore> runs = ScanRuns(pr, lanes);
  runs.erase(std::remove_if(runs.begin(), runs.end(), [&](const RunScore &r) { return r.score.identifiable < o.identifiable; }), runs.end());
  c.loc.runs  = (int)runs.size();
  c.loc.level = o.locationLevel;
  if (runs.empty()) { // every run is confounded with the fit
    c.confoundedWithFit = true;
    c.score.dof = 1;
    return c;
  }
  const RunScore &best = *std::max_element(runs.begin(), runs.end(), [](const RunScore &a, const RunScore &b) { return a.score.T < b.score.T; });
  auto lo = [&](const RunScore &r) { return bx0[laneGroup[r.lane]][r.first]; };
  auto hi = [&](const RunScore &r) { return bx1[laneGroup[r.lane]][r.last]; };
  const int bestGroup = laneGroup[best.lane];
  c.score   = best.score;
  c.score.p = std::min(1.0, best.score.p * (double)runs.size());
  c.loc.side = laneNames[best.lane], c.loc.x0 = lo(best), c.loc.x1 = hi(best);
  c.loc.coord = lay.coord[bestGroup];
  if ((size_t)bestGroup < lay.origin.size()) c.loc.axis = true, c.loc.origin = lay.origin[bestGroup], c.loc.direction3 = lay.direction[bestGroup];
  c.loc.parameter = PatchLayout::Name("dE", c.loc.side, c.loc.x0, c.loc.x1);
  c.names         = {c.loc.parameter};
  for (int b = best.first; b <= best.last; ++b)
    for (int j : lanes[best.lane][b]) c.idx.push_back(C[j]), c.loc.direction.push_back({C[j], 1.0});
  // the plausible runs: T ≥ T_best − q·max(1, χ²/dof), q the χ²₂ quantile −2 ln(1 − level); above
  // the noise level the statistics are inflated by the misfit, so their differences are scaled back.
  // Their starts and ends are those along the best run's axis; runs of other regions (another
  // axis) count in the set and name their lanes
  const double q = -2.0 * std::log(1.0 - o.locationLevel) * std::max(1.0, chi2);
  c.loc.startLo = c.loc.endLo = INFINITY, c.loc.startHi = c.loc.endHi = -INFINITY;
  for (const RunScore &r : runs) {
    if (r.score.T < best.score.T - q) continue;
    ++c.loc.inSet;
    if (laneGroup[r.lane] == bestGroup) {
      c.loc.startLo = std::min(c.loc.startLo, lo(r)), c.loc.startHi = std::max(c.loc.startHi, lo(r));
      c.loc.endLo = std::min(c.loc.endLo, hi(r)), c.loc.endHi = std::max(c.loc.endHi, hi(r));
    }
    if (std::find(c.loc.sides.begin(), c.loc.sides.end(), laneNames[r.lane]) == c.loc.sides.end()) c.loc.sides.push_back(laneNames[r.lane]);
  }
  return c;
}

// score tests of the candidates outside the model, at the fit (their γ = 0), with the fitted
// parameters refitted; one evaluation with every sensitivity
PetscErrorCode ScoreCandidates(WindowProblem &prob, PetscInt nEnd, const ParameterSpace &ps, const FsiStepper &fs, const std::vector<bool> &fitted, const std::vector<bool> &inModel, const std::vector<PetscReal> &theta,
                               const DiagnoseOptions &o, std::vector<CandidateResult> &out)
{
  const int        m = (int)ps.names.size();
  WindowEval       ev;
  std::vector<int> A;
  PetscFunctionBeginUser;
  for (int i = 0; i < m; ++i)
    if (fitted[i]) A.push_back(i);
  prob.SetActive(std::vector<bool>(m, true));
  PetscCall(prob.Evaluate(theta, nEnd, ev));
  const double excess = ev.J - 0.5 * (double)(ev.nObs - (PetscInt)A.size()); // E[J] = (n − m)/2 at the noise level
  const double chi2   = 2 * ev.J / std::max<PetscInt>(1, ev.nObs - (PetscInt)A.size());
  std::vector<double> H(ev.H.begin(), ev.H.end()), g(ev.g.begin(), ev.g.end());
  int                 nCand = 0;
  for (size_t e = 0; e < fs.effects.size(); ++e) nCand += !inModel[e];
  out.clear();
  for (size_t e = 0; e < fs.effects.size(); ++e) {
    if (inModel[e]) continue;
    const std::vector<int> C = IndicesOf(ps, (int)e);
    CandidateResult        c;
    if (fs.effects[e].info.located) c = ScanLocated(fs.effects[e], C, ProjectOut(H, g, m, A, C), chi2, o);
    else {
      c.idx   = C;
      c.names = fs.effects[e].names;
      c.score = ScoreTest(ProjectOut(H, g, m, A, C), fs.effects[e].info.nullAtBound);
    }
    c.effect = (int)e;
    c.name   = fs.effects[e].info.name;
    c.pAdjusted   = std::min(1.0, c.score.p * nCand);
    // significant, and it explains a real part of the gap: a model far from the data inflates every
    // statistic (its residual is model error, not noise), so a candidate must be predicted to remove
    // at least -diagnose_min_share of the misfit above the noise level
    c.gapShare    = excess > 0 ? c.score.drop / excess : INFINITY;
    c.significant = c.pAdjusted < o.alpha && c.gapShare >= o.minShare;
    // its sensitivity is (nearly) that of the fitted parameters: the data cannot tell it from them
    // (whatever its statistic, a fit would only trade it against E)
    c.confoundedWithFit = c.score.identifiable < o.identifiable;
    if (c.confoundedWithFit) c.significantButConfounded = c.significant, c.significant = false;
    out.push_back(c);
  }
  // pairwise angles of the 1-parameter candidates after projecting out the fit
  for (CandidateResult &a : out)
    for (const CandidateResult &b : out)
      if (&a != &b && a.idx.size() == 1 && b.idx.size() == 1) a.cosines.push_back({b.name, ProjectedCosine(H, m, A, a.idx[0], b.idx[0])});
  PetscFunctionReturn(0);
}

// the winner: the significant candidate with the largest statistic; another significant one
// whose projected sensitivity is nearly parallel and that explains the gap about as well is
// reported as confounded with it
int ChooseWinner(std::vector<CandidateResult> &cands, const DiagnoseOptions &o, std::vector<std::string> &confounded)
{
  int best = -1;
  for (size_t i = 0; i < cands.size(); ++i)
    if (cands[i].significant && (best < 0 || cands[i].score.T > cands[best].score.T)) best = (int)i;
  confounded.clear();
  if (best < 0) return best;
  for (const auto &[name, cosv] : cands[best].cosines)
    for (const CandidateResult &c : cands)
      if (c.name == name && c.significant && std::abs(cosv) > o.confound && c.score.T > 0.5 * cands[best].score.T) confounded.push_back(name);
  return best;
}

// the misfit of a round's fit against the noise, its residual map and per-instant drift
PetscErrorCode SummariseFit(MPI_Comm comm, const Measurements &data, const DiagnoseOptions &o, RoundResult &rd)
{
  PetscFunctionBeginUser;
  rd.nObs    = rd.fit.ev.nObs;
  rd.chi2    = 2 * rd.fit.ev.J / std::max<PetscInt>(1, rd.nObs - (PetscInt)rd.fitted.size());
  rd.pMisfit = Chi2Tail(2 * rd.fit.ev.J, (double)(rd.nObs - (PetscInt)rd.fitted.size()));
  rd.drift   = PerInstantDrift(rd.fit.ev, rd.fit.theta[0]);
  PetscCall(ResidualMap(comm, data, rd.fit.ev, o.dir + "/residual_round" + std::to_string(rd.round) + ".h5", rd.residual));
  PetscFunctionReturn(0);
}

// rms of the normalised defect (rank 0; broadcast)
PetscErrorCode DefectSize(MPI_Comm comm, const Measurements &meas, const WindowEval &ev, const std::vector<double> &defect, double *rms)
{
  double         s[2] = {0, 0};
  const PetscInt np = meas.np, dim = meas.ncomp; // values per point
  PetscFunctionBeginUser;
  for (size_t k = 0; k < ev.fitTimes.size() && (k + 1) * np * dim <= defect.size(); ++k) {
    const PetscInt kd = DataInstant(meas, ev.fitTimes[k]);
    for (PetscInt j = 0; j < np * dim && kd < meas.nt; ++j) {
      const double w = meas.weight[kd * np + j / dim];
      if (w > 0) s[0] += defect[k * np * dim + j] * defect[k * np * dim + j] * w, s[1] += 1;
    }
  }
  PetscCallMPI(MPI_Bcast(s, 2, MPI_DOUBLE, 0, comm));
  *rms = s[1] > 0 ? std::sqrt(s[0] / s[1]) : 0;
  PetscFunctionReturn(0);
}

struct Window { // the least-squares problem on (corrected) data
  Mat                            Bw;
  Vec                            tmpl;
  const InstantMap              *instants;
  PetscInt                       nEnd;
  std::unique_ptr<Measurements>  data;
  std::unique_ptr<WindowProblem> prob;
  FsiState                       initial; // the state at t = 0 (the stepper ends every evaluation at the window's end)
  bool                           haveInitial = false;
  std::vector<Direction>         combined; // the located runs added (parameters beyond the pieces)
  PetscErrorCode Reset(FsiCase &fc, FsiStepper &fs, const Measurements &d)
  {
    PetscFunctionBeginUser;
    if (!haveInitial) {
      PetscCall(initial.Setup(fc.disc, fc.ph));
      PetscCall(initial.CopyFrom(fs.st));
      haveInitial = true;
    }
    PetscCall(fs.st.CopyFrom(initial));
    prob.reset();
    data = std::make_unique<Measurements>(d);
    prob = std::make_unique<WindowProblem>(fc, fs, Bw, *data, *instants, combined);
    PetscCall(prob->Setup(tmpl));
    PetscCall(prob->BeginWindow(0));
    PetscFunctionReturn(0);
  }
};

std::vector<std::string> AddedSoFar(const DiagnoseReport &rep)
{
  std::vector<std::string> a;
  for (const RoundResult &rd : rep.rounds)
    if (!rd.added.empty()) a.push_back(rd.added + (rd.addedWhere.empty() ? "" : " (" + rd.addedWhere + ")"));
  return a;
}

// -diagnose_taylor_test: the window sensitivities of every parameter (E and each candidate's,
// here at half its scale) against J, one Taylor test per parameter along its own axis:
// J(θ + h s_i e_i) − J(θ) − h s_i g_i = O(h²). Then stop: a check, not a diagnosis.
PetscErrorCode SensitivityTaylorTests(MPI_Comm comm, WindowProblem &prob, PetscInt nEnd, const ParameterSpace &ps, const DiagnoseOptions &o)
{
  const int              m = (int)ps.names.size();
  std::vector<PetscReal> theta(m);
  WindowEval             ev;
  PetscFunctionBeginUser;
  for (int i = 0; i < m; ++i) theta[i] = ps.group[i] == -1 ? o.E0 : std::min(ps.hi[i], std::max(ps.lo[i], 0.5 * ps.scale[i]));
  prob.SetActive(std::vector<bool>(m, true));
  PetscCall(prob.Evaluate(theta, nEnd, ev));
  prob.SetActive(std::vector<bool>(m, false)); // J alone below
  for (int i = 0; i < m; ++i) {
    const PetscReal step = ps.group[i] == -1 ? 0.1 * o.E0 : ps.scale[i];
    PetscCall(PetscPrintf(comm, "taylor test of %s at %g: J = %.10e, dJ/dh = %.10e\n", ps.names[i].c_str(), (double)theta[i], (double)ev.J, (double)(ev.g[i] * step)));
    std::vector<PetscReal> axis(m, 0.0);
    axis[i] = step;
    PetscCall(WindowTaylorTest(comm, prob, theta, nEnd, ev.J, axis, ev.g[i] * step));
  }
  prob.SetActive({});
  PetscFunctionReturn(0);
}

// The discretisation defect at the round's fit, then the fit again on the corrected data; the
// estimate's move is the discretisation error bar. The mesh (h/2) and time (Δt/2) defects are
// computed apart (two runs, cheaper than one on the refined mesh at Δt/2; their cross term is of
// higher order) and, when both are on, each is also fitted alone: the h/2 and Δt/2 parts of the
// change, as `ifsi estimate -error_check` reports them.
PetscErrorCode CorrectForDefect(MPI_Comm comm, FsiCase &fc, FsiStepper &fs, Window &win, const Measurements &meas, const ParameterSpace &ps, const std::vector<bool> &fitted, const DiagnoseOptions &o, const std::string &label, RoundResult &rd)
{
  std::vector<double> dH, dT, defect;
  PetscFunctionBeginUser;
  PetscCall(DiscretisationDefect(comm, fc.ph, meas, rd.fit.theta, win.combined, rd.fit.ev, o.defectH, false, dH));
  PetscCall(DiscretisationDefect(comm, fc.ph, meas, rd.fit.theta, win.combined, rd.fit.ev, false, o.defectDt, dT));
  defect = dH;
  for (size_t i = 0; i < defect.size(); ++i) defect[i] += dT[i];
  PetscCall(DefectSize(comm, meas, rd.fit.ev, defect, &rd.defectRms));
  PetscCall(PetscPrintf(comm, "%s: discretisation defect (%s) rms %.3g noise std; refitting on the corrected data\n", label.c_str(), o.defectH && o.defectDt ? "refined mesh + dt/2" : o.defectH ? "refined mesh" : "dt/2", rd.defectRms));
  rd.thetaUncorrected = rd.fit.theta;
  rd.defectH = o.defectH, rd.defectDt = o.defectDt;
  if (o.defectH && o.defectDt)
    for (const auto &[part, tag] : {std::make_pair(&dH, "h/2"), std::make_pair(&dT, "dt/2")}) {
      FitResult alone;
      PetscCall(win.Reset(fc, fs, CorrectedData(meas, rd.fit.ev, *part)));
      PetscCall(FitWindow(comm, *win.prob, win.nEnd, ps, fitted, rd.thetaUncorrected, o.maxIt, label + " (" + tag + " defect alone)", alone));
      (part == &dH ? rd.thetaH : rd.thetaDt) = alone.theta;
    }
  PetscCall(win.Reset(fc, fs, CorrectedData(meas, rd.fit.ev, defect)));
  PetscCall(FitWindow(comm, *win.prob, win.nEnd, ps, fitted, rd.thetaUncorrected, o.maxIt, label + " (corrected)", rd.fit));
  PetscFunctionReturn(0);
}

// a run of patches as one more parameter of the space (bounds and scale of its first patch),
// fitted from `value`, and of the window problem (rebuilt on its current data)
PetscErrorCode AddCombined(FsiCase &fc, FsiStepper &fs, Window &win, const std::string &name, const Direction &dir, PetscReal value, ParameterSpace &ps, std::vector<bool> &fitted, std::vector<PetscReal> &theta)
{
  const int a = (int)dir.front().first, i = (int)ps.names.size();
  PetscFunctionBeginUser;
  ps.names.push_back(name), ps.scale.push_back(ps.scale[a]), ps.lo.push_back(ps.lo[a]), ps.hi.push_back(ps.hi[a]), ps.nullAtBound.push_back(false), ps.group.push_back(-2);
  fitted.push_back(true), theta.push_back(std::min(ps.hi[i], std::max(ps.lo[i], value)));
  win.combined.push_back(dir);
  const Measurements current(*win.data);
  PetscCall(win.Reset(fc, fs, current));
  PetscFunctionReturn(0);
}

// -diagnose_taylor_test: a located effect's combined parameters are tested too, on one run (the
// patches of its first side)
PetscErrorCode AddTaylorRuns(FsiCase &fc, FsiStepper &fs, Window &win, ParameterSpace &ps, std::vector<bool> &fitted, std::vector<PetscReal> &theta)
{
  PetscFunctionBeginUser;
  for (size_t e = 0; e < fs.effects.size(); ++e) {
    if (!fs.effects[e].info.located) continue;
    const PatchLayout &lay = fs.effects[e].patches;
    const std::vector<int> C = IndicesOf(ps, (int)e);
    Direction              dir;
    double                 x0 = INFINITY, x1 = -INFINITY;
    for (size_t j = 0; j < C.size(); ++j)
      if (lay.side[j] == 0) dir.push_back({C[j], 1.0}), x0 = std::min(x0, lay.x0[j]), x1 = std::max(x1, lay.x1[j]);
    if (!dir.empty()) PetscCall(AddCombined(fc, fs, win, PatchLayout::Name("dE", lay.sides[0], x0, x1), dir, 0.0, ps, fitted, theta));
  }
  PetscFunctionReturn(0);
}

PetscErrorCode RunDiagnoseRounds(MPI_Comm comm, FsiCase &fc, FsiStepper &fs, Window &win, const Measurements &meas, const DiagnoseOptions &o, DiagnoseReport &rep)
{
  ParameterSpace         ps = MakeSpace(fs, o); // grows by a parameter per located run added
  int                    m  = (int)ps.names.size();
  std::vector<bool>      fitted(m, false), inModel(fs.effects.size(), false);
  std::vector<PetscReal> theta(m, 0.0);
  PetscFunctionBeginUser;
  for (int i = 0; i < m; ++i)
    if (ps.group[i] == -1) fitted[i] = true, theta[i] = o.E0;
  PetscCall(win.Reset(fc, fs, meas));
  if (o.taylor) {
    PetscCall(AddTaylorRuns(fc, fs, win, ps, fitted, theta));
    PetscCall(SensitivityTaylorTests(comm, *win.prob, win.nEnd, ps, o));
    PetscCall(CheckUnusedOptions(comm));
    rep.space = ps;
    PetscFunctionReturn(0);
  }
  for (PetscInt r = 0;; ++r) {
    RoundResult rd;
    rd.round = (int)r + 1;
    const std::string label = "round " + std::to_string(r + 1);
    PetscCall(FitWindow(comm, *win.prob, win.nEnd, ps, fitted, theta, o.maxIt, label, rd.fit));
    if (r == 0) PetscCall(CheckUnusedOptions(comm));
    if (o.defectH || o.defectDt) PetscCall(CorrectForDefect(comm, fc, fs, win, meas, ps, fitted, o, label, rd));
    if (!rd.fit.converged) PetscCall(PetscPrintf(comm, "ifsi diagnose: WARNING: round %d fit did not converge (%s): the best iterate is reported\n", (int)(r + 1), rd.fit.why.c_str()));
    theta = rd.fit.theta;
    for (int i = 0; i < m; ++i)
      if (fitted[i]) rd.fitted.push_back(i);
    PetscCall(SummariseFit(comm, *win.data, o, rd));
    PetscCall(ScoreCandidates(*win.prob, win.nEnd, ps, fs, fitted, inModel, theta, o, rd.candidates));
    const int best = ChooseWinner(rd.candidates, o, rd.confounded);
    PetscCall(PrintRound(comm, ps, rd));
    std::vector<std::string> hidden; // significant, but not separable from the fitted parameters
    for (const CandidateResult &c : rd.candidates)
      if (c.significantButConfounded) hidden.push_back(c.name);
    const std::string caveat = hidden.empty() ? "" : "; " + Join(hidden) + " would lower the misfit significantly but is confounded with the fitted parameters (" + ps.names[0] + " carries it: these data cannot separate them)";
    if (best < 0 || r >= o.maxRounds) {
      const std::string after = r > 0 ? "with " + Join(AddedSoFar(rep)) + " added, " : "";
      rd.decision = best >= 0 ? after + "round limit (-diagnose_max_rounds) reached; " + rd.candidates[best].name + " would be next"
                  : rd.pMisfit > o.alpha ? after + (r > 0 ? "no further missing effect detected" : "no missing effect detected") + ": the misfit is at the noise level"
                                          : after + "misfit unexplained by the library: above the noise level, and no candidate reduces it significantly";
      rd.decision += caveat;
      rep.rounds.push_back(rd);
      break;
    }
    const CandidateResult &w = rd.candidates[best];
    rd.added                 = w.name;
    rd.decision              = "add " + w.name + (w.located ? " (" + w.loc.Describe() + ")" : "") + (rd.confounded.empty() ? std::string() : " (confounded with " + Join(rd.confounded) + ": the data explain the gap about as well with either)");
    if (w.located) { // its best run becomes one combined parameter; the patches stay candidates (another plaque)
      rd.addedWhere = w.loc.Where();
      PetscCall(AddCombined(fc, fs, win, w.loc.parameter, w.loc.direction, (PetscReal)w.score.gamma[0], ps, fitted, theta));
      m = (int)ps.names.size();
    } else {
      inModel[w.effect] = true;
      for (size_t a = 0; a < w.idx.size(); ++a) { // start from the one-step estimate, inside the bounds
        const int i = w.idx[a];
        fitted[i]   = true;
        theta[i]    = std::min(ps.hi[i], std::max(ps.lo[i], (PetscReal)w.score.gamma[a]));
      }
    }
    rep.rounds.push_back(rd);
  }
  rep.space = ps;
  PetscFunctionReturn(0);
}

// the PNGs of the report, by scripts/plot_diagnose.py with Debian's python3 (-diagnose_plots 0:
// skip); a missing interpreter or library is a warning, the report stands without pictures
PetscErrorCode DrawPictures(MPI_Comm comm, const DiagnoseOptions &o)
{
  PetscMPIInt rank;
  int         rc = 0;
  PetscFunctionBeginUser;
  if (!o.plots) PetscFunctionReturn(0);
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  const std::string cmd = std::string("/usr/bin/python3 '") + IFSI_SCRIPTS_DIR + "/plot_diagnose.py' '" + o.dir + "' > '" + o.dir + "/plots.log' 2>&1";
  if (!rank && o.dir.find('\'') == std::string::npos) rc = std::system(cmd.c_str());
  PetscCallMPI(MPI_Bcast(&rc, 1, MPI_INT, 0, comm));
  if (rc) PetscCall(PetscPrintf(comm, "ifsi diagnose: WARNING: no pictures (%s failed: see %s/plots.log)\n", cmd.substr(0, cmd.find(" >")).c_str(), o.dir.c_str()));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode RunDiagnose(MPI_Comm comm)
{
  FsiCase         fc;
  DiagnoseOptions o;
  DiagnoseReport  rep;
  PetscFunctionBeginUser;
  std::vector<std::string> candidates;
  PetscCall(SetCandidateList(comm, &candidates));
  PetscCall(fc.Create(comm));
  PetscCall(ReadDiagnoseOptions(comm, fc.ph.E, o));
  Measurements meas;
  PetscCall(ReadMeasurements(comm, o.data, fc.disc.dim, fc.ph.T, &meas));
  ObservationOperator obs;
  PetscCall(obs.Setup(fc.disc, meas)); // (first: a surface's values are its distances to the model's wall)
  PetscCall(SetNoiseWeights(comm, o.noiseStd, meas, rep.noise));
  PetscCall(MakeOutputDirectory(comm, o.dir));
  FsiStepper fs;
  PetscCall(fs.Setup(fc));
  PetscCheck(fs.par.kind != "cells", comm, PETSC_ERR_USER_INPUT, "ifsi diagnose does not take -E_param cells (too many parameters for a window fit)");
  InstantMap instants;
  PetscInt   offGrid, skipped;
  BuildInstantMap(meas, fc.ph, &instants, &offGrid, &skipped);
  PetscCheck(!instants.empty(), comm, PETSC_ERR_USER_INPUT, "%s: no measurement instant", o.data.c_str());
  PetscCall(PetscPrintf(comm, "ifsi diagnose: %s, %d points x %d instants, noise std %.4g (%s), candidates: %s\n", o.data.c_str(), (int)meas.np, (int)instants.size(), rep.noise.sigma, rep.noise.source.c_str(), Join(candidates).c_str()));
  // (ifsi estimate re-linearises surfaces about its fit; diagnose fits them linearised at rest)
  if (meas.kind == "surface") PetscCall(PetscPrintf(comm, "ifsi diagnose: NOTE: surface data are fitted linearised about the wall at rest (no re-linearisation about the fit, as ifsi estimate does): the wall's tangential motion leaves an error of first order in the motion, which a candidate may take up (docs/inverse.md \"Observation kinds\")\n"));
  VecHandle obsTemplate;
  PetscCall(obs.CreateObservationVec(obsTemplate.out()));
  Window win{obs.Bw(), obsTemplate, &instants, instants.rbegin()->first, nullptr, nullptr, {}, false, {}};
  rep.data = o.data, rep.dir = o.dir, rep.alpha = o.alpha, rep.timeScheme = fc.ph.time_scheme, rep.dt = fc.ph.dt;
  rep.defect = o.defectH && o.defectDt ? "refined mesh and dt/2" : o.defectH ? "refined mesh" : o.defectDt ? "dt/2" : "none";
  PetscCall(RunDiagnoseRounds(comm, fc, fs, win, meas, o, rep));
  if (o.taylor) PetscFunctionReturn(0); // a check: no report
  PetscCall(WriteReport(comm, rep));
  PetscCall(DrawPictures(comm, o));
  PetscCall(PetscPrintf(comm, "ifsi diagnose: %s; wrote %s/report.json, report.md, residual_round*.h5\n", rep.rounds.back().decision.c_str(), o.dir.c_str()));
  PetscFunctionReturn(0);
}

} // namespace ifsi
