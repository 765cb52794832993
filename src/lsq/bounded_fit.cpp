#include "ifsi/lsq/bounded_fit.hpp"

#include "ifsi/lsq/dense.hpp"
#include "ifsi/lsq/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace ifsi::lsq {

namespace {

// f = J + R at an evaluation, its gradient and Gauss–Newton matrix in x over the fitted indices F
struct ModelX {
  PetscReal           f = 0;
  std::vector<double> g, H;
};

ModelX MakeModel(const WindowEval &ev, const Variables &v, const std::vector<int> &F, const Regularization *reg)
{
  const size_t           k = F.size(), m = ev.theta.size();
  std::vector<PetscReal> g(ev.g), H(ev.H);
  ModelX                 md;
  md.f = ev.J + (reg ? reg->Add(ev.theta, g, &H) : 0.0);
  md.g.assign(k, 0.0), md.H.assign(k * k, 0.0);
  for (size_t a = 0; a < k; ++a) {
    const PetscReal Da = v.dThetadx(F[a], v.X(F[a], ev.theta[F[a]]));
    md.g[a]            = Da * g[F[a]];
    for (size_t b = 0; b < k; ++b) md.H[a * k + b] = Da * v.dThetadx(F[b], v.X(F[b], ev.theta[F[b]])) * H[F[a] * m + F[b]];
  }
  return md;
}

// Laplace std in x of the misfit part: W = 1/σ² (haveSigma), else scaled by the residual
// variance 2J/(n_obs − k); infinite where SᵀWS is singular
std::vector<double> MisfitStdX(const WindowEval &ev, const Variables &v, const std::vector<int> &F, bool haveSigma)
{
  const size_t        k = F.size(), m = ev.theta.size();
  std::vector<double> Hx(k * k);
  for (size_t a = 0; a < k; ++a)
    for (size_t b = 0; b < k; ++b) Hx[a * k + b] = v.dThetadx(F[a], v.X(F[a], ev.theta[F[a]])) * v.dThetadx(F[b], v.X(F[b], ev.theta[F[b]])) * ev.H[F[a] * m + F[b]];
  return LaplaceStd(Hx, (int)k, ev.J, ev.nObs, haveSigma);
}

bool AtBoundPushed(const Variables &v, int i, PetscReal theta, double gx) { return (theta <= v.lo[i] && gx > 0) || (theta >= v.hi[i] && gx < 0); }

// One damped Gauss–Newton step from θ on the free parameters (the held ones keep their value),
// projected on the bounds: the trial θ, the model's predicted decrease of f, the relative step
// max |Δx|/max(1, |x|) and the step against the Laplace std (max |Δx_a|/std_a).
struct Trial {
  std::vector<PetscReal> theta;
  double                 pred = 0, stepNorm = 0, rel = 0;
  bool                   solved = true, clipped = false; // clipped: a component cut at its bound
};

Trial DampedStep(const Variables &v, const std::vector<int> &F, const ModelX &md, const std::vector<bool> &held, const std::vector<double> &sx, double lambda, const std::vector<PetscReal> &theta)
{
  const int           k = (int)F.size();
  double              dmax = 0;
  Trial               tr;
  std::vector<double> A(md.H), d(k), dx(k);
  for (int a = 0; a < k; ++a) dmax = std::max(dmax, md.H[a * k + a]);
  for (int a = 0; a < k; ++a) {
    A[a * k + a] += lambda * std::max(md.H[a * k + a], 1e-12 * dmax);
    d[a] = -md.g[a];
    if (held[a]) {
      for (int b = 0; b < k; ++b) A[a * k + b] = A[b * k + a] = 0.0;
      A[a * k + a] = 1.0, d[a] = 0.0;
    }
  }
  tr.theta  = theta;
  tr.solved = Solve(A, k, d);
  if (!tr.solved) return tr;
  for (int a = 0; a < k; ++a) {
    const int    i  = F[a];
    const double x  = v.X(i, theta[i]);
    const double tu = v.Theta(i, x + d[a]), th = std::min(v.hi[i], std::max(v.lo[i], tu)); // projected on the bounds, in θ: a bound is met exactly
    tr.clipped      = tr.clipped || (!held[a] && th != tu);
    dx[a]       = v.X(i, th) - x;
    tr.theta[i] = th;
    tr.stepNorm = std::max(tr.stepNorm, std::abs(dx[a]) / std::max(1.0, std::abs(x)));
    // against the std: only where every free parameter has a finite, nonzero one (a singular misfit
    // matrix or a zero residual leaves the stop to xtol and gatol)
    if (!held[a]) tr.rel = std::max(tr.rel, std::isfinite(sx[a]) && sx[a] > 0 ? std::abs(dx[a]) / sx[a] : INFINITY);
  }
  for (int a = 0; a < k; ++a) {
    tr.pred -= md.g[a] * dx[a];
    for (int b = 0; b < k; ++b) tr.pred -= 0.5 * dx[a] * md.H[a * k + b] * dx[b];
  }
  return tr;
}

// A linearised step (an undamped one: a heavily damped step is small for another reason) is taken
// when its own error is below the stop rule: the next Gauss–Newton
// step after it, estimated for a response η ∝ 1/θ (the wall's, to first order) as Δθ²/θ
// (log variable: Δx² in x), below stdFraction of the Laplace std; one free parameter only, and
// σ from the data (a std scaled by the residual at θ0 holds θ0's own misfit, not the noise: with
// noise-free data it would allow a step whose error is far above the fit's tolerance)
bool SecondOrderSmall(const Variables &v, const std::vector<int> &F, const std::vector<PetscReal> &theta, const std::vector<PetscReal> &thetaT, const std::vector<bool> &held, const std::vector<double> &sx, double stdFraction)
{
  if (F.size() != 1 || held[0] || !(std::isfinite(sx[0]) && sx[0] > 0)) return false;
  const int    i  = F[0];
  const double x  = v.X(i, theta[i]), dx = v.X(i, thetaT[i]) - x;
  const double e2 = v.Log(i) ? dx * dx : dx * dx / std::max(std::abs(v.X(i, thetaT[i])), 1e-300);
  return e2 <= stdFraction * sx[0];
}

std::string Describe(const Variables &v, const std::vector<int> &F, const std::vector<PetscReal> &theta)
{
  std::ostringstream o;
  o.precision(8);
  for (size_t a = 0; a < F.size(); ++a) o << (a ? ", " : "") << v.names[F[a]] << " = " << std::scientific << theta[F[a]];
  return o.str();
}

} // namespace

PetscErrorCode BoundedFit(MPI_Comm comm, WindowProblem &prob, PetscInt nEnd, const Variables &v, const std::vector<bool> &fitted, const std::vector<PetscReal> &theta0, const FitControl &ctl, FitResult &out)
{
  std::vector<int> F;
  for (size_t i = 0; i < fitted.size(); ++i)
    if (fitted[i]) F.push_back((int)i);
  const int              k = (int)F.size();
  std::vector<PetscReal> theta(theta0), lastEvaluated;
  double                 lambda = ctl.lambda0;
  PetscFunctionBeginUser;
  out = FitResult();
  for (int i : F) theta[i] = std::min(v.hi[i], std::max(v.lo[i], theta[i]));
  prob.SetActive(fitted);
  if (ctl.start && ctl.start->theta == theta) out.ev = *ctl.start; // (the stepper is left at its end)
  else {
    PetscCall(prob.Evaluate(theta, nEnd, out.ev));
    ++out.evaluations;
  }
  lastEvaluated = theta;
  if (ctl.history && !ctl.startInHistory) ctl.history->push_back(theta);
  ModelX              md = MakeModel(out.ev, v, F, ctl.reg);
  std::vector<double> sx = MisfitStdX(out.ev, v, F, ctl.haveSigma);
  for (out.its = ctl.its0;; ++out.its) {
    double pg = 0;
    for (int a = 0; a < k; ++a)
      if (!AtBoundPushed(v, F[a], theta[F[a]], md.g[a])) pg += md.g[a] * md.g[a];
    out.pgnorm = std::sqrt(pg);
    PetscCall(PetscPrintf(comm, "%s  it %2d  %s  f = %.6e  |g| = %.3e  lambda = %.1e\n", ctl.label.c_str(), (int)out.its, Describe(v, F, theta).c_str(), (double)md.f, (double)out.pgnorm, lambda));
    if (ctl.gatol > 0 && out.pgnorm <= ctl.gatol) {
      out.converged = true, out.why = "gradient below tolerance";
      break;
    }
    if (out.its >= ctl.maxIt) {
      out.why = "iteration limit (the best iterate is kept)";
      break;
    }
    std::vector<bool> held(k);
    for (int a = 0; a < k; ++a) held[a] = AtBoundPushed(v, F[a], theta[F[a]], md.g[a]);
    bool                   accepted = false, belowStd = false, belowXtol = false; // of a (nearly) undamped step
    double                 stepNorm = 0;
    std::vector<PetscReal> thetaT(theta);
    // damped (λ > 1e-2: steps were rejected), the undamped step still says whether θ is converged:
    // |H⁻¹g| below stdFraction of the Laplace std is the gradient within the data's resolution,
    // however far λ has grown. Where f is flat to round-off (an ill-conditioned instant), ρ is
    // noise and λ grows on every trial: a fit 1e-7 (relative) from its optimum took 8 evaluations
    // more, or stopped "without converging", from one run to the next (test error_check)
    // (not where the step was cut at a bound: the other components assumed its whole move; not
    // where every parameter is held: no step at all)
    if (lambda > 1e-2 && std::count(held.begin(), held.end(), false) > 0) {
      const Trial un = DampedStep(v, F, md, held, sx, 0.0, theta);
      belowStd       = un.solved && !un.clipped && un.rel < ctl.stdFraction;
    }
    for (int attempt = 0; attempt < 12 && !accepted && !belowStd; ++attempt) {
      const Trial tr = DampedStep(v, F, md, held, sx, lambda, theta);
      PetscCheck(tr.solved, comm, PETSC_ERR_NOT_CONVERGED, "%s: the damped Gauss-Newton matrix is singular (the data do not see every parameter)", ctl.label.c_str());
      const double pred = tr.pred, rel = tr.rel;
      stepNorm          = tr.stepNorm;
      thetaT            = tr.theta;
      // a (nearly) undamped step far below the noise std or below xtol: converged (a heavily
      // damped step is small for another reason)
      belowStd  = lambda <= 1e-2 && rel < ctl.stdFraction;
      belowXtol = lambda <= 1e-2 && stepNorm <= ctl.xtol;
      if (belowStd || belowXtol) break; // not worth an evaluation
      if (pred <= 0) {
        lambda *= 4;
        continue;
      }
      if (ctl.linearisedStep && ctl.haveSigma && lambda <= 1e-2 && lastEvaluated == theta && SecondOrderSmall(v, F, theta, thetaT, held, sx, ctl.stdFraction)) { // the step is the answer; the stepper stays at θ (its sensitivity moves it)
        theta = thetaT, out.linearised = true;
        if (ctl.history) ctl.history->push_back(theta);
        break;
      }
      WindowEval evT;
      PetscCall(prob.Evaluate(thetaT, nEnd, evT));
      lastEvaluated = thetaT;
      ++out.evaluations;
      const ModelX mdT = MakeModel(evT, v, F, ctl.reg);
      const double rho = (md.f - mdT.f) / pred;
      if (mdT.f < md.f) {
        const bool undamped = lambda <= 1e-2; // (a heavily damped step is small for another reason)
        accepted = true;
        theta = thetaT, out.ev = evT, md = mdT;
        lambda = std::max(1e-6, lambda * std::max(1.0 / 3.0, 1.0 - std::pow(2 * rho - 1, 3)));
        if (ctl.history) ctl.history->push_back(theta);
        belowStd  = undamped && rel < ctl.stdFraction; // the step just taken was already negligible
        belowXtol = undamped && stepNorm <= 10 * ctl.xtol;
      } else lambda *= 4;
    }
    if (accepted) {
      sx = MisfitStdX(out.ev, v, F, ctl.haveSigma);
      if (ctl.accepted) PetscCall(ctl.accepted(theta, lambda, out.its + 1));
    }
    if (out.linearised) {
      ++out.its, out.converged = true, out.why = "one linearised Gauss-Newton step";
      break;
    }
    if (belowStd || belowXtol) {
      if (accepted) ++out.its;
      out.converged = true;
      out.why       = belowStd ? "step below " + std::to_string((int)std::lround(100 * ctl.stdFraction)) + " % of the Laplace std" : "step below tolerance";
      break;
    }
    if (!accepted) {
      out.why = "no decrease along the damped Gauss-Newton direction (the best iterate is kept)";
      break;
    }
  }
  out.theta = theta, out.f = md.f;
  out.std.assign(theta.size(), 0.0);
  for (int a = 0; a < k; ++a) out.std[F[a]] = sx[a] * v.dThetadx(F[a], v.X(F[a], theta[F[a]]));
  if (lastEvaluated != theta && !out.linearised) PetscCall(prob.Evaluate(theta, nEnd, out.ev)); // the stepper ends at the accepted θ
  PetscFunctionReturn(0);
}

} // namespace ifsi::lsq
