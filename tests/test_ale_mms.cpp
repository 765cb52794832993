// Manufactured solution on a prescribed moving domain: an independent check of the ALE
// (moving-geometry) terms of the production fluid kernels (include/ifsi/kernels/fsi.hpp).
//
// Shares no code with the step system (src/fsi/step_system.cpp, src/fsi/fsi_state.cpp, src/mesh/ale.cpp): its
// own mesh, P2–P1 spaces, auxiliary vector, boundary conditions and time loop (one linear
// solve per step, KSP with LU), and only the pointwise kernels f0_w, f1_w, f0_p, g0/g1/g3_ww,
// g2_wp, g1_pw, f0_open_bd, g0_open_bd and the auxiliary layout enum Aux from the library.
//
// Reference square Ω_0 = (0,1)² (structured triangles), all cells fluid (χ = 1, e = 0). The
// domain moves by a prescribed displacement d(X,t) (loaded as AUX_D, nodal P2 interpolant), the mesh velocity is
// (d^n − d^{n−1})/Δt (AUX_WM), exactly what the production state update produces from d, and
// AUX_GRADD holds ∇d_h cell by cell (discontinuous P1, projected here from the aux d_h itself).
// Only the LoadAux lambda in Run() knows what the auxiliary fields mean.
//   motion "boundary":  d = s(t) (0.1 sin(πX) Y(1−Y), 0.2 Y (1 + X/2))
//     the top edge and the right (traction) edge move; the right edge X = 1 stretches to length
//     1 + 0.3 s, so the Nanson-scaled traction J F⁻ᵀN = (1 + ∂_Y d_y, 0) is not trivial there.
//   motion "interior":  d = s(t) 0.1 sin(πX) sin(πY) (1, 1)
//     vanishes on ∂Ω_0: the domain is fixed, only the mesh moves, so the converged solution
//     must not depend on it.
//
// Exact Eulerian solution on the physical domain (x = X + d), divergence-free in x:
//   stream function ψ = g(t) sin(αx) sin(βy), u = ∂_y ψ, v = −∂_x ψ:
//     u = g β sin(αx) cos(βy),   v = −g α cos(αx) sin(βy),     p = g (c0 + cos x cos y).
// Derivation of the body force f = ρ(∂_t u + C (u·∇)u) − μΔu + ∇p (checked with sympy, not
// generated): ψ is an eigenfunction of the Laplacian, so Δu = −(α²+β²) u; with
//   ∂_x u = gαβ cos(αx)cos(βy), ∂_y u = −gβ² sin(αx)sin(βy),
//   ∂_x v = gα² sin(αx)sin(βy),  ∂_y v = −gαβ cos(αx)cos(βy),
//   (u·∇)u = u ∂_x u + v ∂_y u = g² αβ² sin(αx)cos(αx) (cos²βy + sin²βy) = g² αβ²/2 sin(2αx),
//   (u·∇)v = u ∂_x v + v ∂_y v = g² α²β sin(βy)cos(βy) (sin²αx + cos²αx) = g² α²β/2 sin(2βy),
//   ∇p = −g (sin x cos y, cos x sin y).
// The ALE form with the exact ALE time derivative ∂_t|_X u = ∂_t u + (w_mesh·∇)u is the
// Eulerian equation, ρ(∂_t|_X u + ((C u − w_mesh)·∇)u) − div σ = f, so the same f serves every
// mesh motion; C = 1 Navier–Stokes, C = 0 Stokes (then the mesh-velocity term must remain).
//
// Discrete problem (the paper's semi-implicit step, geometry and convection explicit): on
// Ω^n = X + d^n with u^n and w_mesh^n from the previous step, the production residual plus −J f
// evaluated at (X + d^n(X), t^{n+1}); Dirichlet data u(X + d(X,t^{n+1}), t^{n+1}) on the bottom,
// left and top edges (the nodal value of the moving node, as the wall velocity in the FSI
// problem); on the right edge the production pressure traction +P ñ·v with P = g c0, plus the
// rest of the exact traction, −(σ + P I) ñ·v with ñ = cof(F) N computed here (so a wrong Nanson
// scaling in the kernel is not compensated). Errors are L2 norms on the discrete moved domain:
// ‖e‖² = ∫ J |u_h(X) − u(X + d_h(X))|² dX.
//
// Studies (rates asserted, tables printed; -mms_only space|time|fixed runs one):
//   space: a steady solution (g = 1) on the frozen deformed mesh (s = 1, one step of Δt = 1e8):
//          the pulled-back viscous, pressure, divergence, convection and Nanson terms;
//          velocity O(h³), pressure O(h²).
//   time:  g = 1 + sin(2πt), s = sin(2πt), t ∈ [0, 0.2], Δt = 0.02/0.01/0.005, h = 1/12
//          (-mms_time_n): backward Euler with explicit geometry is first order; an inconsistent ALE term (mass J, mesh velocity, lagged
//          geometry) shows as an error that stops decreasing.
//   the time study with the interior mesh motion (fixed domain) too: a moving mesh that does not
//   move the domain must not change the limit.
#include <petscdmplex.h>
#include <petscds.h>
#include <petscfe.h>
#include <petscksp.h>

#include "ifsi/kernels/fsi.hpp" // after PETSc: the header uses PetscRealPart from petscmath.h

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace k = ifsi::kernels;

namespace {

constexpr PetscReal kAlpha = 2.0, kBeta = 1.5, kC0 = 2.0; // exact solution
constexpr PetscReal kRho = 1.0, kMu = 0.1;
constexpr PetscReal kR0 = 0.5; // axisymmetric: the bottom edge's radius (the axis itself is not in the domain)
// test constants appended after the production ones: g(t) and g'(t) at the forcing time
enum MmsConst { M_G = k::C_NUM, M_GDOT, M_NUM };
// "Face Sets" values of the sides of the unit square
enum Side { SIDE_BOTTOM = 1, SIDE_RIGHT = 2, SIDE_TOP = 3, SIDE_LEFT = 4 };

enum Motion { MOTION_NONE, MOTION_BOUNDARY, MOTION_INTERIOR };

struct Problem {
  Motion    motion    = MOTION_BOUNDARY;
  bool      steady    = false; // g = 1, s = 1
  bool      axi       = false; // axisymmetric (z, r) forms on (0,1) × (R0, R0 + 1)
  PetscReal convection = 1.0;
  PetscReal Y0() const { return axi ? kR0 : 0.0; }
  PetscReal S(PetscReal t) const { return steady ? 1.0 : std::sin(2 * M_PI * t); }
  PetscReal G(PetscReal t) const { return steady ? 1.0 : 1.0 + std::sin(2 * M_PI * t); }
  PetscReal Gdot(PetscReal t) const { return steady ? 0.0 : 2 * M_PI * std::cos(2 * M_PI * t); }
  void      Displacement(const PetscReal X[], PetscReal t, PetscReal d[]) const
  {
    const PetscReal s = S(t), Y = X[1] - Y0(); // (Y from the bottom edge)
    d[0] = d[1] = 0;
    if (motion == MOTION_BOUNDARY) {
      d[0] = s * 0.1 * std::sin(M_PI * X[0]) * Y * (1 - Y);
      d[1] = s * 0.2 * Y * (1 + 0.5 * X[0]);
    } else if (motion == MOTION_INTERIOR) {
      d[0] = d[1] = s * 0.1 * std::sin(M_PI * X[0]) * std::sin(M_PI * Y);
    }
  }
};

// exact velocity, its gradient (row-major ∂u_i/∂x_j), pressure and body force at physical x
struct Exact {
  PetscReal u[2], grad[4], p, f[2];
};

void ExactAt(const PetscReal x[], PetscReal g, PetscReal gdot, PetscReal conv, Exact &e)
{
  const PetscReal a = kAlpha, b = kBeta;
  const PetscReal sa = std::sin(a * x[0]), ca = std::cos(a * x[0]), sb = std::sin(b * x[1]), cb = std::cos(b * x[1]);
  const PetscReal shape[2] = {b * sa * cb, -a * ca * sb};
  e.u[0]    = g * shape[0];
  e.u[1]    = g * shape[1];
  e.grad[0] = g * a * b * ca * cb;
  e.grad[1] = -g * b * b * sa * sb;
  e.grad[2] = g * a * a * sa * sb;
  e.grad[3] = -g * a * b * ca * cb;
  e.p       = g * (kC0 + std::cos(x[0]) * std::cos(x[1]));
  const PetscReal gradp[2] = {-g * std::sin(x[0]) * std::cos(x[1]), -g * std::cos(x[0]) * std::sin(x[1])};
  const PetscReal adv[2]   = {g * g * a * b * b / 2 * std::sin(2 * a * x[0]), g * g * a * a * b / 2 * std::sin(2 * b * x[1])};
  for (int i = 0; i < 2; ++i) e.f[i] = kRho * (gdot * shape[i] + conv * adv[i]) + kMu * (a * a + b * b) * e.u[i] + gradp[i];
}

// The axisymmetric solution at x = (z, r), from the Stokes stream function ψ = g sin(αz) sin(βr):
// u_z = ψ_r/r, u_r = −ψ_z/r (so (1/r)∂_r(r u_r) + ∂_z u_z = 0), p as in the plane case, and
// f = ρ(∂_t u + C (u·∇)u) − μ(Δu_z, Δu_r − u_r/r²) + ∇p with Δ = ∂_zz + ∂_rr + (1/r)∂_r (the
// cylindrical −div σ of a divergence-free u without swirl). Generated by sympy
// (tests/mms_axisymmetric_forcing.py prints this body and asserts the divergence is zero), with
// common subexpressions x0, x1, ... — not hand-derived like the plane force above.
void ExactAxiAt(const PetscReal x[], PetscReal g, PetscReal gdot, PetscReal conv, Exact &e)
{
  using std::cos, std::pow, std::sin;
  const PetscReal z = x[0], r = x[1];
  const PetscReal x0 = 1.0/r;
  const PetscReal x1 = kBeta*x0;
  const PetscReal x2 = kBeta*r;
  const PetscReal x3 = cos(x2);
  const PetscReal x4 = kAlpha*z;
  const PetscReal x5 = sin(x4);
  const PetscReal x6 = g*x5;
  const PetscReal x7 = x3*x6;
  const PetscReal x8 = x1*x7;
  const PetscReal x9 = sin(x2);
  const PetscReal x10 = x0*x9;
  const PetscReal x11 = cos(x4);
  const PetscReal x12 = kAlpha*x11;
  const PetscReal x13 = g*x12;
  const PetscReal x14 = x1*x3;
  const PetscReal x15 = x13*x14;
  const PetscReal x16 = pow(r, -2);
  const PetscReal x17 = kBeta*x16;
  const PetscReal x18 = pow(kBeta, 2);
  const PetscReal x19 = x18*x9;
  const PetscReal x20 = -x0*x19*x6 - x17*x7;
  const PetscReal x21 = pow(kAlpha, 2);
  const PetscReal x22 = g*kAlpha*x11*x16*x9 - x15;
  const PetscReal x23 = cos(r);
  const PetscReal x24 = cos(z);
  const PetscReal x25 = pow(g, 2);
  const PetscReal x26 = x0*x20;
  const PetscReal x27 = x13*x9;
  const PetscReal x28 = 2*x16;
  const PetscReal x29 = 2*x1;
  const PetscReal x30 = x0*x22;
  e.u[0] = x8;
  e.u[1] = -x10*x13;
  e.grad[0] = x15;
  e.grad[1] = x20;
  e.grad[2] = x10*x21*x6;
  e.grad[3] = x22;
  e.p = g*(kC0 + x23*x24);
  e.f[0] = -g*x23*sin(z) - kMu*(x1*x6*(-x18*x3 + x28*x3 + x29*x9) - x21*x8 + x26) + kRho*(conv*(x12*x16*x18*x25*pow(x3, 2)*x5 - x26*x27) + gdot*x14*x5);
  e.f[1] = -g*x24*sin(r) - kMu*(g*pow(kAlpha, 3)*x10*x11 + x0*x13*(x19 - x28*x9 + x29*x3) + x30 + x27/pow(r, 3)) + kRho*(conv*(x17*x21*x25*x3*pow(x5, 2)*x9 - x27*x30) - gdot*x10*x12);
}

void ExactAt(const PetscReal x[], PetscReal g, PetscReal gdot, PetscReal conv, bool axi, Exact &e)
{
  if (axi) ExactAxiAt(x, g, gdot, conv, e);
  else ExactAt(x, g, gdot, conv, e);
}

// F = I + ∇_X d from the auxiliary gradient (own formulas, not the library's AleMap)
struct Geometry {
  PetscReal F[4], J, x[2];
};
// (in face integrals PETSc 3.18's auxiliary gradients are wrong: there ∇d comes from the
// cell-wise field AUX_GRADD, face = true)
void GeometryAt(const PetscReal X[], const PetscScalar a[], const PetscInt aOff[], const PetscScalar a_x[], const PetscInt aOff_x[], Geometry &g, bool face = false)
{
  const PetscScalar *gd = face ? &a[aOff[k::AUX_GRADD]] : &a_x[aOff_x[k::AUX_D]], *d = &a[aOff[k::AUX_D]];
  for (int i = 0; i < 4; ++i) g.F[i] = (i == 0 || i == 3 ? 1.0 : 0.0) + PetscRealPart(gd[i]);
  g.J = g.F[0] * g.F[3] - g.F[1] * g.F[2];
  for (int i = 0; i < 2; ++i) g.x[i] = X[i] + PetscRealPart(d[i]);
}

#define MMS_ARGS                                                                                                              \
  PetscInt dim, PetscInt Nf, PetscInt NfAux, const PetscInt uOff[], const PetscInt uOff_x[], const PetscScalar u[],           \
    const PetscScalar u_t[], const PetscScalar u_x[], const PetscInt aOff[], const PetscInt aOff_x[], const PetscScalar a[], \
    const PetscScalar a_t[], const PetscScalar a_x[], PetscReal t

// production momentum residual minus the body force on Ω^n
void f0_w_mms(MMS_ARGS, const PetscReal X[], PetscInt nc, const PetscScalar c[], PetscScalar f0[])
{
  k::f0_w(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, X, nc, c, f0);
  Geometry g;
  Exact    e;
  GeometryAt(X, a, aOff, a_x, aOff_x, g);
  const bool axi = PetscRealPart(c[k::C_AXI]) != 0;
  ExactAt(g.x, PetscRealPart(c[M_G]), PetscRealPart(c[M_GDOT]), PetscRealPart(c[k::C_CONV]), axi, e);
  const PetscReal w = axi ? g.x[1] : 1.0; // the weight r of the step geometry
  for (int i = 0; i < 2; ++i) f0[i] -= g.J * w * e.f[i];
}

// production pressure traction +P ñ·v plus the rest of the exact traction −(σ + P I) ñ·v
void f0_traction_mms(MMS_ARGS, const PetscReal X[], const PetscReal n[], PetscInt nc, const PetscScalar c[], PetscScalar f0[])
{
  k::f0_open_bd<0>(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, X, n, nc, c, f0);
  Geometry g;
  Exact    e;
  GeometryAt(X, a, aOff, a_x, aOff_x, g, true);
  const bool axi = PetscRealPart(c[k::C_AXI]) != 0;
  ExactAt(g.x, PetscRealPart(c[M_G]), PetscRealPart(c[M_GDOT]), 0.0, axi, e);
  const PetscReal w = axi ? g.x[1] : 1.0; // (σ_θθ does not act on a face of the meridian plane)
  // ñ = cof(F) N, cof(F) = [[F11, −F10], [−F01, F00]]
  const PetscReal nt[2] = {g.F[3] * n[0] - g.F[2] * n[1], -g.F[1] * n[0] + g.F[0] * n[1]};
  const PetscReal P     = PetscRealPart(c[k::C_PRES0]);
  for (int i = 0; i < 2; ++i) {
    PetscReal s = 0;
    for (int j = 0; j < 2; ++j) s += (kMu * (e.grad[i * 2 + j] + e.grad[j * 2 + i]) + (i == j ? P - e.p : 0.0)) * nt[j];
    f0[i] -= w * s;
  }
}

void obj_u(MMS_ARGS, const PetscReal X[], PetscInt nc, const PetscScalar c[], PetscScalar obj[])
{
  Geometry g;
  Exact    e;
  GeometryAt(X, a, aOff, a_x, aOff_x, g);
  const bool axi = PetscRealPart(c[k::C_AXI]) != 0;
  ExactAt(g.x, PetscRealPart(c[M_G]), 0.0, 0.0, axi, e);
  PetscReal s = 0;
  for (int i = 0; i < 2; ++i) s += PetscSqr(PetscRealPart(u[uOff[0] + i]) - e.u[i]);
  obj[0] = g.J * (axi ? g.x[1] : 1.0) * s; // (axisymmetric: the r-weighted norm)
}
void obj_p(MMS_ARGS, const PetscReal X[], PetscInt nc, const PetscScalar c[], PetscScalar obj[])
{
  Geometry g;
  Exact    e;
  GeometryAt(X, a, aOff, a_x, aOff_x, g);
  const bool axi = PetscRealPart(c[k::C_AXI]) != 0;
  ExactAt(g.x, PetscRealPart(c[M_G]), 0.0, 0.0, axi, e);
  obj[0] = g.J * (axi ? g.x[1] : 1.0) * PetscSqr(PetscRealPart(u[uOff[1]]) - e.p);
}

// ∇_X d_h of the aux vector itself, for the cell-wise gradient field AUX_GRADD
void grad_aux_d(MMS_ARGS, const PetscReal X[], PetscInt nc, const PetscScalar c[], PetscScalar g[])
{
  for (PetscInt i = 0; i < dim * dim; ++i) g[i] = u_x[uOff_x[k::AUX_D] + i];
}
#undef MMS_ARGS

// --- projections (ctx = Problem); X is the reference coordinate
PetscErrorCode ExactVelocity(PetscInt, PetscReal t, const PetscReal X[], PetscInt, PetscScalar *v, void *ctx)
{
  const Problem *pb = (const Problem *)ctx;
  PetscReal      d[2], x[2];
  Exact          e;
  pb->Displacement(X, t, d);
  x[0] = X[0] + d[0], x[1] = X[1] + d[1];
  ExactAt(x, pb->G(t), 0.0, 0.0, pb->axi, e);
  v[0] = e.u[0], v[1] = e.u[1];
  return 0;
}
PetscErrorCode ExactPressure(PetscInt, PetscReal t, const PetscReal X[], PetscInt, PetscScalar *v, void *ctx)
{
  const Problem *pb = (const Problem *)ctx;
  PetscReal      d[2], x[2];
  Exact          e;
  pb->Displacement(X, t, d);
  x[0] = X[0] + d[0], x[1] = X[1] + d[1];
  ExactAt(x, pb->G(t), 0.0, 0.0, pb->axi, e);
  v[0] = e.p;
  return 0;
}

struct AuxCtx {
  const Problem *pb;
  PetscReal      dt;
};
PetscErrorCode AuxOne(PetscInt, PetscReal, const PetscReal[], PetscInt Nc, PetscScalar *v, void *)
{
  for (PetscInt i = 0; i < Nc; ++i) v[i] = 1.0;
  return 0;
}
PetscErrorCode AuxZero(PetscInt, PetscReal, const PetscReal[], PetscInt Nc, PetscScalar *v, void *)
{
  for (PetscInt i = 0; i < Nc; ++i) v[i] = 0.0;
  return 0;
}
PetscErrorCode AuxDisplacement(PetscInt, PetscReal t, const PetscReal X[], PetscInt, PetscScalar *v, void *ctx)
{
  PetscReal d[2];
  ((const AuxCtx *)ctx)->pb->Displacement(X, t, d);
  v[0] = d[0], v[1] = d[1];
  return 0;
}
// (d(t) − d(t − Δt))/Δt: the production mesh velocity of a prescribed displacement history
PetscErrorCode AuxMeshVelocity(PetscInt, PetscReal t, const PetscReal X[], PetscInt, PetscScalar *v, void *ctx)
{
  const AuxCtx *ac = (const AuxCtx *)ctx;
  PetscReal     d1[2], d0[2];
  ac->pb->Displacement(X, t, d1);
  ac->pb->Displacement(X, t - ac->dt, d0);
  v[0] = (d1[0] - d0[0]) / ac->dt, v[1] = (d1[1] - d0[1]) / ac->dt;
  return 0;
}

// copy field `from` of a local vector into field `to` of another (same P2 space, same mesh)
PetscErrorCode CopyField(DM dmFrom, Vec vFrom, PetscInt from, DM dmTo, Vec vTo, PetscInt to)
{
  PetscSection       sf, st;
  const PetscScalar *a;
  PetscScalar       *b;
  PetscInt           pStart, pEnd;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(dmFrom, &sf));
  PetscCall(DMGetLocalSection(dmTo, &st));
  PetscCall(PetscSectionGetChart(sf, &pStart, &pEnd));
  PetscCall(VecGetArrayRead(vFrom, &a));
  PetscCall(VecGetArray(vTo, &b));
  for (PetscInt p = pStart; p < pEnd; ++p) {
    PetscInt nf, nt, of, ot;
    PetscCall(PetscSectionGetFieldDof(sf, p, from, &nf));
    PetscCall(PetscSectionGetFieldDof(st, p, to, &nt));
    PetscCheck(nf == nt, PETSC_COMM_SELF, PETSC_ERR_PLIB, "field layouts differ");
    PetscCall(PetscSectionGetFieldOffset(sf, p, from, &of));
    PetscCall(PetscSectionGetFieldOffset(st, p, to, &ot));
    for (PetscInt i = 0; i < nf; ++i) b[ot + i] = a[of + i];
  }
  PetscCall(VecRestoreArray(vTo, &b));
  PetscCall(VecRestoreArrayRead(vFrom, &a));
  PetscFunctionReturn(0);
}

// discontinuous P1 Lagrange, Nc components, quadrature of `like`
PetscErrorCode CreateDiscontinuousP1(PetscInt Nc, PetscFE like, PetscFE *fe)
{
  PetscSpace      sp;
  PetscDualSpace  dsp;
  DM              K;
  PetscQuadrature q, fq;
  PetscFunctionBeginUser;
  PetscCall(PetscSpaceCreate(PETSC_COMM_SELF, &sp));
  PetscCall(PetscSpaceSetType(sp, PETSCSPACEPOLYNOMIAL));
  PetscCall(PetscSpaceSetNumComponents(sp, Nc));
  PetscCall(PetscSpaceSetNumVariables(sp, 2));
  PetscCall(PetscSpaceSetDegree(sp, 1, PETSC_DETERMINE));
  PetscCall(PetscSpaceSetUp(sp));
  PetscCall(PetscDualSpaceCreate(PETSC_COMM_SELF, &dsp));
  PetscCall(PetscDualSpaceSetType(dsp, PETSCDUALSPACELAGRANGE));
  PetscCall(DMPlexCreateReferenceCell(PETSC_COMM_SELF, DM_POLYTOPE_TRIANGLE, &K));
  PetscCall(PetscDualSpaceSetDM(dsp, K));
  PetscCall(DMDestroy(&K));
  PetscCall(PetscDualSpaceSetNumComponents(dsp, Nc));
  PetscCall(PetscDualSpaceSetOrder(dsp, 1));
  PetscCall(PetscDualSpaceLagrangeSetContinuity(dsp, PETSC_FALSE));
  PetscCall(PetscDualSpaceSetUp(dsp));
  PetscCall(PetscFEGetQuadrature(like, &q));
  PetscCall(PetscFEGetFaceQuadrature(like, &fq));
  PetscCall(PetscObjectReference((PetscObject)q)); // consumed by PetscFECreateFromSpaces
  PetscCall(PetscObjectReference((PetscObject)fq));
  PetscCall(PetscFECreateFromSpaces(sp, dsp, q, fq, fe));
  PetscFunctionReturn(0);
}

// n×n squares of the unit box (0,1) × (y0, y0 + 1), each cut into two counter-clockwise triangles
// (this PETSc has no simplex generator); "Face Sets" marks the four sides
PetscErrorCode CreateUnitSquare(MPI_Comm comm, PetscInt n, PetscReal y0, DM *dm)
{
  std::vector<PetscInt>  cells;
  std::vector<PetscReal> coords;
  DMLabel                lab;
  PetscInt               fStart, fEnd;
  PetscFunctionBeginUser;
  for (PetscInt j = 0; j <= n; ++j)
    for (PetscInt i = 0; i <= n; ++i) coords.push_back((PetscReal)i / n), coords.push_back(y0 + (PetscReal)j / n);
  for (PetscInt j = 0; j < n; ++j)
    for (PetscInt i = 0; i < n; ++i) {
      const PetscInt v00 = j * (n + 1) + i, v10 = v00 + 1, v01 = v00 + n + 1, v11 = v01 + 1;
      for (PetscInt v : {v00, v10, v11, v00, v11, v01}) cells.push_back(v);
    }
  PetscCall(DMPlexCreateFromCellListPetsc(comm, 2, 2 * n * n, (n + 1) * (n + 1), 3, PETSC_TRUE, cells.data(), 2, coords.data(), dm));
  PetscCall(DMCreateLabel(*dm, "Face Sets"));
  PetscCall(DMGetLabel(*dm, "Face Sets", &lab));
  PetscCall(DMPlexGetHeightStratum(*dm, 1, &fStart, &fEnd));
  for (PetscInt f = fStart; f < fEnd; ++f) {
    PetscInt support;
    PetscCall(DMPlexGetSupportSize(*dm, f, &support));
    if (support != 1) continue;
    PetscReal vol, x[3], nrm[3];
    PetscCall(DMPlexComputeCellGeometryFVM(*dm, f, &vol, x, nrm));
    const PetscReal tol = 1e-12;
    const PetscInt  side = std::abs(x[1] - y0) < tol ? SIDE_BOTTOM : std::abs(x[0] - 1) < tol ? SIDE_RIGHT : std::abs(x[1] - y0 - 1) < tol ? SIDE_TOP : SIDE_LEFT;
    PetscCall(DMLabelSetValue(lab, f, side));
  }
  PetscFunctionReturn(0);
}

struct Errors {
  PetscReal u, p;
};

// one run: n×n box, `steps` steps of Δt from t = 0
PetscErrorCode Run(const Problem &pb, PetscInt n, PetscReal dt, PetscInt steps, Errors *err)
{
  MPI_Comm  comm = PETSC_COMM_WORLD;
  DM        mesh, dm, dmErr, dmAux;
  PetscFE   feW, feP, fe0, feV, feG;
  DM        dmG;
  Vec       gLoc;
  Vec       xLoc, fLoc, auxLoc, r, delta, xErr;
  Mat       A;
  KSP       ksp;
  DMLabel   faces;
  PetscInt  bd;
  AuxCtx    actx{&pb, dt};
  PetscFunctionBeginUser;
  PetscCall(CreateUnitSquare(comm, n, pb.Y0(), &mesh));
  const PetscInt qorder = 3; // Gauss rules exact to degree 7 (the forcing is smooth)
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, 2, 2, PETSC_TRUE, 2, qorder, &feW));
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, 2, 1, PETSC_TRUE, 1, qorder, &feP));
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, 2, 1, PETSC_TRUE, 0, qorder, &fe0));
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, 2, 2, PETSC_TRUE, 2, qorder, &feV));
  PetscCall(PetscFECopyQuadrature(feW, feP));
  PetscCall(PetscFECopyQuadrature(feW, fe0));
  PetscCall(PetscFECopyQuadrature(feW, feV));
  PetscCall(CreateDiscontinuousP1(4, feW, &feG));

  // unknowns (w, p) with the boundary conditions
  PetscCall(DMClone(mesh, &dm));
  PetscCall(DMSetField(dm, 0, NULL, (PetscObject)feW));
  PetscCall(DMSetField(dm, 1, NULL, (PetscObject)feP));
  PetscCall(DMCreateDS(dm));
  PetscCall(DMGetLabel(dm, "Face Sets", &faces));
  {
    const PetscInt dirichlet[3] = {SIDE_BOTTOM, SIDE_TOP, SIDE_LEFT}, traction = SIDE_RIGHT;
    PetscCall(DMAddBoundary(dm, DM_BC_ESSENTIAL, "dirichlet", faces, 3, dirichlet, 0, 0, NULL, (void (*)(void))ExactVelocity, NULL, (void *)&pb, NULL));
    PetscCall(DMAddBoundary(dm, DM_BC_NATURAL, "traction", faces, 1, &traction, 0, 0, NULL, NULL, NULL, NULL, &bd));
    PetscDS       ds;
    PetscWeakForm wf;
    PetscCall(DMGetDS(dm, &ds));
    PetscCall(PetscDSSetResidual(ds, 0, f0_w_mms, k::f1_w));
    PetscCall(PetscDSSetResidual(ds, 1, k::f0_p, NULL));
    PetscCall(PetscDSSetJacobian(ds, 0, 0, k::g0_ww, k::g1_ww, NULL, k::g3_ww));
    PetscCall(PetscDSSetJacobian(ds, 0, 1, k::g0_wp, NULL, k::g2_wp, NULL)); // (g0: axisymmetric hoop couplings, zero in plane)
    PetscCall(PetscDSSetJacobian(ds, 1, 0, k::g0_pw, k::g1_pw, NULL, NULL));
    PetscCall(PetscDSGetBoundary(ds, bd, &wf, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL));
    PetscCall(PetscWeakFormSetIndexBdResidual(wf, faces, traction, 0, 0, 0, f0_traction_mms, 0, NULL));
    PetscCall(PetscWeakFormSetIndexBdJacobian(wf, faces, traction, 0, 0, 0, 0, k::g0_open_bd<0>, 0, NULL, 0, NULL, 0, NULL));
  }
  // same fields without constraints: error integrals of a local vector that already holds the
  // boundary values (no re-insertion at another time)
  PetscCall(DMClone(mesh, &dmErr));
  PetscCall(DMSetField(dmErr, 0, NULL, (PetscObject)feW));
  PetscCall(DMSetField(dmErr, 1, NULL, (PetscObject)feP));
  PetscCall(DMCreateDS(dmErr));
  {
    PetscDS ds;
    PetscCall(DMGetDS(dmErr, &ds));
    PetscCall(PetscDSSetObjective(ds, 0, obj_u));
    PetscCall(PetscDSSetObjective(ds, 1, obj_p));
  }
  // auxiliary fields in the production layout: χ, e scalar P0; the rest vector P2
  PetscCall(DMClone(mesh, &dmAux));
  PetscCall(DMSetField(dmAux, k::AUX_CHI, NULL, (PetscObject)fe0));
  PetscCall(DMSetField(dmAux, k::AUX_E, NULL, (PetscObject)fe0));
  for (PetscInt f = 0; f < k::AUX_NUM; ++f)
    if (f != k::AUX_CHI && f != k::AUX_E) PetscCall(DMSetField(dmAux, f, NULL, (PetscObject)(f == k::AUX_GRADD ? feG : feV)));
  PetscCall(DMCreateDS(dmAux));
  PetscCall(DMClone(mesh, &dmG));
  PetscCall(DMSetField(dmG, 0, NULL, (PetscObject)feG));
  PetscCall(DMCreateDS(dmG));
  PetscCall(DMCreateLocalVector(dmG, &gLoc));
  PetscCall(DMCreateLocalVector(dmAux, &auxLoc));
  PetscCall(DMSetAuxiliaryVec(dm, NULL, 0, 0, auxLoc));
  PetscCall(DMSetAuxiliaryVec(dm, faces, SIDE_RIGHT, 0, auxLoc));
  PetscCall(DMSetAuxiliaryVec(dmErr, NULL, 0, 0, auxLoc));

  PetscCall(DMCreateLocalVector(dm, &xLoc));
  PetscCall(VecDuplicate(xLoc, &fLoc));
  PetscCall(DMCreateGlobalVector(dm, &r));
  PetscCall(VecDuplicate(r, &delta));
  PetscCall(DMCreateGlobalVector(dmErr, &xErr));
  PetscCall(DMCreateMatrix(dm, &A));
  PetscCall(KSPCreate(comm, &ksp));
  PetscCall(KSPSetOptionsPrefix(ksp, "mms_"));
  PetscCall(KSPSetType(ksp, KSPPREONLY));
  {
    PC pc;
    PetscCall(KSPGetPC(ksp, &pc));
    PetscCall(PCSetType(pc, PCLU));
    PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
  }
  PetscCall(KSPSetFromOptions(ksp));

  // initial state: the exact solution's nodal values
  {
    PetscErrorCode (*funcs[2])(PetscInt, PetscReal, const PetscReal[], PetscInt, PetscScalar *, void *) = {ExactVelocity, ExactPressure};
    void *ctxs[2] = {(void *)&pb, (void *)&pb};
    PetscCall(DMProjectFunctionLocal(dm, 0.0, funcs, ctxs, INSERT_ALL_VALUES, xLoc));
  }
  PetscScalar c[M_NUM] = {0};
  c[k::C_RHOF] = kRho, c[k::C_MU] = kMu, c[k::C_DT] = dt, c[k::C_BASE] = 1.0, c[k::C_EW] = 0.0;
  c[k::C_CONV] = pb.convection, c[k::C_BF_KIND0] = k::BF_NONE; // backflow: a stabilisation, not consistent
  c[k::C_AXI]  = pb.axi ? 1.0 : 0.0;
  // aux at time level t: geometry d(t), mesh velocity (d(t) − d(t−Δt))/Δt, previous velocity u
  auto LoadAux = [&](PetscReal t) {
    PetscErrorCode (*funcs[k::AUX_NUM])(PetscInt, PetscReal, const PetscReal[], PetscInt, PetscScalar *, void *);
    void *ctxs[k::AUX_NUM];
    for (PetscInt f = 0; f < k::AUX_NUM; ++f) funcs[f] = AuxZero, ctxs[f] = (void *)&actx;
    funcs[k::AUX_CHI] = AuxOne;
    funcs[k::AUX_D]   = AuxDisplacement;
    funcs[k::AUX_WM]  = AuxMeshVelocity;
    PetscFunctionBeginUser;
    PetscCall(DMProjectFunctionLocal(dmAux, t, funcs, ctxs, INSERT_ALL_VALUES, auxLoc));
    PetscCall(CopyField(dm, xLoc, 0, dmAux, auxLoc, k::AUX_U));  // backward Euler: velocity history w^n ...
    PetscCall(CopyField(dm, xLoc, 0, dmAux, auxLoc, k::AUX_UC)); // ... and the convective velocity u* = u^n
    {
      void (*gf[1])(PetscInt, PetscInt, PetscInt, const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], PetscReal,
                    const PetscReal[], PetscInt, const PetscScalar[], PetscScalar[]) = {grad_aux_d};
      PetscCall(DMProjectFieldLocal(dmG, t, auxLoc, gf, INSERT_ALL_VALUES, gLoc));
      PetscCall(CopyField(dmG, gLoc, 0, dmAux, auxLoc, k::AUX_GRADD));
    }
    PetscFunctionReturn(0);
  };
  for (PetscInt step = 0; step < steps; ++step) {
    const PetscReal t = step * dt, tNext = (step + 1) * dt;
    KSPConvergedReason reason;
    PetscCall(LoadAux(t));
    c[M_G] = pb.G(tNext), c[M_GDOT] = pb.Gdot(tNext), c[k::C_PRES0] = pb.G(tNext) * kC0;
    {
      PetscDS ds;
      PetscCall(DMGetDS(dm, &ds));
      PetscCall(PetscDSSetConstants(ds, M_NUM, c));
    }
    PetscCall(VecZeroEntries(xLoc));
    PetscCall(DMPlexInsertBoundaryValues(dm, PETSC_TRUE, xLoc, tNext, NULL, NULL, NULL));
    // the step is linear in (w, p): r(x_bc + δ) = r(x_bc) + M δ = 0
    PetscCall(VecZeroEntries(fLoc));
    PetscCall(DMPlexSNESComputeResidualFEM(dm, xLoc, fLoc, NULL));
    PetscCall(VecZeroEntries(r));
    PetscCall(DMLocalToGlobal(dm, fLoc, ADD_VALUES, r));
    PetscCall(VecScale(r, -1.0));
    PetscCall(MatZeroEntries(A));
    PetscCall(DMPlexSNESComputeJacobianFEM(dm, xLoc, A, A, NULL));
    PetscCall(KSPSetOperators(ksp, A, A));
    PetscCall(KSPSolve(ksp, r, delta));
    PetscCall(KSPGetConvergedReason(ksp, &reason));
    PetscCheck(reason >= 0, comm, PETSC_ERR_NOT_CONVERGED, "MMS step solve failed: %s", KSPConvergedReasons[reason]);
    PetscCall(VecZeroEntries(fLoc)); // δ with zero constrained entries (not set by the scatter)
    PetscCall(DMGlobalToLocal(dm, delta, INSERT_VALUES, fLoc));
    PetscCall(VecAXPY(xLoc, 1.0, fLoc));
  }
  // errors on the discrete domain at the final time
  {
    const PetscReal tEnd = steps * dt;
    PetscScalar     integral[2];
    PetscDS         ds;
    PetscCall(LoadAux(tEnd));
    c[M_G] = pb.G(tEnd), c[M_GDOT] = 0;
    PetscCall(DMGetDS(dmErr, &ds));
    PetscCall(PetscDSSetConstants(ds, M_NUM, c));
    PetscCall(DMLocalToGlobal(dmErr, xLoc, INSERT_VALUES, xErr));
    PetscCall(DMPlexComputeIntegralFEM(dmErr, xErr, integral, NULL));
    err->u = std::sqrt(PetscRealPart(integral[0]));
    err->p = std::sqrt(PetscRealPart(integral[1]));
  }
  PetscCall(KSPDestroy(&ksp));
  PetscCall(MatDestroy(&A));
  for (Vec *v : {&xLoc, &fLoc, &auxLoc, &r, &delta, &xErr, &gLoc}) PetscCall(VecDestroy(v));
  for (PetscFE *fe : {&feW, &feP, &fe0, &feV, &feG}) PetscCall(PetscFEDestroy(fe));
  for (DM *d : {&mesh, &dm, &dmErr, &dmAux, &dmG}) PetscCall(DMDestroy(d));
  PetscFunctionReturn(0);
}

int failures = 0;
void Check(bool ok, const std::string &what)
{
  PetscPrintf(PETSC_COMM_WORLD, "%s %s\n", ok ? "PASS" : "FAIL", what.c_str());
  failures += !ok;
}

const char *MotionName(Motion m) { return m == MOTION_NONE ? "none" : m == MOTION_BOUNDARY ? "boundary" : "interior"; }

// space study: the steady solution on the frozen deformed mesh (s = 1), one step of Δt = 1e8, h =
// 1/8, 1/16, 1/32; asserts the L2 rates between the two finest
PetscErrorCode SpaceStudy(Problem pb, const char *label)
{
  std::vector<PetscReal> eu, ep;
  char                   buf[256];
  PetscFunctionBeginUser;
  pb.steady = true;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s, deformed mesh (s = 1), one step of dt = 1e8:\n  %6s %12s %6s %12s %6s\n", label, "h", "|u-u_h|", "rate", "|p-p_h|", "rate"));
  for (PetscInt n : {8, 16, 32}) {
    Errors e;
    PetscCall(Run(pb, n, 1e8, 1, &e));
    eu.push_back(e.u), ep.push_back(e.p);
    const size_t i = eu.size() - 1;
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  1/%-4d %12.4e %6.2f %12.4e %6.2f\n", (int)n, e.u, i ? std::log(eu[i - 1] / eu[i]) / std::log(2.0) : 0.0, e.p, i ? std::log(ep[i - 1] / ep[i]) / std::log(2.0) : 0.0));
  }
  const double ru = std::log(eu[1] / eu[2]) / std::log(2.0), rp = std::log(ep[1] / ep[2]) / std::log(2.0);
  std::snprintf(buf, sizeof buf, "%s: velocity L2 rate %.2f > 2.7", label, ru);
  Check(ru > 2.7, buf);
  std::snprintf(buf, sizeof buf, "%s: pressure L2 rate %.2f > 1.7", label, rp);
  Check(rp > 1.7, buf);
  PetscFunctionReturn(0);
}

// time study: g = 1 + sin 2πt, s = sin 2πt on t ∈ [0, 0.2] with 10, 20, 40 steps at h = 1/n;
// asserts first order between the two finest
PetscErrorCode TimeStudy(const Problem &pb, PetscInt n, const char *label)
{
  const PetscReal        T = 0.2;
  std::vector<PetscReal> eu;
  char                   buf[256];
  PetscFunctionBeginUser;
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, "%s, motion %s, h = 1/%d, t = %g:\n  %8s %12s %6s %12s\n", label, MotionName(pb.motion), (int)n, (double)T, "dt", "|u-u_h|", "rate", "|p-p_h|"));
  for (PetscInt steps : {10, 20, 40}) {
    Errors e;
    PetscCall(Run(pb, n, T / steps, steps, &e));
    eu.push_back(e.u);
    const size_t i = eu.size() - 1;
    PetscCall(PetscPrintf(PETSC_COMM_WORLD, "  %8.5f %12.4e %6.2f %12.4e\n", (double)(T / steps), e.u, i ? std::log(eu[i - 1] / eu[i]) / std::log(2.0) : 0.0, e.p));
  }
  const double rt = std::log(eu[1] / eu[2]) / std::log(2.0);
  std::snprintf(buf, sizeof buf, "%s, motion %s: velocity rate in dt %.2f in (0.85, 1.2)", label, MotionName(pb.motion), rt);
  Check(rt > 0.85 && rt < 1.2, buf);
  PetscFunctionReturn(0);
}

} // namespace

int main(int argc, char **argv)
{
  PetscFunctionBeginUser;
  PetscCall(PetscInitialize(&argc, &argv, NULL, "ALE manufactured-solution test\n"));
  char      only[64] = "";
  PetscInt  nTime = 12;
  PetscCall(PetscOptionsGetString(NULL, NULL, "-mms_only", only, sizeof(only), NULL)); // space|time|fixed|axisymmetric
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-mms_time_n", &nTime, NULL));
  PetscInt spaceMotion = MOTION_BOUNDARY; // (other motions for diagnosis)
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-mms_space_motion", &spaceMotion, NULL));
  const bool all = only[0] == 0;
  char       label[64];

  for (PetscReal conv : {0.0, 1.0}) {
    const char *model = conv > 0 ? "Navier-Stokes" : "Stokes";
    Problem     pb;
    pb.convection = conv;
    // --- space: steady solution on the frozen deformed mesh
    if (all || !std::strcmp(only, "space")) {
      pb.motion = (Motion)spaceMotion;
      std::snprintf(label, sizeof label, "%s space", model);
      PetscCall(SpaceStudy(pb, label));
    }
    // --- time: moving boundary, then moving mesh on a fixed domain
    for (Motion m : {MOTION_BOUNDARY, MOTION_INTERIOR}) {
      if (!(all || !std::strcmp(only, "time") || (!std::strcmp(only, "fixed") && m == MOTION_INTERIOR))) continue;
      pb.motion = m;
      std::snprintf(label, sizeof label, "%s time", model);
      PetscCall(TimeStudy(pb, nTime, label));
    }
  }
  // --- axisymmetric (z, r) forms (C_AXI = 1) on (0,1) × (0.5, 1.5), Navier–Stokes: the r weights
  // on the moving geometry (r = X_r + d_r), the hoop terms u_r/r, 2μu_r/r², p/r and their couplings
  if (all || !std::strcmp(only, "axisymmetric")) {
    Problem pb;
    pb.axi = true, pb.motion = (Motion)spaceMotion;
    PetscCall(SpaceStudy(pb, "axisymmetric space, Navier-Stokes"));
    for (Motion m : {MOTION_BOUNDARY, MOTION_INTERIOR}) {
      pb.motion = m;
      PetscCall(TimeStudy(pb, nTime, "axisymmetric time, Navier-Stokes"));
    }
  }
  PetscCall(PetscPrintf(PETSC_COMM_WORLD, failures ? "%d failed\n" : "all checks passed\n", failures));
  PetscCall(PetscFinalize());
  return failures ? 1 : 0;
}
