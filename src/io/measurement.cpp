#include "ifsi/measurement.hpp"

#include "ifsi/mesh.hpp"

#include <hdf5.h>
#include <petscsf.h>

#include <cmath>

namespace ifsi {

namespace {

PetscReal Distance(const PetscReal *a, const PetscReal *b, PetscInt dim)
{
  PetscReal s = 0;
  for (PetscInt d = 0; d < dim; ++d) s += (a[d] - b[d]) * (a[d] - b[d]);
  return std::sqrt(s);
}

// the closest point y to p of the segment (nv = 2) or triangle (nv = 3) V (Ericson, Real-Time
// Collision Detection §5.1.5: the Voronoi regions of the vertices, edges and face)
void ClosestPointOnSimplex(const PetscReal *p, const PetscReal V[3][3], int nv, PetscInt dim, PetscReal *y)
{
  auto dot = [&](const PetscReal *u, const PetscReal *v) {
    PetscReal s = 0;
    for (PetscInt d = 0; d < dim; ++d) s += u[d] * v[d];
    return s;
  };
  PetscReal ab[3], ac[3], ap[3];
  for (PetscInt d = 0; d < dim; ++d) ab[d] = V[1][d] - V[0][d], ap[d] = p[d] - V[0][d];
  auto set = [&](PetscReal u, PetscReal v) { // y = a + u ab + v ac
    for (PetscInt d = 0; d < dim; ++d) y[d] = V[0][d] + u * ab[d] + v * (nv == 3 ? ac[d] : 0);
  };
  if (nv == 2) {
    const PetscReal L = dot(ab, ab);
    set(L > 0 ? PetscMin(1.0, PetscMax(0.0, dot(ap, ab) / L)) : 0, 0);
    return;
  }
  for (PetscInt d = 0; d < dim; ++d) ac[d] = V[2][d] - V[0][d];
  const PetscReal d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return set(0, 0);
  PetscReal bp[3], cp[3];
  for (PetscInt d = 0; d < dim; ++d) bp[d] = p[d] - V[1][d], cp[d] = p[d] - V[2][d];
  const PetscReal d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return set(1, 0);
  const PetscReal vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return set(d1 / (d1 - d3), 0);
  const PetscReal d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return set(0, 1);
  const PetscReal vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return set(0, d2 / (d2 - d6));
  const PetscReal va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const PetscReal w = (d4 - d3) / ((d4 - d3) + (d5 - d6)); // on BC: a + (1 − w) ab + w ac
    return set(1 - w, w);
  }
  const PetscReal den = 1 / (va + vb + vc);
  set(vb * den, vc * den);
}

// read a float64 dataset of the expected rank on rank 0; returns 0 ok, 1 missing, 2 wrong rank
int ReadDataset(hid_t f, const char *name, int rank, std::vector<hsize_t> &dims, std::vector<double> &data)
{
  if (H5Lexists(f, name, H5P_DEFAULT) <= 0) return 1;
  hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  hid_t sp = H5Dget_space(ds);
  int   r  = H5Sget_simple_extent_ndims(sp);
  int   st = 0;
  if (r != rank) st = 2;
  else {
    dims.resize(r);
    H5Sget_simple_extent_dims(sp, dims.data(), NULL);
    hsize_t n = 1;
    for (hsize_t d : dims) n *= d;
    data.resize(n);
    if (n && H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0) st = 3;
  }
  H5Sclose(sp);
  H5Dclose(ds);
  return st;
}

} // namespace

PetscErrorCode ReadMeasurements(MPI_Comm comm, const std::string &path, PetscInt dim, PetscReal T, Measurements *m)
{
  PetscMPIInt rank;
  char        msg[512] = "";
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  m->path = path;
  m->dim  = dim;
  if (!rank) {
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL); // our own messages, not HDF5's stack dump
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0) snprintf(msg, sizeof(msg), "cannot open measurement file %s", path.c_str());
    else {
      std::vector<hsize_t> dp, dt, dd, dmk, dsg;
      std::vector<double>  mask, sigma;
      int                  sp = ReadDataset(f, "points", 2, dp, m->points), st = ReadDataset(f, "times", 1, dt, m->times), sd = ReadDataset(f, "displacement", 3, dd, m->disp);
      int                  smk = ReadDataset(f, "mask", 2, dmk, mask), ssg = ReadDataset(f, "sigma", 2, dsg, sigma);
      std::vector<hsize_t> dn;
      if (sp != 0 || ReadDataset(f, "normals", 2, dn, m->normals) != 0 || dn[0] != dp[0] || dn[1] != dp[1]) m->normals.clear();
      m->hasSigma              = ssg == 0;
      H5Fclose(f);
      if (sp == 3 || st == 3 || sd == 3) snprintf(msg, sizeof(msg), "%s: points, times and displacement must be numeric datasets", path.c_str());
      else if (sp || st || sd)
        snprintf(msg, sizeof(msg), "%s: need datasets points (Np x d), times (Nt), displacement (Nt x Np x d)%s%s%s", path.c_str(), sp ? " [points missing or not 2-D]" : "", st ? " [times missing or not 1-D]" : "",
                 sd ? " [displacement missing or not 3-D]" : "");
      else {
        m->np = (PetscInt)dp[0];
        m->nt = (PetscInt)dt[0];
        if ((PetscInt)dp[1] != dim) snprintf(msg, sizeof(msg), "%s: points are %d-D, the mesh is %d-D", path.c_str(), (int)dp[1], (int)dim);
        else if (dd[0] != dt[0] || dd[1] != dp[0] || (PetscInt)dd[2] != dim)
          snprintf(msg, sizeof(msg), "%s: displacement is %dx%dx%d, expected %dx%dx%d (times x points x dim)", path.c_str(), (int)dd[0], (int)dd[1], (int)dd[2], (int)m->nt, (int)m->np, (int)dim);
        else if (m->np == 0 || m->nt == 0) snprintf(msg, sizeof(msg), "%s: no points or no times", path.c_str());
        else if ((smk != 1 && (smk || dmk[0] != dt[0] || dmk[1] != dp[0])) || (ssg != 1 && (ssg || dsg[0] != dt[0] || dsg[1] != dp[0])))
          snprintf(msg, sizeof(msg), "%s: mask and sigma must be Nt x Np (%d x %d)", path.c_str(), (int)m->nt, (int)m->np);
        else {
          for (size_t i = 0; i < m->points.size() && !msg[0]; ++i)
            if (!std::isfinite(m->points[i])) snprintf(msg, sizeof(msg), "%s: points[%d] is not finite", path.c_str(), (int)(i / dim));
          for (PetscInt k = 0; k < m->nt && !msg[0]; ++k) {
            if (!std::isfinite(m->times[k])) snprintf(msg, sizeof(msg), "%s: times[%d] is not finite", path.c_str(), (int)k);
            else if (m->times[k] <= 0 || m->times[k] > T * (1 + 1e-12)) snprintf(msg, sizeof(msg), "%s: times[%d] = %g lies outside the run (0, T = %g]", path.c_str(), (int)k, m->times[k], (double)T);
            else if (k && m->times[k] <= m->times[k - 1]) snprintf(msg, sizeof(msg), "%s: times must increase (times[%d] = %g)", path.c_str(), (int)k, m->times[k]);
          }
          m->weight.assign(m->nt * m->np, 1.0);
          for (PetscInt k = 0; k < m->nt && !msg[0]; ++k)
            for (PetscInt i = 0; i < m->np && !msg[0]; ++i) {
              const size_t ki = k * m->np + i;
              if (!mask.empty()) {
                if (!(mask[ki] == 0 || mask[ki] == 1)) snprintf(msg, sizeof(msg), "%s: mask[%d][%d] = %g (must be 0 or 1)", path.c_str(), (int)k, (int)i, mask[ki]);
                m->weight[ki] = mask[ki];
              }
              if (!sigma.empty() && m->weight[ki] > 0) {
                if (!(std::isfinite(sigma[ki]) && sigma[ki] > 0)) snprintf(msg, sizeof(msg), "%s: sigma[%d][%d] = %g (must be positive)", path.c_str(), (int)k, (int)i, sigma[ki]);
                else m->weight[ki] /= sigma[ki] * sigma[ki];
              }
              for (PetscInt c = 0; c < dim && !msg[0] && m->weight[ki] > 0; ++c)
                if (!std::isfinite(m->disp[ki * dim + c])) snprintf(msg, sizeof(msg), "%s: displacement[%d][%d] is not finite (NaN/Inf; mask it out instead)", path.c_str(), (int)k, (int)i);
              if (m->weight[ki] == 0)
                for (PetscInt c = 0; c < dim; ++c) m->disp[ki * dim + c] = 0.0; // masked: its value must not reach the misfit (0·NaN)
            }
        }
      }
    }
  }
  PetscCallMPI(MPI_Bcast(msg, sizeof(msg), MPI_CHAR, 0, comm));
  PetscCheck(!msg[0], comm, PETSC_ERR_USER_INPUT, "%s", msg);
  PetscInt sz[3] = {m->np, m->nt, m->hasSigma ? 1 : 0};
  PetscCallMPI(MPI_Bcast(sz, 3, MPIU_INT, 0, comm));
  m->np = sz[0], m->nt = sz[1], m->hasSigma = sz[2] != 0;
  m->points.resize(m->np * dim);
  m->times.resize(m->nt);
  m->disp.resize(m->nt * m->np * dim);
  m->weight.resize(m->nt * m->np);
  PetscCallMPI(MPI_Bcast(m->points.data(), (int)m->points.size(), MPI_DOUBLE, 0, comm));
  PetscCallMPI(MPI_Bcast(m->times.data(), (int)m->times.size(), MPI_DOUBLE, 0, comm));
  PetscCallMPI(MPI_Bcast(m->disp.data(), (int)m->disp.size(), MPI_DOUBLE, 0, comm));
  PetscCallMPI(MPI_Bcast(m->weight.data(), (int)m->weight.size(), MPI_DOUBLE, 0, comm));
  PetscFunctionReturn(0);
}

PetscErrorCode ObservationOperator::CreateObservationVec(Vec *v) const
{
  PetscFunctionBeginUser;
  PetscCall(MatCreateVecs(Bw_, NULL, v));
  PetscFunctionReturn(0);
}

PetscErrorCode ObservationOperator::Setup(Discretization &disc, const Measurements &m)
{
  DM           dm  = disc.dm;
  MPI_Comm     comm = PetscObjectComm((PetscObject)dm);
  const PetscInt dim = disc.dim, np = m.np;
  PetscMPIInt  rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  // locate all points among the local cells
  std::vector<PetscInt> cellOf(np, -1);
  {
    Vec          pv;
    PetscSF      cellSF = NULL;
    PetscScalar *a;
    PetscCall(VecCreateSeq(PETSC_COMM_SELF, np * dim, &pv));
    PetscCall(VecSetBlockSize(pv, dim));
    PetscCall(VecGetArray(pv, &a));
    for (PetscInt i = 0; i < np * dim; ++i) a[i] = m.points[i];
    PetscCall(VecRestoreArray(pv, &a));
    PetscCall(DMLocatePoints(dm, pv, DM_POINTLOCATION_REMOVE, &cellSF)); // leaves = found points only
    const PetscSFNode *cells;
    const PetscInt    *found;
    PetscInt           nfound;
    PetscCall(PetscSFGetGraph(cellSF, NULL, &nfound, &found, &cells));
    for (PetscInt j = 0; j < nfound; ++j) {
      const PetscInt i = found ? found[j] : j;
      if (cells[j].index >= 0) cellOf[i] = cells[j].index;
    }
    PetscCall(PetscSFDestroy(&cellSF));
    PetscCall(VecDestroy(&pv));
  }
  // each point is owned by the lowest rank that found it
  std::vector<PetscMPIInt> mine(np), owner(np);
  for (PetscInt i = 0; i < np; ++i) mine[i] = cellOf[i] >= 0 ? rank : PETSC_MPI_INT_MAX;
  PetscCallMPI(MPIU_Allreduce(mine.data(), owner.data(), (PetscMPIInt)np, MPI_INT, MPI_MIN, comm));
  // points on a face between ranks can be missed by both (rounding in the inside test): take the
  // local cell with the smallest barycentric violation, the best over ranks, if it is ~0
  {
    PetscInt cStart, cEnd;
    PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
    for (PetscInt i = 0; i < np; ++i) {
      if (owner[i] != PETSC_MPI_INT_MAX) continue;
      struct {
        double v;
        int    r;
      } best = {1e300, rank}, gbest;
      PetscInt bestCell = -1;
      for (PetscInt c = cStart; c < cEnd; ++c) {
        PetscReal ref[3], lam0 = 1, viol = 0;
        PetscCall(DMPlexCoordinatesToReference(dm, c, 1, &m.points[i * dim], ref));
        for (PetscInt d = 0; d < dim; ++d) {
          const PetscReal l = 0.5 * (ref[d] + 1);
          lam0 -= l;
          viol = PetscMax(viol, -l);
        }
        viol = PetscMax(viol, -lam0);
        if (viol < best.v) best.v = viol, bestCell = c;
      }
      PetscCallMPI(MPIU_Allreduce(&best, &gbest, 1, MPI_DOUBLE_INT, MPI_MINLOC, comm));
      if (gbest.v < 1e-8) {
        owner[i] = gbest.r;
        if (gbest.r == rank) cellOf[i] = bestCell;
      }
    }
  }
  // B_w: P2 basis of the velocity at the point, wall dofs only
  PetscInt nLoc;
  {
    Vec g;
    PetscCall(DMGetGlobalVector(dm, &g));
    PetscCall(VecGetLocalSize(g, &nLoc));
    PetscCall(DMRestoreGlobalVector(dm, &g));
  }
  PetscCall(MatCreateAIJ(comm, rank ? 0 : np * dim, nLoc, np * dim, PETSC_DETERMINE, 0, NULL, 0, NULL, Bw_.out()));
  PetscCall(MatSetOption(Bw_, MAT_NEW_NONZERO_ALLOCATION_ERR, PETSC_FALSE));
  PetscCall(MatSetUp(Bw_));
  PetscSection ls, gs, vs;
  PetscFE      fe;
  PetscInt     Nb;
  PetscCall(DMGetLocalSection(dm, &ls));
  PetscCall(DMGetGlobalSection(dm, &gs));
  PetscCall(DMGetLocalSection(disc.dmVec, &vs));
  PetscCall(DMGetField(dm, 0, NULL, (PetscObject *)&fe));
  PetscCall(PetscFEGetDimension(fe, &Nb));
  const PetscScalar *wm;
  PetscCall(VecGetArrayRead(disc.wallMaskLoc, &wm));
  // the basis at x in the cell: its wall entries of row block i of B_w, and the fraction of its
  // weight on wall dofs (1: the point moves with the wall)
  struct Entry {
    PetscInt  row, col;
    PetscReal v;
  };
  auto basisAt = [&](PetscInt i, PetscInt cell, const PetscReal *x, std::vector<Entry> &entries, PetscReal *wallFraction) -> PetscErrorCode {
    PetscReal       ref[3];
    PetscTabulation T;
    PetscInt       *idx = NULL, nidx, offsets[3];
    PetscFunctionBeginUser;
    PetscCall(DMPlexCoordinatesToReference(dm, cell, 1, x, ref));
    PetscCall(PetscFECreateTabulation(fe, 1, 1, ref, 0, &T));
    PetscCall(DMPlexGetClosureIndices(dm, ls, gs, cell, PETSC_TRUE, &nidx, &idx, offsets, NULL));
    // wall flag per closure dof of field 0, in closure order
    std::vector<char> wallDof;
    {
      PetscInt *cl = NULL, ncl;
      PetscCall(DMPlexGetTransitiveClosure(dm, cell, PETSC_TRUE, &ncl, &cl));
      for (PetscInt j = 0; j < ncl; ++j) {
        PetscInt dof, off;
        PetscCall(PetscSectionGetFieldDof(ls, cl[2 * j], 0, &dof));
        PetscCall(PetscSectionGetOffset(vs, cl[2 * j], &off));
        for (PetscInt k = 0; k < dof; ++k) wallDof.push_back(PetscRealPart(wm[off]) > 0.5);
      }
      PetscCall(DMPlexRestoreTransitiveClosure(dm, cell, PETSC_TRUE, &ncl, &cl));
    }
    PetscCheck((PetscInt)wallDof.size() == Nb && offsets[1] - offsets[0] == Nb, PETSC_COMM_SELF, PETSC_ERR_PLIB, "closure layout mismatch");
    PetscReal onWall = 0, total = 0;
    entries.clear();
    for (PetscInt c = 0; c < dim; ++c) {
      const PetscInt row = i * dim + c;
      for (PetscInt b = 0; b < Nb; ++b) {
        const PetscReal v = T->T[0][b * dim + c];
        total += PetscAbsReal(v);
        if (!wallDof[b]) continue;
        onWall += PetscAbsReal(v);
        const PetscInt col = idx[offsets[0] + b];
        if (col < 0 || v == 0.0) continue; // constrained (clamped: zero velocity)
        entries.push_back({row, col, v});
      }
    }
    *wallFraction = total > 0 ? onWall / total : 0;
    PetscCall(DMPlexRestoreClosureIndices(dm, ls, gs, cell, PETSC_TRUE, &nidx, &idx, offsets, NULL));
    PetscCall(PetscTabulationDestroy(&T));
    PetscFunctionReturn(0);
  };
  // A point in the lumen or just outside the mesh (a segmented or image point scatters about Σ;
  // a chord of a coarser Σ passes inside a finer one's vertex) is observed at its nearest point
  // of Σ, if that is within -obs_projection_tol times the nearest interface facet's size (0: refuse
  // it, as before); farther, it is refused with its distance (wrong units or registration).
  PetscReal tol = 0.5;
  PetscCall(PetscOptionsGetReal(NULL, NULL, "-obs_projection_tol", &tol, NULL));
  PetscCheck(tol >= 0 && std::isfinite(tol), comm, PETSC_ERR_USER_INPUT, "-obs_projection_tol must be >= 0 (a fraction of the interface facet size; 0: refuse points off the wall), got %g", (double)tol);
  std::vector<PetscReal> x(m.points.begin(), m.points.end()); // where each point is observed
  std::vector<int>       off(np, 0), offAll(np);
  std::vector<Entry>     entries;
  auto insert = [&]() -> PetscErrorCode {
    PetscFunctionBeginUser;
    for (const Entry &e : entries) PetscCall(MatSetValue(Bw_, e.row, e.col, e.v, ADD_VALUES));
    PetscFunctionReturn(0);
  };
  for (PetscInt i = 0; i < np; ++i) { // the points on the wall go in now, the others after their projection
    PetscReal frac = 0;
    if (owner[i] == rank) PetscCall(basisAt(i, cellOf[i], &x[i * dim], entries, &frac));
    off[i] = owner[i] == PETSC_MPI_INT_MAX || (owner[i] == rank && frac < 1 - 1e-6);
    if (owner[i] == rank && !off[i]) PetscCall(insert());
  }
  PetscCallMPI(MPIU_Allreduce(off.data(), offAll.data(), (PetscMPIInt)np, MPI_INT, MPI_MAX, comm));
  std::vector<PetscInt> offPts;
  for (PetscInt i = 0; i < np; ++i)
    if (offAll[i]) offPts.push_back(i);
  if (!offPts.empty()) {
    // the nearest point on this rank's Σ facets (closest point of a segment or triangle)
    const size_t           K = offPts.size();
    std::vector<PetscReal> bestD(K, PETSC_MAX_REAL), bestX(K * dim), bestSize(K, 0);
    std::vector<PetscInt>  bestCell(K, -1);
    DM                 cdm;
    PetscSection       csec;
    Vec                coords;
    const PetscScalar *xc;
    PetscInt           vStart, vEnd;
    PetscCall(DMGetCoordinateDM(dm, &cdm));
    PetscCall(DMGetLocalSection(cdm, &csec));
    PetscCall(DMGetCoordinatesLocal(dm, &coords));
    PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
    PetscCall(VecGetArrayRead(coords, &xc));
    PetscCall(ForEachLabelFace(dm, disc.interface, [&](PetscInt f) -> PetscErrorCode {
      PetscInt *cl = NULL, ncl, ns;
      PetscReal V[3][3] = {{0}}, size = 0;
      int       nv = 0;
      const PetscInt *supp;
      PetscFunctionBeginUser;
      PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
      for (PetscInt j = 0; j < ncl && nv < 3; ++j) {
        const PetscInt p = cl[2 * j];
        if (p < vStart || p >= vEnd) continue;
        PetscInt coff;
        PetscCall(PetscSectionGetOffset(csec, p, &coff));
        for (PetscInt d = 0; d < dim; ++d) V[nv][d] = PetscRealPart(xc[coff + d]);
        ++nv;
      }
      PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
      PetscCall(DMPlexGetSupportSize(dm, f, &ns));
      PetscCall(DMPlexGetSupport(dm, f, &supp));
      if (ns < 1 || nv != dim) PetscFunctionReturn(0);
      for (int a = 0; a < nv; ++a)
        for (int b = a + 1; b < nv; ++b) size = PetscMax(size, Distance(V[a], V[b], dim));
      for (size_t q = 0; q < K; ++q) {
        PetscReal y[3];
        ClosestPointOnSimplex(&x[offPts[q] * dim], V, nv, dim, y);
        const PetscReal d = Distance(&x[offPts[q] * dim], y, dim);
        if (d < bestD[q]) {
          bestD[q] = d, bestSize[q] = size, bestCell[q] = supp[0];
          for (PetscInt c = 0; c < dim; ++c) bestX[q * dim + c] = y[c];
        }
      }
      PetscFunctionReturn(0);
    }));
    PetscCall(VecRestoreArrayRead(coords, &xc));
    struct DistRank {
      double v;
      int    r;
    };
    std::vector<DistRank> loc(K), glob(K);
    for (size_t q = 0; q < K; ++q) loc[q] = {(double)bestD[q], (int)rank};
    PetscCallMPI(MPIU_Allreduce(loc.data(), glob.data(), (PetscMPIInt)K, MPI_DOUBLE_INT, MPI_MINLOC, comm));
    std::vector<PetscReal> size(K), gsizes(K);
    for (size_t q = 0; q < K; ++q) size[q] = glob[q].r == rank ? bestSize[q] : 0;
    PetscCallMPI(MPIU_Allreduce(size.data(), gsizes.data(), (PetscMPIInt)K, MPIU_REAL, MPI_MAX, comm));
    PetscReal worst = 0;
    for (size_t q = 0; q < K; ++q) {
      const PetscInt  i = offPts[q];
      const DistRank  g = glob[q];
      const PetscReal gsize = gsizes[q];
      PetscCheck(g.v <= tol * gsize, comm, PETSC_ERR_USER_INPUT, "%s: point %d (%g, %g%s) is not on the wall: %g from the interface (more than -obs_projection_tol %g x its facet size %g: wrong units or registration?)", m.path.c_str(), (int)i,
                 m.points[i * dim], m.points[i * dim + 1], dim > 2 ? ", ..." : "", g.v, (double)tol, (double)gsize);
      owner[i] = g.r, cellOf[i] = g.r == rank ? bestCell[q] : -1;
      if (g.r == rank)
        for (PetscInt c = 0; c < dim; ++c) x[i * dim + c] = bestX[q * dim + c];
      worst = PetscMax(worst, (PetscReal)g.v);
    }
    PetscCall(PetscPrintf(comm, "ifsi: %s: %d of %d observation points lie off the wall (in the lumen or outside the mesh) by at most %.3g: each is observed at its nearest point of the interface\n", m.path.c_str(), (int)K, (int)np, (double)worst));
  }
  int badLocal = -1, bad; // (checked on every rank before the collective assembly)
  for (PetscInt i = 0; i < np; ++i) {
    if (!offAll[i] || owner[i] != rank) continue;
    PetscReal frac;
    PetscCall(basisAt(i, cellOf[i], &x[i * dim], entries, &frac));
    if (frac < 1 - 1e-6 && badLocal < 0) badLocal = (int)i;
    PetscCall(insert());
  }
  PetscCall(VecRestoreArrayRead(disc.wallMaskLoc, &wm));
  PetscCallMPI(MPIU_Allreduce(&badLocal, &bad, 1, MPI_INT, MPI_MAX, comm));
  PetscCheck(bad < 0, comm, PETSC_ERR_USER_INPUT, "%s: point %d: its nearest interface facet is not in the wall's closure (a mislabelled interface?)", m.path.c_str(), bad);
  PetscCall(MatAssemblyBegin(Bw_, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(Bw_, MAT_FINAL_ASSEMBLY));
  PetscFunctionReturn(0);
}

} // namespace ifsi
