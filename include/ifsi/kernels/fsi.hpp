#pragma once
// Pointwise kernels of the monolithic step system (paper eq. 2.5; docs/theory.md).
//
// Solution fields:  0: w  velocity, continuous over fluid ∪ wall (P2)
//                      fluid: w = u^{n+1};  wall: w = ∂η/∂t at t^{n+1}, η^{n+1} = η_hist + C_DT·w
//                   1: p  pressure (P1), meaningful on fluid vertices only
// Auxiliary fields (formed by FsiState::LoadAux from the carried state; with the BDF
// coefficients (a0, a1, a2) = (1, 1, 0) for backward Euler, (3/2, 2, 1/2) for BDF2, and
// C_DT = Δt/a0, every time derivative below is a0/Δt (y^{n+1} − y_hist)):
//                   AUX_CHI  fluid indicator χ_f (P0): 1 fluid, 0 wall
//                   AUX_E    stiffness map e(x) (P0): the wall Young modulus is C_EW·e(x)
//                   AUX_D    extrapolated mesh displacement d* (P2): fluid geometry Ω* = X + d*(X)
//                   AUX_U    velocity history w_hist = (a1 w^n − a2 w^{n−1})/a0 (P2)
//                   AUX_WM   extrapolated mesh velocity w_mesh* (P2)
//                   AUX_ETA  wall displacement history η_hist = (a1 η^n − a2 η^{n−1})/a0 (P2)
//                   AUX_UC   extrapolated fluid velocity u* of the convective term (P2)
// (BE: d* = d^n, u* = w^n, w_mesh* = (d^n − d^{n−1})/Δt, w_hist = w^n, η_hist = η^n.)
//                   AUX_BETA membrane curvature coefficient β (P0, on the fluid cells beside Σ;
//                            paper eq. 6.1; 0 elsewhere and for the thick wall)
//                   AUX_NRM  membrane: the unit normal of Σ at its nodes (P2; the face normals averaged
//                            at shared vertices), continuous along Σ (0 elsewhere)
//                   AUX_GRADD ∇_X d^n cell by cell (discontinuous P1, dim×dim row-major): the
//                            boundary kernels read the geometry from it, because PETSc 3.18 returns
//                            wrong auxiliary-field gradients in face integrals (tangential part
//                            scaled by the face Jacobian; found by tests/test_ale_mms.cpp)
//
// Fluid terms are integrated on Ω^n pulled back to the reference mesh (F = I + ∇d, J = det F,
// ∇_x = ∇_X F^{-1}), wall terms on the reference configuration. The residual is affine in the
// wall stiffness: r = C_BASE·(E-free terms) + C_EW·e(x)·(elastic + ring terms); assembling with
// (C_BASE, C_EW) = (1, 0) and (0, 1) gives the pieces M0, M1 of M(E) = M0 + E M1.
#include <petscsystypes.h>

namespace ifsi::kernels {

enum Aux { AUX_CHI = 0, AUX_E, AUX_D, AUX_U, AUX_WM, AUX_ETA, AUX_UC, AUX_GRADD, AUX_BETA, AUX_NRM, AUX_NUM };
enum Const {
  C_RHOF = 0, C_RHOS, C_MU, C_NU, C_DT, C_BETA0, C_BASE, C_EW, C_CONV, // C_CONV: 1 Navier–Stokes, 0 Stokes
  C_AXI,                  // 1: axisymmetric (x, y) = (z, r) forms (r-weighted, hoop terms), 0: plane
  C_PRES0,                // C_PRES0 + slot: pressure P(t) of natural boundary `slot`
  C_BF_KIND0 = C_PRES0 + 8,  // C_BF_KIND0 + slot: backflow stabilisation of boundary `slot` (enum Backflow)
  C_BF_BETA0 = C_BF_KIND0 + 8, // C_BF_BETA0 + slot: its coefficient β
  C_BF_BETAN0 = C_BF_BETA0 + 8, // C_BF_BETAN0 + slot: BF_TANGENTIAL's coefficient β_n of the normal part
  // weights of the model-gap effects (src/fsi/effects.cpp; each is an affine parameter, 0 = plain model)
  C_KS = C_BF_BETAN0 + 8, // tissue support stiffness k_s on the tissue boundary: traction −k_s (η·n) n
  C_CS,                   // tissue support damping c_s: traction −c_s (∂_tη·n) n
  C_EV,                   // Kelvin–Voigt wall viscosity E_v: stress E S_s(η) + E_v S_s(∂_tη), ring term alike
  C_PSCALE0,              // C_PSCALE0 + slot: relative change s of the pressure of boundary `slot`, P → (1 + s) P
  C_NLOAD0 = C_PSCALE0 + 8, // C_NLOAD0 + slot: a unit normal load on boundary `slot` (assembles the flux
                            // functional b_i = ∫ φ_i·n ds of the outlet resistance, StepSystem)
  C_HS = C_NLOAD0 + 8,     // membrane thickness h_s (paper eq. 6.1)
  C_SLIP,                   // membrane: penalty γ of the tangential velocity on Σ
  C_GEOM,                   // 1: the thick wall's geometric (initial-stress) stiffness, -wall_geometric_stiffness
  C_NUM
};
constexpr int kMaxPressureSlots = 8;
// Backflow stabilisations of an open boundary (docs/theory.md §2.1), with c = u^n − w_mesh^n and
// |c·n|₋ = max(−c·n, 0):
//   BF_VELOCITY   β ρ/2 ∫ |c·n|₋ u·v                  (Esmaily Moghadam et al. 2011)
//   BF_TANGENTIAL ρ/2 ∫ |c·n|₋ (β (u − (u·n)n) + β_n (u·n)n)·v   (the tangential velocity; by default
//                 β_n = 0, β_n = β is BF_VELOCITY)
//   BF_GRADIENT   β ρ/2 ∫ |c·n|₋ ∇_Γu : ∇_Γv          (tangential derivatives, Bertoglio–Caiazzo; β is a length²)
enum Backflow { BF_NONE = 0, BF_VELOCITY, BF_TANGENTIAL, BF_GRADIENT, BF_NUM };

// --- geometry of the ALE map -------------------------------------------------------------
struct AleMap {
  PetscReal F[9], Finv[9], J; // row-major dim×dim
};

inline void MakeAleMap(PetscInt dim, const PetscScalar *gradD, AleMap &m)
{
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) m.F[i * dim + k] = (i == k ? 1.0 : 0.0) + PetscRealPart(gradD[i * dim + k]);
  const PetscReal *F = m.F;
  if (dim == 2) {
    m.J       = F[0] * F[3] - F[1] * F[2];
    m.Finv[0] = F[3] / m.J;
    m.Finv[1] = -F[1] / m.J;
    m.Finv[2] = -F[2] / m.J;
    m.Finv[3] = F[0] / m.J;
  } else {
    m.J = F[0] * (F[4] * F[8] - F[5] * F[7]) - F[1] * (F[3] * F[8] - F[5] * F[6]) + F[2] * (F[3] * F[7] - F[4] * F[6]);
    const PetscReal iJ = 1.0 / m.J;
    m.Finv[0] = (F[4] * F[8] - F[5] * F[7]) * iJ;
    m.Finv[1] = (F[2] * F[7] - F[1] * F[8]) * iJ;
    m.Finv[2] = (F[1] * F[5] - F[2] * F[4]) * iJ;
    m.Finv[3] = (F[5] * F[6] - F[3] * F[8]) * iJ;
    m.Finv[4] = (F[0] * F[8] - F[2] * F[6]) * iJ;
    m.Finv[5] = (F[2] * F[3] - F[0] * F[5]) * iJ;
    m.Finv[6] = (F[3] * F[7] - F[4] * F[6]) * iJ;
    m.Finv[7] = (F[1] * F[6] - F[0] * F[7]) * iJ;
    m.Finv[8] = (F[0] * F[4] - F[1] * F[3]) * iJ;
  }
}

// physical gradient G_ij = Σ_k ∂u_i/∂X_k Finv_kj
inline void PhysGrad(PetscInt dim, const PetscScalar *gradX, const AleMap &m, PetscReal *G)
{
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) {
      PetscReal s = 0;
      for (PetscInt k = 0; k < dim; ++k) s += PetscRealPart(gradX[i * dim + k]) * m.Finv[k * dim + j];
      G[i * dim + j] = s;
    }
}

inline PetscReal Chi(const PetscScalar a[], const PetscInt aOff[]) { return PetscRealPart(a[aOff[AUX_CHI]]); }

// --- axisymmetric forms (C_AXI = 1; docs/theory.md §2.4) ---------------------------------
// On a 2D (z, r) mesh with the axis at r = 0, every integral carries the weight r (the 2π is
// dropped everywhere alike) and the hoop components enter: ∇·u = ∂_z u_z + ∂_r u_r + u_r/r,
// ε_θθ = u_r/r in the viscous stress and the wall strain. Plane forms: weight 1, no hoop term.
inline bool Axisymmetric(const PetscScalar c[]) { return PetscRealPart(c[C_AXI]) != 0.0; }
// the fluid's radius on the step's geometry Ω* (reference point X + d*) and the wall's (reference)
inline PetscReal FluidRadius(const PetscReal x[], const PetscScalar a[], const PetscInt aOff[]) { return x[1] + PetscRealPart(a[aOff[AUX_D] + 1]); }
inline PetscReal FluidWeight(const PetscReal x[], const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[]) { return Axisymmetric(c) ? FluidRadius(x, a, aOff) : 1.0; }
inline PetscReal WallWeight(const PetscReal x[], const PetscScalar c[]) { return Axisymmetric(c) ? x[1] : 1.0; }

// component j of the explicit convective (relative) velocity C u* − w_mesh* of the fluid terms and
// the backflow term, C = C_CONV (1 Navier–Stokes, 0 Stokes): one place for the time scheme's
// extrapolation. The mesh-velocity part stays in Stokes mode: ∂_t|_x u = ∂_t|_X u − (w_mesh·∇)u,
// without it a moving mesh changes the Stokes solution even on a fixed domain (tests/test_ale_mms.cpp).
inline PetscReal ConvectiveVelocity(const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[], PetscInt j) { return PetscRealPart(c[C_CONV] * a[aOff[AUX_UC] + j] - a[aOff[AUX_WM] + j]); }

// Lamé-like factors of S_s (T_s = E S_s): S_s(η) = a (∇η + ∇ηᵀ) + b (∇·η) I
inline void WallFactors(const PetscScalar c[], PetscReal *a, PetscReal *b)
{
  const PetscReal nu = PetscRealPart(c[C_NU]);
  *a = 1.0 / (2.0 * (1.0 + nu));
  *b = nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
}

#define IFSI_KERNEL_ARGS                                                                                                     \
  PetscInt dim, PetscInt Nf, PetscInt NfAux, const PetscInt uOff[], const PetscInt uOff_x[], const PetscScalar u[],           \
    const PetscScalar u_t[], const PetscScalar u_x[], const PetscInt aOff[], const PetscInt aOff_x[], const PetscScalar a[], \
    const PetscScalar a_t[], const PetscScalar a_x[], PetscReal t
#define IFSI_JAC_ARGS IFSI_KERNEL_ARGS, PetscReal u_tShift, const PetscReal x[], PetscInt numConstants, const PetscScalar c[]

// The volume kernels come in two region modules (src/fsi/physics_modules.cpp registers them by
// name): the ALE Navier–Stokes fluid (fluid_*: every term ∝ C_BASE) and the thick linear-elastic
// wall (wall_*). The cell assembler (src/mesh/cell_assembler.cpp) calls each region's set on
// its own cells; the PetscFE reference path registers the χ-dispatching kernels at the end of
// this block, which call the same functions.

// ---------------------------------------------------------------- fluid (ALE Navier–Stokes on Ω^n)
inline void fluid_f0_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  const PetscReal    dt = PetscRealPart(c[C_DT]);
  const PetscScalar *w = &u[uOff[0]], *wn = &a[aOff[AUX_U]];
  AleMap             m;
  PetscReal          G[9];
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  PhysGrad(dim, &u_x[uOff_x[0]], m, G);
  const PetscReal rho = PetscRealPart(c[C_RHOF]);
  PetscReal       conv[3];
  for (PetscInt j = 0; j < dim; ++j) conv[j] = ConvectiveVelocity(a, aOff, c, j);
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i) {
    PetscScalar s = rho / dt * (w[i] - wn[i]);
    for (PetscInt j = 0; j < dim; ++j) s += rho * G[i * dim + j] * conv[j];
    f0[i] = c[C_BASE] * m.J * om * s;
  }
  // hoop part of (T_f, ∇v) r: (2μ u_r/r² − p/r) v_r r
  if (Axisymmetric(c)) f0[1] += c[C_BASE] * m.J * (2.0 * PetscRealPart(c[C_MU]) * w[1] / om - u[uOff[1]]);
}

inline void fluid_f1_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f1[])
{
  AleMap    m;
  PetscReal G[9], S[9];
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  PhysGrad(dim, &u_x[uOff_x[0]], m, G);
  const PetscReal mu = PetscRealPart(c[C_MU]), p = PetscRealPart(u[uOff[1]]);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) S[i * dim + j] = mu * (G[i * dim + j] + G[j * dim + i]) - (i == j ? p : 0.0);
  // Piola: f1_ik = J Σ_j S_ij Finv_kj
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) {
      PetscReal s = 0;
      for (PetscInt j = 0; j < dim; ++j) s += S[i * dim + j] * m.Finv[k * dim + j];
      f1[i * dim + k] = c[C_BASE] * m.J * om * s;
    }
}

inline void fluid_f0_p(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  PetscReal div = 0;
  for (PetscInt g = 0; g < dim; ++g)
    for (PetscInt k = 0; k < dim; ++k) div += PetscRealPart(u_x[uOff_x[0] + g * dim + k]) * m.Finv[k * dim + g];
  // axisymmetric: (∇·u + u_r/r) r
  const PetscReal hoop = Axisymmetric(c) ? PetscRealPart(u[uOff[0] + 1]) : 0.0;
  f0[0] = -c[C_BASE] * m.J * (FluidWeight(x, a, aOff, c) * div + hoop);
}

inline void fluid_g0_ww(IFSI_JAC_ARGS, PetscScalar g0[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  const PetscReal om = FluidWeight(x, a, aOff, c), s = PetscRealPart(c[C_BASE]) * m.J * PetscRealPart(c[C_RHOF]) / PetscRealPart(c[C_DT]) * om;
  for (PetscInt i = 0; i < dim; ++i) g0[i * dim + i] = s;
  if (Axisymmetric(c)) g0[1 * dim + 1] += PetscRealPart(c[C_BASE]) * m.J * 2.0 * PetscRealPart(c[C_MU]) / om;
}

// convection: test value, trial gradient
inline void fluid_g1_ww(IFSI_JAC_ARGS, PetscScalar g1[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  const PetscReal rho = PetscRealPart(c[C_RHOF]);
  PetscReal       conv[3], cx[3];
  for (PetscInt j = 0; j < dim; ++j) conv[j] = ConvectiveVelocity(a, aOff, c, j);
  for (PetscInt k = 0; k < dim; ++k) {
    cx[k] = 0;
    for (PetscInt j = 0; j < dim; ++j) cx[k] += m.Finv[k * dim + j] * conv[j];
  }
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) g1[(i * dim + i) * dim + k] = PetscRealPart(c[C_BASE]) * m.J * om * rho * cx[k];
}

inline void fluid_g3_ww(IFSI_JAC_ARGS, PetscScalar g3[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  const PetscReal s = PetscRealPart(c[C_BASE]) * m.J * PetscRealPart(c[C_MU]) * FluidWeight(x, a, aOff, c);
  PetscReal       Gm[9];
  for (PetscInt k = 0; k < dim; ++k)
    for (PetscInt l = 0; l < dim; ++l) {
      Gm[k * dim + l] = 0;
      for (PetscInt j = 0; j < dim; ++j) Gm[k * dim + l] += m.Finv[k * dim + j] * m.Finv[l * dim + j];
    }
  // ∂f1_ik/∂(∂w_g/∂X_l) = J μ (δ_ig (Finv Finvᵀ)_lk + Finv_li Finv_kg)
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt g = 0; g < dim; ++g)
      for (PetscInt k = 0; k < dim; ++k)
        for (PetscInt l = 0; l < dim; ++l) g3[((i * dim + g) * dim + k) * dim + l] = s * ((i == g ? Gm[l * dim + k] : 0.0) + m.Finv[l * dim + i] * m.Finv[k * dim + g]);
}

// pressure in the momentum equation: test gradient of w, trial p
inline void fluid_g2_wp(IFSI_JAC_ARGS, PetscScalar g2[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) g2[i * dim + k] = -PetscRealPart(c[C_BASE]) * m.J * om * m.Finv[k * dim + i];
}

// axisymmetric hoop couplings of p and u_r (value–value): −J p v_r in the momentum equation,
// −J u_r q in the continuity equation (zero in the plane forms)
inline void fluid_g0_wp(IFSI_JAC_ARGS, PetscScalar g0[])
{
  if (!Axisymmetric(c)) return;
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  g0[1] = -PetscRealPart(c[C_BASE]) * m.J;
}
inline void fluid_g0_pw(IFSI_JAC_ARGS, PetscScalar g0[])
{
  if (!Axisymmetric(c)) return;
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  g0[1] = -PetscRealPart(c[C_BASE]) * m.J;
}

// continuity: test p, trial gradient of w
inline void fluid_g1_pw(IFSI_JAC_ARGS, PetscScalar g1[])
{
  AleMap m;
  MakeAleMap(dim, &a_x[aOff_x[AUX_D]], m);
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt g = 0; g < dim; ++g)
    for (PetscInt k = 0; k < dim; ++k) g1[g * dim + k] = -PetscRealPart(c[C_BASE]) * m.J * om * m.Finv[k * dim + g];
}

// ---------------------------------------------------------------- thick linear-elastic wall (reference configuration)
// The stress is E S_s(η^{n+1}) + E_v S_s(w) = S_s(E η_hist + (E C_DT + E_v) w) (S_s is linear): the
// kernels form that combination's value Q and gradient G once. Axisymmetric: the weight r = X_r,
// the hoop strain Q_r/r in the trace, and the hoop stress S_θθ = 2a Q_r/r + b tr tested with v_r/r.
struct WallStrain {
  PetscReal Q[3], G[9]; // E η_hist + Ew w and its gradient
  PetscReal tr, hoop;   // trace of the strain (hoop included) and the hoop strain (0 in the plane)
};
inline void MakeWallStrain(PetscInt dim, const PetscScalar u[], const PetscInt uOff[], const PetscScalar u_x[], const PetscInt uOff_x[], const PetscScalar a[], const PetscInt aOff[], const PetscScalar a_x[],
                           const PetscInt aOff_x[], const PetscReal x[], const PetscScalar c[], PetscReal E, PetscReal Ew, WallStrain &st)
{
  const PetscScalar *w = &u[uOff[0]], *gw = &u_x[uOff_x[0]], *en = &a[aOff[AUX_ETA]], *ge = &a_x[aOff_x[AUX_ETA]];
  st.tr = 0;
  for (PetscInt i = 0; i < dim; ++i) {
    st.Q[i] = PetscRealPart(E * en[i] + Ew * w[i]);
    for (PetscInt k = 0; k < dim; ++k) st.G[i * dim + k] = PetscRealPart(E * ge[i * dim + k] + Ew * gw[i * dim + k]);
    st.tr += st.G[i * dim + i];
  }
  st.hoop = Axisymmetric(c) ? st.Q[1] / x[1] : 0.0;
  st.tr += st.hoop;
}

inline void wall_f0_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  const PetscReal    dt = PetscRealPart(c[C_DT]);
  const PetscScalar *w = &u[uOff[0]], *wn = &a[aOff[AUX_U]], *etan = &a[aOff[AUX_ETA]];
  const PetscReal    E = PetscRealPart(c[C_EW] * a[aOff[AUX_E]]), Ev = PetscRealPart(c[C_EV]), rho = PetscRealPart(c[C_RHOS]), beta0 = PetscRealPart(c[C_BETA0]);
  const PetscReal    om = WallWeight(x, c);
  for (PetscInt i = 0; i < dim; ++i) f0[i] = om * (c[C_BASE] * rho / dt * (w[i] - wn[i]) + beta0 * (E * (etan[i] + dt * w[i]) + Ev * w[i]));
  if (Axisymmetric(c)) {
    PetscReal aa, bb;
    WallFactors(c, &aa, &bb);
    WallStrain st;
    MakeWallStrain(dim, u, uOff, u_x, uOff_x, a, aOff, a_x, aOff_x, x, c, E, E * dt + Ev, st);
    f0[1] += 2.0 * aa * st.hoop + bb * st.tr; // S_θθ (v_r/r) r
  }
}

// -wall_geometric_stiffness (plane and 3D forms): the first Piola stress of the linear strain,
// P = (I + ∇η) σ(η), to second order: the wall's stress σ* = E S_s(d*) on the step's extrapolated
// geometry (d = η on the wall), lagged, turning with the wall, ∇η^{n+1} σ* added to σ(η^{n+1}).
// It is the geometric (initial-stress) stiffness that balances the pressure's follower load on a
// rotated wall (docs/theory.md §4, "A rotation the linear wall does not resist"); affine in E, so
// it belongs to the E pieces, which then change with the state every step (StepSystem::Assemble).
inline void WallGeometricStress(PetscInt dim, const PetscScalar a_x[], const PetscInt aOff_x[], PetscReal E, PetscReal aa, PetscReal bb, PetscReal S[9])
{
  const PetscScalar *gd = &a_x[aOff_x[AUX_D]];
  PetscReal          tr = 0;
  for (PetscInt l = 0; l < dim; ++l) tr += PetscRealPart(gd[l * dim + l]);
  for (PetscInt l = 0; l < dim; ++l)
    for (PetscInt k = 0; k < dim; ++k) S[l * dim + k] = E * (aa * PetscRealPart(gd[l * dim + k] + gd[k * dim + l]) + (l == k ? bb * tr : 0.0));
}

inline void wall_f1_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f1[])
{
  const PetscReal dt = PetscRealPart(c[C_DT]);
  PetscReal       aa, bb;
  WallFactors(c, &aa, &bb);
  const PetscReal E = PetscRealPart(c[C_EW] * a[aOff[AUX_E]]), om = WallWeight(x, c);
  WallStrain      st;
  MakeWallStrain(dim, u, uOff, u_x, uOff_x, a, aOff, a_x, aOff_x, x, c, E, E * dt + PetscRealPart(c[C_EV]), st);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) f1[i * dim + k] = om * (aa * (st.G[i * dim + k] + st.G[k * dim + i]) + (i == k ? bb * st.tr : 0.0));
  if (PetscRealPart(c[C_GEOM]) != 0.0 && E != 0.0) {
    PetscReal          S[9];
    const PetscScalar *gw = &u_x[uOff_x[0]], *ge = &a_x[aOff_x[AUX_ETA]];
    WallGeometricStress(dim, a_x, aOff_x, E, aa, bb, S);
    for (PetscInt i = 0; i < dim; ++i)
      for (PetscInt k = 0; k < dim; ++k) {
        PetscReal v = 0;
        for (PetscInt l = 0; l < dim; ++l) v += PetscRealPart(ge[i * dim + l] + dt * gw[i * dim + l]) * S[l * dim + k]; // ∇η^{n+1} σ*
        f1[i * dim + k] += om * v;
      }
  }
}

// ∂(E S_s)/∂w scales with s = E C_DT + E_v
inline PetscReal WallRate(const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[]) { return PetscRealPart(c[C_EW] * a[aOff[AUX_E]]) * PetscRealPart(c[C_DT]) + PetscRealPart(c[C_EV]); }

inline void wall_g0_ww(IFSI_JAC_ARGS, PetscScalar g0[])
{
  const PetscReal dt = PetscRealPart(c[C_DT]), rate = WallRate(a, aOff, c);
  const PetscReal s  = WallWeight(x, c) * (PetscRealPart(c[C_BASE]) * PetscRealPart(c[C_RHOS]) / dt + rate * PetscRealPart(c[C_BETA0]));
  for (PetscInt i = 0; i < dim; ++i) g0[i * dim + i] = s;
  if (Axisymmetric(c)) {
    PetscReal aa, bb;
    WallFactors(c, &aa, &bb);
    g0[1 * dim + 1] += rate * (2.0 * aa + bb) / x[1];
  }
}

// axisymmetric: the hoop stress's trace part b ∇·w tested with v_r (g1) and the hoop strain w_r/r
// in the trace tested with ∇·v (g2); zero in the plane forms
inline void wall_g1_ww(IFSI_JAC_ARGS, PetscScalar g1[])
{
  if (!Axisymmetric(c)) return;
  PetscReal aa, bb;
  WallFactors(c, &aa, &bb);
  const PetscReal s = bb * WallRate(a, aOff, c);
  for (PetscInt g = 0; g < dim; ++g) g1[(1 * dim + g) * dim + g] = s;
}
inline void wall_g2_ww(IFSI_JAC_ARGS, PetscScalar g2[])
{
  if (!Axisymmetric(c)) return;
  PetscReal aa, bb;
  WallFactors(c, &aa, &bb);
  const PetscReal s = bb * WallRate(a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i) g2[(i * dim + 1) * dim + i] = s;
}

inline void wall_g3_ww(IFSI_JAC_ARGS, PetscScalar g3[])
{
  PetscReal aa, bb;
  WallFactors(c, &aa, &bb);
  const PetscReal s = WallRate(a, aOff, c) * WallWeight(x, c);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt g = 0; g < dim; ++g)
      for (PetscInt k = 0; k < dim; ++k)
        for (PetscInt l = 0; l < dim; ++l) g3[((i * dim + g) * dim + k) * dim + l] = s * (aa * ((i == g && k == l ? 1.0 : 0.0) + (i == l && k == g ? 1.0 : 0.0)) + (i == k && g == l ? bb : 0.0));
  const PetscReal E = PetscRealPart(c[C_EW] * a[aOff[AUX_E]]);
  if (PetscRealPart(c[C_GEOM]) != 0.0 && E != 0.0) { // ∂(∇η^{n+1} σ*)/∂∇w = C_DT δ_ig σ*_lk
    PetscReal S[9];
    WallGeometricStress(dim, a_x, aOff_x, E, aa, bb, S);
    const PetscReal sg = WallWeight(x, c) * PetscRealPart(c[C_DT]);
    for (PetscInt i = 0; i < dim; ++i)
      for (PetscInt k = 0; k < dim; ++k)
        for (PetscInt l = 0; l < dim; ++l) g3[((i * dim + i) * dim + k) * dim + l] += sg * S[l * dim + k];
  }
}

// ---------------------------------------------------------------- χ-dispatch (PetscFE reference path)
inline void f0_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  if (Chi(a, aOff) > 0.5) fluid_f0_w(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, x, numConstants, c, f0);
  else wall_f0_w(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, x, numConstants, c, f0);
}
inline void f1_w(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f1[])
{
  if (Chi(a, aOff) > 0.5) fluid_f1_w(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, x, numConstants, c, f1);
  else wall_f1_w(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, x, numConstants, c, f1);
}
inline void f0_p(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  f0[0] = 0.0;
  if (Chi(a, aOff) > 0.5) fluid_f0_p(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, x, numConstants, c, f0);
}
inline void g0_ww(IFSI_JAC_ARGS, PetscScalar g0[])
{
  if (Chi(a, aOff) > 0.5) fluid_g0_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g0);
  else wall_g0_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g0);
}
inline void g1_ww(IFSI_JAC_ARGS, PetscScalar g1[])
{
  if (Chi(a, aOff) > 0.5) fluid_g1_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g1);
  else wall_g1_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g1);
}
inline void g2_ww(IFSI_JAC_ARGS, PetscScalar g2[])
{
  if (Chi(a, aOff) < 0.5) wall_g2_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g2);
}
inline void g0_wp(IFSI_JAC_ARGS, PetscScalar g0[])
{
  if (Chi(a, aOff) > 0.5) fluid_g0_wp(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g0);
}
inline void g0_pw(IFSI_JAC_ARGS, PetscScalar g0[])
{
  if (Chi(a, aOff) > 0.5) fluid_g0_pw(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g0);
}
inline void g3_ww(IFSI_JAC_ARGS, PetscScalar g3[])
{
  if (Chi(a, aOff) > 0.5) fluid_g3_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g3);
  else wall_g3_ww(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g3);
}
inline void g2_wp(IFSI_JAC_ARGS, PetscScalar g2[])
{
  if (Chi(a, aOff) > 0.5) fluid_g2_wp(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g2);
}
inline void g1_pw(IFSI_JAC_ARGS, PetscScalar g1[])
{
  if (Chi(a, aOff) > 0.5) fluid_g1_pw(dim, Nf, NfAux, uOff, uOff_x, u, u_t, u_x, aOff, aOff_x, a, a_t, a_x, t, u_tShift, x, numConstants, c, g1);
}

// ---------------------------------------------------------------- natural (open) boundaries
// T_f n = −P(t) n on the moved boundary; the residual term +∫ P n·v ds is pulled back with
// Nanson's formula n ds = J F^{-T} N dS =: ñ dS, F from AUX_GRADD (not a_x: see the field list). Open boundaries may also carry a backflow
// stabilisation (enum Backflow) with the explicit relative velocity c = u^n − w_mesh^n: it removes
// the energy that inflow through a traction boundary injects by convection. |c·n|₋ ds = |c·ñ|₋ dS,
// so the coefficients below need no further surface factor. One instantiation per boundary slot
// (kernels carry no context); kind and β of the slot are kernel constants.
inline void ScaledNormal(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscReal n[], PetscReal nt[])
{
  AleMap m;
  MakeAleMap(dim, &a[aOff[AUX_GRADD]], m);
  for (PetscInt i = 0; i < dim; ++i) {
    nt[i] = 0;
    for (PetscInt k = 0; k < dim; ++k) nt[i] += m.J * m.Finv[k * dim + i] * n[k];
  }
}

// ρ/2 |c·ñ|₋ of an open boundary (0 off the fluid and for Stokes)
inline PetscReal InflowCoefficient(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[], const PetscReal nt[])
{
  if (Chi(a, aOff) < 0.5) return 0.0;
  PetscReal cn = 0;
  for (PetscInt i = 0; i < dim; ++i) cn += ConvectiveVelocity(a, aOff, c, i) * nt[i];
  return PetscRealPart(c[C_CONV]) * 0.5 * PetscRealPart(c[C_RHOF]) * (cn < 0 ? -cn : 0.0);
}

// β ρ/2 |c·ñ|₋ of boundary `slot`
inline PetscReal BackflowCoefficient(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[], PetscInt slot, const PetscReal nt[])
{
  return PetscRealPart(c[C_BF_BETA0 + slot]) * InflowCoefficient(dim, a, aOff, c, nt);
}

inline int BackflowKind(const PetscScalar c[], PetscInt slot) { return (int)PetscRealPart(c[C_BF_KIND0 + slot]); }

// the velocity-value part (BF_VELOCITY, BF_TANGENTIAL) K u of boundary `slot`: K = β ρ/2 |c·ñ|₋ I,
// or ρ/2 |c·ñ|₋ (β (I − n̂n̂ᵀ) + β_n n̂n̂ᵀ)
inline void BackflowValueOperator(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscScalar c[], PetscInt slot, const PetscReal nt[], PetscReal K[])
{
  const int       kind = BackflowKind(c, slot);
  const PetscReal in = InflowCoefficient(dim, a, aOff, c, nt), beta = PetscRealPart(c[C_BF_BETA0 + slot]), betan = PetscRealPart(c[C_BF_BETAN0 + slot]);
  PetscReal       nn = 0;
  for (PetscInt i = 0; i < dim; ++i) nn += nt[i] * nt[i];
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) {
      const PetscReal id = (i == j ? 1.0 : 0.0), nnij = nt[i] * nt[j] / nn;
      PetscReal       k  = 0;
      if (kind == BF_VELOCITY) k = beta * id;
      else if (kind == BF_TANGENTIAL) k = beta * (id - nnij) + betan * nnij;
      K[i * dim + j] = in * k;
    }
}

// the tangential-derivative part (BF_GRADIENT): with ∇_x v = ∇_X v F⁻¹ and the tangential
// projector P = I − n̂n̂ᵀ, ∇_Γu : ∇_Γv = Σ_ik (∂v_i/∂X_k) Σ_l (∇_x u P)_il Finv_kl, so the trial
// gradient enters through A = Finv P Finvᵀ: f1_ik = bf Σ_m (∂u_i/∂X_m) A_mk.
inline void BackflowGradientOperator(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscReal nt[], PetscReal A[])
{
  AleMap m;
  MakeAleMap(dim, &a[aOff[AUX_GRADD]], m); // (face integrals: the cell-wise ∇d, see AUX_GRADD)
  PetscReal nn = 0, P[9], FP[9];
  for (PetscInt i = 0; i < dim; ++i) nn += nt[i] * nt[i];
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) P[i * dim + j] = (i == j ? 1.0 : 0.0) - nt[i] * nt[j] / nn;
  for (PetscInt k = 0; k < dim; ++k)
    for (PetscInt j = 0; j < dim; ++j) {
      FP[k * dim + j] = 0;
      for (PetscInt l = 0; l < dim; ++l) FP[k * dim + j] += m.Finv[k * dim + l] * P[l * dim + j];
    }
  for (PetscInt k = 0; k < dim; ++k)
    for (PetscInt l = 0; l < dim; ++l) {
      A[k * dim + l] = 0;
      for (PetscInt j = 0; j < dim; ++j) A[k * dim + l] += FP[k * dim + j] * m.Finv[l * dim + j];
    }
}

template <int Slot>
void f0_open_bd(IFSI_KERNEL_ARGS, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  PetscReal nt[3] = {0, 0, 0}, K[9] = {0};
  ScaledNormal(dim, a, aOff, n, nt);
  BackflowValueOperator(dim, a, aOff, c, Slot, nt, K);
  const PetscScalar P = c[C_PRES0 + Slot], Pw = (c[C_BASE] + c[C_PSCALE0 + Slot]) * P + c[C_NLOAD0 + Slot]; // (1 + s) P
  const PetscReal   om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim; ++i) {
    PetscScalar s = 0;
    for (PetscInt j = 0; j < dim; ++j) s += K[i * dim + j] * u[uOff[0] + j];
    f0[i] = om * (Pw * nt[i] + c[C_BASE] * s);
  }
}

template <int Slot>
void g0_open_bd(IFSI_KERNEL_ARGS, PetscReal u_tShift, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar g0[])
{
  PetscReal nt[3] = {0, 0, 0}, K[9] = {0};
  ScaledNormal(dim, a, aOff, n, nt);
  BackflowValueOperator(dim, a, aOff, c, Slot, nt, K);
  const PetscReal om = FluidWeight(x, a, aOff, c);
  for (PetscInt i = 0; i < dim * dim; ++i) g0[i] = PetscRealPart(c[C_BASE]) * om * K[i];
}

// registered only on BF_GRADIENT boundaries
template <int Slot>
void f1_open_bd(IFSI_KERNEL_ARGS, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar f1[])
{
  PetscReal nt[3] = {0, 0, 0}, A[9] = {0};
  ScaledNormal(dim, a, aOff, n, nt);
  const PetscReal bf = PetscRealPart(c[C_BASE]) * BackflowCoefficient(dim, a, aOff, c, Slot, nt) * FluidWeight(x, a, aOff, c);
  BackflowGradientOperator(dim, a, aOff, nt, A);
  const PetscScalar *gu = &u_x[uOff_x[0]];
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) {
      PetscScalar s = 0;
      for (PetscInt m = 0; m < dim; ++m) s += gu[i * dim + m] * A[m * dim + k];
      f1[i * dim + k] = bf * s;
    }
}

template <int Slot>
void g3_open_bd(IFSI_KERNEL_ARGS, PetscReal u_tShift, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar g3[])
{
  PetscReal nt[3] = {0, 0, 0}, A[9] = {0};
  ScaledNormal(dim, a, aOff, n, nt);
  const PetscReal bf = PetscRealPart(c[C_BASE]) * BackflowCoefficient(dim, a, aOff, c, Slot, nt) * FluidWeight(x, a, aOff, c);
  BackflowGradientOperator(dim, a, aOff, nt, A);
  // ∂f1_ik/∂(∂u_g/∂X_m) = bf δ_ig A_mk
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k)
      for (PetscInt m = 0; m < dim; ++m) g3[((i * dim + i) * dim + k) * dim + m] = bf * A[m * dim + k];
}

// ---------------------------------------------------------------- tissue support (an effect)
// External tissue on the wall's outer surface (Moireau et al. 2012): traction
// −(k_s η·n + c_s ∂_tη·n) n with η^{n+1} = η_hist + C_DT w and ∂_tη^{n+1} = w; the wall lives on
// the reference configuration, so n is the reference normal.
inline void f0_tissue_bd(IFSI_KERNEL_ARGS, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  const PetscScalar *w = &u[uOff[0]], *etan = &a[aOff[AUX_ETA]];
  const PetscReal    dt = PetscRealPart(c[C_DT]);
  PetscScalar        en = 0, wn = 0;
  for (PetscInt i = 0; i < dim; ++i) en += (etan[i] + dt * w[i]) * n[i], wn += w[i] * n[i];
  const PetscScalar s = WallWeight(x, c) * (c[C_KS] * en + c[C_CS] * wn);
  for (PetscInt i = 0; i < dim; ++i) f0[i] = s * n[i];
}

inline void g0_tissue_bd(IFSI_KERNEL_ARGS, PetscReal u_tShift, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar g0[])
{
  const PetscReal s = WallWeight(x, c) * (PetscRealPart(c[C_KS]) * PetscRealPart(c[C_DT]) + PetscRealPart(c[C_CS]));
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) g0[i * dim + j] = s * n[i] * n[j];
}

// ---------------------------------------------------------------- membrane wall (paper eq. 6.1)
// The thin wall as a generalised Robin condition on Σ of the fluid-only mesh (docs/theory.md §2.5):
// with the normal velocity u_n = w·n on Σ, the normal displacement η̂^{n+1} = η_hist·n + C_DT u_n
// and the normal acceleration (u_n − w_hist·n)/C_DT,
//   ∫_Σ [ρ_s h_s (u_n − w_hist·n)/C_DT + β (E η̂^{n+1} + E_v u_n)] v·n dσ + ∫_Σ γ (w − u_n n)·v dσ:
// for backward Euler exactly (ρ_s h_s/Δt + E β Δt) u·n v·n − (ρ_s h_s (η̂^n − η̂^{n−1})/Δt² − E β η̂^n) v·n
// of eq. 6.1, with the penalty γ holding the tangential velocity at zero (V_m). Like the thick wall
// (small displacements) the membrane lives on the reference configuration: n, dσ and the radius
// are Σ's, so its stiffness piece is assembled once. E = C_EW e(x) from the face's cell: affine.
// the membrane's normal: the nodal normal field of Σ at the point, normalised. A face normal would
// lock: where two faces of different normals share a node, the penalty of each face's tangential
// velocity together holds that node still (measured on the aneurysm: η_n 20× too small at z = 2)
inline void MembraneNormal(PetscInt dim, const PetscScalar a[], const PetscInt aOff[], const PetscReal n[], PetscReal nh[])
{
  PetscReal nn = 0;
  for (PetscInt i = 0; i < dim; ++i) nh[i] = PetscRealPart(a[aOff[AUX_NRM] + i]), nn += nh[i] * nh[i];
  nn = PetscSqrtReal(nn);
  for (PetscInt i = 0; i < dim; ++i) nh[i] = nn > 0 ? nh[i] / nn : n[i];
}

inline void f0_membrane_bd(IFSI_KERNEL_ARGS, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar f0[])
{
  const PetscScalar *w = &u[uOff[0]], *wh = &a[aOff[AUX_U]], *eh = &a[aOff[AUX_ETA]];
  const PetscReal    dt = PetscRealPart(c[C_DT]), E = PetscRealPart(c[C_EW] * a[aOff[AUX_E]]), beta = PetscRealPart(a[aOff[AUX_BETA]]);
  const PetscReal    rhoh = PetscRealPart(c[C_RHOS]) * PetscRealPart(c[C_HS]), base = PetscRealPart(c[C_BASE]), om = WallWeight(x, c);
  PetscReal          nh[3] = {0, 0, 0}, un = 0, uh = 0, en = 0;
  MembraneNormal(dim, a, aOff, n, nh);
  for (PetscInt i = 0; i < dim; ++i) un += PetscRealPart(w[i]) * nh[i], uh += PetscRealPart(wh[i]) * nh[i], en += PetscRealPart(eh[i]) * nh[i];
  const PetscReal s = base * rhoh * (un - uh) / dt + beta * (E * (en + dt * un) + PetscRealPart(c[C_EV]) * un);
  for (PetscInt i = 0; i < dim; ++i) f0[i] = om * (s * nh[i] + base * PetscRealPart(c[C_SLIP]) * (PetscRealPart(w[i]) - un * nh[i]));
}

inline void g0_membrane_bd(IFSI_KERNEL_ARGS, PetscReal u_tShift, const PetscReal x[], const PetscReal n[], PetscInt numConstants, const PetscScalar c[], PetscScalar g0[])
{
  const PetscReal dt = PetscRealPart(c[C_DT]), E = PetscRealPart(c[C_EW] * a[aOff[AUX_E]]), beta = PetscRealPart(a[aOff[AUX_BETA]]);
  const PetscReal base = PetscRealPart(c[C_BASE]), om = WallWeight(x, c);
  const PetscReal kn = base * PetscRealPart(c[C_RHOS]) * PetscRealPart(c[C_HS]) / dt + beta * (E * dt + PetscRealPart(c[C_EV])), kt = base * PetscRealPart(c[C_SLIP]);
  PetscReal       nh[3] = {0, 0, 0};
  MembraneNormal(dim, a, aOff, n, nh);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt j = 0; j < dim; ++j) g0[i * dim + j] = om * (kn * nh[i] * nh[j] + kt * ((i == j ? 1.0 : 0.0) - nh[i] * nh[j]));
}

// ---------------------------------------------------------------- geometry for face integrals
// pointwise ∇_X d for DMProjectFieldLocal from a DM whose field 0 is d (fills AUX_GRADD)
inline void gradient_of_field0(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar g[])
{
  for (PetscInt i = 0; i < dim * dim; ++i) g[i] = u_x[uOff_x[0] + i];
}

// ---------------------------------------------------------------- harmonic extension (ALE)
// Laplacian of the mesh displacement on the fluid cells of the reference mesh.
inline void f1_ext(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar f1[])
{
  const PetscReal chi = PetscRealPart(a[aOff[0]]);
  for (PetscInt i = 0; i < dim * dim; ++i) f1[i] = chi * u_x[i];
}
inline void g3_ext(IFSI_JAC_ARGS, PetscScalar g3[])
{
  const PetscReal chi = PetscRealPart(a[aOff[0]]);
  for (PetscInt i = 0; i < dim; ++i)
    for (PetscInt k = 0; k < dim; ++k) g3[((i * dim + i) * dim + k) * dim + k] = chi;
}

// ---------------------------------------------------------------- stiffness gradient (element loop)
// F is linear in the stiffness map: on a wall cell f0 = e β0 η^{n+1}, f1 = e S_s(η^{n+1}) with
// η^{n+1} = η_hist + C_DT w. So ∂(λᵀF)/∂e_cell = ∫_cell β0 η^{n+1}·λ + S_s(η^{n+1}) : ∇λ, integrated
// cell by cell on a DM with fields 0: η_hist, 1: w, 2: λ (velocity part of the adjoint), all P2.
inline void wall_unit_work(IFSI_KERNEL_ARGS, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar obj[])
{
  PetscReal aa, bb;
  WallFactors(c, &aa, &bb);
  const PetscReal    dt = PetscRealPart(c[C_DT]), beta0 = PetscRealPart(c[C_BETA0]);
  const PetscScalar *en = &u[uOff[0]], *w = &u[uOff[1]], *l = &u[uOff[2]];
  const PetscScalar *ge = &u_x[uOff_x[0]], *gw = &u_x[uOff_x[1]], *gl = &u_x[uOff_x[2]];
  const PetscReal    om = WallWeight(x, c);
  PetscReal          div = 0, s = 0;
  for (PetscInt i = 0; i < dim; ++i) div += PetscRealPart(ge[i * dim + i] + dt * gw[i * dim + i]);
  const PetscReal hoop = Axisymmetric(c) ? PetscRealPart(en[1] + dt * w[1]) / x[1] : 0.0; // η_r/r
  div += hoop;
  for (PetscInt i = 0; i < dim; ++i) {
    s += beta0 * PetscRealPart((en[i] + dt * w[i]) * l[i]);
    for (PetscInt k = 0; k < dim; ++k) {
      const PetscReal gik = PetscRealPart(ge[i * dim + k] + dt * gw[i * dim + k]), gki = PetscRealPart(ge[k * dim + i] + dt * gw[k * dim + i]);
      s += (aa * (gik + gki) + (i == k ? bb * div : 0.0)) * PetscRealPart(gl[i * dim + k]);
    }
  }
  s *= om;
  if (Axisymmetric(c)) s += (2.0 * aa * hoop + bb * div) * PetscRealPart(l[1]); // S_θθ (λ_r/r) r
  obj[0] = s;
}

#undef IFSI_KERNEL_ARGS
#undef IFSI_JAC_ARGS
} // namespace ifsi::kernels

// ---------------------------------------------------------------- geometry diagnostics
// Fields of the diagnostic DM: 0 = mesh displacement d, 1 = velocity w; aux 0 = χ_f.
namespace ifsi::kernels::geometry {
inline void volume(PetscInt dim, PetscInt Nf, PetscInt NfAux, const PetscInt uOff[], const PetscInt uOff_x[], const PetscScalar u[], const PetscScalar u_t[], const PetscScalar u_x[], const PetscInt aOff[],
                   const PetscInt aOff_x[], const PetscScalar a[], const PetscScalar a_t[], const PetscScalar a_x[], PetscReal t, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar obj[])
{
  AleMap m;
  MakeAleMap(dim, &u_x[uOff_x[0]], m);
  obj[0] = PetscRealPart(a[aOff[0]]) * m.J;
}
// volume of inverted fluid (J < 0): zero for a valid moved mesh
inline void inverted(PetscInt dim, PetscInt Nf, PetscInt NfAux, const PetscInt uOff[], const PetscInt uOff_x[], const PetscScalar u[], const PetscScalar u_t[], const PetscScalar u_x[], const PetscInt aOff[],
                     const PetscInt aOff_x[], const PetscScalar a[], const PetscScalar a_t[], const PetscScalar a_x[], PetscReal t, const PetscReal x[], PetscInt numConstants, const PetscScalar c[], PetscScalar obj[])
{
  AleMap m;
  MakeAleMap(dim, &u_x[uOff_x[0]], m);
  obj[0] = PetscRealPart(a[aOff[0]]) * (m.J < 0 ? -m.J : 0.0);
}
} // namespace ifsi::kernels::geometry
