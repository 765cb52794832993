// The model-gap effects (include/ifsi/effects.hpp): each effect is one creator registered by name
// (PetscFunctionList, as the physics modules are) that describes it, returns its affine pieces and,
// if it acts on a surface of its own, sets that surface's kernels up. Physics in kernels/fsi.hpp.
#include "ifsi/effects.hpp"

#include "ifsi/expression.hpp"
#include "ifsi/kernels/fsi.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/options.hpp"
#include "ifsi/parameterization.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>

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
// A region's own axis (-stiffness_patches_regions): the principal axis of its wall cells' volume
// through its centroid c (a branch's chord: its centreline where the branch is straight), s along it
// from the region's end nearer the origin group, sectors around it from u (the mesh axis after
// a's largest component, made normal to a) towards v = a × u.
struct PatchFrame {
  PetscReal c[3] = {0, 0, 0}, a[3] = {1, 0, 0}, u[3] = {0, 1, 0}, v[3] = {0, 0, 1};
  PetscReal s0 = 0, s1 = 1; // the region's extent along a, (x − c)·a, over its cells' vertices
  void      SetV() { v[0] = a[1] * u[2] - a[2] * u[1], v[1] = a[2] * u[0] - a[0] * u[2], v[2] = a[0] * u[1] - a[1] * u[0]; } // v = a × u
};

struct PatchGeometry {
  PetscInt  K = 12, S = 2, axis = 0, dim = 2;
  PetscReal lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  WallRegions             regions; // -stiffness_patches_regions (none: the mesh's axis)
  std::vector<PatchFrame> frames;
  bool                    byRegion() const { return !regions.names.empty(); }
  // the region holding x (first match; the mesh's axis: 0), −1 in none (or not finite: refused by CheckRegionCarriers)
  int Region(const PetscReal *x) const
  {
    if (!byRegion()) return 0;
    const int r = regions.Of(x);
    return r < 0 ? -1 : r;
  }
  static PetscReal Dot(const PetscReal *a, const PetscReal *b, const PetscReal *c)
  {
    return (a[0] - c[0]) * b[0] + (a[1] - c[1]) * b[1] + (a[2] - c[2]) * b[2];
  }
  PetscInt Bin(int r, const PetscReal *x) const
  {
    const PetscReal f = !byRegion() ? (x[axis] - lo[axis]) / (hi[axis] - lo[axis]) : (Dot(x, frames[r].a, frames[r].c) - frames[r].s0) / (frames[r].s1 - frames[r].s0);
    return std::max<PetscInt>(0, std::min(K - 1, (PetscInt)std::floor(f * K)));
  }
  // 2D: top (0) above the transverse centre, bottom (1) below; 3D: the angular sector around the axis
  PetscInt Side(int r, const PetscReal *x) const
  {
    if (S == 1) return 0;
    PetscReal u, v;
    if (!byRegion()) {
      const PetscInt a = (axis + 1) % dim, b = (axis + 2) % dim;
      u = x[a] - 0.5 * (lo[a] + hi[a]);
      if (dim == 2) return u > 0 ? 0 : 1;
      v = x[b] - 0.5 * (lo[b] + hi[b]);
    } else u = Dot(x, frames[r].u, frames[r].c), v = Dot(x, frames[r].v, frames[r].c);
    const PetscReal phi = std::atan2(v, u) + PETSC_PI; // (0, 2π]
    return std::min(S - 1, (PetscInt)std::floor(phi / (2 * PETSC_PI) * S));
  }
};

// the carriers of E against the regions, refused on every rank alike (a check on one rank only
// would leave the others in a reduction): a region's expression not finite at a carrier's point,
// as by -E_param regions; carriers that are not tetrahedra (the frames' moments are a
// tetrahedron's). Carriers in no region carry no patch: said
PetscErrorCode CheckRegionCarriers(const Discretization &disc, const PatchGeometry &g)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscInt cStart, cEnd, bad[3] = {0, 0, 0}, gbad[3];
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    const PetscInt k = disc.stiffnessCarrier[c - cStart];
    if (k < 0) continue;
    const int r = g.regions.Of(&disc.stiffnessPoints[3 * k]);
    PetscInt  n;
    bad[0] += r == -2, bad[2] += r == -1;
    PetscCall(DMPlexGetConeSize(disc.dm, c, &n));
    bad[1] += n != 4;
  }
  PetscCall(MPIU_Allreduce(bad, gbad, 3, MPIU_INT, MPI_SUM, comm));
  PetscCheck(gbad[0] == 0, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_regions: a region's expression is not finite at %d wall cell centroids", (int)gbad[0]);
  PetscCheck(gbad[1] == 0, comm, PETSC_ERR_SUP, "-stiffness_patches_regions: %d of the cells carrying E are not tetrahedra (the regions' axes are built from tetrahedra)", (int)gbad[1]);
  if (gbad[2] > 0) PetscCall(PetscPrintf(comm, "ifsi: stiffness patches: %d cells carrying E lie in none of -stiffness_patches_regions and carry no patch\n", (int)gbad[2]));
  PetscFunctionReturn(0);
}

// each region's frame: the centroid and principal axis of its carrier cells (their volume), its
// extent over their vertices, oriented away from the origin group's centroid
PetscErrorCode RegionFrames(const Discretization &disc, const std::string &origin, PatchGeometry *g)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)disc.dm.get());
  const size_t   R    = g->regions.names.size();
  PetscInt       cStart, cEnd;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  DM  cdm;
  Vec coords;
  PetscCall(DMGetCoordinateDM(disc.dm, &cdm));
  PetscCall(DMGetCoordinatesLocal(disc.dm, &coords));
  // fn(r, x) for every carrier cell of a region r, x its tetrahedron's vertices
  auto forEachCell = [&](const std::function<void(int, const PetscReal (*)[3])> &fn) -> PetscErrorCode {
    PetscFunctionBeginUser;
    for (PetscInt c = cStart; c < cEnd; ++c) {
      const PetscInt k = disc.stiffnessCarrier[c - cStart];
      if (k < 0) continue;
      const int r = g->Region(&disc.stiffnessPoints[3 * k]);
      if (r < 0) continue;
      PetscScalar *X = NULL;
      PetscInt     n;
      PetscReal    x[4][3];
      PetscCall(DMPlexVecGetClosure(cdm, NULL, coords, c, &n, &X));
      PetscCheck(n == 12, PETSC_COMM_SELF, PETSC_ERR_PLIB, "a tetrahedron with %d coordinates", (int)n); // (non-tetrahedra refused above)
      for (int v = 0; v < 4; ++v)
        for (int i = 0; i < 3; ++i) x[v][i] = PetscRealPart(X[3 * v + i]);
      PetscCall(DMPlexVecRestoreClosure(cdm, NULL, coords, c, &n, &X));
      fn(r, x);
    }
    PetscFunctionReturn(0);
  };
  // 1. the cell count, volume V, ∫x and ∫x xᵀ of each region's carrier cells: the moments of the
  // meshed wall itself, exact on its tetrahedra, ∫ x xᵀ = V/20 (Σ_a x_a x_aᵀ + (Σ_a x_a)(Σ_a x_a)ᵀ),
  // so a mesh with the tube's symmetry has its axis to round-off (the cells' centroids alone
  // lean with the split of the prisms: 2e-3 on the extruded tube)
  std::vector<PetscReal> m(11 * R, 0.0), gm(11 * R);
  PetscCall(forEachCell([&](int r, const PetscReal(*x)[3]) {
    PetscReal sum[3] = {0, 0, 0}, e[3][3];
    for (int v = 0; v < 4; ++v)
      for (int i = 0; i < 3; ++i) sum[i] += x[v][i];
    for (int v = 1; v < 4; ++v)
      for (int i = 0; i < 3; ++i) e[v - 1][i] = x[v][i] - x[0][i];
    const PetscReal V = PetscAbsReal(e[0][0] * (e[1][1] * e[2][2] - e[1][2] * e[2][1]) - e[0][1] * (e[1][0] * e[2][2] - e[1][2] * e[2][0]) + e[0][2] * (e[1][0] * e[2][1] - e[1][1] * e[2][0])) / 6;
    PetscReal *q = &m[11 * r];
    q[0] += 1, q[1] += V;
    for (int i = 0; i < 3; ++i) q[2 + i] += V * sum[i] / 4;
    for (int i = 0, l = 5; i < 3; ++i)
      for (int j = i; j < 3; ++j, ++l) {
        PetscReal xx = sum[i] * sum[j];
        for (int v = 0; v < 4; ++v) xx += x[v][i] * x[v][j];
        q[l] += V / 20 * xx;
      }
  }));
  PetscCall(MPIU_Allreduce(m.data(), gm.data(), (PetscMPIInt)m.size(), MPIU_REAL, MPIU_SUM, comm));
  // the origin group's centroid (area-weighted face centroids)
  LabelRef  lab;
  PetscReal o[4] = {0, 0, 0, 0}, go[4];
  PetscCall(GetRequiredLabel(disc.dm, origin, "-stiffness_patches_origin (where each region's s starts)", &lab));
  PetscCall(ForEachLabelFace(disc.dm, lab, [&](PetscInt f) -> PetscErrorCode {
    PetscReal area, cen[3] = {0, 0, 0};
    PetscFunctionBeginUser;
    PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, f, &area, cen, NULL));
    o[0] += area;
    for (int i = 0; i < 3; ++i) o[1 + i] += area * cen[i];
    PetscFunctionReturn(0);
  }));
  PetscCall(MPIU_Allreduce(o, go, 4, MPIU_REAL, MPIU_SUM, comm));
  PetscCheck(go[0] > 0, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_origin '%s' has no faces", origin.c_str());
  g->frames.assign(R, PatchFrame());
  for (size_t r = 0; r < R; ++r) {
    const PetscReal *q = &gm[11 * r];
    PetscCheck(q[0] >= 3 && q[1] > 0, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_regions: region %s holds %d wall cells (at least 3 give it an axis)", g->regions.names[r].c_str(), (int)q[0]);
    PatchFrame &F = g->frames[r];
    PetscReal   C[3][3];
    for (int i = 0; i < 3; ++i) F.c[i] = q[2 + i] / q[1];
    for (int i = 0, n = 5; i < 3; ++i)
      for (int j = i; j < 3; ++j, ++n) C[i][j] = C[j][i] = q[n] / q[1] - F.c[i] * F.c[j];
    // eigen-decomposition of the 3×3 covariance by cyclic Jacobi rotations (converges to round-off)
    PetscReal V[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (int sweep = 0; sweep < 50; ++sweep) {
      const PetscReal off = C[0][1] * C[0][1] + C[0][2] * C[0][2] + C[1][2] * C[1][2];
      if (off <= 1e-30 * (C[0][0] * C[0][0] + C[1][1] * C[1][1] + C[2][2] * C[2][2])) break;
      for (int p = 0; p < 2; ++p)
        for (int qq = p + 1; qq < 3; ++qq) {
          if (C[p][qq] == 0) continue;
          const PetscReal th = 0.5 * (C[qq][qq] - C[p][p]) / C[p][qq];
          const PetscReal t  = (th >= 0 ? 1 : -1) / (PetscAbsReal(th) + std::sqrt(th * th + 1));
          const PetscReal cs = 1 / std::sqrt(t * t + 1), sn = t * cs;
          for (int k = 0; k < 3; ++k) { // C ← Jᵀ C J, V ← V J
            const PetscReal a = C[k][p], b = C[k][qq];
            C[k][p] = cs * a - sn * b, C[k][qq] = sn * a + cs * b;
          }
          for (int k = 0; k < 3; ++k) {
            const PetscReal a = C[p][k], b = C[qq][k];
            C[p][k] = cs * a - sn * b, C[qq][k] = sn * a + cs * b;
          }
          for (int k = 0; k < 3; ++k) {
            const PetscReal a = V[k][p], b = V[k][qq];
            V[k][p] = cs * a - sn * b, V[k][qq] = sn * a + cs * b;
          }
        }
    }
    int top = 0, second = -1;
    for (int i = 1; i < 3; ++i)
      if (C[i][i] > C[top][top]) top = i;
    for (int i = 0; i < 3; ++i)
      if (i != top && (second < 0 || C[i][i] > C[second][second])) second = i;
    // a region about as wide as it is long has no axis to lay bins along (a tube of length L and
    // radius R: variances L²/12 along, R²/2 across; the ratio 1.5 is L ≈ 3 R)
    PetscCheck(C[top][top] > 1.5 * C[second][second], comm, PETSC_ERR_USER_INPUT,
               "-stiffness_patches_regions: region %s is not elongated (its wall's variance along its principal axis %.3g against %.3g across): merge it with a neighbour or leave it out", g->regions.names[r].c_str(), (double)C[top][top], (double)C[second][second]);
    for (int i = 0; i < 3; ++i) F.a[i] = V[i][top];
    // the sectors' reference: the mesh axis after a's largest component, made normal to a
    int big = 0;
    for (int i = 1; i < 3; ++i)
      if (PetscAbsReal(F.a[i]) > PetscAbsReal(F.a[big])) big = i;
    PetscReal e[3] = {0, 0, 0}, ea;
    e[(big + 1) % 3] = 1;
    ea = e[0] * F.a[0] + e[1] * F.a[1] + e[2] * F.a[2];
    PetscReal un = 0;
    for (int i = 0; i < 3; ++i) F.u[i] = e[i] - ea * F.a[i], un += F.u[i] * F.u[i];
    for (int i = 0; i < 3; ++i) F.u[i] /= std::sqrt(un);
  }
  // 2. each region's extent along its axis over its carriers' vertices
  std::vector<PetscReal> lo(R, PETSC_MAX_REAL), hi(R, PETSC_MIN_REAL), glo(R), ghi(R);
  PetscCall(forEachCell([&](int r, const PetscReal(*x)[3]) {
    for (int v = 0; v < 4; ++v) {
      const PetscReal s = PatchGeometry::Dot(x[v], g->frames[r].a, g->frames[r].c);
      lo[r] = std::min(lo[r], s), hi[r] = std::max(hi[r], s);
    }
  }));
  PetscCall(MPIU_Allreduce(lo.data(), glo.data(), (PetscMPIInt)R, MPIU_REAL, MPIU_MIN, comm));
  PetscCall(MPIU_Allreduce(hi.data(), ghi.data(), (PetscMPIInt)R, MPIU_REAL, MPIU_MAX, comm));
  for (size_t r = 0; r < R; ++r) {
    PatchFrame     &F = g->frames[r];
    const PetscReal oc[3] = {go[1] / go[0], go[2] / go[0], go[3] / go[0]}, so = PatchGeometry::Dot(oc, F.a, F.c);
    F.s0 = glo[r], F.s1 = ghi[r];
    if (PetscAbsReal(so - F.s1) < PetscAbsReal(so - F.s0)) { // the far end is nearer the origin: turn a round
      for (int i = 0; i < 3; ++i) F.a[i] = -F.a[i];
      F.s0 = -ghi[r], F.s1 = -glo[r];
    }
    F.SetV();
  }
  PetscFunctionReturn(0);
}

PetscErrorCode ReadPatchGeometry(const Discretization &disc, PatchGeometry *g)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)disc.dm.get());
  char      regions[1024] = "", origin[256] = "inlet";
  PetscBool axisSet = PETSC_FALSE;
  PetscFunctionBeginUser;
  g->dim = disc.dim, g->S = disc.axisymmetric ? 1 : disc.dim == 2 ? 2 : 4; // axisymmetric: a patch is a ring
  PetscOptionsBegin(comm, "", "Stiffness patches (effect stiffness_patches)", "ifsi");
  PetscCall(PetscOptionsInt("-stiffness_patches_bins", "axial bins of the wall (per region with -stiffness_patches_regions)", "", g->K, &g->K, NULL));
  PetscCall(PetscOptionsInt("-stiffness_patches_axis", "the vessel axis", "", g->axis, &g->axis, &axisSet));
  PetscCall(PetscOptionsInt("-stiffness_patches_sides", "sides of the wall (2D: 1 or 2, top/bottom; 3D: angular sectors; axisymmetric: 1)", "", g->S, &g->S, NULL));
  PetscCall(PetscOptionsString("-stiffness_patches_regions", "3D: patches along each named region's own axis, the regions -E_region_<name> (first match wins)", "", regions, regions, sizeof(regions), NULL));
  PetscCall(PetscOptionsString("-stiffness_patches_origin", "the group each region's coordinate s starts nearest (-stiffness_patches_regions)", "", origin, origin, sizeof(origin), NULL));
  PetscOptionsEnd();
  PetscCheck(g->K >= 1 && g->K <= 64, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_bins must be in 1..64 (got %d)", (int)g->K);
  PetscCheck(g->axis >= 0 && g->axis < disc.dim, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_axis %d is not an axis of this %dD mesh", (int)g->axis, (int)disc.dim);
  PetscCheck(g->S >= 1 && g->S <= (disc.dim == 2 ? 2 : 16), comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_sides must be in 1..%d (got %d)", disc.dim == 2 ? 2 : 16, (int)g->S);
  PetscCall(DMGetBoundingBox(disc.dm, g->lo, g->hi));
  const std::vector<std::string> names = SplitList(regions);
  if (names.empty()) PetscFunctionReturn(0);
  PetscCheck(disc.dim == 3, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_regions lays patches along 3D branches; this mesh is %dD (use -stiffness_patches_axis)", (int)disc.dim);
  PetscCheck(!axisSet, comm, PETSC_ERR_USER_INPUT, "-stiffness_patches_regions gives each region its own axis: leave -stiffness_patches_axis out");
  PetscCall(ReadWallRegions(comm, names, "-stiffness_patches_regions", &g->regions));
  PetscCall(CheckRegionCarriers(disc, *g));
  // each region's frame: -stiffness_patches_frame_<name> c,a,u,s0,s1 (11 numbers) if given, else
  // computed and then set there, so that every later model of this run (diagnose's refined-mesh
  // and Δt/2 defect models, the error bars' refits) lays its patches on the same frames: computed
  // again on a refined mesh, whose region membership follows its own cells' centroids, c and a
  // would move a little, and u could turn by 90° where a's two largest components nearly tie
  std::vector<char> pinned(names.size(), 0);
  g->frames.assign(names.size(), PatchFrame());
  for (size_t r = 0; r < names.size(); ++r) {
    PetscReal       v[11];
    PetscInt        nv  = 11;
    PetscBool       set = PETSC_FALSE;
    const std::string opt = "-stiffness_patches_frame_" + names[r];
    PetscCall(PetscOptionsGetRealArray(NULL, NULL, opt.c_str(), v, &nv, &set));
    if (!set) continue;
    PetscCheck(nv == 11, comm, PETSC_ERR_USER_INPUT, "%s needs 11 numbers: the centre c, the axis a, the sectors' reference u (3 each), the extent s0, s1 along a (got %d)", opt.c_str(), (int)nv);
    PatchFrame &F = g->frames[r];
    PetscReal   an = 0, un = 0, au = 0;
    for (int i = 0; i < 3; ++i) F.c[i] = v[i], F.a[i] = v[3 + i], F.u[i] = v[6 + i], an += v[3 + i] * v[3 + i], un += v[6 + i] * v[6 + i], au += v[3 + i] * v[6 + i];
    F.s0 = v[9], F.s1 = v[10];
    PetscCheck(PetscAbsReal(an - 1) < 1e-8 && PetscAbsReal(un - 1) < 1e-8 && PetscAbsReal(au) < 1e-8 && F.s1 > F.s0, comm, PETSC_ERR_USER_INPUT, "%s: a and u must be orthonormal and s0 < s1", opt.c_str());
    F.SetV();
    pinned[r] = 1;
  }
  if (std::find(pinned.begin(), pinned.end(), 0) != pinned.end()) {
    const std::vector<PatchFrame> given = g->frames;
    PetscCall(RegionFrames(disc, origin, g));
    for (size_t r = 0; r < names.size(); ++r) {
      if (pinned[r]) {
        g->frames[r] = given[r];
        continue;
      }
      const PatchFrame &F = g->frames[r];
      char              text[512];
      std::snprintf(text, sizeof(text), "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", F.c[0], F.c[1], F.c[2], F.a[0], F.a[1], F.a[2], F.u[0], F.u[1], F.u[2], F.s0, F.s1);
      const std::string opt = "-stiffness_patches_frame_" + names[r];
      PetscReal         v[11];
      PetscInt          nv = 11;
      PetscCall(PetscOptionsSetValue(NULL, opt.c_str(), text));
      PetscCall(PetscOptionsGetRealArray(NULL, NULL, opt.c_str(), v, &nv, NULL)); // (read: an option set here is not an unused one)
    }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode StiffnessPatchesPieces(Discretization &disc, Effect *e)
{
  MPI_Comm      comm = PetscObjectComm((PetscObject)disc.dm.get());
  PatchGeometry g;
  PetscFunctionBeginUser;
  PetscCall(ReadPatchGeometry(disc, &g));
  PatchLayout &lay = e->patches;
  lay              = PatchLayout();
  lay.axis         = (int)g.axis;
  const bool byRegion = g.byRegion();
  const int  R        = byRegion ? (int)g.regions.names.size() : 1;
  for (int r = 0; r < R; ++r) {
    const std::string pre = byRegion ? g.regions.names[r] + (g.S > 1 ? "_" : "") : "";
    lay.groups.push_back(byRegion ? g.regions.names[r] : "");
    lay.coord.push_back(byRegion ? "s_" + g.regions.names[r] : std::string(1, "xyz"[g.axis]));
    if (byRegion) {
      const PatchFrame &F = g.frames[r];
      lay.origin.push_back({F.c[0] + F.s0 * F.a[0], F.c[1] + F.s0 * F.a[1], F.c[2] + F.s0 * F.a[2]});
      lay.direction.push_back({F.a[0], F.a[1], F.a[2]});
      PetscCall(PetscPrintf(comm, "ifsi: stiffness patches along region %s: from (%.6g, %.6g, %.6g) along (%.6f, %.6f, %.6f), length %.6g, %d bins x %d sectors\n", g.regions.names[r].c_str(), lay.origin.back()[0], lay.origin.back()[1], lay.origin.back()[2],
                            F.a[0], F.a[1], F.a[2], (double)(F.s1 - F.s0), (int)g.K, (int)g.S));
    }
    for (PetscInt s = 0; s < g.S; ++s) {
      lay.sides.push_back(g.S == 1 ? (byRegion ? g.regions.names[r] : "wall") : pre + (g.dim == 2 ? (s ? "bottom" : "top") : "sector" + std::to_string(s + 1)));
      lay.group.push_back(r);
    }
  }
  for (int r = 0; r < R; ++r) {
    const PetscReal start = byRegion ? 0.0 : g.lo[g.axis], w = (byRegion ? g.frames[r].s1 - g.frames[r].s0 : g.hi[g.axis] - g.lo[g.axis]) / g.K;
    for (PetscInt s = 0; s < g.S; ++s)
      for (PetscInt b = 0; b < g.K; ++b) {
        const int side = r * (int)g.S + (int)s;
        e->pieces.push_back(StiffnessPiece([g, r, s, b](Discretization &d) {
          return SetStiffnessMap(d, [g, r, s, b](PetscInt, const PetscReal *x) { return g.Region(x) == r && g.Side(r, x) == s && g.Bin(r, x) == b ? 1.0 : 0.0; });
        }));
        e->names.push_back(PatchLayout::Name("dE_patch", lay.sides[side], start + b * w, start + (b + 1) * w));
        lay.side.push_back(side), lay.bin.push_back((int)b), lay.x0.push_back(start + b * w), lay.x1.push_back(start + (b + 1) * w);
      }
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

// a region's all-sides lane: "<region> all sides"
static bool RegionAllSides(const std::string &lane, std::string *region)
{
  const std::string tail = std::string(" ") + PatchLayout::allSides;
  if (lane.size() <= tail.size() || lane.compare(lane.size() - tail.size(), tail.size(), tail) != 0) return false;
  *region = lane.substr(0, lane.size() - tail.size());
  return true;
}

std::string PatchLayout::Where(const std::string &lane)
{
  std::string region;
  if (lane == allSides) return "all sides of the wall";
  if (RegionAllSides(lane, &region)) return "all sides of the " + region + " wall";
  return lane == "wall" ? "the wall" : "the " + lane + " wall";
}

std::string PatchLayout::Name(const std::string &prefix, const std::string &lane, double x0, double x1)
{
  char        name[256];
  std::string region;
  const std::string l = lane == allSides ? "all" : RegionAllSides(lane, &region) ? region + "_all" : lane;
  std::snprintf(name, sizeof(name), "%s_%s[%.4g,%.4g]", prefix.c_str(), l.c_str(), x0, x1);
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
