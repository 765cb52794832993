#pragma once
// Statistics of a least-squares fit J(θ) = ½ rᵀ W r (estimate's Laplace std, diagnose's score
// tests; docs/diagnose.md), on its Gauss–Newton quantities: gradient g = Sᵀ W r and information
// H = Sᵀ W S (dense, row-major). The score test works over the fitted parameters A and a
// candidate's parameters C at the fit (γ_C = 0). Plain C++: no PETSc, tested on its own.
#include <string>
#include <vector>

namespace ifsi::lsq {

// upper tail P(X > x) of the χ² distribution with k degrees of freedom (Boost.Math)
double Chi2Tail(double x, double k);

// Laplace (Gauss–Newton) standard deviations sqrt(σ² diag H⁻¹) of an m-parameter fit: σ² = 1
// when W holds 1/σ² from the data (haveSigma), else the residual variance 2J/(n_obs − m);
// infinite where H is singular, or without σ when there are no more observations than parameters.
std::vector<double> LaplaceStd(const std::vector<double> &H, int m, double J, long nObs, bool haveSigma);

// the Schur complement of the fitted block: information of C with A refitted,
// I_C = H_CC − H_CA H_AA⁻¹ H_AC, and the effective score u_C = −(g_C − H_CA H_AA⁻¹ g_A)
struct Projected {
  std::vector<double> info;  // |C|×|C|
  std::vector<double> score; // |C|
  std::vector<double> raw;   // diag H_CC (the information before projection)
  std::vector<double> rawInfo; // H_CC (|C|×|C|)
  bool                ok = false; // false when H_AA is singular
};
Projected ProjectOut(const std::vector<double> &H, const std::vector<double> &g, int m, const std::vector<int> &A, const std::vector<int> &C);

// The score test of one candidate: T = uᵀ I⁻¹ u ~ χ²_k under "no effect"; one-sided when the null
// sits on the lower bound of a single parameter (T = 0 when the score points below the bound,
// else p = ½ P(χ²₁ > T)); the predicted misfit drop is T/2 (in J) and the one-step estimate
// γ = I⁻¹ u.
struct ScoreResult {
  double              T = 0, p = 1, drop = 0;
  int                 dof = 0;
  std::vector<double> gamma; // one Gauss–Newton step from γ = 0 with A refitted
  double              identifiable = 0; // min over C of I_cc / H_cc: share of its sensitivity not explained by A
  bool                wrongSign = false;
};
ScoreResult ScoreTest(const Projected &pr, bool nullAtBound);

// A scan over contiguous runs of a located candidate's parameters C (docs/diagnose.md, "where"):
// lanes[l] lists lane l's bins in axial order, each bin a set of positions in C (one side: one
// patch per bin; all sides: a patch per side). Run (l, first..last) is the 1-parameter candidate
// u = Σ of its patches' indicators, with T_u = (uᵀ s)² / (uᵀ I u) from the projected score s and
// information I (exactly the score test of that combined parameter), γ_u = uᵀ s / uᵀ I u and
// identifiable = uᵀ I u / uᵀ H_CC u. Two-sided (a patch may be stiffer or softer).
struct RunScore {
  int         lane = 0, first = 0, last = 0;
  ScoreResult score;
};
std::vector<RunScore> ScanRuns(const Projected &pr, const std::vector<std::vector<std::vector<int>>> &lanes);

// cosine of the angle between two candidates' sensitivities after projecting out A (1-parameter
// candidates: I_ab / √(I_aa I_bb) of the joint Schur complement)
double ProjectedCosine(const std::vector<double> &H, int m, const std::vector<int> &A, int a, int b);

} // namespace ifsi::lsq
