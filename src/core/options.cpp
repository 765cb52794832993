#include "ifsi/options.hpp"

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <unistd.h>

namespace ifsi {

PetscErrorCode ReadPhysics(MPI_Comm comm, Physics &ph)
{
  PetscFunctionBeginUser;
  PetscOptionsBegin(comm, "", "Physical parameters", "ifsi");
  PetscCall(PetscOptionsReal("-rho_f", "fluid density", "", ph.rho_f, &ph.rho_f, NULL));
  PetscCall(PetscOptionsReal("-rho_s", "wall density", "", ph.rho_s, &ph.rho_s, NULL));
  PetscCall(PetscOptionsReal("-mu", "fluid dynamic viscosity", "", ph.mu, &ph.mu, NULL));
  PetscCall(PetscOptionsReal("-E", "wall Young modulus", "", ph.E, &ph.E, NULL));
  PetscCall(PetscOptionsReal("-nu", "wall Poisson ratio", "", ph.nu, &ph.nu, NULL));
  PetscCall(PetscOptionsReal("-ring_radius", "radius R of the 2D ring term beta = E/((1-nu^2)R^2); 0 = off", "", ph.ring_radius, &ph.ring_radius, NULL));
  PetscCall(PetscOptionsReal("-dt", "time step", "", ph.dt, &ph.dt, NULL));
  PetscCall(PetscOptionsReal("-T", "final time", "", ph.T, &ph.T, NULL));
  PetscCall(PetscOptionsReal("-backflow_beta", "backflow stabilisation on open boundaries (0 = off)", "", ph.backflow_beta, &ph.backflow_beta, NULL));
  PetscCall(PetscOptionsBool("-convection", "Navier-Stokes convection (false: Stokes)", "", ph.convection, &ph.convection, NULL));
  PetscCall(PetscOptionsBool("-axisymmetric", "2D (z, r) mesh (x = z along the axis, y = r >= 0): r-weighted forms with the hoop terms", "", ph.axisymmetric, &ph.axisymmetric, NULL));
  {
    char wm[64] = "";
    PetscCall(PetscOptionsString("-wall_model", "wall physics: linear_elastic (thick wall; _axisymmetric under -axisymmetric) or membrane (eq. 6.1, fluid-only mesh)", "", wm, wm, sizeof(wm), NULL));
    ph.wall_model = wm;
  }
  PetscCall(PetscOptionsReal("-membrane_thickness", "membrane wall thickness h_s", "", ph.membrane_thickness, &ph.membrane_thickness, NULL));
  PetscCall(PetscOptionsReal("-membrane_slip_penalty", "membrane: penalty gamma of the tangential velocity on the interface", "", ph.membrane_slip_penalty, &ph.membrane_slip_penalty, NULL));
  PetscCall(PetscOptionsBool("-wall_geometric_stiffness", "thick wall: add the geometric (initial-stress) stiffness of its lagged stress, grad(eta) sigma*, which a pressure turning with the wall needs (not the paper's model)", "", ph.wall_geometric, &ph.wall_geometric, NULL));
  PetscCall(PetscOptionsBool("-moving_mesh", "ALE geometry update (false: fluid on the fixed reference mesh)", "", ph.moving_mesh, &ph.moving_mesh, NULL));
  {
    char scheme[32];
    PetscCall(PetscStrncpy(scheme, ph.time_scheme.c_str(), sizeof(scheme)));
    PetscCall(PetscOptionsString("-time_scheme", "be (backward Euler, first order) or bdf2 (second order; geometry and convection extrapolated)", "", scheme, scheme, sizeof(scheme), NULL));
    ph.time_scheme = scheme;
    PetscReal times[64];
    PetscInt  nt = 64;
    PetscBool set;
    PetscCall(PetscOptionsRealArray("-bdf_restart_times", "bdf2: times where the forcing jumps (e.g. the end of a step pulse); the step from each (and the first step) is a backward-Euler step, which keeps BDF2 second order", "", times, &nt, &set));
    if (set) ph.bdf_restart_times.assign(times, times + nt);
    char init[32];
    PetscCall(PetscStrncpy(init, ph.initial_state.c_str(), sizeof(init)));
    PetscCall(PetscOptionsString("-initial_state", "rest (everything zero for t <= 0, the paper's) or steady (the steady state of the boundary data at t = 0: fluid, Windkessels and wall in equilibrium)", "", init, init, sizeof(init), NULL));
    ph.initial_state = init;
    PetscCall(PetscOptionsReal("-steady_dt", "-initial_state steady: length of its pseudo-time steps", "", ph.steady_dt, &ph.steady_dt, NULL));
    PetscCall(PetscOptionsReal("-steady_rtol", "-initial_state steady: stop when the relative change of the step's unknowns over a pseudo-step is below this", "", ph.steady_rtol, &ph.steady_rtol, NULL));
    PetscCall(PetscOptionsInt("-steady_max_steps", "-initial_state steady: at most this many pseudo-time steps", "", ph.steady_max_steps, &ph.steady_max_steps, NULL));
  }
  PetscOptionsEnd();
  PetscCheck(ph.initial_state == "rest" || ph.initial_state == "steady", comm, PETSC_ERR_USER_INPUT, "unknown -initial_state %s (rest, steady)", ph.initial_state.c_str());
  PetscCheck(std::isfinite(ph.steady_dt) && ph.steady_dt > 0, comm, PETSC_ERR_USER_INPUT, "-steady_dt must be positive (got %g)", (double)ph.steady_dt);
  PetscCheck(std::isfinite(ph.steady_rtol) && ph.steady_rtol > 0, comm, PETSC_ERR_USER_INPUT, "-steady_rtol must be positive (got %g)", (double)ph.steady_rtol);
  PetscCheck(ph.steady_max_steps > 0, comm, PETSC_ERR_USER_INPUT, "-steady_max_steps must be positive (got %d)", (int)ph.steady_max_steps);
  PetscCheck(ph.time_scheme == "be" || ph.time_scheme == "bdf2", comm, PETSC_ERR_USER_INPUT, "unknown -time_scheme %s (be, bdf2)", ph.time_scheme.c_str());
  auto finitePos = [](PetscReal v) { return std::isfinite(v) && v > 0; };
  PetscCheck(finitePos(ph.dt), comm, PETSC_ERR_USER_INPUT, "-dt must be positive (got %g)", (double)ph.dt);
  PetscCheck(finitePos(ph.T), comm, PETSC_ERR_USER_INPUT, "-T must be positive (got %g)", (double)ph.T);
  PetscCheck(ph.numSteps() >= 1, comm, PETSC_ERR_USER_INPUT, "-T %g is shorter than half a step (-dt %g): no step to take", (double)ph.T, (double)ph.dt);
  PetscCheck(finitePos(ph.E), comm, PETSC_ERR_USER_INPUT, "-E must be positive (got %g)", (double)ph.E);
  PetscCheck(finitePos(ph.rho_f) && finitePos(ph.rho_s), comm, PETSC_ERR_USER_INPUT, "-rho_f and -rho_s must be positive");
  PetscCheck(finitePos(ph.mu), comm, PETSC_ERR_USER_INPUT, "-mu must be positive (got %g)", (double)ph.mu);
  PetscCheck(ph.nu > -1.0 && ph.nu < 0.5, comm, PETSC_ERR_USER_INPUT, "-nu must lie in (-1, 0.5) (got %g)", (double)ph.nu);
  PetscCheck(ph.ring_radius >= 0, comm, PETSC_ERR_USER_INPUT, "-ring_radius must be >= 0");
  PetscCheck(ph.membrane_thickness > 0 && std::isfinite(ph.membrane_thickness), comm, PETSC_ERR_USER_INPUT, "-membrane_thickness must be positive");
  PetscCheck(ph.membrane_slip_penalty >= 0 && std::isfinite(ph.membrane_slip_penalty), comm, PETSC_ERR_USER_INPUT, "-membrane_slip_penalty must be >= 0");
  PetscCheck(!ph.wall_geometric || (!ph.axisymmetric && !ph.membrane()), comm, PETSC_ERR_USER_INPUT, "-wall_geometric_stiffness has the thick wall's plane and 3D forms only (not -axisymmetric, not -wall_model membrane)");
  PetscCheck(!ph.wall_geometric || ph.moving_mesh, comm, PETSC_ERR_USER_INPUT, "-wall_geometric_stiffness balances the load on the moved wall: without -moving_mesh there is none (and no moved geometry to take its stress from)");
  PetscCheck(!(ph.axisymmetric && ph.ring_radius > 0), comm, PETSC_ERR_USER_INPUT, "-ring_radius is the plane model's stand-in for the hoop strain, which -axisymmetric has itself: set -ring_radius 0");
  PetscFunctionReturn(0);
}

PetscErrorCode ReadLabels(MPI_Comm comm, Labels &lb)
{
  char f[256], w[256], i[256];
  PetscFunctionBeginUser;
  PetscCall(PetscStrncpy(f, lb.fluid.c_str(), sizeof(f)));
  PetscCall(PetscStrncpy(w, lb.wall.c_str(), sizeof(w)));
  PetscCall(PetscStrncpy(i, lb.interface.c_str(), sizeof(i)));
  PetscOptionsBegin(comm, "", "Physical group names", "ifsi");
  PetscCall(PetscOptionsString("-label_fluid", "cell group of the fluid", "", f, f, sizeof(f), NULL));
  PetscCall(PetscOptionsString("-label_wall", "cell group of the wall", "", w, w, sizeof(w), NULL));
  PetscCall(PetscOptionsString("-label_interface", "face group of the fluid-wall interface", "", i, i, sizeof(i), NULL));
  PetscOptionsEnd();
  lb.fluid = f, lb.wall = w, lb.interface = i;
  PetscFunctionReturn(0);
}

std::vector<std::string> SplitList(const std::string &s)
{
  std::vector<std::string> out;
  std::stringstream        ss(s);
  std::string              item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

bool EndsWith(const std::string &s, const std::string &suffix)
{
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool FileExists(MPI_Comm comm, const std::string &path)
{
  PetscMPIInt rank;
  int         ok = 0;
  MPI_Comm_rank(comm, &rank);
  if (!rank) ok = access(path.c_str(), R_OK) == 0;
  MPI_Bcast(&ok, 1, MPI_INT, 0, comm);
  return ok != 0;
}

PetscErrorCode MakeOutputDirectory(MPI_Comm comm, const std::string &dir)
{
  PetscMPIInt rank;
  int         err = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) err = std::system(("mkdir -p '" + dir + "'").c_str());
  PetscCallMPI(MPI_Bcast(&err, 1, MPI_INT, 0, comm));
  PetscCheck(!err, comm, PETSC_ERR_FILE_OPEN, "cannot create output directory %s", dir.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode CreateDirectSolver(MPI_Comm comm, const char *prefix, KSP *ksp)
{
  PC pc;
  PetscFunctionBeginUser;
  PetscCall(KSPCreate(comm, ksp));
  PetscCall(KSPSetOptionsPrefix(*ksp, prefix));
  PetscCall(KSPSetType(*ksp, KSPPREONLY));
  PetscCall(KSPGetPC(*ksp, &pc));
  PetscCall(PCSetType(pc, PCLU));
  PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
  PetscCall(KSPSetFromOptions(*ksp));
  PetscFunctionReturn(0);
}

PetscErrorCode DirectSolverMemory(KSP ksp, PetscReal *maxMB, PetscReal *sumMB)
{
  PC            pc;
  Mat           F;
  MatSolverType type;
  PetscBool     lu, mumps;
  PetscFunctionBeginUser;
  *maxMB = *sumMB = -1;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscCall(PetscObjectTypeCompareAny((PetscObject)pc, &lu, PCLU, PCCHOLESKY, ""));
  if (!lu) PetscFunctionReturn(0);
  PetscCall(PCFactorGetMatSolverType(pc, &type));
  PetscCall(PetscStrcmp(type, MATSOLVERMUMPS, &mumps));
  if (!mumps) PetscFunctionReturn(0);
  PetscCall(PCFactorGetMatrix(pc, &F));
  PetscInt a, b;
  PetscCall(MatMumpsGetInfog(F, 21, &a));
  PetscCall(MatMumpsGetInfog(F, 22, &b));
  *maxMB = (PetscReal)a, *sumMB = (PetscReal)b;
  PetscFunctionReturn(0);
}

PetscErrorCode CheckUnusedOptions(MPI_Comm comm)
{
  PetscInt  n;
  char    **names, **values;
  PetscBool allow = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetBool(NULL, NULL, "-allow_unused_options", &allow, NULL));
  if (allow) PetscFunctionReturn(0);
  PetscCall(PetscOptionsLeftGet(NULL, &n, &names, &values));
  std::string bad;
  for (PetscInt i = 0; i < n; ++i) {
    std::string nm = names[i];
    // consumed by PETSc outside any query we can trigger early
    if (nm == "log_view" || nm.rfind("log_", 0) == 0 || nm == "options_left" || nm == "malloc_debug" || nm == "help") continue;
    bad += (bad.empty() ? "-" : ", -") + nm;
  }
  PetscCall(PetscOptionsLeftRestore(NULL, &n, &names, &values));
  PetscCheck(bad.empty(), comm, PETSC_ERR_USER_INPUT, "unknown or unused option(s): %s (see -help; -allow_unused_options to ignore)", bad.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode OptionOverrides::Set(const std::string &name, const std::string &value)
{
  const char *val = nullptr;
  PetscBool   had;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsFindPair(NULL, NULL, name.c_str(), &val, &had));
  saved_.push_back({name, had && val ? val : "", had});
  PetscCall(PetscOptionsSetValue(NULL, name.c_str(), value.empty() ? NULL : value.c_str()));
  PetscFunctionReturn(0);
}

PetscErrorCode OptionOverrides::Restore()
{
  PetscFunctionBeginUser;
  for (auto it = saved_.rbegin(); it != saved_.rend(); ++it) {
    if (it->had) PetscCall(PetscOptionsSetValue(NULL, it->name.c_str(), it->value.empty() ? NULL : it->value.c_str()));
    else PetscCall(PetscOptionsClearValue(NULL, it->name.c_str()));
  }
  saved_.clear();
  PetscFunctionReturn(0);
}

PetscErrorCode GetStringOption(const std::string &name, std::string *value, PetscBool *set)
{
  char      buf[4096];
  PetscBool has;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetString(NULL, NULL, name.c_str(), buf, sizeof(buf), &has));
  if (has) *value = buf;
  if (set) *set = has;
  PetscFunctionReturn(0);
}

} // namespace ifsi
