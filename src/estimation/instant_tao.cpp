// The per-instant optimiser's plumbing (TAO, prefix inv_): parameter vectors on rank 0, the
// stopping rule and best iterate, the Gauss–Newton start of BLMVM's quasi-Newton model.
#include "estimate_internal.hpp"

#include "ifsi/lsq/dense.hpp"
#include "ifsi/lsq/statistics.hpp"

#include <cmath>

namespace ifsi {

// the parameter vector lives on rank 0; every rank needs θ
PetscErrorCode GatherParameters(Vec X, PetscInt n, std::vector<PetscReal> &x)
{
  const PetscScalar *a;
  PetscMPIInt        rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(PetscObjectComm((PetscObject)X), &rank));
  x.assign(n, 0.0);
  PetscCall(VecGetArrayRead(X, &a));
  if (!rank)
    for (PetscInt i = 0; i < n; ++i) x[i] = PetscRealPart(a[i]);
  PetscCall(VecRestoreArrayRead(X, &a));
  PetscCallMPI(MPI_Bcast(x.data(), (int)n, MPIU_REAL, 0, PetscObjectComm((PetscObject)X)));
  PetscFunctionReturn(0);
}

PetscErrorCode SetX(Vec X, const std::vector<PetscReal> &x)
{
  PetscScalar *a;
  PetscInt     nl;
  PetscFunctionBeginUser;
  PetscCall(VecGetLocalSize(X, &nl));
  PetscCall(VecGetArray(X, &a));
  for (PetscInt i = 0; i < nl; ++i) a[i] = x[i];
  PetscCall(VecRestoreArray(X, &a));
  PetscFunctionReturn(0);
}

PetscReal StepOverStd(const std::vector<PetscReal> &g, const std::vector<PetscReal> &H, const std::vector<PetscReal> &Hmisfit, PetscReal J, PetscInt nObs, bool haveSigma)
{
  const int           m = (int)g.size();
  std::vector<double> d(g.begin(), g.end());
  if (m == 0 || !lsq::Solve(std::vector<double>(H.begin(), H.end()), m, d)) return INFINITY;
  const std::vector<double> sd = lsq::LaplaceStd(std::vector<double>(Hmisfit.begin(), Hmisfit.end()), m, J, nObs, haveSigma);
  PetscReal                 r  = 0;
  for (int i = 0; i < m; ++i) r = PetscMax(r, std::isfinite(sd[i]) && sd[i] > 0 ? PetscAbsReal(d[i]) / sd[i] : INFINITY);
  return r;
}

PetscErrorCode InstantConvergenceTest(Tao tao, void *ctx)
{
  auto              *s = static_cast<InstantStop *>(ctx);
  TaoConvergedReason reason;
  PetscInt           its, n;
  PetscReal          f, gnorm, cnorm, xdiff;
  Vec                X;
  PetscFunctionBeginUser;
  PetscCall(TaoDefaultConvergenceTest(tao, NULL)); // gatol, NaN, iteration and evaluation limits
  PetscCall(TaoGetSolutionStatus(tao, &its, &f, &gnorm, &cnorm, &xdiff, &reason));
  if (f == s->bestF) s->bestGnorm = gnorm; // the best point so far is this iterate
  if (reason != TAO_CONTINUE_ITERATING && reason != TAO_DIVERGED_MAXITS) PetscFunctionReturn(0);
  PetscCall(TaoGetSolution(tao, &X));
  PetscCall(VecGetSize(X, &n));
  std::vector<PetscReal> x, theta;
  PetscCall(GatherParameters(X, n, x));
  for (PetscReal v : x) theta.push_back(s->eo->Theta(v));
  // the statistical rule, at the iterate TAO holds when the last evaluation was there (also at
  // its start: a warm start already within the fraction stops with no step)
  if (s->eo->stopStd > 0 && s->modelTheta == theta && StepOverStd(s->modelG, s->modelH, s->misfitH, s->misfitJ, s->nObs, s->haveSigma) <= s->eo->stopStd) {
    s->why = "Gauss-Newton step below " + std::to_string((int)std::lround(100 * s->eo->stopStd)) + " % of the Laplace std";
    PetscCall(TaoSetConvergedReason(tao, TAO_CONVERGED_USER));
    s->thetaPrev = theta, s->fPrev = f;
    PetscFunctionReturn(0);
  }
  if (its > 0 && s->thetaPrev.size() == theta.size()) {
    PetscReal step = 0;
    for (size_t i = 0; i < theta.size(); ++i) step = PetscMax(step, PetscAbsReal(std::log(theta[i] / s->thetaPrev[i])));
    const PetscReal decrease = (s->fPrev - f) / PetscMax(PetscAbsReal(s->fPrev), PETSC_MIN_REAL);
    if (step <= s->eo->xtol) {
      s->why = "step in log E below -estimate_xtol";
      PetscCall(TaoSetConvergedReason(tao, TAO_CONVERGED_STEPTOL));
    } else if (decrease >= 0 && decrease <= s->eo->ftol) {
      s->why = "relative decrease of J below -estimate_ftol";
      PetscCall(TaoSetConvergedReason(tao, TAO_CONVERGED_USER));
    }
  }
  s->thetaPrev = theta, s->fPrev = f;
  PetscFunctionReturn(0);
}

PetscErrorCode InstantResult(Tao tao, const InstantStop &stop, const std::vector<PetscReal> &solution, InstantOutcome *out)
{
  TaoConvergedReason reason;
  PetscFunctionBeginUser;
  PetscCall(TaoGetConvergedReason(tao, &reason));
  out->converged = reason > 0;
  out->stop      = !stop.why.empty() && reason > 0 ? stop.why : TaoConvergedReasons[reason];
  out->theta     = solution;
  PetscCall(TaoGetSolutionStatus(tao, NULL, NULL, &out->gnorm, NULL, NULL, NULL));
  if (!out->converged && !stop.bestTheta.empty()) out->theta = stop.bestTheta, out->gnorm = stop.bestGnorm; // TAO may stop away from it (a failed line search)
  PetscFunctionReturn(0);
}

PetscErrorCode CreateInstantTao(MPI_Comm comm, PetscInt n, const EstimateOptions &eo, PetscErrorCode (*fg)(Tao, Vec, PetscReal *, Vec, void *), void *ctx, InstantStop *stop, Tao *tao, Vec *x)
{
  PetscMPIInt rank;
  VecHandle   lo, hi;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(VecCreateMPI(comm, rank ? 0 : n, n, x));
  PetscCall(VecDuplicate(*x, lo.out()));
  PetscCall(VecDuplicate(*x, hi.out()));
  PetscCall(VecSet(lo, eo.ToX(eo.Emin)));
  PetscCall(VecSet(hi, eo.ToX(eo.Emax)));
  PetscCall(TaoCreate(comm, tao));
  PetscCall(TaoSetOptionsPrefix(*tao, "inv_"));
  PetscCall(TaoSetType(*tao, TAOBLMVM));
  PetscCall(TaoSetSolution(*tao, *x));
  PetscCall(TaoSetVariableBounds(*tao, lo, hi));
  PetscCall(TaoSetObjectiveAndGradient(*tao, NULL, fg, ctx));
  PetscCall(TaoSetMaximumIterations(*tao, 50));
  PetscCall(TaoSetTolerances(*tao, PETSC_DEFAULT, 0.0, 0.0));
  stop->eo = &eo;
  PetscCall(TaoSetConvergenceTest(*tao, InstantConvergenceTest, stop));
  PetscFunctionReturn(0);
}

namespace {

// BLMVM's starting quasi-Newton matrix diag(d): a shell with the MatMult and MatSolve that the
// LMVM matrix asks of a user J0
PetscErrorCode DiagMult(Mat J0, Vec x, Vec y)
{
  Vec d;
  PetscFunctionBeginUser;
  PetscCall(MatShellGetContext(J0, &d));
  PetscCall(VecPointwiseMult(y, d, x));
  PetscFunctionReturn(0);
}
PetscErrorCode DiagSolve(Mat J0, Vec x, Vec y)
{
  Vec d;
  PetscFunctionBeginUser;
  PetscCall(MatShellGetContext(J0, &d));
  PetscCall(VecPointwiseDivide(y, x, d));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode AttachDiagonalH0(Tao tao, Vec x, PetscBool *lmvm, Vec *d, Mat *H0)
{
  PetscInt nl, n;
  PetscFunctionBeginUser;
  *d = NULL, *H0 = NULL;
  PetscCall(PetscObjectTypeCompareAny((PetscObject)tao, lmvm, TAOBLMVM, TAOLMVM, ""));
  if (!*lmvm) PetscFunctionReturn(0);
  PetscCall(VecDuplicate(x, d));
  PetscCall(VecSet(*d, 1.0));
  PetscCall(VecGetLocalSize(x, &nl));
  PetscCall(VecGetSize(x, &n));
  PetscCall(MatCreateShell(PetscObjectComm((PetscObject)x), nl, nl, n, n, *d, H0));
  PetscCall(MatShellSetOperation(*H0, MATOP_MULT, (void (*)(void))DiagMult));
  PetscCall(MatShellSetOperation(*H0, MATOP_SOLVE, (void (*)(void))DiagSolve));
  PetscCall(TaoLMVMSetH0(tao, *H0));
  PetscFunctionReturn(0);
}

std::vector<PetscReal> GaussNewtonDiagonal(const EstimateOptions &eo, const std::vector<PetscReal> &H, const std::vector<PetscReal> &g, PetscReal J, const std::vector<PetscReal> &x0)
{
  const size_t           m = x0.size();
  std::vector<PetscReal> diag(m);
  PetscReal              g2 = 0;
  for (size_t i = 0; i < m; ++i) g2 += std::pow(g[i] * eo.dThetadx(x0[i]), 2);
  for (size_t i = 0; i < m; ++i) {
    const PetscReal s = eo.dThetadx(x0[i]);
    diag[i]           = H[i * m + i] * s * s;
    if (!(diag[i] > 0) || !std::isfinite(diag[i])) diag[i] = J > 0 && g2 > 0 ? g2 / (2 * J) : 1.0;
  }
  return diag;
}

} // namespace ifsi
