#include "ifsi/ale.hpp"

#include "ifsi/cell_assembler.hpp"
#include "ifsi/log.hpp"
#include "ifsi/kernels/fsi.hpp"

#include <petscblaslapack.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <sstream>

namespace ifsi {

namespace {

// owned global rows where the global image of a local mask (summed over copies) is > 0
PetscErrorCode RowsFromMask(DM dm, Vec maskLoc, std::vector<PetscInt> &rows, const std::vector<PetscInt> *exclude)
{
  Vec                g;
  const PetscScalar *a;
  PetscInt           rs, re;
  PetscFunctionBeginUser;
  PetscCall(DMGetGlobalVector(dm, &g));
  PetscCall(VecZeroEntries(g));
  PetscCall(DMLocalToGlobal(dm, maskLoc, ADD_VALUES, g));
  PetscCall(VecGetOwnershipRange(g, &rs, &re));
  PetscCall(VecGetArrayRead(g, &a));
  rows.clear();
  for (PetscInt i = 0; i < re - rs; ++i)
    if (PetscRealPart(a[i]) > 0.5) {
      const PetscInt r = rs + i;
      if (exclude && std::binary_search(exclude->begin(), exclude->end(), r)) continue;
      rows.push_back(r);
    }
  PetscCall(VecRestoreArrayRead(g, &a));
  PetscCall(DMRestoreGlobalVector(dm, &g));
  PetscFunctionReturn(0);
}

// owned global rows of local offsets (a dof shared by ranks is kept by its owner only)
PetscErrorCode OwnedRows(DM dm, const std::map<PetscInt, std::array<PetscReal, 3>> &local, std::vector<PetscInt> &rows, std::vector<std::array<PetscReal, 3>> &X)
{
  ISLocalToGlobalMapping l2g;
  PetscInt               rs, re;
  Vec                    g;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalToGlobalMapping(dm, &l2g));
  PetscCall(DMGetGlobalVector(dm, &g));
  PetscCall(VecGetOwnershipRange(g, &rs, &re));
  PetscCall(DMRestoreGlobalVector(dm, &g));
  for (const auto &kv : local) {
    PetscInt r;
    PetscCall(ISLocalToGlobalMappingApply(l2g, 1, &kv.first, &r));
    if (r < rs || r >= re) continue; // another rank's (or constrained: negative)
    rows.push_back(r), X.push_back(kv.second);
  }
  PetscFunctionReturn(0);
}

// the location of point p's dofs: the mean of the coordinates of the vertices in its closure
PetscErrorCode PointLocation(DM dm, PetscInt p, std::array<PetscReal, 3> &X)
{
  Vec                cLoc;
  PetscSection       cs;
  const PetscScalar *c;
  PetscInt          *cl = NULL, ncl, vStart, vEnd, nv = 0, dim;
  PetscFunctionBeginUser;
  PetscCall(DMGetCoordinateDim(dm, &dim));
  PetscCall(DMGetCoordinatesLocal(dm, &cLoc));
  PetscCall(DMGetCoordinateSection(dm, &cs));
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  PetscCall(VecGetArrayRead(cLoc, &c));
  X = {0, 0, 0};
  PetscCall(DMPlexGetTransitiveClosure(dm, p, PETSC_TRUE, &ncl, &cl));
  for (PetscInt j = 0; j < ncl; ++j) {
    const PetscInt q = cl[2 * j];
    if (q < vStart || q >= vEnd) continue;
    PetscInt off;
    PetscCall(PetscSectionGetOffset(cs, q, &off));
    for (PetscInt k = 0; k < dim; ++k) X[k] += PetscRealPart(c[off + k]);
    ++nv;
  }
  PetscCall(DMPlexRestoreTransitiveClosure(dm, p, PETSC_TRUE, &ncl, &cl));
  PetscCall(VecRestoreArrayRead(cLoc, &c));
  for (auto &x : X) x /= PetscMax(nv, 1);
  PetscFunctionReturn(0);
}

} // namespace

// The harmonic extension's operator (χ_f ∇d : ∇v on the reference mesh), assembled by the cell
// assembler with its one module, or by PetscFE's path (reference = true)
PetscErrorCode AleExtension::AssembleLaplacian(Discretization &disc, Vec xLoc, Mat A, bool reference)
{
  PetscFunctionBeginUser;
  PetscCall(MatZeroEntries(A));
  if (reference) {
    PetscCall(DMPlexSNESComputeJacobianFEM(disc.dmVec, xLoc, A, A, NULL));
    PetscFunctionReturn(0);
  }
  VolumeModule m;
  PetscInt     cStart, cEnd;
  m.name        = "ale_harmonic";
  m.f1[0]       = kernels::f1_ext;
  m.g[0][0][3]  = kernels::g3_ext;
  m.auxGradients = 0;
  PetscCall(DMPlexGetHeightStratum(disc.dmVec, 0, &cStart, &cEnd));
  CellAssembler ca;
  PetscCall(ca.Setup(disc.dmVec, disc.dmExtAux, {m}, std::vector<PetscInt>(cEnd - cStart, 0)));
  PetscCall(ca.Assemble(xLoc, disc.extAuxLoc, 0, NULL, A, NULL));
  PetscCall(MatAssemblyBegin(A, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(A, MAT_FINAL_ASSEMBLY));
  PetscFunctionReturn(0);
}

PetscErrorCode AleExtension::AssemblyDifference(Discretization &disc, PetscReal *rel)
{
  MatHandle A, B;
  VecHandle xLoc;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLocalVector(disc.dmVec, xLoc.out()));
  PetscCall(VecZeroEntries(xLoc));
  PetscCall(MatDuplicate(A0_, MAT_DO_NOT_COPY_VALUES, A.out()));
  PetscCall(MatDuplicate(A0_, MAT_DO_NOT_COPY_VALUES, B.out()));
  PetscCall(AssembleLaplacian(disc, xLoc, A, false));
  PetscCall(AssembleLaplacian(disc, xLoc, B, true));
  PetscCall(RelativeDifference(A, B, rel));
  PetscFunctionReturn(0);
}

PetscErrorCode AleExtension::Setup(Discretization &disc)
{
  DM        dm = disc.dmVec;
  VecHandle xLoc, slideLoc;
  PetscInt  dim = disc.dim;
  PetscFunctionBeginUser;
  dim_  = dim;
  comm_ = PetscObjectComm((PetscObject)dm);
  following_.clear();
  PetscCall(DMCreateMatrix(dm, A0_.out()));
  PetscCall(DMCreateLocalVector(dm, xLoc.out()));
  PetscCall(VecZeroEntries(xLoc));
  bool reference;
  PetscCall(ReadAssemblyKind(PetscObjectComm((PetscObject)dm), &reference));
  PetscCall(AssembleLaplacian(disc, xLoc, A0_, reference));
  PetscCall(MatCreateVecs(A0_, NULL, b_.out()));

  PetscCall(RowsFromMask(dm, disc.wallMaskLoc, wallRows_, nullptr));
  // sliding sections
  PetscCall(VecDuplicate(xLoc, slideLoc.out()));
  PetscCall(VecZeroEntries(slideLoc));
  {
    char      buf[1024] = "";
    PetscBool set;
    PetscCall(PetscOptionsGetString(NULL, NULL, "-ale_bc_list", buf, sizeof(buf), &set));
    std::stringstream ss(buf);
    std::string        name;
    PetscSection       s;
    PetscScalar       *a;
    const PetscScalar *wallMask;
    PetscCall(DMGetLocalSection(dm, &s));
    PetscCall(VecGetArray(slideLoc, &a));
    PetscCall(VecGetArrayRead(disc.wallMaskLoc, &wallMask));
    while (std::getline(ss, name, ',')) {
      if (name.empty()) continue;
      LabelRef lab;
      PetscInt comps[3] = {0, 1, 2}, nc = 3;
      PetscCall(GetRequiredLabel(dm, name, "-ale_bc_list", &lab));
      PetscCall(PetscOptionsGetIntArray(NULL, NULL, ("-ale_bc_" + name + "_components").c_str(), comps, &nc, &set));
      if (!set) nc = dim;
      PetscBool follow = PETSC_FALSE;
      PetscCall(PetscOptionsGetBool(NULL, NULL, ("-ale_bc_" + name + "_follow").c_str(), &follow, NULL));
      PetscCheck(!follow || nc == 1, PetscObjectComm((PetscObject)dm), PETSC_ERR_USER_INPUT, "-ale_bc_%s_follow needs one held component (-ale_bc_%s_components: the section's normal), got %d", name.c_str(), name.c_str(), (int)nc);
      std::map<PetscInt, std::array<PetscReal, 3>> rowsX, rimX; // local offset -> location
      PetscCall(ForEachLabelFace(dm, lab, [&](PetscInt f) -> PetscErrorCode {
        PetscInt *cl = NULL, ncl;
        PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
        for (PetscInt j = 0; j < ncl; ++j) {
          PetscInt dof, off;
          PetscCall(PetscSectionGetDof(s, cl[2 * j], &dof));
          PetscCall(PetscSectionGetOffset(s, cl[2 * j], &off));
          for (PetscInt k = 0; k < dof / dim; ++k)
            for (PetscInt c = 0; c < nc; ++c) a[off + k * dim + comps[c]] = 1.0;
          if (follow && dof > 0) {
            std::array<PetscReal, 3> X;
            PetscCall(PointLocation(dm, cl[2 * j], X));
            const PetscInt o = off + comps[0]; // P2: one node per point
            (PetscRealPart(wallMask[o]) > 0.5 ? rimX : rowsX)[o] = X;
          }
        }
        PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
        return 0;
      }));
      if (follow) {
        FollowingSection fs;
        fs.comp = comps[0];
        PetscCall(OwnedRows(dm, rowsX, fs.rows, fs.X));
        PetscCall(OwnedRows(dm, rimX, fs.rimRows, fs.rimX));
        following_.push_back(fs);
      }
    }
    PetscCall(VecRestoreArray(slideLoc, &a));
    PetscCall(VecRestoreArrayRead(disc.wallMaskLoc, &wallMask));
  }
  PetscCall(RowsFromMask(dm, slideLoc, slideRows_, &wallRows_));

  std::vector<PetscInt> all(wallRows_);
  all.insert(all.end(), slideRows_.begin(), slideRows_.end());
  PetscCall(MatDuplicate(A0_, MAT_COPY_VALUES, A_.out()));
  PetscCall(MatZeroRowsColumns(A_, (PetscInt)all.size(), all.data(), 1.0, NULL, NULL));
  PetscCall(CreateDirectSolver(PetscObjectComm((PetscObject)dm), "ale_", ksp_.out()));
  PetscCall(KSPSetOperators(ksp_, A_, A_));
  PetscCall(KSPSetUp(ksp_));
  PetscFunctionReturn(0);
}

PetscErrorCode AleExtension::Extend(Vec eta, Vec d)
{
  const PetscScalar *e;
  PetscScalar       *b;
  PetscInt           rs;
  KSPConvergedReason reason;
  PetscFunctionBeginUser;
  PetscCall(InStage(&LogStages::ale, [&]() -> PetscErrorCode {
    PetscCall(MatMult(A0_, eta, b_));
    PetscCall(VecScale(b_, -1.0));
    PetscCall(VecGetOwnershipRange(b_, &rs, NULL));
    PetscCall(VecGetArrayRead(eta, &e));
    PetscCall(VecGetArray(b_, &b));
    for (PetscInt r : wallRows_) b[r - rs] = e[r - rs];
    for (PetscInt r : slideRows_) b[r - rs] = 0.0;
    PetscCall(FollowRims(e, rs, b));
    PetscCall(VecRestoreArray(b_, &b));
    PetscCall(VecRestoreArrayRead(eta, &e));
    PetscCall(KSPSolve(ksp_, b_, d));
    PetscCall(KSPGetConvergedReason(ksp_, &reason));
    PetscCheck(reason >= 0, PetscObjectComm((PetscObject)ksp_.get()), PETSC_ERR_NOT_CONVERGED, "ALE extension solve failed: %s", KSPConvergedReasons[reason]);
    return PetscErrorCode(0);
  }));
  PetscFunctionReturn(0);
}

// b on the following sections: the affine least-squares fit, in the coordinates other than the
// held component, of η's held component on the rim (exact through two corners in 2D; a plane
// through a circular rim in 3D); a constant where the rim cannot carry the affine fit
PetscErrorCode AleExtension::FollowRims(const PetscScalar *eta, PetscInt rs, PetscScalar *b) const
{
  PetscFunctionBeginUser;
  for (const FollowingSection &fs : following_) {
    std::vector<PetscInt> other;
    for (PetscInt k = 0; k < dim_; ++k)
      if (k != fs.comp) other.push_back(k);
    const PetscInt      m = 1 + (PetscInt)other.size();
    std::vector<double> N(m * m + m, 0.0); // normal equations and right-hand side, summed over ranks
    auto                basis = [&](const std::array<PetscReal, 3> &X, std::vector<double> &phi) {
      phi.assign(1, 1.0);
      for (PetscInt k : other) phi.push_back(X[k]);
    };
    std::vector<double> phi;
    for (size_t i = 0; i < fs.rimRows.size(); ++i) {
      basis(fs.rimX[i], phi);
      for (PetscInt r = 0; r < m; ++r) {
        for (PetscInt c = 0; c < m; ++c) N[r * m + c] += phi[r] * phi[c];
        N[m * m + r] += phi[r] * PetscRealPart(eta[fs.rimRows[i] - rs]);
      }
    }
    PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, N.data(), (int)N.size(), MPI_DOUBLE, MPI_SUM, comm_));
    PetscCheck(N[0] > 0, comm_, PETSC_ERR_USER_INPUT, "ALE: a section set to follow its rim (-ale_bc_*_follow) touches no interface node");
    // the (symmetric) normal equations by LAPACK; a singular one (a rim on a line in 3D, one
    // corner in 2D) drops to the mean
    std::vector<PetscScalar>  A(N.begin(), N.begin() + m * m), coef(N.begin() + m * m, N.end());
    std::vector<PetscBLASInt> pivots(m);
    PetscBLASInt              n = (PetscBLASInt)m, one = 1, info = 0;
    PetscCallBLAS("LAPACKgesv", LAPACKgesv_(&n, &one, A.data(), &n, pivots.data(), coef.data(), &n, &info));
    bool ok = info == 0;
    for (PetscInt k = 0; ok && k < m; ++k) ok = std::isfinite(PetscRealPart(coef[k])) && PetscAbsScalar(A[k * m + k]) > 1e-10 * PetscAbsReal(N[k * m + k]);
    if (!ok) coef.assign(m, 0.0), coef[0] = N[m * m] / N[0];
    for (size_t i = 0; i < fs.rows.size(); ++i) {
      basis(fs.X[i], phi);
      PetscScalar v = 0;
      for (PetscInt k = 0; k < m; ++k) v += coef[k] * phi[k];
      b[fs.rows[i] - rs] = v;
    }
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi

namespace ifsi {

namespace {

// P2 trace on a simplex face (edge in 2D, triangle in 3D) from the face's vertices and edges:
// values f at quadrature point with barycentrics lam: Σ_i λ_i(2λ_i−1) f_i + Σ_(ij) 4λ_iλ_j f_ij.
struct FaceP2 {
  PetscInt nv = 0, ne = 0;
  PetscInt vert[3];
  PetscInt edge[3], ev[3][2]; // edge point and its two local vertex indices
};

PetscErrorCode GetFaceP2(DM dm, PetscInt face, PetscInt dim, FaceP2 &fp)
{
  PetscInt *cl = NULL, ncl, vStart, vEnd, eStart, eEnd;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  PetscCall(DMPlexGetDepthStratum(dm, 1, &eStart, &eEnd));
  fp.nv = fp.ne = 0;
  PetscCall(DMPlexGetTransitiveClosure(dm, face, PETSC_TRUE, &ncl, &cl));
  for (PetscInt j = 0; j < ncl; ++j)
    if (cl[2 * j] >= vStart && cl[2 * j] < vEnd) fp.vert[fp.nv++] = cl[2 * j];
  for (PetscInt j = 0; j < ncl; ++j) {
    const PetscInt p = cl[2 * j];
    if (p < eStart || p >= eEnd) continue;
    const PetscInt *cone;
    PetscCall(DMPlexGetCone(dm, p, &cone));
    fp.edge[fp.ne] = p;
    for (PetscInt k = 0; k < 2; ++k)
      for (PetscInt v = 0; v < fp.nv; ++v)
        if (fp.vert[v] == cone[k]) fp.ev[fp.ne][k] = v;
    ++fp.ne;
  }
  PetscCall(DMPlexRestoreTransitiveClosure(dm, face, PETSC_TRUE, &ncl, &cl));
  PetscCheck(fp.nv == dim, PETSC_COMM_SELF, PETSC_ERR_SUP, "interface face is not a simplex");
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode GeometryMonitor::Setup(Discretization &disc)
{
  PetscDS ds;
  PetscFE fe;
  PetscFunctionBeginUser;
  disc_ = &disc;
  PetscCall(DMClone(disc.dmVec, dmGeo_.out()));
  PetscCall(DMGetField(disc.dmVec, 0, NULL, (PetscObject *)&fe));
  PetscCall(DMSetField(dmGeo_, 0, NULL, (PetscObject)fe));
  PetscCall(DMSetField(dmGeo_, 1, NULL, (PetscObject)fe));
  PetscCall(DMCreateDS(dmGeo_));
  PetscCall(DMGetDS(dmGeo_, &ds));
  PetscCall(PetscDSSetObjective(ds, 0, kernels::geometry::volume));
  PetscCall(PetscDSSetObjective(ds, 1, kernels::geometry::inverted));
  PetscCall(DMSetAuxiliaryVec(dmGeo_, NULL, 0, 0, disc.extAuxLoc));
  PetscCall(DMCreateGlobalVector(dmGeo_, xGlob_.out()));
  PetscCall(DMCreateLocalVector(dmGeo_, xLoc_.out()));
  PetscCall(DMCreateLocalVector(disc.dmVec, dLoc_.out()));
  PetscFunctionReturn(0);
}

// Δt ∫_Σ w·ñ(d_mid) with ñ dS = cof(F)N dS: the P2 traces of w and d_mid are integrated exactly
// on each interface face (Gauss rules of degree 3 on edges, 4 on triangles), oriented fluid → wall.
PetscErrorCode GeometryMonitor::InterfaceFlux(Vec wLoc, PetscReal dt, PetscReal *flux)
{
  DM                 dm  = disc_->dmVec;
  const PetscInt     dim = disc_->dim;
  PetscSection       s, cs, sw;
  Vec                coords;
  DM                 cdm;
  const PetscScalar *ca, *da, *wa;
  PetscReal          local = 0;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(dm, &s));
  PetscCall(DMGetLocalSection(disc_->dm, &sw));
  PetscCall(DMGetCoordinatesLocal(dm, &coords));
  PetscCall(DMGetCoordinateDM(dm, &cdm));
  PetscCall(DMGetLocalSection(cdm, &cs));
  PetscCall(VecGetArrayRead(coords, &ca));
  PetscCall(VecGetArrayRead(dLoc_, &da));
  PetscCall(VecGetArrayRead(wLoc, &wa));
  // quadrature on the reference face (barycentrics, weights summing to 1)
  std::vector<std::array<PetscReal, 3>> qp;
  std::vector<PetscReal>                qw;
  if (dim == 2) {
    const PetscReal g = std::sqrt(0.6);
    for (PetscReal x : {-g, 0.0, g}) qp.push_back({0.5 * (1 - x), 0.5 * (1 + x), 0});
    qw = {5.0 / 18, 8.0 / 18, 5.0 / 18};
  } else { // Strang–Fix 6-point rule, degree 4
    const PetscReal a1 = 0.445948490915965, b1 = 1 - 2 * a1, w1 = 0.223381589678011;
    const PetscReal a2 = 0.091576213509771, b2 = 1 - 2 * a2, w2 = 0.109951743655322;
    qp = {{a1, a1, b1}, {a1, b1, a1}, {b1, a1, a1}, {a2, a2, b2}, {a2, b2, a2}, {b2, a2, a2}};
    qw = {w1, w1, w1, w2, w2, w2};
  }
  auto value = [&](const PetscScalar *arr, PetscSection sec, PetscInt field, PetscInt p, PetscInt c) {
    PetscInt off;
    if (field < 0) PetscSectionGetOffset(sec, p, &off);
    else PetscSectionGetFieldOffset(sec, p, field, &off);
    return PetscRealPart(arr[off + c]);
  };
  {
    PetscCall(ForEachLabelFace(dm, disc_->interface, [&](PetscInt f) -> PetscErrorCode {
      FaceP2 fp;
      PetscCall(GetFaceP2(dm, f, dim, fp));
      PetscReal       X[3][3], cell[3] = {0, 0, 0}, fc[3] = {0, 0, 0};
      const PetscInt *supp;
      PetscInt        ns, fc0 = -1, cv;
      PetscCall(DMPlexGetSupportSize(dm, f, &ns));
      PetscCall(DMPlexGetSupport(dm, f, &supp));
      for (PetscInt k = 0; k < ns; ++k) {
        PetscCall(DMLabelGetValue(disc_->fluid.label, supp[k], &cv));
        if (cv == disc_->fluid.value) fc0 = supp[k];
      }
      if (fc0 < 0) return 0; // counted once: on the rank that holds the fluid cell
      for (PetscInt v = 0; v < fp.nv; ++v)
        for (PetscInt c = 0; c < dim; ++c) X[v][c] = value(ca, cs, -1, fp.vert[v], c);
      { // orientation: away from the fluid cell
        PetscReal vol;
        PetscCall(DMPlexComputeCellGeometryFVM(dm, fc0, &vol, cell, NULL));
        for (PetscInt v = 0; v < fp.nv; ++v)
          for (PetscInt c = 0; c < dim; ++c) fc[c] += X[v][c] / fp.nv;
      }
      PetscReal sum = 0, sgn = 0;
      for (size_t q = 0; q < qw.size(); ++q) {
        const PetscReal *lam = qp[q].data();
        // shape values and derivatives along the face parameters (λ_0 = 1 − Σ ξ_k, λ_k = ξ_k)
        PetscReal w[3] = {0, 0, 0}, T[2][3] = {{0, 0, 0}, {0, 0, 0}};
        auto add = [&](PetscReal N, const PetscReal dN[2], PetscInt p, bool vertex, PetscInt v) {
          for (PetscInt c = 0; c < dim; ++c) {
            const PetscReal wv = value(wa, sw, 0, p, c), dv = value(da, s, -1, p, c);
            const PetscReal xv = vertex ? X[v][c] : 0.0;
            w[c] += N * wv;
            for (PetscInt k = 0; k < dim - 1; ++k) T[k][c] += dN[k] * (xv + dv);
          }
        };
        // derivative of λ_i w.r.t. ξ_k: dλ_0 = −1, dλ_j = δ_jk
        auto dl = [&](PetscInt i, PetscInt k) { return i == 0 ? -1.0 : (i == k + 1 ? 1.0 : 0.0); };
        for (PetscInt v = 0; v < fp.nv; ++v) {
          PetscReal dN[2];
          for (PetscInt k = 0; k < dim - 1; ++k) dN[k] = (4 * lam[v] - 1) * dl(v, k);
          add(lam[v] * (2 * lam[v] - 1), dN, fp.vert[v], true, v);
        }
        for (PetscInt e = 0; e < fp.ne; ++e) {
          const PetscInt a = fp.ev[e][0], b = fp.ev[e][1];
          PetscReal      dN[2];
          for (PetscInt k = 0; k < dim - 1; ++k) dN[k] = 4 * (dl(a, k) * lam[b] + lam[a] * dl(b, k));
          // the edge-midpoint node: reference position (X_a + X_b)/2 plus its displacement dof
          for (PetscInt c = 0; c < dim; ++c) {
            const PetscReal wv = value(wa, sw, 0, fp.edge[e], c), dv = value(da, s, -1, fp.edge[e], c);
            w[c] += 4 * lam[a] * lam[b] * wv;
            for (PetscInt k = 0; k < dim - 1; ++k) T[k][c] += dN[k] * (0.5 * (X[a][c] + X[b][c]) + dv);
          }
        }
        PetscReal nt[3];
        if (dim == 2) {
          nt[0] = T[0][1];
          nt[1] = -T[0][0];
        } else {
          nt[0] = T[0][1] * T[1][2] - T[0][2] * T[1][1];
          nt[1] = T[0][2] * T[1][0] - T[0][0] * T[1][2];
          nt[2] = T[0][0] * T[1][1] - T[0][1] * T[1][0];
        }
        if (q == 0) {
          PetscReal dot = 0;
          for (PetscInt c = 0; c < dim; ++c) dot += nt[c] * (fc[c] - cell[c]);
          sgn = dot >= 0 ? 1.0 : -1.0;
        }
        PetscReal wn = 0;
        for (PetscInt c = 0; c < dim; ++c) wn += w[c] * nt[c];
        sum += qw[q] * (dim == 3 ? 0.5 : 1.0) * wn; // reference triangle area 1/2
      }
      local += sgn * sum;
      return 0;
    }));
  }
  PetscCall(VecRestoreArrayRead(coords, &ca));
  PetscCall(VecRestoreArrayRead(dLoc_, &da));
  PetscCall(VecRestoreArrayRead(wLoc, &wa));
  PetscCall(MPIU_Allreduce(&local, flux, 1, MPIU_REAL, MPI_SUM, PetscObjectComm((PetscObject)dm)));
  *flux *= dt;
  PetscFunctionReturn(0);
}

PetscErrorCode GeometryMonitor::Evaluate(Vec dOld, Vec dNew, Vec wLoc, PetscReal dt, GeometryReport *rep)
{
  PetscScalar vol[2];
  PetscFunctionBeginUser;
  auto load = [&](Vec d, PetscReal scale) {
    PetscFunctionBeginUser;
    PetscCall(DMGlobalToLocal(disc_->dmVec, d, INSERT_VALUES, dLoc_));
    PetscCall(VecScale(dLoc_, scale));
    PetscCall(CopyFieldLocal(disc_->dmVec, dLoc_, 0, dmGeo_, xLoc_, 0));
    PetscFunctionReturn(0);
  };
  PetscCall(VecZeroEntries(xLoc_));
  PetscCall(CopyFieldLocal(disc_->dm, wLoc, 0, dmGeo_, xLoc_, 1));
  PetscCall(load(dOld, 1.0));
  PetscCall(DMLocalToGlobal(dmGeo_, xLoc_, INSERT_VALUES, xGlob_));
  PetscCall(DMPlexComputeIntegralFEM(dmGeo_, xGlob_, vol, NULL));
  rep->volumeOld = PetscRealPart(vol[0]);
  PetscCall(load(dNew, 1.0));
  PetscCall(DMLocalToGlobal(dmGeo_, xLoc_, INSERT_VALUES, xGlob_));
  PetscCall(DMPlexComputeIntegralFEM(dmGeo_, xGlob_, vol, NULL));
  rep->volumeNew = PetscRealPart(vol[0]);
  rep->inverted  = PetscRealPart(vol[1]);
  // midpoint configuration
  {
    VecHandle mid;
    PetscCall(VecDuplicate(dNew, mid.out()));
    PetscCall(VecAXPBYPCZ(mid, 0.5, 0.5, 0.0, dOld, dNew));
    PetscCall(load(mid, 1.0));
  }
  PetscCall(DMLocalToGlobal(dmGeo_, xLoc_, INSERT_VALUES, xGlob_));
  PetscCall(InterfaceFlux(wLoc, dt, &rep->interfaceFlux));
  PetscFunctionReturn(0);
}

} // namespace ifsi
