#pragma once
// -initial_state steady: the run starts from the steady state of its boundary data at t = 0
// instead of from rest. An imaged vessel is not at rest: blood flows through it at its diastolic
// rate, the outlets' Windkessels hold their pressure, and the wall carries it. Starting such a case
// from rest with the inflow switched on at once is an impulsive start (the carotid distends near
// its apex by 10× its physiological motion within 10 ms, docs/theory.md §2.10).
//
// The steady state is found by pseudo-time steps of the same semi-implicit scheme at t = 0
// (Physics::StepBdf(n < 0): backward Euler of length -steady_dt, the boundary data frozen at
// t = 0): the fluid's viscous and convective transients, the Windkessels' P_c and the wall's
// quasi-static response all decay, and their fixed point is the steady state of the discrete
// problem. Then every history is set to it (the state of a run that had been steady for all
// t ≤ 0: equal levels, zero wall and mesh velocities), so BDF2 starts from it as well.
#include "ifsi/fsi_state.hpp"

#include <vector>

namespace ifsi {

// Pseudo-time steps until the relative change of the step's unknowns is below -steady_rtol
// (Physics::steady_rtol; at most -steady_max_steps, else a one-line error), progress printed
// per pseudo-step; the state fs.st is left at the steady state with its histories settled.
PetscErrorCode SteadyStart(FsiCase &fc, FsiStepper &fs, const std::vector<PetscReal> &theta);

// A one-line error under -initial_state steady for the inverse paths that differentiate a run
// from rest only (per-instant estimation): the steady state depends on θ, and its sensitivity is
// built in the window problem only (lsq::WindowProblem::SteadyStart: estimate's window mode, diagnose).
PetscErrorCode RefuseSteadyStart(MPI_Comm comm, const Physics &ph, const char *command);

} // namespace ifsi
