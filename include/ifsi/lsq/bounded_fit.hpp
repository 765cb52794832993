#pragma once
// The one bounded least-squares solver of the project, for `ifsi estimate -estimate_mode window`
// and `ifsi diagnose` (per-instant fits use TAO): Levenberg–Marquardt on the window problem's
// Gauss–Newton model of f(θ) = J(θ) + R(θ) (WindowProblem: misfit, gradient, SᵀWS from forward
// sensitivities; R optional), over a subset of the parameters (the others held), within bounds.
// Variables x_i = θ_i/s_i or log(θ_i/s_i). A misspecified model leaves a large residual, where
// plain Gauss–Newton can oscillate (33 iterations against 8 on diagnose's case): the damping λ
// grows on every rejected step and shrinks on every accepted one, so f decreases monotonically
// and the last accepted iterate is the best. Parameters at a bound that the gradient pushes
// against are held there for the step. Stopping (any one, all scale-free or tied to the data):
//   - every step component below `stdFraction` of its Laplace std (W = 1/σ² from the data:
//     haveSigma; else the std scaled by the residual variance 2J/(n_obs − k), which is zero for
//     a zero residual, where only xtol stops);
//   - the relative step max_i |Δx_i|/max(1, |x_i|) below xtol;
//   - the projected gradient below gatol (0: off);
// on the iteration limit, or when no damping gives a decrease, the best iterate is returned with
// converged = false (the caller warns).
#include "ifsi/lsq/regularization.hpp"
#include "ifsi/lsq/window_problem.hpp"

#include <functional>
#include <string>
#include <vector>

namespace ifsi::lsq {

// the optimiser's view of θ: x_i = θ_i/scale_i, or log(θ_i/scale_i) where logScale[i]; physical bounds lo_i..hi_i
struct Variables {
  std::vector<std::string> names;
  std::vector<PetscReal>   scale, lo, hi;
  std::vector<bool>        logScale; // empty: all linear
  bool      Log(size_t i) const { return !logScale.empty() && logScale[i]; }
  PetscReal X(size_t i, PetscReal th) const { return Log(i) ? std::log(th / scale[i]) : th / scale[i]; }
  PetscReal Theta(size_t i, PetscReal x) const { return Log(i) ? scale[i] * std::exp(x) : scale[i] * x; }
  PetscReal dThetadx(size_t i, PetscReal x) const { return Log(i) ? scale[i] * std::exp(x) : scale[i]; }
};

struct FitControl {
  PetscInt    maxIt       = 20;
  PetscReal   gatol       = 0;    // projected gradient in x (0: off)
  PetscReal   xtol        = 1e-9; // relative step in x
  PetscReal   stdFraction = 1e-2; // step against the Laplace std
  bool        haveSigma   = true; // W = 1/σ² from the data (else the std is scaled by the residual variance)
  const Regularization *reg = nullptr; // R(θ), or none
  std::string label;                   // prefix of the per-iteration line
  std::vector<std::vector<PetscReal>> *history = nullptr; // θ at the start and after every accepted step
  const WindowEval *start = nullptr; // an evaluation the caller made at θ0 (used when its θ is θ0: one evaluation fewer)
  // a Gauss–Newton step from the last evaluated iterate returned without evaluating it
  // (FitResult::linearised; the caller moves the state along its sensitivity,
  // WindowProblem::ShiftLinearised) when its estimated second-order error (Δθ²/θ, as for
  // η ∝ 1/θ; one free parameter; σ from the data) is below stdFraction of the Laplace std: a
  // refit whose optimum is a small change away (-error_check), a per-instant fit from the last
  // instant's E; a larger step is evaluated as usual
  bool linearisedStep = false;
  // a resumed fit (-restart inside a window's fit): the damping and the iterations the
  // interrupted fit had reached at θ0, its last accepted iterate
  double   lambda0 = 1e-3;
  PetscInt its0    = 0;
  bool     startInHistory = false; // θ0 is already history's last entry (an accepted iterate resumed)
  // after every accepted step: θ, the damping for the next step, the iterations made (a
  // checkpoint of the fit; null: none)
  std::function<PetscErrorCode(const std::vector<PetscReal> &theta, double lambda, PetscInt its)> accepted;
};

struct FitResult {
  std::vector<PetscReal> theta, std; // std: Laplace of the misfit over the fitted ones (0 elsewhere)
  WindowEval             ev;         // at theta (the stepper is left there)
  PetscReal              f = 0, pgnorm = 0; // J + R and the projected gradient norm (in x) at theta
  PetscInt               its = 0, evaluations = 0;
  bool                   converged = false;
  bool                   linearised = false; // FitControl::linearisedStep taken: ev, f and std are θ0's
  std::string            why;
};

PetscErrorCode BoundedFit(MPI_Comm comm, WindowProblem &prob, PetscInt nEnd, const Variables &vars, const std::vector<bool> &fitted, const std::vector<PetscReal> &theta0, const FitControl &ctl, FitResult &out);

} // namespace ifsi::lsq
