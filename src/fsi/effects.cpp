// The model-gap effects (include/ifsi/effects.hpp): each effect is one creator registered by name
// (PetscFunctionList, as the physics modules are) that describes it, returns its affine pieces and,
// if it acts on a surface of its own, sets that surface's kernels up. Physics in kernels/fsi.hpp.
#include "ifsi/effects.hpp"

#include "ifsi/kernels/fsi.hpp"
#include "ifsi/options.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ifsi {

namespace {

// one parameter that multiplies the kernel weight `weight` (M_i ∝ Δt^dtPower)
void SingleWeight(const EffectInfo &info, int weight, int dtPower, Effect *e)
{
  e->pieces.push_back({StiffnessBasis(), weight, dtPower});
  e->names.push_back(info.symbol);
}

// the kernel slot of the open boundary named by `option` (an effect acting on it)
PetscErrorCode OpenBoundarySlot(const Discretization &disc, const std::string &effect, const char *option, const char *dflt, int *slot)
{
  std::string b = dflt;
  PetscFunctionBeginUser;
  PetscCall(GetStringOption(option, &b));
  *slot = -1;
  for (const PressureBC &pb : disc.bcs.pressure)
    if (pb.name == b) *slot = pb.slot;
  PetscCheck(*slot >= 0, PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_USER_INPUT, "effect %s: '%s' (%s) is not an open (pressure or free) boundary of -bc_list", effect.c_str(), b.c_str(), option);
  PetscFunctionReturn(0);
}

// whether the boundary named by `option` (default dflt) is in -bc_list with one of `types`
PetscErrorCode OpenBoundaryApplies(const char *option, const char *dflt, const std::vector<std::string> &types, bool *ok, std::string *why)
{
  std::string b = dflt, list, type;
  PetscFunctionBeginUser;
  PetscCall(GetStringOption(option, &b));
  PetscCall(GetStringOption("-bc_list", &list));
  const std::vector<std::string> names = SplitList(list);
  *ok = std::find(names.begin(), names.end(), b) != names.end();
  if (!*ok) {
    *why = "'" + b + "' (" + option + ") is not in -bc_list";
    PetscFunctionReturn(0);
  }
  PetscCall(GetStringOption("-bc_" + b + "_type", &type));
  *ok = std::find(types.begin(), types.end(), type) != types.end();
  if (!*ok) *why = "'" + b + "' (" + option + ") is a " + type + " boundary";
  PetscFunctionReturn(0);
}

// --- tissue support (k_s, c_s): a traction on -tissue_boundary, shared by both tissue effects
PetscErrorCode SetupTissueBoundary(Discretization &disc)
{
  std::string group = "wall_outer";
  LabelRef          lab;
  PetscInt          bd;
  PetscWeakForm     wf;
  PetscDS           ds;
  PetscFunctionBeginUser;
  PetscCall(GetStringOption("-tissue_boundary", &group));
  PetscCall(GetRequiredLabel(disc.dm, group, "-tissue_boundary (the tissue effects' surface)", &lab));
  PetscCall(DMAddBoundary(disc.dm, DM_BC_NATURAL, kTissueBoundary, lab.label, 1, &lab.value, 0, 0, NULL, NULL, NULL, NULL, &bd));
  PetscCall(DMGetDS(disc.dm, &ds));
  PetscCall(PetscDSGetBoundary(ds, bd, &wf, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL));
  PetscCall(PetscWeakFormSetIndexBdResidual(wf, lab.label, lab.value, 0, 0, 0, kernels::f0_tissue_bd, 0, NULL));
  PetscCall(PetscWeakFormSetIndexBdJacobian(wf, lab.label, lab.value, 0, 0, 0, 0, kernels::g0_tissue_bd, 0, NULL, 0, NULL, 0, NULL));
  disc.effectBoundaries.push_back(lab);
  PetscFunctionReturn(0);
}

PetscErrorCode CheckTissueBoundary(const Discretization &disc, const std::string &name)
{
  PetscFunctionBeginUser;
  PetscCheck(!disc.effectBoundaries.empty(), PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_USER_INPUT, "effect '%s' must be listed in -effects (its boundary kernels are set up with the discretisation)", name.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode TissueStiffnessPieces(Discretization &disc, Effect *e)
{
  PetscFunctionBeginUser;
  PetscCall(CheckTissueBoundary(disc, e->info.name));
  SingleWeight(e->info, kernels::C_KS, 1, e);
  PetscFunctionReturn(0);
}

PetscErrorCode TissueDampingPieces(Discretization &disc, Effect *e)
{
  PetscFunctionBeginUser;
  PetscCall(CheckTissueBoundary(disc, e->info.name));
  SingleWeight(e->info, kernels::C_CS, 0, e);
  PetscFunctionReturn(0);
}

PetscErrorCode TissueStiffness(EffectModule *m)
{
  m->info          = {"tissue_stiffness", "k_s", "dyn/cm^3", "elastic support of the wall by the surrounding tissue", 0.0, 1e9, 1e5, true};
  m->setupBoundary = SetupTissueBoundary;
  m->pieces        = TissueStiffnessPieces;
  return 0;
}

PetscErrorCode TissueDamping(EffectModule *m)
{
  m->info          = {"tissue_damping", "c_s", "dyn s/cm^3", "viscous support of the wall by the surrounding tissue", 0.0, 1e7, 200.0, true};
  m->setupBoundary = SetupTissueBoundary;
  m->pieces        = TissueDampingPieces;
  return 0;
}

// --- Kelvin–Voigt wall viscosity E_v: a weight of the wall module's kernels
PetscErrorCode WallViscosityPieces(Discretization &, Effect *e)
{
  SingleWeight(e->info, kernels::C_EV, 0, e);
  return 0;
}

PetscErrorCode WallViscosity(EffectModule *m)
{
  m->info   = {"wall_viscosity", "E_v", "dyn s/cm^2", "Kelvin-Voigt viscosity of the wall", 0.0, 1e7, 300.0, true};
  m->pieces = WallViscosityPieces;
  return 0;
}

// --- effects on an open boundary: one parameter weighting its kernel slot (weight0 + slot)
PetscErrorCode OpenBoundaryWeight(Discretization &disc, Effect *e, const char *option, const char *dflt, int weight0, int *slot)
{
  PetscFunctionBeginUser;
  PetscCall(OpenBoundarySlot(disc, e->info.name, option, dflt, slot));
  SingleWeight(e->info, weight0 + *slot, 0, e);
  PetscFunctionReturn(0);
}

// inlet pressure scale s: P → (1 + s) P on -pressure_scale_boundary
PetscErrorCode PressureScalePieces(Discretization &disc, Effect *e)
{
  int slot;
  PetscFunctionBeginUser;
  PetscCall(OpenBoundaryWeight(disc, e, "-pressure_scale_boundary", "inlet", kernels::C_PSCALE0, &slot));
  // an rcr boundary's pressure is the Windkessel's: the scale would reach its explicit part only
  for (const PressureBC &pb : disc.bcs.pressure)
    PetscCheck(pb.slot != slot || pb.rcr < 0, PetscObjectComm((PetscObject)disc.dm.get()), PETSC_ERR_SUP, "effect inlet_pressure_scale: '%s' is an rcr boundary, whose pressure comes from its Windkessel (scale an imposed pressure)", pb.name.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode InletPressureScale(EffectModule *m)
{
  m->info   = {"inlet_pressure_scale", "s", "1", "relative error of the imposed inlet pressure, P -> (1 + s) P", -0.9, 10.0, 0.1, false};
  m->pieces  = PressureScalePieces;
  m->applies = [](bool *ok, std::string *why) { return OpenBoundaryApplies("-pressure_scale_boundary", "inlet", {"pressure"}, ok, why); };
  return 0;
}

// outlet resistance R: traction −R Q n on -resistance_boundary, Q = ∫ u·n ds
PetscErrorCode OutletResistancePieces(Discretization &disc, Effect *e)
{
  int slot;
  PetscFunctionBeginUser;
  PetscCall(OpenBoundaryWeight(disc, e, "-resistance_boundary", "outlet", kernels::C_NLOAD0, &slot));
  e->pieces.back().fluxSlot = slot; // the rank-one piece b bᵀ of the flux functional (StepSystem)
  PetscFunctionReturn(0);
}

PetscErrorCode OutletResistance(EffectModule *m)
{
  m->info   = {"outlet_resistance", "R", "dyn s/cm^4 (3D: cm^5)", "lumped resistance of the downstream vessels: outlet traction -R Q n", 0.0, 1e9, 30.0, true};
  m->pieces  = OutletResistancePieces;
  m->applies = [](bool *ok, std::string *why) { return OpenBoundaryApplies("-resistance_boundary", "outlet", {"pressure", "free", "absorbing", "rcr"}, ok, why); };
  return 0;
}

// --- axial stiffness segments δE_2..δE_K: stiffness maps of segments 2..K
PetscErrorCode StiffnessSegmentsPieces(Discretization &disc, Effect *e)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscInt  K = 3, axis = 0;
  PetscReal lo[3], hi[3];
  PetscFunctionBeginUser;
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
  PetscFunctionReturn(0);
}

// the forward values of a multi-parameter effect: `option` with exactly one value per parameter
PetscErrorCode ReadValueList(MPI_Comm comm, const Effect &e, const char *option, const char *what, std::vector<PetscReal> *values)
{
  PetscBool set = PETSC_FALSE;
  PetscInt  n   = (PetscInt)values->size();
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetRealArray(NULL, NULL, option, values->data(), &n, &set));
  PetscCheck(set && n == (PetscInt)values->size(), comm, PETSC_ERR_USER_INPUT, "effect %s: %s needs %d values (%s)", e.info.name.c_str(), option, (int)values->size(), what);
  PetscFunctionReturn(0);
}

PetscErrorCode StiffnessSegmentsValues(MPI_Comm comm, const Effect &e, std::vector<PetscReal> *values)
{
  return ReadValueList(comm, e, "-stiffness_segments_values", "dE of segments 2..K", values);
}

PetscErrorCode StiffnessSegments(EffectModule *m)
{
  m->info             = {"stiffness_segments", "dE", "dyn/cm^2", "axial stiffness heterogeneity: E + dE_j on segment j", -1e9, 1e9, 1e5, false};
  m->info.relativeToE = true;
  m->pieces     = StiffnessSegmentsPieces;
  m->readValues = StiffnessSegmentsValues;
  return 0;
}

// --- stiffness patches δE_{s,b}: stiffness maps of (side, axial bin) cells of the wall
struct PatchGeometry {
  PetscInt  K = 12, S = 2, axis = 0, dim = 2;
  PetscReal lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  PetscInt  Bin(const PetscReal *x) const { return std::max<PetscInt>(0, std::min(K - 1, (PetscInt)std::floor((x[axis] - lo[axis]) / (hi[axis] - lo[axis]) * K))); }
  // 2D: top (0) above the transverse centre, bottom (1) below; 3D: the angular sector around the axis
  PetscInt Side(const PetscReal *x) const
  {
    if (S == 1) return 0;
    const PetscInt a = (axis + 1) % dim, b = (axis + 2) % dim;
    const PetscReal u = x[a] - 0.5 * (lo[a] + hi[a]);
    if (dim == 2) return u > 0 ? 0 : 1;
    const PetscReal v = x[b] - 0.5 * (lo[b] + hi[b]), phi = std::atan2(v, u) + PETSC_PI; // (0, 2π]
    return std::min(S - 1, (PetscInt)std::floor(phi / (2 * PETSC_PI) * S));
  }
};

PetscErrorCode ReadPatchGeometry(const Discretization &disc, PatchGeometry *g)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscFunctionBeginUser;
  g->dim = disc.dim, g->S = disc.axisymmetric ? 1 : disc.dim == 2 ? 2 : 4; // axisymmetric: a patch is a ring
  PetscOptionsBegin(comm, "", "Stiffness patches (effect stiffness_patches)", "ifsi");
  PetscCall(PetscOptionsInt("-stiffness_patches_bins", "axial bins of the wall", "", g->K, &g->K, NULL));
  PetscCall(PetscOptionsInt("-stiffness_patches_axis", "the vessel axis", "", g->axis, &g->axis, NULL));
  PetscCall(PetscOptionsInt("-stiffness_patches_sides", "sides of the wall (2D: 1 or 2, top/bottom; 3D: angular sectors; axisymmetric: 1)", "", g->S, &g->S, NULL));
  PetscOptionsEnd();
  PetscCheck(g->K >= 1 && g->K <= 64, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_bins must be in 1..64 (got %d)", (int)g->K);
  PetscCheck(g->axis >= 0 && g->axis < disc.dim, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_axis %d is not an axis of this %dD mesh", (int)g->axis, (int)disc.dim);
  PetscCheck(g->S >= 1 && g->S <= (disc.dim == 2 ? 2 : 16), comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_sides must be in 1..%d (got %d)", disc.dim == 2 ? 2 : 16, (int)g->S);
  PetscCall(DMGetBoundingBox(disc.dm, g->lo, g->hi));
  PetscFunctionReturn(0);
}

PetscErrorCode StiffnessPatchesPieces(Discretization &disc, Effect *e)
{
  PatchGeometry g;
  PetscFunctionBeginUser;
  PetscCall(ReadPatchGeometry(disc, &g));
  PatchLayout &lay = e->patches;
  lay       = PatchLayout();
  lay.axis  = (int)g.axis;
  for (PetscInt s = 0; s < g.S; ++s) lay.sides.push_back(g.S == 1 ? "wall" : g.dim == 2 ? (s ? "bottom" : "top") : "sector" + std::to_string(s + 1));
  const PetscReal w = (g.hi[g.axis] - g.lo[g.axis]) / g.K;
  for (PetscInt s = 0; s < g.S; ++s)
    for (PetscInt b = 0; b < g.K; ++b) {
      e->pieces.push_back(StiffnessPiece([g, s, b](Discretization &d) { return SetStiffnessMap(d, [g, s, b](PetscInt, const PetscReal *x) { return g.Side(x) == s && g.Bin(x) == b ? 1.0 : 0.0; }); }));
      e->names.push_back(PatchLayout::Name("dE_patch", lay.sides[s], g.lo[g.axis] + b * w, g.lo[g.axis] + (b + 1) * w));
      lay.side.push_back((int)s), lay.x0.push_back(g.lo[g.axis] + b * w), lay.x1.push_back(g.lo[g.axis] + (b + 1) * w);
    }
  PetscFunctionReturn(0);
}

PetscErrorCode StiffnessPatchesValues(MPI_Comm comm, const Effect &e, std::vector<PetscReal> *values)
{
  return ReadValueList(comm, e, "-stiffness_patches_values", "dE per patch, side by side, bins along the axis", values);
}

PetscErrorCode StiffnessPatches(EffectModule *m)
{
  m->info             = {"stiffness_patches", "dE", "dyn/cm^2", "located stiffness heterogeneity: E + dE on a run of wall patches (a plaque)", -1e9, 1e9, 1e5, false};
  m->info.located     = true;
  m->info.relativeToE = true;
  m->pieces       = StiffnessPatchesPieces;
  m->readValues   = StiffnessPatchesValues;
  return 0;
}

// the library, in the order diagnose tries it; EffectRegister adds to it
PetscFunctionList &Registry()
{
  static PetscFunctionList list = nullptr;
  return list;
}

PetscErrorCode RegisterLibrary()
{
  static bool done = false;
  PetscFunctionBeginUser;
  if (done) PetscFunctionReturn(0);
  done = true; // PetscFunctionListAdd allocates; PetscFinalize frees the list
  PetscCall(PetscFunctionListAdd(&Registry(), "tissue_stiffness", TissueStiffness));
  PetscCall(PetscFunctionListAdd(&Registry(), "tissue_damping", TissueDamping));
  PetscCall(PetscFunctionListAdd(&Registry(), "wall_viscosity", WallViscosity));
  PetscCall(PetscFunctionListAdd(&Registry(), "inlet_pressure_scale", InletPressureScale));
  PetscCall(PetscFunctionListAdd(&Registry(), "stiffness_segments", StiffnessSegments));
  PetscCall(PetscFunctionListAdd(&Registry(), "stiffness_patches", StiffnessPatches));
  PetscCall(PetscFunctionListAdd(&Registry(), "outlet_resistance", OutletResistance));
  PetscFunctionReturn(0);
}

// the module of `name`, or an error naming the library
PetscErrorCode FindModule(MPI_Comm comm, const std::string &name, const char *where, EffectModule *m)
{
  EffectCreator create = nullptr;
  PetscFunctionBeginUser;
  PetscCall(RegisterLibrary());
  PetscCall(PetscFunctionListFind(Registry(), name.c_str(), &create));
  if (!create) {
    std::vector<std::string> all;
    std::string              known;
    PetscCall(EffectLibrary(&all));
    for (const std::string &n : all) known += (known.empty() ? "" : "|") + n;
    SETERRQ(comm, PETSC_ERR_USER_INPUT, "unknown effect '%s'%s (%s)", name.c_str(), where, known.c_str());
  }
  *m = EffectModule();
  PetscCall(create(m));
  PetscCheck(m->info.name == name && m->pieces, comm, PETSC_ERR_PLIB, "effect '%s': its creator must name it and give its pieces", name.c_str());
  PetscFunctionReturn(0);
}

} // namespace

std::string PatchLayout::Name(const std::string &prefix, const std::string &lane, double x0, double x1)
{
  char name[160];
  std::snprintf(name, sizeof(name), "%s_%s[%.4g,%.4g]", prefix.c_str(), lane == allSides ? "all" : lane.c_str(), x0, x1);
  return name;
}

PetscErrorCode EffectRegister(const std::string &name, EffectCreator create)
{
  PetscFunctionBeginUser;
  PetscCall(RegisterLibrary());
  PetscCall(PetscFunctionListAdd(&Registry(), name.c_str(), create));
  PetscFunctionReturn(0);
}

PetscErrorCode EffectApplies(MPI_Comm comm, const std::string &name, bool *applies, std::string *why)
{
  EffectModule m;
  PetscFunctionBeginUser;
  PetscCall(FindModule(comm, name, "", &m));
  *applies = true;
  why->clear();
  if (m.applies) PetscCall(m.applies(applies, why));
  PetscFunctionReturn(0);
}

PetscErrorCode EffectLibrary(std::vector<std::string> *names)
{
  const char **array = nullptr;
  int          n     = 0;
  PetscFunctionBeginUser;
  PetscCall(RegisterLibrary());
  PetscCall(PetscFunctionListGet(Registry(), &array, &n));
  names->clear();
  for (int i = 0; i < n && array[i]; ++i) names->push_back(array[i]);
  PetscCall(PetscFree(array));
  PetscFunctionReturn(0);
}

PetscErrorCode ReadEffectList(MPI_Comm comm, std::vector<std::string> *names)
{
  std::string list;
  PetscFunctionBeginUser;
  PetscCall(GetStringOption("-effects", &list));
  *names = SplitList(list);
  for (const std::string &n : *names) {
    EffectModule m;
    PetscCall(FindModule(comm, n, " in -effects", &m));
    PetscCheck(std::count(names->begin(), names->end(), n) == 1, comm, PETSC_ERR_USER_INPUT, "effect '%s' appears twice in -effects", n.c_str());
  }
  PetscFunctionReturn(0);
}

PetscErrorCode SetupEffectBoundaries(Discretization &disc)
{
  MPI_Comm                                        comm = PetscObjectComm((PetscObject)disc.dm.get());
  std::vector<std::string>                        names;
  std::vector<PetscErrorCode (*)(Discretization &)> done; // a surface shared by two effects is set up once
  PetscFunctionBeginUser;
  PetscCall(ReadEffectList(comm, &names));
  for (const std::string &n : names) {
    EffectModule m;
    PetscCall(FindModule(comm, n, "", &m));
    if (!m.setupBoundary || std::count(done.begin(), done.end(), m.setupBoundary)) continue;
    PetscCall(m.setupBoundary(disc));
    done.push_back(m.setupBoundary);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode CreateEffect(Discretization &disc, const std::string &name, Effect *e)
{
  EffectModule m;
  PetscFunctionBeginUser;
  PetscCall(FindModule(PetscObjectComm((PetscObject)disc.dm.get()), name, "", &m));
  e->info = m.info;
  e->pieces.clear();
  e->names.clear();
  PetscCall(m.pieces(disc, e));
  PetscFunctionReturn(0);
}

PetscErrorCode ReadEffectValues(MPI_Comm comm, const Effect &e, std::vector<PetscReal> *values)
{
  EffectModule m;
  PetscBool    set = PETSC_FALSE;
  PetscFunctionBeginUser;
  PetscCall(FindModule(comm, e.info.name, "", &m));
  values->assign(e.pieces.size(), 0.0);
  if (m.readValues) PetscCall(m.readValues(comm, e, values));
  else {
    PetscCheck(values->size() == 1, comm, PETSC_ERR_PLIB, "effect %s has %d parameters: it needs its own readValues", e.info.name.c_str(), (int)values->size());
    PetscCall(PetscOptionsGetReal(NULL, NULL, ("-" + e.info.name).c_str(), &(*values)[0], &set));
    PetscCheck(set, comm, PETSC_ERR_USER_INPUT, "effect %s is in -effects: give its value with -%s (%s, in %s)", e.info.name.c_str(), e.info.name.c_str(), e.info.symbol.c_str(), e.info.unit.c_str());
  }
  for (PetscReal v : *values)
    PetscCheck(std::isfinite(v) && v >= e.info.lower && v <= e.info.upper, comm, PETSC_ERR_USER_INPUT, "effect %s: value %g outside its bounds [%g, %g]", e.info.name.c_str(), (double)v, (double)e.info.lower, (double)e.info.upper);
  PetscFunctionReturn(0);
}

} // namespace ifsi
