// -error_check of `ifsi estimate`: the discretisation error bar of an estimate (docs/inverse.md,
// "Three error measures").
#include "estimate_internal.hpp"

#include "ifsi/io/json.hpp"
#include "ifsi/richardson.hpp"

#include <cmath>
#include <cstdio>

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
  io::Json check;
  Refit                  dtHalf("dt_half", "dt/2");
  std::vector<PetscReal> hBarPerRecord; // relative, per record (SpatialOrder)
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
    check["h_order"] = SpatialOrder(o, hHalf, o.refine >= 1 ? &hDouble : nullptr, hBar, hBarPerRecord, line);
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
