#pragma once
// `ifsi estimate`: Young-modulus estimation from measured wall displacement (paper Problem 2,
// per-instant mode): at each measurement instant τ_k = n_k Δt minimise
//   J_k(E) = ½ Σ_i w_i |(B η^{n_k}(E))_i − d_{k,i}|²,  η^{n_k} = η^{n_k−1} + Δt Mask w(E),
// with TAO (default BLMVM, bounds E_min ≤ E ≤ E_max), the gradient from the discrete adjoint
//   M(E)ᵀ λ = Δt B_wᵀ W (Bη − d),   dJ/dE = −λᵀ (M_1 w + r_1)
// (same MUMPS factors, transpose solve); between instants the forward step runs with the last
// estimate, which also warm-starts the next instant.
#include <petscsys.h>

namespace ifsi {
PetscErrorCode RunEstimate(MPI_Comm comm);
}
