#include "ifsi/discretization.hpp"

#include "ifsi/gather.hpp"
#include "ifsi/kernels/fsi.hpp"
#include "ifsi/surface_curvature.hpp"

#include <petscsf.h>
#include <algorithm>
#include <cmath>
#include <array>
#include <map>
#include <set>
#include <tuple>
#include <vector>

namespace ifsi {

namespace {

PetscErrorCode ZeroValue(PetscInt dim, PetscReal time, const PetscReal x[], PetscInt Nc, PetscScalar *u, void *ctx)
{
  for (PetscInt c = 0; c < Nc; ++c) u[c] = 0.0;
  return 0;
}

PetscErrorCode CreateFE(DM dm, PetscInt Nc, PetscInt degree, PetscInt qorder, const char *name, PetscFE *fe)
{
  PetscInt       dim;
  DMPolytopeType ct;
  PetscInt       cStart;
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(dm, &dim));
  PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, NULL));
  PetscCall(DMPlexGetCellType(dm, cStart, &ct));
  PetscCheck(ct == DM_POLYTOPE_TRIANGLE || ct == DM_POLYTOPE_TETRAHEDRON || ct == DM_POLYTOPE_UNKNOWN, PetscObjectComm((PetscObject)dm), PETSC_ERR_SUP, "only simplex meshes are supported");
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, dim, Nc, PETSC_TRUE, degree, qorder, fe));
  PetscCall(PetscObjectSetName((PetscObject)*fe, name));
  PetscFunctionReturn(0);
}

// The cell quadrature of every field (volume terms, both assembly paths; face integrals keep the
// FE's face rule): PETSc's fully symmetric rule (Witherden–Vincent triangles, Jaśkowiec–Sukumar
// tetrahedra) of degree 2p + d(p − 1), the degree of the ALE mass form J ρ w·v (J = det(I + ∇d) has
// degree d(p − 1)): 6 in 2D (12 points), 7 in 3D (31 points). PETSc's Lagrange default for this
// order (-quadrature_degree -1) is the Stroud conical rule with 2p + 1 points per direction (25 on a
// triangle, 125 on a tetrahedron); on the shipped pipe and tube the two give the same wall motion
// to 3e-11 and 2e-13 (docs/theory.md §3, "Cell quadrature").
PetscErrorCode SetCellQuadrature(MPI_Comm comm, PetscInt dim, PetscInt p, PetscFE fe)
{
  PetscInt        k = 2 * p + dim * (p - 1);
  PetscBool       set;
  PetscQuadrature q;
  PetscFunctionBeginUser;
  PetscOptionsBegin(comm, NULL, "Cell quadrature", "ifsi");
  PetscCall(PetscOptionsInt("-quadrature_degree", "degree of the symmetric cell quadrature (-1: PETSc's Lagrange default, the Stroud conical rule)", "", k, &k, &set));
  PetscOptionsEnd();
  if (k < 0) PetscFunctionReturn(0);
  PetscCheck(k >= 1, comm, PETSC_ERR_USER_INPUT, "-quadrature_degree %d: must be >= 1 (or -1 for PETSc's default)", (int)k);
  PetscCall(PetscDTSimplexQuadrature(dim, k, PETSCDTSIMPLEXQUAD_MINSYM, &q));
  PetscCall(PetscFESetQuadrature(fe, q));
  PetscCall(PetscQuadratureDestroy(&q));
  PetscFunctionReturn(0);
}

// Discontinuous P1 Lagrange with Nc components on simplices, quadrature of `like`
PetscErrorCode CreateDiscontinuousP1(DM dm, PetscInt Nc, PetscFE like, PetscFE *fe)
{
  PetscSpace      sp;
  PetscDualSpace  dsp;
  DM              K;
  PetscInt        dim;
  PetscQuadrature q, fq;
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(dm, &dim));
  PetscCall(PetscSpaceCreate(PETSC_COMM_SELF, &sp));
  PetscCall(PetscSpaceSetType(sp, PETSCSPACEPOLYNOMIAL));
  PetscCall(PetscSpaceSetNumComponents(sp, Nc));
  PetscCall(PetscSpaceSetNumVariables(sp, dim));
  PetscCall(PetscSpaceSetDegree(sp, 1, PETSC_DETERMINE));
  PetscCall(PetscSpaceSetUp(sp));
  PetscCall(PetscDualSpaceCreate(PETSC_COMM_SELF, &dsp));
  PetscCall(PetscDualSpaceSetType(dsp, PETSCDUALSPACELAGRANGE));
  PetscCall(DMPlexCreateReferenceCell(PETSC_COMM_SELF, dim == 2 ? DM_POLYTOPE_TRIANGLE : DM_POLYTOPE_TETRAHEDRON, &K));
  PetscCall(PetscDualSpaceSetDM(dsp, K));
  PetscCall(DMDestroy(&K));
  PetscCall(PetscDualSpaceSetNumComponents(dsp, Nc));
  PetscCall(PetscDualSpaceSetOrder(dsp, 1));
  PetscCall(PetscDualSpaceLagrangeSetContinuity(dsp, PETSC_FALSE));
  PetscCall(PetscDualSpaceSetUp(dsp));
  PetscCall(PetscFEGetQuadrature(like, &q));
  PetscCall(PetscFEGetFaceQuadrature(like, &fq));
  // PetscFECreateFromSpaces consumes one reference of each argument
  PetscCall(PetscObjectReference((PetscObject)q));
  PetscCall(PetscObjectReference((PetscObject)fq));
  PetscCall(PetscFECreateFromSpaces(sp, dsp, q, fq, fe));
  PetscCall(PetscObjectSetName((PetscObject)*fe, "displacement_gradient"));
  PetscFunctionReturn(0);
}

// Mark points in the closure of the cells of `lab` (faces: of its faces); synchronised over the
// point SF (a point is marked on every rank that holds a copy if any rank marks it).
PetscErrorCode MarkClosure(DM dm, const LabelRef &lab, std::vector<PetscInt> &mark, bool faces = false)
{
  PetscInt pStart, pEnd, cStart, cEnd;
  PetscSF  sf;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetChart(dm, &pStart, &pEnd));
  PetscCall(DMPlexGetHeightStratum(dm, faces ? 1 : 0, &cStart, &cEnd));
  mark.assign(pEnd - pStart, 0);
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscInt v = -1;
    if (lab.label) PetscCall(DMLabelGetValue(lab.label, c, &v));
    if (v != lab.value) continue;
    PetscInt *cl = NULL, ncl;
    PetscCall(DMPlexGetTransitiveClosure(dm, c, PETSC_TRUE, &ncl, &cl));
    for (PetscInt i = 0; i < ncl; ++i) mark[cl[2 * i] - pStart] = 1;
    PetscCall(DMPlexRestoreTransitiveClosure(dm, c, PETSC_TRUE, &ncl, &cl));
  }
  PetscCall(DMGetPointSF(dm, &sf));
  std::vector<PetscInt> root(mark);
  PetscCall(PetscSFReduceBegin(sf, MPIU_INT, mark.data(), root.data(), MPI_MAX));
  PetscCall(PetscSFReduceEnd(sf, MPIU_INT, mark.data(), root.data(), MPI_MAX));
  PetscCall(PetscSFBcastBegin(sf, MPIU_INT, root.data(), mark.data(), MPI_REPLACE));
  PetscCall(PetscSFBcastEnd(sf, MPIU_INT, root.data(), mark.data(), MPI_REPLACE));
  for (size_t i = 0; i < mark.size(); ++i) mark[i] = std::max(mark[i], root[i]);
  PetscFunctionReturn(0);
}

// dmVec-local mask: 1 on every dof of the marked points
PetscErrorCode MaskFromMarks(DM dmVec, const std::vector<PetscInt> &mark, Vec *mask)
{
  PetscSection s;
  PetscScalar *a;
  PetscInt     pStart, pEnd;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLocalVector(dmVec, mask));
  PetscCall(DMGetLocalSection(dmVec, &s));
  PetscCall(PetscSectionGetChart(s, &pStart, &pEnd));
  PetscCall(VecGetArray(*mask, &a));
  for (PetscInt p = pStart; p < pEnd; ++p) {
    PetscInt dof, off;
    PetscCall(PetscSectionGetDof(s, p, &dof));
    PetscCall(PetscSectionGetOffset(s, p, &off));
    for (PetscInt d = 0; d < dof; ++d) a[off + d] = mark[p - pStart] ? 1.0 : 0.0;
  }
  PetscCall(VecRestoreArray(*mask, &a));
  PetscFunctionReturn(0);
}

// fn(face) for every local face of the interface group
static PetscErrorCode ForEachInterfaceFace(const Discretization &disc, const std::function<PetscErrorCode(PetscInt)> &fn) { return ForEachLabelFace(disc.dm, disc.interface, fn); }

// The points whose velocity dofs are the wall's (η is updated there, the ALE extension takes d = η
// there): the closure of the wall cells, or of the interface faces for the membrane
PetscErrorCode MarkWall(const Discretization &disc, std::vector<PetscInt> &mark)
{
  PetscFunctionBeginUser;
  if (disc.membrane) PetscCall(MarkClosure(disc.dm, disc.interface, mark, true));
  else PetscCall(MarkClosure(disc.dm, disc.wall, mark));
  PetscFunctionReturn(0);
}

// The cells that carry the stiffness map e(x) and the points where it is evaluated: the wall
// cells at their centroids, or (membrane) the fluid cells with a face on Σ at that face's centroid
PetscErrorCode FindStiffnessCarriers(Discretization &disc)
{
  PetscInt cStart, cEnd;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  disc.stiffnessCarrier.assign(cEnd - cStart, -1);
  disc.stiffnessPoints.clear();
  auto add = [&](PetscInt c, const PetscReal *x) {
    disc.stiffnessCarrier[c - cStart] = (PetscInt)(disc.stiffnessPoints.size() / 3);
    for (PetscInt d = 0; d < 3; ++d) disc.stiffnessPoints.push_back(d < disc.dim ? x[d] : 0.0);
  };
  if (!disc.membrane) {
    for (PetscInt c = cStart; c < cEnd; ++c) {
      PetscInt  v;
      PetscReal vol, cen[3] = {0, 0, 0};
      PetscCall(DMLabelGetValue(disc.wall.label, c, &v));
      if (v != disc.wall.value) continue;
      PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, c, &vol, cen, NULL));
      add(c, cen);
    }
    PetscFunctionReturn(0);
  }
  PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
    const PetscInt *supp;
    PetscInt        ns;
    PetscReal       area, fc[3] = {0, 0, 0};
    PetscCall(DMPlexGetSupportSize(disc.dm, f, &ns));
    PetscCall(DMPlexGetSupport(disc.dm, f, &supp));
    PetscCheck(ns == 1, PETSC_COMM_SELF, PETSC_ERR_USER_INPUT, "-wall_model membrane: interface face %d is not on the boundary of the fluid-only mesh (%d cells beside it: remove the wall cells)", (int)f, (int)ns);
    if (supp[0] < cStart || supp[0] >= cEnd || disc.stiffnessCarrier[supp[0] - cStart] >= 0) return PetscErrorCode(0); // a cell with two faces on Σ: its first
    PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, f, &area, fc, NULL));
    add(supp[0], fc);
    return PetscErrorCode(0);
  }));
  PetscFunctionReturn(0);
}

// Pressure exists on fluid vertices only: constrain it to 0 on wall vertices off the interface.
PetscErrorCode AddWallPressureConstraint(DM dm, const std::vector<PetscInt> &fluidMark, const std::vector<PetscInt> &wallMark)
{
  DMLabel  lab;
  PetscInt pStart, vStart, vEnd, one = 1;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLabel(dm, "ifsi_pressure_off"));
  PetscCall(DMGetLabel(dm, "ifsi_pressure_off", &lab));
  PetscCall(DMPlexGetChart(dm, &pStart, NULL));
  // vertices only: PETSc completes BC labels with the closure, so a labelled wall cell would
  // also constrain the interface vertices
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  for (PetscInt p = vStart; p < vEnd; ++p)
    if (wallMark[p - pStart] && !fluidMark[p - pStart]) PetscCall(DMLabelSetValue(lab, p, 1));
  PetscCall(DMAddBoundary(dm, DM_BC_ESSENTIAL, "pressure_off_wall", lab, 1, &one, 1, 0, NULL, (void (*)(void))ZeroValue, NULL, NULL, NULL));
  PetscFunctionReturn(0);
}

// PETSc makes a DM's coordinate field lazily and collectively, at its first face integral or label
// projection; those run on the ranks that have points of the boundary only (a boundary may lie on
// one rank): made here on every rank, or the ranks' collectives cross (MPI_ERR_TRUNCATE in
// DMFieldCreateDSWithDG, or a hang)
static PetscErrorCode MakeCoordinateField(DM dm)
{
  DMField field;
  PetscFunctionBeginUser;
  PetscCall(DMGetCoordinateField(dm, &field));
  PetscFunctionReturn(0);
}

// Label "ifsi_face_cells" (value 1) on dmGrad: the cells with a face on a natural boundary of the
// step problem (open boundaries, effect boundaries). Only the face kernels read ∇d (AUX_GRADD),
// so LoadDisplacementGradient projects it on these cells only (elsewhere it stays 0, unread).
PetscErrorCode MarkNaturalBoundaryCells(Discretization &disc)
{
  DMLabel  cells;
  PetscDS  ds;
  PetscInt nb;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLabel(disc.dmGrad, "ifsi_face_cells"));
  PetscCall(DMGetLabel(disc.dmGrad, "ifsi_face_cells", &cells));
  PetscCall(DMGetDS(disc.dm, &ds));
  PetscCall(PetscDSGetNumBoundary(ds, &nb));
  for (PetscInt b = 0; b < nb; ++b) {
    DMBoundaryConditionType type;
    DMLabel                 label;
    const PetscInt         *values;
    PetscInt                nv;
    PetscCall(PetscDSGetBoundary(ds, b, NULL, &type, NULL, &label, &nv, &values, NULL, NULL, NULL, NULL, NULL, NULL));
    if (type & DM_BC_ESSENTIAL) continue;
    for (PetscInt v = 0; v < nv; ++v)
      PetscCall(ForEachLabelFace(disc.dm, LabelRef{label, values[v]}, [&](PetscInt f) -> PetscErrorCode {
        PetscInt        ns;
        const PetscInt *supp;
        PetscCall(DMPlexGetSupportSize(disc.dm, f, &ns));
        PetscCall(DMPlexGetSupport(disc.dm, f, &supp));
        for (PetscInt k = 0; k < ns; ++k) PetscCall(DMLabelSetValue(cells, supp[k], 1));
        return 0;
      }));
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode CopyFieldLocal(DM dmFrom, Vec from, PetscInt fFrom, DM dmTo, Vec to, PetscInt fTo)
{
  // the offset pairs of a (section, field) → (section, field) copy, built once: the copies of
  // every step's aux loading are then a gather (sections never change; PetscObject ids are never
  // reused, so a key cannot meet another section at the same address)
  using Key = std::tuple<PetscObjectId, PetscInt, PetscObjectId, PetscInt>;
  static std::map<Key, std::pair<std::vector<PetscInt>, std::vector<PetscInt>>> cache;
  PetscSection       sf, st;
  PetscObjectId      idf, idt;
  const PetscScalar *a;
  PetscScalar       *b;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(dmFrom, &sf));
  PetscCall(DMGetLocalSection(dmTo, &st));
  PetscCall(PetscObjectGetId((PetscObject)sf, &idf));
  PetscCall(PetscObjectGetId((PetscObject)st, &idt));
  const Key key{idf, fFrom, idt, fTo};
  auto      it = cache.find(key);
  if (it == cache.end()) {
    std::vector<PetscInt> src, dst;
    PetscInt              pStart, pEnd;
    PetscCall(PetscSectionGetChart(st, &pStart, &pEnd));
    for (PetscInt p = pStart; p < pEnd; ++p) {
      PetscInt dt, df, ot, of;
      PetscCall(PetscSectionGetFieldDof(st, p, fTo, &dt));
      if (!dt) continue;
      PetscCall(PetscSectionGetFieldDof(sf, p, fFrom, &df));
      PetscCheck(df >= dt, PETSC_COMM_SELF, PETSC_ERR_ARG_INCOMP, "field copy: point %d has %d < %d dofs", (int)p, (int)df, (int)dt);
      PetscCall(PetscSectionGetFieldOffset(st, p, fTo, &ot));
      PetscCall(PetscSectionGetFieldOffset(sf, p, fFrom, &of));
      for (PetscInt d = 0; d < dt; ++d) src.push_back(of + d), dst.push_back(ot + d);
    }
    it = cache.emplace(key, std::make_pair(std::move(src), std::move(dst))).first;
  }
  const std::vector<PetscInt> &src = it->second.first, &dst = it->second.second;
  PetscCall(VecGetArrayRead(from, &a));
  PetscCall(VecGetArray(to, &b));
  for (size_t i = 0; i < src.size(); ++i) b[dst[i]] = a[src[i]];
  PetscCall(VecRestoreArray(to, &b));
  PetscCall(VecRestoreArrayRead(from, &a));
  PetscFunctionReturn(0);
}

PetscErrorCode SetStiffnessMap(Discretization &disc, const std::function<PetscReal(PetscInt, const PetscReal *)> &f)
{
  PetscSection s;
  PetscScalar *a;
  PetscInt     cStart, cEnd;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(disc.dmAux, &s));
  PetscCall(DMPlexGetHeightStratum(disc.dmAux, 0, &cStart, &cEnd));
  PetscCall(VecGetArray(disc.auxLoc, &a));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscInt off;
    PetscCall(PetscSectionGetFieldOffset(s, c, kernels::AUX_E, &off));
    const PetscInt k = disc.stiffnessCarrier[c - cStart];
    a[off]           = k < 0 ? 0.0 : f(c, &disc.stiffnessPoints[3 * k]);
  }
  PetscCall(VecRestoreArray(disc.auxLoc, &a));
  PetscFunctionReturn(0);
}

// The membrane's Robin condition on the interface faces (kernels::f0_membrane_bd)
static PetscErrorCode SetupMembraneBoundary(Discretization &disc)
{
  PetscInt      bd;
  PetscWeakForm wf;
  PetscDS       ds;
  PetscFunctionBeginUser;
  PetscCall(DMAddBoundary(disc.dm, DM_BC_NATURAL, kMembraneBoundary, disc.interface.label, 1, &disc.interface.value, 0, 0, NULL, NULL, NULL, NULL, &bd));
  PetscCall(DMGetDS(disc.dm, &ds));
  PetscCall(PetscDSGetBoundary(ds, bd, &wf, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL));
  PetscCall(PetscWeakFormSetIndexBdResidual(wf, disc.interface.label, disc.interface.value, 0, 0, 0, kernels::f0_membrane_bd, 0, NULL));
  PetscCall(PetscWeakFormSetIndexBdJacobian(wf, disc.interface.label, disc.interface.value, 0, 0, 0, 0, kernels::g0_membrane_bd, 0, NULL, 0, NULL, 0, NULL));
  PetscFunctionReturn(0);
}

// AUX_NRM: the unit normal of Σ (out of the fluid) at its nodes, the face normals summed over the
// faces of each closure point (all ranks) and normalised
static PetscErrorCode SetMembraneNormals(Discretization &disc)
{
  const PetscInt dim = disc.dim;
  PetscSection   s;
  VecHandle      loc, glob;
  PetscScalar   *v;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLocalVector(disc.dmVec, loc.out()));
  PetscCall(DMCreateGlobalVector(disc.dmVec, glob.out()));
  PetscCall(VecZeroEntries(loc));
  PetscCall(DMGetLocalSection(disc.dmVec, &s));
  PetscCall(VecGetArray(loc, &v));
  PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
    const PetscInt *supp;
    PetscReal       area, fc[3] = {0, 0, 0}, nrm[3] = {0, 0, 0}, cc[3] = {0, 0, 0}, vol, dot = 0, nn = 0;
    PetscCall(DMPlexGetSupport(disc.dm, f, &supp));
    PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, f, &area, fc, nrm));
    PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, supp[0], &vol, cc, NULL));
    for (PetscInt d = 0; d < dim; ++d) dot += nrm[d] * (fc[d] - cc[d]), nn += nrm[d] * nrm[d];
    const PetscReal sgn = (dot >= 0 ? 1.0 : -1.0) / PetscSqrtReal(nn);
    PetscInt *cl = NULL, ncl;
    PetscCall(DMPlexGetTransitiveClosure(disc.dm, f, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl; ++j) {
      PetscInt dof, off;
      PetscCall(PetscSectionGetDof(s, cl[2 * j], &dof));
      PetscCall(PetscSectionGetOffset(s, cl[2 * j], &off));
      for (PetscInt k = 0; k + dim <= dof; k += dim)
        for (PetscInt d = 0; d < dim; ++d) v[off + k + d] += sgn * nrm[d];
    }
    PetscCall(DMPlexRestoreTransitiveClosure(disc.dm, f, PETSC_TRUE, &ncl, &cl));
    return PetscErrorCode(0);
  }));
  PetscCall(VecRestoreArray(loc, &v));
  PetscCall(VecZeroEntries(glob));
  PetscCall(DMLocalToGlobal(disc.dmVec, loc, ADD_VALUES, glob));
  PetscCall(DMGlobalToLocal(disc.dmVec, glob, INSERT_VALUES, loc));
  PetscInt n;
  PetscCall(VecGetLocalSize(loc, &n));
  PetscCall(VecGetArray(loc, &v));
  for (PetscInt i = 0; i + dim <= n; i += dim) { // (the vector DM is blocked: dim values per node)
    PetscReal nn = 0;
    for (PetscInt d = 0; d < dim; ++d) nn += PetscRealPart(v[i + d] * v[i + d]);
    if (nn > 0)
      for (PetscInt d = 0; d < dim; ++d) v[i + d] /= PetscSqrtReal(nn);
  }
  PetscCall(VecRestoreArray(loc, &v));
  PetscCall(CopyFieldLocal(disc.dmVec, loc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_NRM));
  PetscFunctionReturn(0);
}

// β on a 3D interface: the triangles of Σ from every rank (their vertices matched by their
// coordinates, which the distribution copies exactly), the mean and Gaussian curvatures at the
// vertices (surface_curvature.hpp: a local fit over the 1-ring, the rim from its neighbours), and
// on each face the mean of its vertices' β (a fluid cell with two faces on Σ keeps the last)
static PetscErrorCode SetMembraneCurvature3D(Discretization &disc, double c0, double nu)
{
  MPI_Comm     comm = PetscObjectComm((PetscObject)disc.dm.get());
  Vec          coords;
  PetscSection cs;
  PetscInt     vStart, vEnd;
  PetscFunctionBeginUser;
  PetscCall(DMGetCoordinatesLocal(disc.dm, &coords));
  PetscCall(DMGetCoordinateSection(disc.dm, &cs));
  PetscCall(DMPlexGetDepthStratum(disc.dm, 0, &vStart, &vEnd));
  const PetscScalar *xc;
  PetscCall(VecGetArrayRead(coords, &xc));
  // the three vertices' coordinates of a face of Σ
  auto corners = [&](PetscInt f, std::array<double, 9> &c) -> PetscErrorCode {
    PetscInt *cl = NULL, ncl, k = 0;
    PetscFunctionBeginUser;
    PetscCall(DMPlexGetTransitiveClosure(disc.dm, f, PETSC_TRUE, &ncl, &cl));
    for (PetscInt i = 0; i < ncl; ++i) {
      const PetscInt p = cl[2 * i];
      if (p < vStart || p >= vEnd) continue;
      PetscCheck(k < 3, PETSC_COMM_SELF, PETSC_ERR_SUP, "-wall_model membrane in 3D: the interface faces must be triangles");
      PetscInt off;
      PetscCall(PetscSectionGetOffset(cs, p, &off));
      for (int d = 0; d < 3; ++d) c[3 * k + d] = PetscRealPart(xc[off + d]);
      ++k;
    }
    PetscCall(DMPlexRestoreTransitiveClosure(disc.dm, f, PETSC_TRUE, &ncl, &cl));
    PetscCheck(k == 3, PETSC_COMM_SELF, PETSC_ERR_SUP, "-wall_model membrane in 3D: the interface faces must be triangles");
    PetscFunctionReturn(0);
  };
  std::vector<double> mine, all;
  PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
    std::array<double, 9> c;
    PetscCall(corners(f, c));
    mine.insert(mine.end(), c.begin(), c.end());
    return PetscErrorCode(0);
  }));
  PetscCall(AllGatherConcat(comm, mine, all));
  std::map<std::array<double, 3>, int> id; // vertex by its coordinates
  std::vector<double>                  xyz;
  auto                                 vertex = [&](const double *x) {
    const std::array<double, 3> key = {x[0], x[1], x[2]};
    auto                        it  = id.find(key);
    if (it != id.end()) return it->second;
    xyz.insert(xyz.end(), x, x + 3);
    return id[key] = (int)id.size();
  };
  std::set<std::array<int, 3>>    seen; // a face held by two ranks (overlap) counts once
  std::vector<std::array<int, 3>> tri;
  for (size_t i = 0; i + 9 <= all.size(); i += 9) {
    std::array<int, 3> t = {vertex(&all[i]), vertex(&all[i + 3]), vertex(&all[i + 6])}, key = t;
    std::sort(key.begin(), key.end());
    if (seen.insert(key).second) tri.push_back(t);
  }
  PetscCheck(!tri.empty(), comm, PETSC_ERR_USER_INPUT, "-wall_model membrane: the interface has no faces");
  const SurfaceCurvature sc = ComputeSurfaceCurvature(xyz, tri);
  PetscCheck(sc.unset == 0, comm, PETSC_ERR_USER_INPUT, "-wall_model membrane: the curvature of the interface could not be fitted at %d of its %d vertices (too few interior vertices: refine the mesh)", sc.unset, (int)id.size());
  auto beta = [&](int v) { return c0 * (4 * sc.mean[v] * sc.mean[v] - 2 * (1 - nu) * sc.gauss[v]); };
  PetscSection s;
  PetscScalar *a;
  double       bmin = 1e300, bmax = -1e300, gmin, gmax;
  PetscCall(DMGetLocalSection(disc.dmAux, &s));
  PetscCall(VecGetArray(disc.auxLoc, &a));
  PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
    std::array<double, 9> c;
    const PetscInt       *supp;
    PetscInt              off;
    PetscCall(corners(f, c));
    const double b = (beta(id.at({c[0], c[1], c[2]})) + beta(id.at({c[3], c[4], c[5]})) + beta(id.at({c[6], c[7], c[8]}))) / 3;
    PetscCall(DMPlexGetSupport(disc.dm, f, &supp));
    PetscCall(PetscSectionGetFieldOffset(s, supp[0], kernels::AUX_BETA, &off));
    a[off] = b;
    bmin = std::min(bmin, b), bmax = std::max(bmax, b);
    return PetscErrorCode(0);
  }));
  PetscCall(VecRestoreArray(disc.auxLoc, &a));
  PetscCall(VecRestoreArrayRead(coords, &xc));
  PetscCall(SetMembraneNormals(disc));
  PetscCallMPI(MPI_Allreduce(&bmin, &gmin, 1, MPI_DOUBLE, MPI_MIN, comm));
  PetscCallMPI(MPI_Allreduce(&bmax, &gmax, 1, MPI_DOUBLE, MPI_MAX, comm));
  PetscCall(PetscPrintf(comm, "ifsi: membrane wall (3D), h_s/(1 - nu^2) = %g, beta in [%g, %g] over %d interface triangles, %d vertices\n", c0, gmin, gmax, (int)tri.size(), (int)id.size()));
  PetscFunctionReturn(0);
}

PetscErrorCode SetMembraneCurvature(Discretization &disc, const Physics &ph)
{
  MPI_Comm       comm = PetscObjectComm((PetscObject)disc.dm.get());
  const PetscInt dim  = disc.dim;
  const double   hs = ph.membrane_thickness, nu = ph.nu, c0 = hs / (1.0 - nu * nu);
  PetscFunctionBeginUser;
  if (dim == 3) {
    PetscCall(SetMembraneCurvature3D(disc, c0, nu));
    PetscFunctionReturn(0);
  }
  PetscCheck(ph.axisymmetric || ph.ring_radius > 0, comm, PETSC_ERR_USER_INPUT, "-wall_model membrane in plane 2D needs the ring radius R of beta = h_s/((1 - nu^2) R^2): set -ring_radius (or -axisymmetric)");
  // the meridian: every interface vertex (z, r) on every rank, sorted by z, duplicates removed
  std::vector<double> mine, all;
  {
    Vec                coords;
    PetscSection       cs;
    const PetscScalar *xc;
    PetscCall(DMGetCoordinatesLocal(disc.dm, &coords));
    PetscCall(DMGetCoordinateSection(disc.dm, &cs));
    PetscCall(VecGetArrayRead(coords, &xc));
    PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
      const PetscInt *cone;
      PetscCall(DMPlexGetCone(disc.dm, f, &cone));
      for (PetscInt k = 0; k < 2; ++k) {
        PetscInt off;
        PetscCall(PetscSectionGetOffset(cs, cone[k], &off));
        mine.push_back(PetscRealPart(xc[off])), mine.push_back(PetscRealPart(xc[off + 1]));
      }
      return PetscErrorCode(0);
    }));
    PetscCall(VecRestoreArrayRead(coords, &xc));
    PetscCall(AllGatherConcat(comm, mine, all));
  }
  std::vector<std::pair<double, double>> zr;
  for (size_t i = 0; i + 1 < all.size(); i += 2) zr.push_back({all[i], all[i + 1]});
  std::sort(zr.begin(), zr.end());
  std::vector<std::pair<double, double>> pts;
  for (const auto &p : zr)
    if (pts.empty() || std::abs(p.first - pts.back().first) + std::abs(p.second - pts.back().second) > 1e-12) pts.push_back(p);
  const size_t np = pts.size();
  PetscCheck(np >= 2, comm, PETSC_ERR_USER_INPUT, "-wall_model membrane: the interface has %d nodes", (int)np);
  for (size_t i = 1; i < np; ++i)
    PetscCheck(pts[i].first > pts[i - 1].first, comm, PETSC_ERR_USER_INPUT, "-wall_model membrane: the interface must be one curve r(z) over the axis (two nodes at z = %g)", pts[i].first);
  // meridional curvature at the nodes (signed Menger curvature of the polyline; positive where Σ
  // bends towards the axis, as the hoop curvature does), the end nodes take their neighbour's
  std::vector<double> k1(np, 0.0);
  for (size_t i = 1; i + 1 < np; ++i) {
    const double ax = pts[i].first - pts[i - 1].first, ay = pts[i].second - pts[i - 1].second;
    const double bx = pts[i + 1].first - pts[i].first, by = pts[i + 1].second - pts[i].second;
    const double cx = pts[i + 1].first - pts[i - 1].first, cy = pts[i + 1].second - pts[i - 1].second;
    k1[i]           = -2.0 * (ax * by - ay * bx) / (std::hypot(ax, ay) * std::hypot(bx, by) * std::hypot(cx, cy));
  }
  if (np > 2) k1[0] = k1[1], k1[np - 1] = k1[np - 2];
  auto meridional = [&](double z) { // linear in z between the nodes
    size_t j = std::upper_bound(pts.begin(), pts.end(), std::make_pair(z, -1e300)) - pts.begin();
    j        = std::min(std::max<size_t>(j, 1), np - 1);
    const double t = (z - pts[j - 1].first) / (pts[j].first - pts[j - 1].first);
    return (1 - t) * k1[j - 1] + t * k1[j];
  };
  // β per carrier cell at its face's centroid
  PetscSection s;
  PetscScalar *a;
  PetscInt     cStart, cEnd;
  double       bmin = 1e300, bmax = -1e300, gmin, gmax;
  PetscCall(DMGetLocalSection(disc.dmAux, &s));
  PetscCall(DMPlexGetHeightStratum(disc.dmAux, 0, &cStart, &cEnd));
  PetscCall(VecGetArray(disc.auxLoc, &a));
  PetscCall(ForEachInterfaceFace(disc, [&](PetscInt f) -> PetscErrorCode {
    const PetscInt *supp;
    PetscInt        off;
    PetscReal       area, fc[3] = {0, 0, 0}, nrm[3] = {0, 0, 0};
    PetscCall(DMPlexGetSupport(disc.dm, f, &supp));
    PetscCall(DMPlexComputeCellGeometryFVM(disc.dm, f, &area, fc, nrm));
    double beta;
    if (ph.axisymmetric) {
      const double nn = std::hypot(nrm[0], nrm[1]), ka = meridional(fc[0]), kb = std::abs(nrm[1]) / nn / fc[1]; // hoop: n_r/r
      beta = c0 * (ka * ka + kb * kb + 2 * nu * ka * kb); // 4ρ₁² − 2(1−ν)ρ₂ with ρ₁ = (κ_a + κ_b)/2, ρ₂ = κ_a κ_b
    } else beta = c0 / (ph.ring_radius * ph.ring_radius);
    PetscCall(PetscSectionGetFieldOffset(s, supp[0], kernels::AUX_BETA, &off));
    a[off] = beta;
    bmin = std::min(bmin, beta), bmax = std::max(bmax, beta);
    return PetscErrorCode(0);
  }));
  PetscCall(VecRestoreArray(disc.auxLoc, &a));
  PetscCall(SetMembraneNormals(disc));
  PetscCallMPI(MPI_Allreduce(&bmin, &gmin, 1, MPI_DOUBLE, MPI_MIN, comm));
  PetscCallMPI(MPI_Allreduce(&bmax, &gmax, 1, MPI_DOUBLE, MPI_MAX, comm));
  PetscCall(PetscPrintf(comm, "ifsi: membrane wall, h_s = %g, beta in [%g, %g] over %d interface nodes\n", hs, gmin, gmax, (int)np));
  PetscFunctionReturn(0);
}

PetscErrorCode CreateDiscretization(DM mesh, const Labels &labels, Discretization &disc, const BoundarySetup &extraBoundaries)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)mesh);
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(mesh, &disc.dim));
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-vel_degree", &disc.velDegree, NULL));
  // P2–P1 only for now: a P(k>=3)–P(k−1) pair has pressure dofs on wall edges/faces without an
  // equation, and the interface observations assume one node per point
  PetscCheck(disc.velDegree == 2, comm, PETSC_ERR_SUP, "-vel_degree %d: only Taylor-Hood P2-P1 (2) is supported", (int)disc.velDegree);
  const PetscInt qorder = 2 * disc.velDegree;
  PetscCall(DMClone(mesh, disc.dm.out()));
  PetscCall(GetRequiredLabel(disc.dm, labels.fluid, "-label_fluid", &disc.fluid));
  if (!disc.membrane) PetscCall(GetRequiredLabel(disc.dm, labels.wall, "-label_wall", &disc.wall));
  else {
    // the membrane's mesh is the lumen alone: a wall group, if the mesh has one, must be empty
    PetscBool has;
    PetscInt  n = 0, gn;
    PetscCall(DMHasLabel(disc.dm, labels.wall.c_str(), &has));
    if (has) {
      DMLabel l;
      PetscCall(DMGetLabel(disc.dm, labels.wall.c_str(), &l));
      PetscCall(DMLabelGetNumValues(l, &n));
    }
    PetscCall(MPIU_Allreduce(&n, &gn, 1, MPIU_INT, MPI_MAX, comm));
    PetscCheck(gn == 0, comm, PETSC_ERR_USER_INPUT, "-wall_model membrane needs a mesh of the lumen alone; this one has a '%s' group (e.g. -mesh_geo_set wall=0)", labels.wall.c_str());
  }
  PetscCall(GetRequiredLabel(disc.dm, labels.interface, "-label_interface", &disc.interface));

  // --- FSI fields
  FEHandle feW, feP, feChi, feE, feVecAux;
  PetscCall(CreateFE(disc.dm, disc.dim, disc.velDegree, qorder, "velocity", feW.out()));
  PetscCall(CreateFE(disc.dm, 1, disc.velDegree - 1, qorder, "pressure", feP.out()));
  PetscCall(SetCellQuadrature(comm, disc.dim, disc.velDegree, feW));
  PetscCall(PetscFECopyQuadrature(feW, feP));
  PetscCall(DMSetField(disc.dm, 0, NULL, (PetscObject)feW.get()));
  PetscCall(DMSetField(disc.dm, 1, NULL, (PetscObject)feP.get()));

  std::vector<PetscInt> fluidMark, wallMark;
  PetscCall(MarkClosure(disc.dm, disc.fluid, fluidMark));
  PetscCall(MarkWall(disc, wallMark));
  PetscCall(DMCreateDS(disc.dm));
  PetscCall(MakeCoordinateField(disc.dm));
  PetscCall(AddWallPressureConstraint(disc.dm, fluidMark, wallMark));
  PetscCall(SetupBoundaryConditions(disc.dm, disc.bcs, disc.axisymmetric, disc.kinematicViscosity));
  {
    PetscDS ds;
    PetscCall(DMGetDS(disc.dm, &ds));
    PetscCall(PetscDSSetResidual(ds, 0, kernels::f0_w, kernels::f1_w));
    PetscCall(PetscDSSetResidual(ds, 1, kernels::f0_p, NULL));
    // (g2_ww, g0_wp, g0_pw: the axisymmetric hoop couplings, zero in the plane forms)
    PetscCall(PetscDSSetJacobian(ds, 0, 0, kernels::g0_ww, kernels::g1_ww, kernels::g2_ww, kernels::g3_ww));
    PetscCall(PetscDSSetJacobian(ds, 0, 1, kernels::g0_wp, NULL, kernels::g2_wp, NULL));
    PetscCall(PetscDSSetJacobian(ds, 1, 0, kernels::g0_pw, kernels::g1_pw, NULL, NULL));
  }
  PetscCall(AttachPressureKernels(disc.dm, disc.bcs));
  if (disc.membrane) PetscCall(SetupMembraneBoundary(disc));
  if (extraBoundaries) PetscCall(extraBoundaries(disc));

  // --- auxiliary fields of the step kernels
  PetscCall(DMClone(mesh, disc.dmAux.out()));
  PetscCall(CreateFE(disc.dm, 1, 0, qorder, "fluid_indicator", feChi.out()));
  PetscCall(CreateFE(disc.dm, 1, 0, qorder, "stiffness_map", feE.out()));
  PetscCall(CreateFE(disc.dm, disc.dim, disc.velDegree, qorder, "vector", feVecAux.out()));
  PetscCall(PetscFECopyQuadrature(feW, feChi));
  PetscCall(PetscFECopyQuadrature(feW, feE));
  PetscCall(PetscFECopyQuadrature(feW, feVecAux));
  PetscCall(DMSetField(disc.dmAux, kernels::AUX_CHI, NULL, (PetscObject)feChi.get()));
  PetscCall(DMSetField(disc.dmAux, kernels::AUX_E, NULL, (PetscObject)feE.get()));
  FEHandle feGrad;
  PetscCall(CreateDiscontinuousP1(disc.dm, disc.dim * disc.dim, feW, feGrad.out()));
  for (PetscInt f = kernels::AUX_D; f < kernels::AUX_NUM; ++f)
    PetscCall(DMSetField(disc.dmAux, f, NULL, (PetscObject)(f == kernels::AUX_GRADD ? feGrad.get() : f == kernels::AUX_BETA ? feE.get() : feVecAux.get())));
  PetscCall(DMCreateDS(disc.dmAux));
  PetscCall(DMCreateLocalVector(disc.dmAux, disc.auxLoc.out()));
  PetscCall(VecSet(disc.auxLoc, 0.0));
  {
    PetscSection s;
    PetscScalar *a;
    PetscInt     cStart, cEnd;
    PetscCall(DMGetLocalSection(disc.dmAux, &s));
    PetscCall(DMPlexGetHeightStratum(disc.dmAux, 0, &cStart, &cEnd));
    PetscCall(VecGetArray(disc.auxLoc, &a));
    for (PetscInt c = cStart; c < cEnd; ++c) {
      PetscInt v, off;
      PetscCall(DMLabelGetValue(disc.fluid.label, c, &v));
      PetscCall(PetscSectionGetFieldOffset(s, c, kernels::AUX_CHI, &off));
      a[off] = (v == disc.fluid.value) ? 1.0 : 0.0;
    }
    PetscCall(VecRestoreArray(disc.auxLoc, &a));
  }
  PetscCall(DMSetAuxiliaryVec(disc.dm, NULL, 0, 0, disc.auxLoc));
  for (const PressureBC &pb : disc.bcs.pressure) PetscCall(DMSetAuxiliaryVec(disc.dm, pb.label.label, pb.label.value, 0, disc.auxLoc));
  for (const LabelRef &lab : disc.effectBoundaries) PetscCall(DMSetAuxiliaryVec(disc.dm, lab.label, lab.value, 0, disc.auxLoc));
  if (disc.membrane) PetscCall(DMSetAuxiliaryVec(disc.dm, disc.interface.label, disc.interface.value, 0, disc.auxLoc));
  PetscCall(FindStiffnessCarriers(disc));

  // --- plain vector space (η, d, w_mesh) and the harmonic-extension problem on it
  PetscCall(DMClone(mesh, disc.dmVec.out()));
  PetscCall(DMSetField(disc.dmVec, 0, NULL, (PetscObject)feVecAux.get()));
  PetscCall(DMCreateDS(disc.dmVec));
  {
    PetscDS ds;
    PetscCall(DMGetDS(disc.dmVec, &ds));
    PetscCall(PetscDSSetResidual(ds, 0, NULL, kernels::f1_ext));
    PetscCall(PetscDSSetJacobian(ds, 0, 0, NULL, NULL, NULL, kernels::g3_ext));
  }
  PetscCall(DMClone(mesh, disc.dmExtAux.out()));
  PetscCall(DMSetField(disc.dmExtAux, 0, NULL, (PetscObject)feChi.get()));
  PetscCall(DMCreateDS(disc.dmExtAux));
  PetscCall(DMCreateLocalVector(disc.dmExtAux, disc.extAuxLoc.out()));
  PetscCall(CopyFieldLocal(disc.dmAux, disc.auxLoc, kernels::AUX_CHI, disc.dmExtAux, disc.extAuxLoc, 0));
  PetscCall(DMSetAuxiliaryVec(disc.dmVec, NULL, 0, 0, disc.extAuxLoc));

  PetscCall(MaskFromMarks(disc.dmVec, wallMark, disc.wallMaskLoc.out()));

  PetscCall(DMClone(mesh, disc.dmGrad.out()));
  PetscCall(DMSetField(disc.dmGrad, 0, NULL, (PetscObject)feGrad.get()));
  PetscCall(DMCreateDS(disc.dmGrad));
  PetscCall(MakeCoordinateField(disc.dmGrad)); // LoadDisplacementGradient projects on the ranks with face cells only
  PetscCall(DMCreateLocalVector(disc.dmGrad, disc.gradLoc.out()));
  PetscCall(VecZeroEntries(disc.gradLoc));
  PetscCall(MarkNaturalBoundaryCells(disc));
  PetscFunctionReturn(0);
}

PetscErrorCode CreateWallVelocityMark(const Discretization &disc, Vec *mark)
{
  std::vector<PetscInt> wallMark;
  PetscSection          s;
  PetscInt              pStart, pEnd;
  Vec                   loc;
  PetscScalar          *a;
  PetscFunctionBeginUser;
  PetscCall(MarkWall(disc, wallMark)); // consistent across ranks
  PetscCall(DMGetLocalSection(disc.dm, &s));
  PetscCall(PetscSectionGetChart(s, &pStart, &pEnd));
  PetscCall(DMGetLocalVector(disc.dm, &loc));
  PetscCall(VecZeroEntries(loc));
  PetscCall(VecGetArray(loc, &a));
  for (PetscInt p = pStart; p < pEnd; ++p) {
    PetscInt dof, off;
    PetscCall(PetscSectionGetFieldDof(s, p, 0, &dof));
    PetscCall(PetscSectionGetFieldOffset(s, p, 0, &off));
    for (PetscInt d = 0; d < dof; ++d) a[off + d] = wallMark[p - pStart] ? 1.0 : 0.0;
  }
  PetscCall(VecRestoreArray(loc, &a));
  PetscCall(DMCreateGlobalVector(disc.dm, mark));
  PetscCall(DMLocalToGlobal(disc.dm, loc, INSERT_VALUES, *mark));
  PetscCall(DMRestoreLocalVector(disc.dm, &loc));
  PetscFunctionReturn(0);
}

PetscErrorCode LoadDisplacementGradient(Discretization &disc, Vec dLoc)
{
  void (*funcs[1])(PetscInt, PetscInt, PetscInt, const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], const PetscInt[], const PetscInt[], const PetscScalar[], const PetscScalar[], const PetscScalar[], PetscReal,
                   const PetscReal[], PetscInt, const PetscScalar[], PetscScalar[]) = {kernels::gradient_of_field0};
  PetscFunctionBeginUser;
  // nodal values of ∇d_h at each cell's vertices: exact for the cell-wise linear gradient of P2
  // d_h; on the cells next to a natural boundary only (the face kernels' cells)
  DMLabel        cells;
  const PetscInt one = 1;
  PetscInt       nMarked;
  PetscCall(DMGetLabel(disc.dmGrad, "ifsi_face_cells", &cells));
  PetscCall(DMLabelGetStratumSize(cells, 1, &nMarked));
  if (nMarked > 0) PetscCall(DMProjectFieldLabelLocal(disc.dmGrad, 0.0, cells, 1, &one, 0, NULL, dLoc, funcs, INSERT_ALL_VALUES, disc.gradLoc));
  PetscCall(CopyFieldLocal(disc.dmGrad, disc.gradLoc, 0, disc.dmAux, disc.auxLoc, kernels::AUX_GRADD));
  PetscFunctionReturn(0);
}

} // namespace ifsi
