#pragma once
// The linear system of one semi-implicit FSI step (paper eq. 2.5), in affine form
//   M(θ) w = −r(θ),   M(θ) = M0 + Σ_i θ_i M_i,   r(θ) = r0 + Σ_i θ_i r_i,
// with θ the wall-stiffness parameters (M_i, r_i assembled with the stiffness map e = φ_i) and the
// parameters of the model-gap effects (src/fsi/effects.cpp: M_i, r_i assembled with the effect's kernel
// weight set to 1). M_i does not depend on the state: it is assembled once. M0, r0, r_i are
// assembled per step.
// One numeric factorisation per solve; the symbolic analysis is reused (fixed pattern).
#include "ifsi/cell_assembler.hpp"
#include "ifsi/discretization.hpp"
#include "ifsi/log.hpp"

#include <cmath>
#include <functional>
#include <utility>
#include <vector>

namespace ifsi {

// φ_i: fills the stiffness map of parameter i (called with the Discretization's aux vector)
using StiffnessBasis = std::function<PetscErrorCode(Discretization &)>;

// One affine parameter θ_i of the step system: the kernel constant it multiplies (kernels::C_EW
// with a stiffness map for the wall stiffness, an effect's weight otherwise) and the power of
// C_DT = Δt/a0 in its Jacobian piece (1 for η-terms such as E, 0 for ∂_tη-terms such as a
// viscosity), so the piece assembled once with a0 = 1 serves every step's BDF coefficient.
// A flux piece (fluxSlot ≥ 0) is not a kernel weight but the rank-one term of a lumped outlet
// resistance: F_i = b (bᵀ w), M_i = b bᵀ, with b_k = ∫ φ_k·n ds the flux functional of open
// boundary `fluxSlot` on the step's geometry (Q = bᵀ w), re-assembled every step; its dofs are
// added to the matrix pattern once (a dense block of the boundary's velocity dofs).
struct AffinePiece {
  StiffnessBasis map;     // C_EW pieces: writes e = φ_i; empty for effects
  int            weight;  // kernels::Const index
  int            dtPower; // M_i ∝ C_DT^dtPower
  int            fluxSlot = -1;
};
AffinePiece StiffnessPiece(StiffnessBasis phi);

class StepSystem {
public:
  PetscErrorCode Setup(Discretization &disc, const Physics &ph, std::vector<AffinePiece> pieces);
  // Cell-wise field: one parameter per wall cell, cellIndex[c − cStart] the parameter of local
  // cell c (−1 off the wall). There is no M_i per parameter: M(θ) = M0 + M_E(θ) is assembled with
  // the stiffness map e = θ at each solve, and gradients are an element loop (ParameterGradient).
  PetscErrorCode SetupCells(Discretization &disc, const Physics &ph, PetscInt n, std::vector<PetscInt> cellIndex);
  // p_i = λᵀ ∂F/∂θ_i = λᵀ (M_i w + r_i) at the state w of the last Assemble, every parameter, on
  // all ranks (affine pieces: n dot products; cell-wise: one cell-by-cell integral)
  PetscErrorCode ParameterGradient(Vec w, Vec lambda, std::vector<PetscReal> &p);
  // ∂F/∂θ_i = M_i w + r_i at the state w of the last Assemble (affine pieces only)
  PetscErrorCode ParameterDerivative(PetscInt i, Vec w, Vec out) const;
  bool           cellwise() const { return !cellIndex_.empty(); }
  // Assemble M0, r0, r_i at the current aux state (d^n, w^n, w_mesh^n, η^n) for time t^{n+1}.
  PetscErrorCode Assemble(PetscReal tNext);
  // Solve M(θ) w = −r(θ); w is a global vector of disc.dm. Errors on a failed solve. With an
  // iterative step solver, w on entry is the last step's solution w^n and wPrev (if given) the
  // one before, w^{n−1}: the initial guess is -fwd_initial_guess's (zero: the KSP's own setting;
  // previous: w^n; extrapolated: 2 w^n − w^{n−1})
  PetscErrorCode Solve(const std::vector<PetscReal> &theta, Vec w, Vec wPrev = nullptr);
  // Solve M(θ) s = b with the operator of the last Solve for a forward sensitivity or tangent
  // (`what` names it in the error). With an iterative step solver s on entry is the previous
  // step's sensitivity and sPrev (if given) the one before, the guess -fwd_sens_initial_guess's
  // (previous by default: it changes little from step to step), and the relative tolerance is
  // -fwd_sens_rtol (default: the state's); with an LU, a back-substitution.
  PetscErrorCode SolveSensitivity(Vec b, Vec s, const char *what, Vec sPrev = nullptr);
  // Solve M(θ)ᵀ x = b with the operator of the last Solve (the adjoint). Errors on a failed solve.
  PetscErrorCode SolveTranspose(Vec b, Vec x);
  // Full step residual F(w; θ) = M(θ) w + r(θ) under the current aux fields, at a local state
  // wLoc that holds the essential-BC values of tNext (forward sensitivities differentiate it
  // with respect to the aux fields).
  PetscErrorCode Residual(const std::vector<PetscReal> &theta, Vec wLoc, Vec F);
  // Linearity check of the assembled pieces: ‖r(θ; x_bc + δ) − r(θ; x_bc) − M(θ) δ‖ / ‖M(θ) δ‖ for a
  // random δ (residual and Jacobian kernels must agree; this is a test, not used in runs).
  PetscErrorCode ConsistencyError(const std::vector<PetscReal> &theta, PetscReal *err);
  // The cell assembler against the PetscFE reference path at the state of the last Assemble:
  // the largest relative difference over M0 and the M_i (Frobenius) and over r0, the r_i and the
  // flux functionals (2-norm). A test, not used in runs (-check_assembly).
  PetscErrorCode AssemblyDifference(PetscReal *matErr, PetscReal *vecErr);
  // Windkessel outlets: Q = s bᵀ w per RCR outlet (index PressureBC::rcr) with the flux functional b
  // of the last Assemble (s = 2π under -axisymmetric), for a state w or a sensitivity ∂w/∂θ
  PetscErrorCode OutletFluxes(Vec w, std::vector<PetscReal> &Q) const;
  // ... and Q = s b(aux)ᵀ w at the aux geometry and state of the last Residual (its central
  // differences give the geometric part of a flux sensitivity, D_s Q[∂s/∂θ])
  const std::vector<PetscReal> &ResidualFluxes() const { return rcrFlux_; }
  // Local vector with the essential-BC values at tNext and zeros elsewhere + w.
  PetscErrorCode ToLocal(Vec w, Vec wLoc) const;

  Mat      M0() const { return M0_; }
  Mat      Mi(size_t i) const { return Mi_[i]; } // affine pieces (not for a cell-wise field)
  Vec      r0() const { return r0_; }
  Vec      ri(size_t i) const { return ri_[i]; }
  Mat      M() const { return M_; }
  KSP      ksp() const { return ksp_; }
  PetscInt numParameters() const { return cellwise() ? nCells_ : (PetscInt)pieces_.size(); }
  PetscInt lastIterations() const { return lastIts_; }
  // the sensitivities' D_sF by forward differences from one shared residual (-fwd_sens_dsf_difference
  // forward), not central ones (the default: two residuals per direction)
  bool     ForwardDsF() const { return dsfForward_; }
  PetscReal lastRelResidual() const { return lastRes_; }

private:
  // kernel constants at time t: C_BASE = base, every weight 0 except those listed
  PetscErrorCode SetConstants(PetscReal base, PetscReal t, const std::vector<std::pair<int, PetscReal>> &weights);
  PetscErrorCode SetPiece(size_t i, PetscReal t); // map and weight of piece i alone (C_BASE = 0)
  PetscErrorCode SetCombined(const std::vector<PetscReal> &theta, PetscReal t); // F_base + Σ θ_i F_i in one assembly
  PetscReal      MiScale(size_t i) const { return pieces_[i].dtPower ? miScale_ : 1.0; }
  PetscInt       StepOf(PetscReal tNext) const { return (PetscInt)std::lround(tNext / ph_.dt) - 1; } // the step n ending at t^{n+1} = tNext
  PetscErrorCode ComputeJacobian(Mat J, const std::vector<char> *cells = nullptr);
  PetscErrorCode ComputeResidual(Vec r, const std::vector<char> *cells = nullptr);
  // J (if not NULL) and r (if not NULL) at xbcLoc_ and the current constants and aux fields, in one
  // pass: the cell assembler's volume and face terms, or PetscFE's path (reference = true);
  // cells: the cell assembler's volume terms on these cells only (a piece's support)
  PetscErrorCode AssembleTerms(Mat J, Vec r, bool reference, const std::vector<char> *cells = nullptr);
  const std::vector<char> *Support(size_t i) const { return support_[i].empty() ? nullptr : &support_[i]; }
  PetscErrorCode SetCellStiffness(const std::vector<PetscReal> &theta);
  PetscErrorCode SetCombinedStiffness(const std::vector<PetscReal> &theta); // map Σ θ_i φ_i
  PetscErrorCode CacheStiffnessMaps();                                      // φ_i at the AUX_E offsets, once
  PetscErrorCode WriteStiffnessMap(const std::vector<PetscReal> &e);       // the AUX_E field := e
  PetscErrorCode SetupCommon(Discretization &disc, const Physics &ph);
  PetscErrorCode SetupCellAssembler(Discretization &disc);
  // flux pieces: the boundary's velocity dofs into the pattern of M0; b on the current geometry; M_i = b bᵀ
  struct Flux {
    std::vector<PetscInt> dofs;  // global velocity dofs of the boundary's closure (all ranks, sorted)
    std::vector<PetscInt> owned; // positions in dofs of this rank's rows
    VecHandle             b, bAll; // b (global) and its values at dofs on every rank
    VecScatterHandle      toAll;
  };
  bool           IsFlux(size_t i) const { return pieces_[i].fluxSlot >= 0; }
  PetscErrorCode SetupFlux(Flux &fx, int slot);   // the dofs of open boundary `slot` and its b
  PetscErrorCode AddDenseBlocks(const std::vector<const Flux *> &blocks); // M0 preallocated with their dense blocks
  PetscErrorCode CreateCompactPiece(size_t i, Mat *Mi); // M_i preallocated with the entries piece i's assembly inserts
  PetscErrorCode AssembleFlux(int slot, Vec b);   // b at the current aux geometry (constants changed)
  PetscErrorCode SetFluxMatrix(Flux &fx, Mat M);  // M = b bᵀ from fx.b
  PetscErrorCode AddFluxResidual(const std::vector<PetscReal> &theta, Vec F); // F += Σ θ_i b (bᵀ w) + Σ Z b (bᵀ w) at xbcLoc_
  // absorbing outlets (PressureBC::absorbing): the fixed resistance Z b bᵀ, part of M0; Windkessel
  // outlets (PressureBC::rcr): the same with the step's Z = s (R_p + α), plus their explicit
  // pressure in the constants (SetConstants)
  struct Absorbing {
    int               slot;
    PetscReal         Z = 0;
    Flux              fx;
    MatHandle         M; // b bᵀ
    const Windkessel *wk = nullptr; // rcr: its parameters (in disc_->bcs)
    int               rcr = -1;
    PetscReal         fluxScale = 1; // physical flux Q = fluxScale bᵀ w
    PetscReal         Zstep = 0;     // this step's coefficient of b bᵀ (Assemble)
  };
  PetscErrorCode SetupAbsorbing(const PressureBC &pb);

  Discretization             *disc_ = nullptr;
  CellAssembler               cells_;
  bool                        referenceAssembly_ = false; // -assembly petscfe
  const LogStages            *log_ = nullptr;
  std::vector<PetscInt>       eOffsets_;  // AUX_E offset of each local cell
  std::vector<std::vector<PetscReal>> mapValues_; // per piece: its stiffness map φ_i per cell (empty without a map)
  std::vector<std::vector<char>>      support_;   // per piece: the cells where φ_i ≠ 0 (empty: all cells), so that
                                                  // a piece of a few cells (a stiffness patch) costs a few cells
  Physics                     ph_;
  std::vector<AffinePiece>    pieces_;
  MatHandle                   M0_, M_;
  std::vector<MatHandle>      Mi_;
  std::vector<char>           compact_; // per piece: M_i holds only its support's entries (a subset of M0's pattern)
  // M_ += α M_i: BLAS on the shared pattern, or, for a compact piece, through each of its values'
  // position in M_'s AIJ arrays (found once; PETSc's SUBSET MatAXPY inserts row by row, 4.7x slower)
  struct SubsetMap {
    bool                  direct = false; // both AIJ, every position found on every rank
    std::vector<PetscInt> d, o;           // diagonal and off-diagonal blocks
  };
  std::vector<SubsetMap> subset_;
  PetscErrorCode MapCompactPieces();                    // subset_, once the pieces are assembled
  PetscErrorCode AddPiece(size_t i, PetscScalar alpha); // after MatCopy(M0, M_)
  VecHandle                   r0_, rhs_, tmp_, xbcLoc_, fLoc_;
  std::vector<VecHandle>      ri_;
  std::vector<Flux>           flux_; // per piece (used by flux pieces only)
  std::vector<Absorbing>      absorbing_;
  std::vector<PetscReal>      rcrFlux_; // Q per Windkessel outlet at the last AddFluxResidual
  VecHandle                   fluxB_, fluxW_; // AddFluxResidual's b and global w (made when a flux piece exists)
  KSPHandle                   ksp_;
  bool                        solverConfigured_ = false; // ConfigureVelocitySplit done
  KSPHandle                   kspT_;                     // Mᵀ's solver where KSPSolveTranspose cannot be used
  MatHandle                   Mt_;
  bool                        mtCurrent_ = false;        // Mt_ = M_ᵀ of the last Solve
  PetscReal                   tNext_ = 0;
  PetscReal                   miScale_ = 1; // this step's C_DT over the C_DT = Δt of the M_i
  PetscInt                    lastIts_ = 0;
  // -fwd_wall_refactor_growth g (> 0): the wall split's factorisation is kept across solves and
  // refreshed when a solve's outer iterations exceed g times those of the solve that made it, or
  // when the parameters or the step's Δt/a0 differ from that solve's (a fit's new E, the steady
  // start's pseudo-steps: they change the wall block by its whole stiffness)
  PetscReal                   wallGrowth_ = 0;
  PetscReal                   sensRtol_ = 0;     // -fwd_sens_rtol (0: the state solve's rtol)
  // the iterative solves' initial guesses (-fwd_initial_guess, -fwd_sens_initial_guess)
  enum class Guess { zero, previous, extrapolated };
  Guess                       stateGuess_ = Guess::zero, sensGuess_ = Guess::previous;
  bool                        dsfForward_ = false; // -fwd_sens_dsf_difference forward
  // x (the last step's solution on entry) := the guess, and the KSP told whether it has one;
  // the state's setting is restored by the caller
  PetscErrorCode              SetGuess(Guess g, Vec x, Vec xPrev);
  PetscInt                    wallBaseIts_ = -1; // that solve's iterations (−1: refresh at the next solve)
  std::vector<PetscReal>      wallTheta_;        // its parameters
  PetscReal                   wallDt_ = 0;       // and its C_DT = Δt/a0
  PetscReal                   lastRes_ = 0;
  // cell-wise field
  PetscInt                    nCells_ = 0;
  std::vector<PetscInt>       cellIndex_;
  MatHandle                   ME_;
  VecHandle                   rE_;
  DMHandle                    dmPair_, dmCell_; // fields (η^n, w, λ) for the element loop; P0 result
  VecHandle                   pairLoc_, pairGlob_, cellLoc_, wTmpLoc_, lamLoc_;
};

// The paper's parameterisation: one E on all wall cells.
StiffnessBasis ConstantStiffness();

} // namespace ifsi
