#pragma once
// What one diagnosis round found, and the report writers (report.json, report.md; rank 0,
// temporary file then rename).
#include "fit.hpp"

#include <array>
#include <string>
#include <utility>
#include <vector>

namespace ifsi::diagnose {

struct NoiseInfo {
  double      sigma = 0;  // the noise std used for the weights (a typical one when per datum)
  std::string source;     // "data file", "-noise_std", "estimated from the data (...)"
};

struct Drift { // linearised per-instant estimates of the first parameter at the window fit
  std::vector<double> t, E, std;
  double              slope = 0, slopeStd = INFINITY, scatter = 0; // scatter: Σ w (E_k − Ē)²/(K − 1), 1 when consistent
};

struct ResidualSummary {
  std::string         file;
  double              worstTime = 0, worstTimeShare = 0, worstTenthShare = 0;
  std::vector<double> worstPoint, timeProfile; // timeProfile: mean squared normalised residual per instant
};

// Where a located candidate's best run lies, with the runs as plausible as it (the set of runs
// whose T is within the χ²₂ quantile of the best: its two ends are the unknowns)
struct Location {
  std::string              side, parameter; // the best run's lane ("top", "all sides", ...) and parameter name
  double                   x0 = 0, x1 = 0;  // its axial extent, along coord
  std::string              coord = "x";     // the axis's coordinate ("x"; "s_ica": along a region's own axis)
  bool                     axis = false;    // a region's axis: coord is s = (x − origin)·direction3
  std::array<double, 3>    origin{}, direction3{};
  double                   startLo = 0, startHi = 0, endLo = 0, endHi = 0; // the set's range of starts and ends
  std::vector<std::string> sides;           // the lanes in the set
  int                      runs = 0, inSet = 0; // identifiable runs scanned, runs in the set
  double                   level = 0.95;
  lsq::Direction           direction;       // the run as a combined parameter (pieces, 1 each)
  std::string              Where() const;    // "the top wall, 2 < x < 3.5"
  std::string              Describe() const; // with the set
};

struct CandidateResult {
  int                                       effect = -1;
  std::string                               name;
  std::vector<int>                          idx;
  std::vector<std::string>                  names;
  ScoreResult                               score;
  double                                    pAdjusted = 1; // Bonferroni over the candidates of the round
  double                                    gapShare  = 0; // predicted drop / the misfit above the noise level
  bool                                      significant = false, confoundedWithFit = false, significantButConfounded = false;
  std::vector<std::pair<std::string, double>> cosines; // projected cosines with the other 1-parameter candidates
  bool                                      located = false; // a scan of runs (its score is the best run's, p Bonferroni-corrected over the runs)
  Location                                  loc;
};

// The three error bars of a fitted parameter (as `ifsi estimate -error_check` reports them): the
// noise std (Laplace, W = 1/σ²), the same scaled by sqrt(χ²/dof) where the misfit is above the
// noise (a model or discretisation error the noise std does not see), and the change of the
// estimate when the data are corrected for the model's discretisation defect (the refined mesh
// and/or Δt/2 of -diagnose_defect; NaN when that is off), with its h/2 and Δt/2 parts (each
// defect fitted alone when both are on; the one that is on otherwise; NaN when off); `dominant`
// names the largest.
struct ErrorBar {
  double      noise = 0, misfitScaled = 0, discretisation = NAN, discretisationH = NAN, discretisationDt = NAN;
  std::string dominant;
};

struct RoundResult {
  int                          round = 0;
  FitResult                    fit;
  std::vector<PetscReal>       thetaUncorrected; // the fit before the defect correction (empty: none)
  std::vector<PetscReal>       thetaH, thetaDt;  // the fits with the h/2 or the Δt/2 defect alone (when both are on)
  bool                         defectH = false, defectDt = false;
  std::vector<int>             fitted;
  PetscInt                     nObs = 0;
  double                       chi2 = 0, pMisfit = 0, defectRms = 0; // defectRms: the discretisation defect in noise stds
  Drift                        drift;
  ResidualSummary              residual;
  std::vector<CandidateResult> candidates;
  std::vector<std::string>     confounded;
  std::string                  added, decision;
  std::string                  addedWhere; // a located effect's place ("the top wall, 2 < x < 3.5")
};

struct DiagnoseReport {
  std::string              data, dir, timeScheme, defect;
  double                   alpha = 0.01, dt = 0;
  NoiseInfo                noise;
  ParameterSpace           space;
  std::vector<RoundResult> rounds;
};

std::string    Join(const std::vector<std::string> &v);
ErrorBar       ErrorBarOf(const RoundResult &rd, int i); // of parameter i (fitted)
PetscErrorCode PrintRound(MPI_Comm comm, const ParameterSpace &ps, const RoundResult &rd);
PetscErrorCode WriteReport(MPI_Comm comm, const DiagnoseReport &rep);

} // namespace ifsi::diagnose
