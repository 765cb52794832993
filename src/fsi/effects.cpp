// The model-gap effects (include/ifsi/effects.hpp): physics in kernels/fsi.hpp, one entry each here.
#include "ifsi/effects.hpp"

#include "ifsi/kernels/fsi.hpp"
#include "ifsi/options.hpp"

#include <algorithm>
#include <cmath>

namespace ifsi {

namespace {

std::string StringOption(const char *name, const std::string &dflt)
{
  char      buf[256];
  PetscBool set = PETSC_FALSE;
  if (PetscOptionsGetString(NULL, NULL, name, buf, sizeof(buf), &set) || !set) return dflt;
  return buf;
}

// the library: the scales are what changes the pipe's wall motion by ≈ 10 % (docs/diagnose.md)
const std::vector<EffectInfo> kEffects = {
  {"tissue_stiffness", "k_s", "dyn/cm^3", "elastic support of the wall by the surrounding tissue", 0.0, 1e9, 1e5, true},
  {"tissue_damping", "c_s", "dyn s/cm^3", "viscous support of the wall by the surrounding tissue", 0.0, 1e7, 200.0, true},
  {"wall_viscosity", "E_v", "dyn s/cm^2", "Kelvin-Voigt viscosity of the wall", 0.0, 1e7, 300.0, true},
  {"inlet_pressure_scale", "s", "1", "relative error of the imposed inlet pressure, P -> (1 + s) P", -0.9, 10.0, 0.1, false},
  {"stiffness_segments", "dE", "dyn/cm^2", "axial stiffness heterogeneity: E + dE_j on segment j", -1e9, 1e9, 1e5, false},
  {"outlet_resistance", "R", "dyn s/cm^4 (3D: cm^5)", "lumped resistance of the downstream vessels: outlet traction -R Q n", 0.0, 1e9, 30.0, true},
};

const EffectInfo *Find(const std::string &name)
{
  for (const EffectInfo &e : kEffects)
    if (e.name == name) return &e;
  return nullptr;
}

bool NeedsTissue(const std::vector<std::string> &names)
{
  return std::any_of(names.begin(), names.end(), [](const std::string &n) { return n == "tissue_stiffness" || n == "tissue_damping"; });
}

// the kernel slot of the open boundary named by `option` (an effect acting on it)
PetscErrorCode OpenBoundarySlot(const Discretization &disc, const std::string &effect, const char *option, const char *dflt, int *slot)
{
  const std::string b = StringOption(option, dflt);
  PetscFunctionBeginUser;
  *slot = -1;
  for (const PressureBC &pb : disc.bcs.pressure)
    if (pb.name == b) *slot = pb.slot;
  PetscCheck(*slot >= 0, PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_USER_INPUT, "effect %s: '%s' (%s) is not an open (pressure or free) boundary of -bc_list", effect.c_str(), b.c_str(), option);
  PetscFunctionReturn(0);
}

} // namespace

std::vector<std::string> EffectLibrary()
{
  std::vector<std::string> n;
  for (const EffectInfo &e : kEffects) n.push_back(e.name);
  return n;
}

PetscErrorCode ReadEffectList(MPI_Comm comm, std::vector<std::string> *names)
{
  PetscFunctionBeginUser;
  *names = SplitList(StringOption("-effects", ""));
  for (const std::string &n : *names) {
    std::string all;
    for (const EffectInfo &e : kEffects) all += (all.empty() ? "" : "|") + e.name;
    PetscCheck(Find(n), comm, PETSC_ERR_USER_INPUT, "unknown effect '%s' in -effects (%s)", n.c_str(), all.c_str());
    PetscCheck(std::count(names->begin(), names->end(), n) == 1, comm, PETSC_ERR_USER_INPUT, "effect '%s' appears twice in -effects", n.c_str());
  }
  PetscFunctionReturn(0);
}

PetscErrorCode SetupEffectBoundaries(Discretization &disc)
{
  MPI_Comm                 comm = PetscObjectComm((PetscObject)disc.dm.get());
  std::vector<std::string> names;
  PetscFunctionBeginUser;
  PetscCall(ReadEffectList(comm, &names));
  if (!NeedsTissue(names)) PetscFunctionReturn(0);
  const std::string group = StringOption("-tissue_boundary", "wall_outer");
  LabelRef          lab;
  PetscCall(GetRequiredLabel(disc.dm, group, "-tissue_boundary (the tissue effects' surface)", &lab));
  PetscInt      bd;
  PetscWeakForm wf;
  PetscDS       ds;
  PetscCall(DMAddBoundary(disc.dm, DM_BC_NATURAL, "tissue", lab.label, 1, &lab.value, 0, 0, NULL, NULL, NULL, NULL, &bd));
  PetscCall(DMGetDS(disc.dm, &ds));
  PetscCall(PetscDSGetBoundary(ds, bd, &wf, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL));
  PetscCall(PetscWeakFormSetIndexBdResidual(wf, lab.label, lab.value, 0, 0, 0, kernels::f0_tissue_bd, 0, NULL));
  PetscCall(PetscWeakFormSetIndexBdJacobian(wf, lab.label, lab.value, 0, 0, 0, 0, kernels::g0_tissue_bd, 0, NULL, 0, NULL, 0, NULL));
  disc.effectBoundaries.push_back(lab);
  PetscFunctionReturn(0);
}

PetscErrorCode CreateEffect(Discretization &disc, const std::string &name, Effect *e)
{
  MPI_Comm          comm = PetscObjectComm((PetscObject)disc.dm.get());
  const EffectInfo *info = Find(name);
  PetscFunctionBeginUser;
  PetscCheck(info, comm, PETSC_ERR_USER_INPUT, "unknown effect '%s'", name.c_str());
  e->info = *info;
  e->pieces.clear();
  e->names.clear();
  if (name == "tissue_stiffness" || name == "tissue_damping") {
    PetscCheck(!disc.effectBoundaries.empty(), comm, PETSC_ERR_USER_INPUT, "effect '%s' must be listed in -effects (its boundary kernels are set up with the discretisation)", name.c_str());
    if (name == "tissue_stiffness") e->pieces.push_back({StiffnessBasis(), kernels::C_KS, 1});
    else e->pieces.push_back({StiffnessBasis(), kernels::C_CS, 0});
    e->names.push_back(info->symbol);
  } else if (name == "wall_viscosity") {
    e->pieces.push_back({StiffnessBasis(), kernels::C_EV, 0});
    e->names.push_back(info->symbol);
  } else if (name == "inlet_pressure_scale") {
    int slot;
    PetscCall(OpenBoundarySlot(disc, name, "-pressure_scale_boundary", "inlet", &slot));
    e->pieces.push_back({StiffnessBasis(), kernels::C_PSCALE0 + slot, 0});
    e->names.push_back(info->symbol);
  } else if (name == "outlet_resistance") {
    int slot;
    PetscCall(OpenBoundarySlot(disc, name, "-resistance_boundary", "outlet", &slot));
    AffinePiece piece{StiffnessBasis(), kernels::C_NLOAD0 + slot, 0};
    piece.fluxSlot = slot; // traction −R Q n, Q = ∫ u·n ds: the rank-one piece b bᵀ (StepSystem)
    e->pieces.push_back(piece);
    e->names.push_back(info->symbol);
  } else if (name == "stiffness_segments") {
    PetscInt  K = 3, axis = 0;
    PetscReal lo[3], hi[3];
    PetscCall(PetscOptionsGetInt(NULL, NULL, "-stiffness_segments", &K, NULL));
    PetscCall(PetscOptionsGetInt(NULL, NULL, "-stiffness_segments_axis", &axis, NULL));
    PetscCheck(K >= 2 && K <= 32, comm, PETSC_ERR_USER_INPUT, "-stiffness_segments must be in 2..32 (got %d)", (int)K);
    PetscCheck(axis >= 0 && axis < disc.dim, comm, PETSC_ERR_USER_INPUT, "-stiffness_segments_axis %d is not an axis of this %dD mesh", (int)axis, (int)disc.dim);
    PetscCall(DMGetBoundingBox(disc.dm, lo, hi));
    const PetscReal x0 = lo[axis], L = hi[axis] - lo[axis];
    for (PetscInt j = 1; j < K; ++j) {
      auto phi = [x0, L, K, axis, j](Discretization &d) {
        return SetStiffnessMap(d, [=](PetscInt, const PetscReal *x) {
          const PetscInt seg = std::min(K - 1, (PetscInt)std::floor((x[axis] - x0) / L * K));
          return seg == j ? 1.0 : 0.0;
        });
      };
      e->pieces.push_back(StiffnessPiece(phi));
      e->names.push_back("dE_seg" + std::to_string(j + 1));
    }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode ReadEffectValues(MPI_Comm comm, const Effect &e, std::vector<PetscReal> *values)
{
  PetscBool set = PETSC_FALSE;
  PetscFunctionBeginUser;
  values->assign(e.pieces.size(), 0.0);
  if (e.info.name == "stiffness_segments") {
    PetscInt n = (PetscInt)values->size();
    PetscCall(PetscOptionsGetRealArray(NULL, NULL, "-stiffness_segments_values", values->data(), &n, &set));
    PetscCheck(set && n == (PetscInt)values->size(), comm, PETSC_ERR_USER_INPUT, "effect stiffness_segments: -stiffness_segments_values needs %d values (dE of segments 2..K)", (int)values->size());
  } else {
    PetscCall(PetscOptionsGetReal(NULL, NULL, ("-" + e.info.name).c_str(), &(*values)[0], &set));
    PetscCheck(set, comm, PETSC_ERR_USER_INPUT, "effect %s is in -effects: give its value with -%s (%s, in %s)", e.info.name.c_str(), e.info.name.c_str(), e.info.symbol.c_str(), e.info.unit.c_str());
  }
  for (PetscReal v : *values)
    PetscCheck(std::isfinite(v) && v >= e.info.lower && v <= e.info.upper, comm, PETSC_ERR_USER_INPUT, "effect %s: value %g outside its bounds [%g, %g]", e.info.name.c_str(), (double)v, (double)e.info.lower, (double)e.info.upper);
  PetscFunctionReturn(0);
}

} // namespace ifsi
