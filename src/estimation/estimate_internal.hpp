#pragma once
// Pieces shared by the two estimation modes of `ifsi estimate` (src/estimation/estimate.cpp: per-instant
// with TAO; src/estimation/window_estimate.cpp: one parameter set per window, Gauss–Newton with forward
// sensitivities). Not a public interface.
#include "ifsi/fsi_state.hpp"
#include "ifsi/measurement.hpp"

#include <petsctao.h>

#include <cmath>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace ifsi {

// Regularisation R(θ), relative to E_reg (both optional, added):
//   Tikhonov (paper 2.10)   ξ_T/2 Σ_i ((θ_i − E_reg)/E_reg)²
//   log-L∞ (paper Prop. 6)  ξ_L/2 max_i log²(θ_i/E_reg)   (nonsmooth where the maximiser switches;
//                           its gradient is taken at the first maximiser)
//   log-W^{1,∞} (paper Prop. 5), hat functions only: with u_i = log²(θ_i/E_reg) at the nodes x_i,
//                           ξ_W/2 (max_i u_i + max_i |u_{i+1} − u_i|/(x_{i+1} − x_i))
//                           (the norm of the nodal interpolant of log²(E/E_reg); gradient at the
//                           first maximisers, no Gauss–Newton term)
// `scale` multiplies all: 1, or the factor chosen by Morozov's discrepancy principle.
struct Regularization {
  PetscReal           xiT = 0, xiL = 0, Ereg = 1, scale = 1, xiW = 0;
  std::vector<double> nodes; // hat nodes (Prop. 5)
  PetscReal           weight() const { return scale * (xiT + xiL + xiW); }
  // R(θ); adds dR/dθ to g and (if given) a Gauss–Newton Hessian to the m×m matrix H
  PetscReal Add(const std::vector<PetscReal> &th, std::vector<PetscReal> &g, std::vector<PetscReal> *H = nullptr) const
  {
    const size_t m = th.size();
    PetscReal    R = 0;
    if (xiT > 0)
      for (size_t i = 0; i < m; ++i) {
        const PetscReal r = (th[i] - Ereg) / Ereg;
        R += 0.5 * scale * xiT * r * r;
        g[i] += scale * xiT * r / Ereg;
        if (H) (*H)[i * m + i] += scale * xiT / (Ereg * Ereg);
      }
    if (xiL > 0 && m) {
      size_t    imax = 0;
      PetscReal lmax = -1;
      for (size_t i = 0; i < m; ++i)
        if (std::abs(std::log(th[i] / Ereg)) > lmax) lmax = std::abs(std::log(th[i] / Ereg)), imax = i;
      const PetscReal l = std::log(th[imax] / Ereg);
      R += 0.5 * scale * xiL * l * l;
      g[imax] += scale * xiL * l / th[imax];
      if (H) (*H)[imax * m + imax] += scale * xiL / (th[imax] * th[imax]);
    }
    if (xiW > 0 && m >= 2 && nodes.size() == m) {
      std::vector<PetscReal> u(m), du(m);
      for (size_t i = 0; i < m; ++i) {
        const PetscReal l = std::log(th[i] / Ereg);
        u[i] = l * l, du[i] = 2 * l / th[i];
      }
      size_t iu = 0, js = 0;
      for (size_t i = 1; i < m; ++i)
        if (u[i] > u[iu]) iu = i;
      auto slope = [&](size_t j) { return (u[j + 1] - u[j]) / (nodes[j + 1] - nodes[j]); };
      for (size_t j = 1; j + 1 < m; ++j)
        if (std::abs(slope(j)) > std::abs(slope(js))) js = j;
      const PetscReal sj = slope(js), sg = sj > 0 ? 1.0 : (sj < 0 ? -1.0 : 0.0), dx = nodes[js + 1] - nodes[js];
      R += 0.5 * scale * xiW * (u[iu] + std::abs(sj));
      g[iu] += 0.5 * scale * xiW * du[iu];
      g[js + 1] += 0.5 * scale * xiW * sg * du[js + 1] / dx;
      g[js] -= 0.5 * scale * xiW * sg * du[js] / dx;
    }
    return R;
  }
};

struct EstimateOptions {
  std::string data, dir = "ifsi-out";
  std::string mode = "per-instant"; // per-instant (paper Problem 2) | window
  PetscInt    windowInstants = 0;   // window mode: instants per window (0: all in one window)
  PetscInt    gnMaxIt = 20;         // window mode: Gauss–Newton iterations per window
  PetscReal   gnXtol  = 1e-9;       // window mode: stop when the step in x is below this
  PetscBool   continuation = PETSC_TRUE; // window mode: grow the fitted window 1, 2, 4, ... instants
  PetscReal   E0 = 1e5, Emin = 1e3, Emax = 1e9, Eref = -1;
  std::string variable = "scaled"; // scaled: x = E/E_ref; log: x = log(E/E_ref) (paper Remark 3)
  std::string method   = "blmvm";
  PetscBool   taylor = PETSC_FALSE;
  PetscInt    gradientCheck = 0; // components of the adjoint gradient checked against finite differences
  PetscReal   gatolRel = 1e-9; // stop when |dJ/dx| <= gatolRel * ½|d|²_W (J's natural scale)
  PetscReal   xi = 0, xiLog = 0, xiW = 0, Ereg = -1; // Tikhonov, log-L∞, log-W^{1,∞} weights, reference E_reg
  std::vector<double> hatNodes;                      // for the W^{1,∞} term (set from the parameterisation)
  PetscReal   morozovTau = 0;               // > 0: per-instant weights scaled so that 2J = τ·n_obs (Morozov)
  PetscBool   errorCheck  = PETSC_FALSE;    // refit at Δt/2 (and h/2) and report the change of E
  PetscBool   errorCheckH = PETSC_TRUE;     // ... including h/2 (-dm_refine + 1)
  Regularization Reg() const { return {xi, xiLog, Ereg, 1.0, xiW, hatNodes}; }

  PetscReal ToX(PetscReal e) const { return variable == "log" ? std::log(e / Eref) : e / Eref; }
  PetscReal Theta(PetscReal x) const { return variable == "log" ? Eref * std::exp(x) : Eref * x; }
  PetscReal dThetadx(PetscReal x) const { return variable == "log" ? Eref * std::exp(x) : Eref; }
};

// A measurement instant τ_k = (n + α)Δt, fitted at step n+1 with the model's η interpolated
// linearly in time between t^n and t^{n+1} (α = 1: on the grid); keyed by the step n+1.
struct Instant {
  PetscInt  k;
  PetscReal alpha;
};
using InstantMap = std::map<PetscInt, Instant>;
// τ_k = (n + α)Δt is fitted at step n+1 (α = 1 on the grid); of several instants inside one step
// only the last is kept (counted in skipped; offGrid: those between steps)
void BuildInstantMap(const Measurements &meas, const Physics &ph, InstantMap *map, PetscInt *offGrid, PetscInt *skipped);

// The model's displacement at the observation points, Bη, tracked through the step unknown w
// (the same BDF update as the wall, src/fsi/fsi_state.cpp):
//   Bη^{n+1} = Bη_hist + (Δt/a0) B_w w,   Bη_hist = (a1 Bη^n − a2 Bη^{n−1})/a0,
// and an instant at t^n + αΔt sees (1 − α)Bη^n + α Bη^{n+1} = Base(α) + Coefficient(α) B_w w.
// One helper for the per-instant misfit and adjoint, the window misfit and its sensitivities
// (a sensitivity ∂Bη/∂θ_i obeys the same update, from zero history).
struct ObservedDisplacement {
  VecHandle cur, prev, work; // Bη^n, Bη^{n−1} (obs space)
  Physics   ph;              // the BDF coefficients of each step (Physics::StepBdf)

  PetscErrorCode Setup(Vec obsTemplate, const Physics &phys)
  {
    PetscFunctionBeginUser;
    ph = phys;
    for (Vec *v : {cur.out(), prev.out(), work.out()}) PetscCall(VecDuplicate(obsTemplate, v));
    PetscCall(Zero());
    PetscFunctionReturn(0);
  }
  PetscErrorCode Zero()
  {
    PetscFunctionBeginUser;
    PetscCall(VecZeroEntries(cur));
    PetscCall(VecZeroEntries(prev));
    PetscFunctionReturn(0);
  }
  PetscErrorCode CopyFrom(const ObservedDisplacement &o)
  {
    PetscFunctionBeginUser;
    PetscCall(VecCopy(o.cur, cur));
    PetscCall(VecCopy(o.prev, prev));
    PetscFunctionReturn(0);
  }
  // of an instant inside step n (t^n → t^{n+1})
  PetscReal Coefficient(PetscReal alpha, PetscInt n) const { return alpha * ph.dt / ph.StepBdf(n).a0; }
  // out = (1 − α)Bη^n + α Bη_hist (backward Euler: Bη^n, copied exactly)
  PetscErrorCode Base(PetscReal alpha, PetscInt n, Vec out) const
  {
    const Physics::Bdf b = ph.StepBdf(n);
    PetscFunctionBeginUser;
    if (!b.second) PetscCall(VecCopy(cur, out));
    else PetscCall(VecAXPBYPCZ(out, 1.0 - alpha + alpha * b.a1 / b.a0, -alpha * b.a2 / b.a0, 0.0, cur, prev));
    PetscFunctionReturn(0);
  }
  // step n with the new B_w w
  PetscErrorCode Advance(Vec Bww, PetscInt n)
  {
    const Physics::Bdf b = ph.StepBdf(n);
    PetscFunctionBeginUser;
    if (!b.second) {
      PetscCall(VecCopy(cur, prev));
      PetscCall(VecAXPY(cur, ph.dt, Bww));
    } else {
      PetscCall(VecAXPBYPCZ(work, b.a1 / b.a0, -b.a2 / b.a0, 0.0, cur, prev));
      PetscCall(VecAXPY(work, ph.dt / b.a0, Bww));
      PetscCall(VecCopy(cur, prev));
      PetscCall(VecCopy(work, cur));
    }
    PetscFunctionReturn(0);
  }
};

// Measured displacement and weights (mask/σ²) of instant k, per observation row (rank 0 layout).
void InstantData(const Measurements &meas, PetscInt k, std::vector<double> &d, std::vector<double> &w);
PetscErrorCode VecFromArray(Vec v, const double *a); // fill the rank-0 entries of an obs vector

// Inverse of a small dense matrix (row-major m×m) by Gauss–Jordan with partial pivoting;
// false when it is singular to 1e-13 relative.
bool InvertSmall(std::vector<PetscReal> H, PetscInt m, std::vector<PetscReal> &Hinv);

// Laplace (Gauss–Newton) standard deviations from H = SᵀWS (m×m): sqrt(σ² diag H⁻¹) with σ² = 1
// when W holds 1/σ² from the data, else the residual variance 2J/(n_obs − m); infinite when H is
// singular or there are no more observations than parameters.
std::vector<PetscReal> LaplaceStdFromH(const std::vector<PetscReal> &H, PetscInt m, PetscReal J, PetscInt nObs, bool haveSigma);

// Taylor test along a direction: prints |J(θ+hδ) − J(θ) − h gd| and its rate for h = 1e-2 … 4e-5
// (the lines the tests parse); Jh(h, &J) evaluates the objective at θ + hδ.
PetscErrorCode TaylorTest(MPI_Comm comm, PetscReal J0, PetscReal gd, const std::function<PetscErrorCode(PetscReal, PetscReal *)> &Jh);

// Parameter vectors of the optimiser live on rank 0: every rank gets θ (n entries); SetX fills
// the locally owned entries.
PetscErrorCode GatherParameters(Vec X, PetscInt n, std::vector<PetscReal> &x);
PetscErrorCode SetX(Vec X, const std::vector<PetscReal> &x);
// The per-instant optimiser: TAO (prefix inv_, default BLMVM) on n parameters owned by rank 0,
// bounds E_min..E_max in the optimiser's variable, 50 iterations; the caller applies
// TaoSetFromOptions once.
PetscErrorCode CreateInstantTao(MPI_Comm comm, PetscInt n, const EstimateOptions &eo, PetscErrorCode (*fg)(Tao, Vec, PetscReal *, Vec, void *), void *ctx, Tao *tao, Vec *x);
// BLMVM scales its first step for a zero-residual problem (2J/|g|², PETSc 3.18): under noise that
// step overshoots, often to a bound, and the line search spends state solves coming back. Its
// quasi-Newton model starts instead from diag(d) (d set by the caller before each solve: the
// Gauss–Newton Hessian's diagonal, GaussNewtonDiagonal). *lmvm: whether the TAO type has such a
// model (BLMVM, LMVM); if not, nothing is attached. After TaoSetFromOptions.
PetscErrorCode AttachDiagonalH0(Tao tao, Vec x, PetscBool *lmvm, Vec *d, Mat *H0);
// d_i = H_ii (dθ_i/dx_i)² of an m×m Gauss–Newton Hessian H in θ at x0; where it has no
// curvature, BLMVM's own scaling |g_x|²/(2J) (g given in θ, g_x = g dθ/dx)
std::vector<PetscReal> GaussNewtonDiagonal(const EstimateOptions &eo, const std::vector<PetscReal> &H, const std::vector<PetscReal> &g, PetscReal J, const std::vector<PetscReal> &x0);

// One estimate (an instant, or a window of instants) for the summary.
struct EstimateRecord {
  PetscReal              t, tFirst; // last and first measurement time it fits
  PetscReal              J, gnorm;
  std::vector<PetscReal> theta, std;
  PetscInt               its, stateSolves, adjointSolves, sensitivitySolves, nInstants;
  PetscReal              regScale = 1; // the Morozov factor on the regularisation weights (1 without)
  PetscInt               nObs     = 0; // observations fitted (for χ² = 2J/n_obs with σ from the data)
  bool                   converged = true; // window mode: false when the fit stopped on a limit (the best iterate is kept)
  std::string            stop;             // window mode: why the fit stopped
};

// Window mode: march the measurement instants in windows of eo.windowInstants; in each, fit
// one θ by projected Gauss–Newton. Fills the records (one per window), the model's B η at
// every instant (fit, fitTimes) and θ per iteration of the first window.
PetscErrorCode RunWindowMode(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, std::vector<EstimateRecord> &records, std::vector<double> &fit,
                             std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history);

// Per-instant mode when some instant lies more than one step after the previous one (or the
// first instant after step 1): every step since the previous instant belongs to the instant's
// problem J_k(θ) and uses its θ, so the gradient runs through several steps — the forward
// sensitivities of the window problem holding that one instant — and TAO fits it as in the
// one-step case. Same outputs as RunWindowMode, one record per instant.
PetscErrorCode RunPerInstantStepped(FsiCase &fc, FsiStepper &fs, Mat Bw, Vec obsTemplate, const Measurements &meas, const InstantMap &instants, const EstimateOptions &eo, std::vector<EstimateRecord> &records,
                                    std::vector<double> &fit, std::vector<double> &fitTimes, std::vector<std::vector<PetscReal>> &history);

// Options set for a nested run (a refit at Δt/2, a model on the refined mesh) and restored after it.
class OptionOverrides {
public:
  PetscErrorCode Set(const std::string &name, const std::string &value)
  {
    const char *val = nullptr;
    PetscBool   had;
    PetscFunctionBeginUser;
    PetscCall(PetscOptionsFindPair(NULL, NULL, name.c_str(), &val, &had));
    saved_.push_back({name, had && val ? val : "", had});
    PetscCall(PetscOptionsSetValue(NULL, name.c_str(), value.empty() ? NULL : value.c_str()));
    PetscFunctionReturn(0);
  }
  PetscErrorCode Restore()
  {
    PetscFunctionBeginUser;
    for (auto it = saved_.rbegin(); it != saved_.rend(); ++it) {
      if (it->had) PetscCall(PetscOptionsSetValue(NULL, it->name.c_str(), it->value.empty() ? NULL : it->value.c_str()));
      else PetscCall(PetscOptionsClearValue(NULL, it->name.c_str()));
    }
    saved_.clear();
    PetscFunctionReturn(0);
  }

private:
  struct Saved {
    std::string name, value;
    PetscBool   had;
  };
  std::vector<Saved> saved_;
};

} // namespace ifsi
