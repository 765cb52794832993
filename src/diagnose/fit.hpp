#pragma once
// The parameter space of `ifsi diagnose` (the wall stiffness and each candidate effect's
// parameters) on the least-squares layer: its fits are lsq::BoundedFit (the solver `ifsi estimate
// -estimate_mode window` uses), its score tests lsq::ScoreTest.
#include "ifsi/lsq/bounded_fit.hpp"
#include "ifsi/lsq/statistics.hpp"
#include "ifsi/lsq/window_problem.hpp"

#include <string>
#include <vector>

namespace ifsi::diagnose {

// the least-squares layer (include/ifsi/lsq/)
using lsq::BuildInstantMap;
using lsq::Chi2Tail;
using lsq::Direction;
using lsq::FitResult;
using lsq::InstantMap;
using lsq::ProjectedCosine;
using lsq::Projected;
using lsq::ProjectOut;
using lsq::RunScore;
using lsq::ScanRuns;
using lsq::ScoreResult;
using lsq::ScoreTest;
using lsq::WindowEval;
using lsq::WindowProblem;

// x_i = θ_i / scale_i within [lo_i, hi_i] (physical bounds), and what diagnose needs beside
struct ParameterSpace : lsq::Variables {
  std::vector<bool> nullAtBound; // the effect's null value is its lower bound
  std::vector<int>  group;       // -1: wall stiffness, -2: a located run (a combined parameter), else the index of the effect
};

// one round's fit: the fitted parameters by lsq::BoundedFit (σ from the data's weights: the
// step-below-1 %-of-the-Laplace-std rule), the others held at their values
inline PetscErrorCode FitWindow(MPI_Comm comm, WindowProblem &prob, PetscInt nEnd, const ParameterSpace &ps, const std::vector<bool> &fitted, const std::vector<PetscReal> &theta0, PetscInt maxIt, const std::string &label, FitResult &out)
{
  lsq::FitControl ctl;
  ctl.maxIt = maxIt, ctl.label = label, ctl.haveSigma = true;
  return lsq::BoundedFit(comm, prob, nEnd, ps, fitted, theta0, ctl, out);
}

} // namespace ifsi::diagnose
