#pragma once
// What one diagnosis round found, and the report writers (report.json, report.md; rank 0,
// temporary file then rename).
#include "fit.hpp"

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
};

// The three error bars of a fitted parameter (as `ifsi estimate -error_check` reports them): the
// noise std (Laplace, W = 1/σ²), the same scaled by sqrt(χ²/dof) where the misfit is above the
// noise (a model or discretisation error the noise std does not see), and the change of the
// estimate when the data are corrected for the model's discretisation defect (the refined mesh
// and/or Δt/2 of -diagnose_defect; NaN when that is off); `dominant` names the largest.
struct ErrorBar {
  double      noise = 0, misfitScaled = 0, discretisation = NAN;
  std::string dominant;
};

struct RoundResult {
  int                          round = 0;
  FitResult                    fit;
  std::vector<PetscReal>       thetaUncorrected; // the fit before the defect correction (empty: none)
  std::vector<int>             fitted;
  PetscInt                     nObs = 0;
  double                       chi2 = 0, pMisfit = 0, defectRms = 0; // defectRms: the discretisation defect in noise stds
  Drift                        drift;
  ResidualSummary              residual;
  std::vector<CandidateResult> candidates;
  std::vector<std::string>     confounded;
  std::string                  added, decision;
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
