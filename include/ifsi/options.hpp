#pragma once
// Physical and time-stepping parameters (all from options; CGS units in the shipped cases).
#include <petscksp.h>
#include <petscsys.h>
#include <cmath>
#include <string>
#include <vector>

namespace ifsi {

struct Physics {
  PetscReal rho_f = 1.0;    // -rho_f   fluid density
  PetscReal rho_s = 1.1;    // -rho_s   wall density
  PetscReal mu    = 0.035;  // -mu      dynamic viscosity
  PetscReal E     = 1.3e6;  // -E       wall Young modulus
  PetscReal nu    = 0.3;    // -nu      wall Poisson ratio
  PetscReal ring_radius = 0.0; // -ring_radius R: 2D ring term β = E/((1−ν²)R²); 0 = off
  PetscReal dt    = 1e-3;   // -dt
  PetscReal T     = 1e-2;   // -T       final time
  PetscReal backflow_beta = 1.0; // -backflow_beta: backflow stabilisation on open boundaries (0 = off)
  PetscBool convection = PETSC_TRUE; // -convection: Navier–Stokes (true) or Stokes (false)
  PetscBool moving_mesh = PETSC_TRUE; // -moving_mesh: ALE geometry update (false: fixed reference geometry)
  // -wall_geometric_stiffness: the thick wall's initial-stress stiffness (kernels::wall_f1_w; not the
  // paper's model: off by default; plane and 3D forms)
  PetscBool wall_geometric = PETSC_FALSE;
  PetscBool axisymmetric = PETSC_FALSE; // -axisymmetric: a 2D (z, r) mesh, r = y ≥ 0, forms of the body of revolution
  // -wall_model: the wall's physics module (linear_elastic[_axisymmetric], the default) or
  // `membrane`: the thin wall of paper eq. 6.1 as a generalised Robin condition on Σ of a
  // fluid-only mesh (docs/theory.md §2.5)
  std::string wall_model;
  PetscReal membrane_thickness = 0.1;  // -membrane_thickness h_s
  PetscReal membrane_slip_penalty = 1e8; // -membrane_slip_penalty γ: traction γ u_t holds the tangential velocity on Σ at ≈ 0
  bool membrane() const { return wall_model == "membrane"; }
  std::string time_scheme = "be"; // -time_scheme: be (backward Euler, the paper's) or bdf2
  std::vector<PetscReal> bdf_restart_times; // -bdf_restart_times: where the forcing jumps (BDF2 restarts)
  bool bdf2() const { return time_scheme == "bdf2"; }
  // -initial_state: `rest` (the paper's: everything zero for t <= 0) or `steady`: the steady state
  // of the data at t = 0 (the inflow Q(0), the Windkessels in equilibrium with it, the wall in
  // static equilibrium with the fluid's pressure), found by pseudo-time steps of length
  // -steady_dt before the first step (src/fsi/steady_start.cpp; docs/theory.md §2.10)
  std::string initial_state = "rest";
  PetscReal   steady_dt     = 1.0;
  PetscReal   steady_rtol   = 1e-8; // stop when the relative change over a pseudo-step is below this
  PetscInt    steady_max_steps = 60;
  bool steadyStart() const { return initial_state == "steady"; }
  // BDF coefficients of step n (t^n → t^{n+1}), a0 y^{n+1} − a1 y^n + a2 y^{n−1} ≈ Δt ẏ^{n+1}:
  // (1, 1, 0) backward Euler, (3/2, 2, 1/2) BDF2 (docs/theory.md §2, §5). Under bdf2 the first
  // step and the step from each forcing jump (a time of -bdf_restart_times in [t^n, t^{n+1})) are
  // backward-Euler steps without extrapolation: a BDF2 stencil across a kink of the solution is
  // first order for the rest of the run, one backward-Euler step is not.
  struct Bdf {
    PetscReal a0, a1, a2;
    bool      second; // BDF2 with second-order extrapolation of geometry and convection
  };
  // Steps n < 0 are the steady start's pseudo-time steps: backward Euler of length steady_dt at
  // t = 0, written with a0 = a1 = Δt/steady_dt so that every Δt/a0 of the step is steady_dt.
  Bdf StepBdf(PetscInt n) const
  {
    if (n < 0) return {dt / steady_dt, dt / steady_dt, 0.0, false};
    if (!bdf2() || n == 0) return {1.0, 1.0, 0.0, false};
    for (PetscReal tj : bdf_restart_times) {
      const PetscReal s = tj / dt;
      if (n == (PetscInt)std::floor(s + 1e-6)) return {1.0, 1.0, 0.0, false};
    }
    return {1.5, 2.0, 0.5, true};
  }
  PetscReal beta0() const { return ring_radius > 0 ? 1.0 / ((1.0 - nu * nu) * ring_radius * ring_radius) : 0.0; }
  PetscInt  numSteps() const { return (PetscInt)(T / dt + 0.5); }
};

struct Labels { // names of the physical groups the formulation needs (options, not literals)
  std::string fluid = "fluid", wall = "wall", interface = "interface";
};

PetscErrorCode ReadPhysics(MPI_Comm comm, Physics &ph);
PetscErrorCode ReadLabels(MPI_Comm comm, Labels &lb);

// "a,b,,c" → {a, b, c}: the comma lists of options (-bc_list, -E_groups, ...)
std::vector<std::string> SplitList(const std::string &s);
// whether s ends in suffix (file names: ".geo", ".yaml")
bool EndsWith(const std::string &s, const std::string &suffix);

// The value of the string option `name` into *value, left as is (the default) when absent;
// *set (if given) says which. PETSc errors are reported, not swallowed.
PetscErrorCode GetStringOption(const std::string &name, std::string *value, PetscBool *set = nullptr);

// Create `dir` (and parents) on rank 0; an error on every rank if that fails.
PetscErrorCode MakeOutputDirectory(MPI_Comm comm, const std::string &dir);
// whether rank 0 can read the file (the answer on every rank: a collective decision)
bool FileExists(MPI_Comm comm, const std::string &path);

// KSP with the project's default direct solver (preonly + LU from MUMPS), prefix, options applied
PetscErrorCode CreateDirectSolver(MPI_Comm comm, const char *prefix, KSP *ksp);
// Memory MUMPS used in its last factorisation of ksp's operator, in MB: the largest rank's and
// the sum over ranks (INFOG(21), INFOG(22)); -1 when the PC is not a MUMPS factorisation.
PetscErrorCode DirectSolverMemory(KSP ksp, PetscReal *maxMB, PetscReal *sumMB);

// Options set for a nested run (a refit at Δt/2, a model on the refined mesh) and restored after it.
class OptionOverrides {
public:
  PetscErrorCode Set(const std::string &name, const std::string &value); // "" sets a flag without a value
  PetscErrorCode Restore();                                              // every Set undone, in reverse

private:
  struct Saved {
    std::string name, value;
    PetscBool   had;
  };
  std::vector<Saved> saved_;
};

// Error if the options database holds an option that nothing queried (a typo must not be ignored).
PetscErrorCode CheckUnusedOptions(MPI_Comm comm);

} // namespace ifsi
