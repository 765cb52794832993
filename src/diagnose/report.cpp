#include "report.hpp"

#include "ifsi/io/files.hpp"
#include "ifsi/io/json.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace ifsi::diagnose {

namespace {

using io::Json;

Json Num(double v) { return io::Number(v); }
Json Nums(const std::vector<double> &v) { return io::NumberList(v); }

} // namespace

std::string Location::Where() const
{
  char buf[128];
  std::snprintf(buf, sizeof(buf), ", %.4g < %s < %.4g", x0, coord.c_str(), x1);
  return PatchLayout::Where(side) + buf;
}

std::string Location::Describe() const
{
  char buf[512];
  std::snprintf(buf, sizeof(buf), "E + dE on %s; %.0f %% set of %d of %d runs: start %.4g..%.4g, end %.4g..%.4g, sides %s", Where().c_str(), 100 * level, inSet, runs, startLo, startHi, endLo, endHi, Join(sides).c_str());
  return buf;
}

ErrorBar ErrorBarOf(const RoundResult &rd, int i)
{
  ErrorBar b;
  b.noise        = rd.fit.std[i];
  b.misfitScaled = b.noise * std::sqrt(std::max(1.0, rd.chi2));
  if (!rd.thetaUncorrected.empty()) {
    b.discretisation   = std::abs(rd.fit.theta[i] - rd.thetaUncorrected[i]);
    b.discretisationH  = !rd.thetaH.empty() ? std::abs(rd.thetaH[i] - rd.thetaUncorrected[i]) : rd.defectH && !rd.defectDt ? b.discretisation : NAN;
    b.discretisationDt = !rd.thetaDt.empty() ? std::abs(rd.thetaDt[i] - rd.thetaUncorrected[i]) : rd.defectDt && !rd.defectH ? b.discretisation : NAN;
  }
  b.dominant = "noise";
  double big = b.noise;
  if (b.misfitScaled > big) b.dominant = "misfit (chi2/dof above 1)", big = b.misfitScaled;
  if (std::isfinite(b.discretisation) && b.discretisation > big) b.dominant = "discretisation";
  return b;
}

namespace {

Json RoundJson(const ParameterSpace &ps, const RoundResult &rd)
{
  Json r, par = Json::array(), cands = Json::array();
  r["round"] = rd.round;
  for (int i : rd.fitted) {
    const ErrorBar b = ErrorBarOf(rd, i);
    par.push_back({{"name", ps.names[i]}, {"value", Num(rd.fit.theta[i])}, {"std", Num(rd.fit.std[i])}, {"misfit_scaled_std", Num(b.misfitScaled)}, {"discretisation_change", Num(b.discretisation)},
                   {"discretisation_change_h", Num(b.discretisationH)}, {"discretisation_change_dt", Num(b.discretisationDt)}, {"dominant_error", b.dominant}});
  }
  r["parameters"] = par;
  r["fit"]        = {{"converged", rd.fit.converged}, {"why", rd.fit.why}, {"iterations", rd.fit.its}, {"evaluations", rd.fit.evaluations}};
  r["misfit"]     = {{"J", Num(rd.fit.ev.J)}, {"n_obs", rd.nObs}, {"chi2_per_dof", Num(rd.chi2)}, {"p_value", Num(rd.pMisfit)}, {"discretisation_defect_rms", Num(rd.defectRms)}};
  r["residual"]   = {{"file", rd.residual.file}, {"worst_time", Num(rd.residual.worstTime)}, {"worst_time_share", Num(rd.residual.worstTimeShare)}, {"worst_point", Nums(rd.residual.worstPoint)},
                     {"worst_tenth_of_points_share", Num(rd.residual.worstTenthShare)}, {"mean_square_per_instant", Nums(rd.residual.timeProfile)}};
  r["per_instant_drift"] = {{"t", Nums(rd.drift.t)}, {"E", Nums(rd.drift.E)}, {"std", Nums(rd.drift.std)}, {"slope", Num(rd.drift.slope)}, {"slope_std", Num(rd.drift.slopeStd)}, {"scatter_chi2", Num(rd.drift.scatter)}};
  for (const CandidateResult &c : rd.candidates) {
    Json cj, cos = Json::object();
    cj["name"] = c.name, cj["parameters"] = c.names, cj["dof"] = c.score.dof;
    cj["score_statistic"] = Num(c.score.T), cj["p_value"] = Num(c.score.p), cj["p_adjusted"] = Num(c.pAdjusted);
    cj["predicted_drop_J"] = Num(c.score.drop), cj["share_of_gap"] = Num(c.gapShare), cj["one_step_estimate"] = Nums(c.score.gamma), cj["identifiable_share"] = Num(c.score.identifiable);
    cj["score_towards_bound"] = c.score.wrongSign, cj["significant"] = c.significant, cj["confounded_with_fitted"] = c.confoundedWithFit, cj["significant_but_confounded"] = c.significantButConfounded;
    for (const auto &[n, v] : c.cosines) cos[n] = Num(v);
    cj["projected_cosines"] = cos;
    if (c.located)
      cj["location"] = {{"side", c.loc.side}, {"parameter", c.loc.parameter}, {"x", Nums({c.loc.x0, c.loc.x1})}, {"start_range", Nums({c.loc.startLo, c.loc.startHi})}, {"end_range", Nums({c.loc.endLo, c.loc.endHi})},
                        {"sides", c.loc.sides}, {"runs_scanned", c.loc.runs}, {"runs_in_set", c.loc.inSet}, {"level", c.loc.level}, {"coordinate", c.loc.coord}};
    if (c.located && c.loc.axis) // a region's own axis: s = (x − axis_origin)·axis_direction
      cj["location"]["axis_origin"] = Nums({c.loc.origin[0], c.loc.origin[1], c.loc.origin[2]}), cj["location"]["axis_direction"] = Nums({c.loc.direction3[0], c.loc.direction3[1], c.loc.direction3[2]});
    cands.push_back(cj);
  }
  r["candidates"] = cands;
  r["confounded"] = rd.confounded;
  r["added"]      = rd.added.empty() ? Json(nullptr) : Json(rd.added);
  r["added_where"] = rd.addedWhere.empty() ? Json(nullptr) : Json(rd.addedWhere);
  r["decision"]   = rd.decision;
  return r;
}

std::string Markdown(const DiagnoseReport &rep)
{
  std::ostringstream md;
  const ParameterSpace &ps = rep.space;
  md.precision(4);
  md << "# ifsi diagnose\n\nData: `" << rep.data << "`; time scheme " << rep.timeScheme << ", dt = " << rep.dt << "; noise std " << rep.noise.sigma << " (" << rep.noise.source << "); significance " << rep.alpha
     << " after a Bonferroni correction over the candidates; data corrected for the model's discretisation defect (" << rep.defect << ").\n\n";
  md << "**Verdict:** " << rep.rounds.back().decision << ".\n\n";
  md << "| round | model | estimates ± Laplace std | chi2/dof | misfit p | added |\n|---|---|---|---|---|---|\n";
  for (const RoundResult &rd : rep.rounds) {
    std::ostringstream model, est;
    est.precision(5);
    for (size_t a = 0; a < rd.fitted.size(); ++a) {
      const int i = rd.fitted[a];
      model << (a ? " + " : "") << ps.names[i];
      est << (a ? ", " : "") << ps.names[i] << " = " << rd.fit.theta[i] << " ± " << rd.fit.std[i];
    }
    md << "| " << rd.round << " | " << model.str() << " | " << est.str() << (rd.fit.converged ? "" : " (**not converged**: " + rd.fit.why + ")") << " | " << rd.chi2 << " | " << rd.pMisfit << " | " << (rd.added.empty() ? "-" : rd.added) << " |\n";
  }
  for (const RoundResult &rd : rep.rounds) {
    md << "\n## Round " << rd.round << "\n\nResidual (`" << rd.residual.file << "`, picture `residual_round" << rd.round << ".png`): worst instant t = " << rd.residual.worstTime << " holds " << 100 * rd.residual.worstTimeShare
       << " % of the misfit; the worst tenth of the points holds " << 100 * rd.residual.worstTenthShare << " % (10 % when uniform). Discretisation defect removed from the data: rms " << rd.defectRms << " noise std.\n";
    md << "Per-instant " << ps.names[0] << " (linearised at the fit): slope " << rd.drift.slope << " ± " << rd.drift.slopeStd << " per s, scatter chi2 " << rd.drift.scatter << " (1 when the instants agree within their std).\n\n";
    md << "| candidate | dof | score T | p | p (adjusted) | predicted drop of J | share of the gap | one-step estimate | identifiable share | verdict |\n|---|---|---|---|---|---|---|---|---|---|\n";
    for (const CandidateResult &c : rd.candidates) {
      std::ostringstream g;
      g.precision(4);
      for (size_t a = 0; a < c.score.gamma.size(); ++a) g << (a ? ", " : "") << c.names[a] << " = " << c.score.gamma[a];
      const std::string v = c.significant ? "significant" : c.significantButConfounded ? "significant, but confounded with the fitted parameters" : c.confoundedWithFit ? "confounded with the fitted parameters" : c.score.wrongSign ? "score towards its bound" : "-";
      md << "| " << c.name << " | " << c.score.dof << " | " << c.score.T << " | " << c.score.p << " | " << c.pAdjusted << " | " << c.score.drop << " | " << c.gapShare << " | " << g.str() << " | " << c.score.identifiable << " | " << v << " |\n";
    }
    for (const CandidateResult &c : rd.candidates)
      if (c.located && c.loc.runs > 0) md << "\nWhere " << c.name << " would act (best of its runs): " << c.loc.Describe() << ".\n";
    if (!rd.confounded.empty()) md << "\nConfounded with the winner (projected cosine above the threshold, similar statistic): " << Join(rd.confounded) << ". Data that separate them: a longer window, another pulse shape, or the outer-wall motion.\n";
    md << "\nDecision: " << rd.decision << ".\n";
  }
  md << "\nPictures: `scripts/plot_diagnose.py " << rep.dir << "` draws residual_round<r>.png, drift_round<r>.png and misfit.png.\n";
  return md.str();
}

} // namespace

std::string Join(const std::vector<std::string> &v)
{
  std::string s;
  for (const std::string &x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

PetscErrorCode PrintRound(MPI_Comm comm, const ParameterSpace &ps, const RoundResult &rd)
{
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(comm, "round %d: chi2/dof = %.4f (p = %.3g), fit %s\n", rd.round, rd.chi2, rd.pMisfit, rd.fit.why.c_str()));
  for (int i : rd.fitted) {
    const ErrorBar b = ErrorBarOf(rd, i);
    PetscCall(PetscPrintf(comm, "  %s = %.6e +- %.3e (noise std); misfit-scaled std %.3e; discretisation change %.3e (h/2 %.3e, dt/2 %.3e): %s dominates\n", ps.names[i].c_str(), (double)rd.fit.theta[i], b.noise, b.misfitScaled, b.discretisation,
                          b.discretisationH, b.discretisationDt, b.dominant.c_str()));
  }
  for (const CandidateResult &c : rd.candidates)
    PetscCall(PetscPrintf(comm, "  candidate %-22s T = %10.4g  p = %9.3g  adjusted %9.3g  share of the gap %8.3g  identifiable %.3f%s\n", c.name.c_str(), c.score.T, c.score.p, c.pAdjusted, c.gapShare, c.score.identifiable,
                          c.significant ? "  significant" : c.confoundedWithFit ? "  confounded with the fit" : ""));
  for (const CandidateResult &c : rd.candidates)
    if (c.located && c.loc.runs > 0) PetscCall(PetscPrintf(comm, "  %s: best run %s = %.4g (one step): %s\n", c.name.c_str(), c.loc.parameter.c_str(), c.score.gamma.empty() ? 0.0 : c.score.gamma[0], c.loc.Describe().c_str()));
  PetscFunctionReturn(0);
}

PetscErrorCode WriteReport(MPI_Comm comm, const DiagnoseReport &rep)
{
  PetscMPIInt rank;
  int         failed = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) {
    Json j, rounds = Json::array();
    j["data"] = rep.data, j["time_scheme"] = rep.timeScheme, j["dt"] = rep.dt, j["alpha"] = rep.alpha, j["discretisation_defect"] = rep.defect;
    j["noise"] = {{"sigma", Num(rep.noise.sigma)}, {"source", rep.noise.source}};
    for (const RoundResult &rd : rep.rounds) rounds.push_back(RoundJson(rep.space, rd));
    j["rounds"] = rounds;
    Json added = Json::array();
    for (const RoundResult &rd : rep.rounds)
      if (!rd.added.empty()) added.push_back(rd.added);
    j["effects_added"] = added;
    j["verdict"]       = rep.rounds.back().decision;
    PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
    failed = io::WriteTextFile(rep.dir + "/report.json", j.dump(2) + "\n") != 0 || io::WriteTextFile(rep.dir + "/report.md", Markdown(rep)) != 0;
    PetscCall(PetscPopErrorHandler());
  }
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot write %s/report.json or report.md", rep.dir.c_str());
  PetscFunctionReturn(0);
}

} // namespace ifsi::diagnose
