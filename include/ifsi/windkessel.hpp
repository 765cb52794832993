#pragma once
// Three-element Windkessel (RCR) at an open boundary (-bc_<name>_type rcr; docs/theory.md §2.7):
//   traction −P n,  P = R_p Q + P_c,  C dP_c/dt = Q − (P_c − P_d)/R_d,  Q = ∫ u·n ds (outward).
// Discretised with the step's own BDF formula, d/dt y^{n+1} ≈ (y^{n+1} − y_hist)/k with k = Δt/a0 and
// y_hist = (a1 y^n − a2 y^{n−1})/a0 (backward Euler: a0 = a1 = 1, a2 = 0):
//   P_c^{n+1} = α (C/k P_c,hist + P_d/R_d + Q^{n+1}),   α = k R_d/(R_d C + k),
//   P^{n+1}   = Z Q^{n+1} + P_expl,   Z = R_p + α,   P_expl = α (C/k P_c,hist + P_d/R_d),
// so that the implicit part is the rank-one resistance Z b bᵀ of an absorbing outlet and the
// explicit part a pressure load from the stored P_c. C = 0 gives the resistance R_p + R_d.
// Pure arithmetic: no PETSc objects (the step system and the state use it).
#include <petscsys.h>

namespace ifsi {

struct Windkessel {
  PetscReal Rp = 0, C = 0, Rd = 0; // proximal resistance, compliance, distal resistance
  PetscReal Pd  = 0;               // distal (venous) pressure
  PetscReal Pc0 = 0;               // P_c at t = 0 (default P_d: the rest state at Q = 0)

  PetscReal Alpha(PetscReal k) const { return k * Rd / (Rd * C + k); }
  // the step's resistance Z = ∂P^{n+1}/∂Q^{n+1}
  PetscReal Impedance(PetscReal k) const { return Rp + Alpha(k); }
  // the explicit part of P^{n+1}; homogeneous: without the distal pressure (a sensitivity)
  PetscReal ExplicitPressure(PetscReal k, PetscReal pcHist, bool homogeneous = false) const
  {
    return Alpha(k) * (C / k * pcHist + (homogeneous ? 0.0 : Pd / Rd));
  }
  // P_c^{n+1} from its history and the step's flux
  PetscReal Update(PetscReal k, PetscReal pcHist, PetscReal Q, bool homogeneous = false) const { return ExplicitPressure(k, pcHist, homogeneous) + Alpha(k) * Q; }
};

} // namespace ifsi
