#include "ifsi/wall_shear_stress.hpp"

#include "ifsi/kernels/fsi.hpp"
#include "ifsi/mesh.hpp"

#include <cmath>
#include <set>

namespace ifsi {

namespace {
// ∇_X of every basis function of fe at the reference points ref (np of them) in a cell with the
// affine map's invJ: out[((p Nb + b) Nc + c) dim + d]
PetscErrorCode BasisGradients(PetscFE fe, PetscInt dim, PetscInt np, const PetscReal *ref, const PetscReal *invJ, PetscInt *Nb, std::vector<PetscReal> &out)
{
  PetscTabulation T;
  PetscInt        Nc;
  PetscFunctionBeginUser;
  PetscCall(PetscFEGetDimension(fe, Nb));
  PetscCall(PetscFEGetNumComponents(fe, &Nc));
  PetscCheck(Nc == dim, PETSC_COMM_SELF, PETSC_ERR_PLIB, "wall shear stress: a vector field of %d components expected, %d found", (int)dim, (int)Nc);
  PetscCall(PetscFECreateTabulation(fe, 1, np, ref, 1, &T));
  out.assign((size_t)np * *Nb * Nc * dim, 0.0);
  for (PetscInt p = 0; p < np; ++p)
    for (PetscInt b = 0; b < *Nb; ++b)
      for (PetscInt c = 0; c < Nc; ++c)
        for (PetscInt d = 0; d < dim; ++d) {
          PetscReal g = 0;
          for (PetscInt e = 0; e < dim; ++e) g += T->T[1][((p * *Nb + b) * Nc + c) * dim + e] * invJ[e * dim + d];
          out[((p * *Nb + b) * Nc + c) * dim + d] = g;
        }
  PetscCall(PetscTabulationDestroy(&T));
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode WallShearStress::Setup(const Discretization &disc, PetscReal mu, DM dmOut)
{
  DM           dm = disc.dm, cdm;
  const PetscInt dim = disc.dim;
  PetscSection outSec, csec;
  Vec          coords;
  PetscSF      sf;
  PetscInt     nLeaves, vStart, vEnd;
  const PetscInt *leaves;
  PetscObject  feW, feD;
  std::set<PetscInt> ghosts;
  PetscFunctionBeginUser;
  disc_ = &disc, mu_ = mu, dmOut_ = dmOut;
  faces_.clear();
  PetscCall(DMGetField(dm, 0, NULL, &feW));
  PetscCall(DMGetField(disc.dmVec, 0, NULL, &feD));
  PetscCall(DMGetLocalSection(dmOut, &outSec));
  PetscCall(DMGetCoordinateDM(dm, &cdm));
  PetscCall(DMGetLocalSection(cdm, &csec));
  PetscCall(DMGetCoordinatesLocal(dm, &coords));
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  PetscCall(DMGetPointSF(dm, &sf));
  PetscCall(PetscSFGetGraph(sf, NULL, &nLeaves, &leaves, NULL));
  for (PetscInt i = 0; i < nLeaves; ++i) ghosts.insert(leaves ? leaves[i] : i);
  const PetscScalar *xc;
  PetscCall(VecGetArrayRead(coords, &xc));
  PetscCall(ForEachLabelFace(dm, disc.interface, [&](PetscInt f) -> PetscErrorCode {
    const PetscInt *supp;
    PetscInt        ns, cell = -1;
    PetscFunctionBeginUser;
    PetscCall(DMPlexGetSupportSize(dm, f, &ns));
    PetscCall(DMPlexGetSupport(dm, f, &supp));
    for (PetscInt s = 0; s < ns; ++s) {
      PetscInt v;
      PetscCall(DMLabelGetValue(disc.fluid.label, supp[s], &v));
      if (v == disc.fluid.value && !ghosts.count(supp[s])) cell = supp[s];
    }
    if (cell < 0) PetscFunctionReturn(0); // its fluid cell is another rank's
    Face      fc;
    PetscReal fcen[3] = {0, 0, 0}, ccen[3] = {0, 0, 0}, vol, v0[3], J[9], invJ[9], detJ, nn = 0, s = 0;
    fc.cell = cell;
    PetscCall(DMPlexComputeCellGeometryFVM(dm, f, &fc.area, fcen, fc.N));
    PetscCall(DMPlexComputeCellGeometryFVM(dm, cell, &vol, ccen, NULL));
    for (PetscInt d = 0; d < dim; ++d) nn += fc.N[d] * fc.N[d], s += fc.N[d] * (fcen[d] - ccen[d]);
    for (PetscInt d = 0; d < dim; ++d) fc.N[d] *= (s < 0 ? -1 : 1) / std::sqrt(nn);
    // the face's vertices, their coordinates and reference points in the cell
    PetscInt *cl = NULL, ncl;
    std::vector<PetscReal> X, ref;
    PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl; ++j) {
      const PetscInt p = cl[2 * j];
      if (p < vStart || p >= vEnd) continue;
      PetscInt off, coff;
      PetscCall(PetscSectionGetOffset(outSec, p, &off));
      PetscCall(PetscSectionGetOffset(csec, p, &coff));
      for (PetscInt d = 0; d < dim; ++d) X.push_back(PetscRealPart(xc[coff + d]));
      fc.outOff.push_back(off);
    }
    PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    const PetscInt nv = (PetscInt)fc.outOff.size();
    ref.resize((size_t)nv * dim);
    PetscCall(DMPlexComputeCellGeometryAffineFEM(dm, cell, v0, J, invJ, &detJ));
    PetscCall(ReferenceCoordinates(dm, cell, nv, X.data(), ref.data()));
    PetscCall(BasisGradients((PetscFE)feW, dim, nv, ref.data(), invJ, &nbW_, fc.gradW));
    PetscCall(BasisGradients((PetscFE)feD, dim, nv, ref.data(), invJ, &nbD_, fc.gradD));
    faces_.push_back(std::move(fc));
    PetscFunctionReturn(0);
  }));
  PetscCall(VecRestoreArrayRead(coords, &xc));
  PetscCall(DMCreateLocalVector(dmOut, sumLoc_.out()));
  PetscCall(VecDuplicate(sumLoc_, wgtLoc_.out()));
  PetscCall(DMCreateGlobalVector(dmOut, wgt_.out()));
  PetscFunctionReturn(0);
}

PetscErrorCode WallShearStress::Compute(Vec wLoc, Vec dLoc, Vec out)
{
  const PetscInt dim = disc_->dim;
  PetscSection   sW, sD;
  PetscScalar   *sum, *wgt;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(disc_->dm, &sW));
  PetscCall(DMGetLocalSection(disc_->dmVec, &sD));
  PetscCall(VecZeroEntries(sumLoc_));
  PetscCall(VecZeroEntries(wgtLoc_));
  PetscCall(VecGetArray(sumLoc_, &sum));
  PetscCall(VecGetArray(wgtLoc_, &wgt));
  for (const Face &fc : faces_) {
    PetscScalar *w = NULL, *dd = NULL;
    PetscInt     nw, nd;
    PetscCall(DMPlexVecGetClosure(disc_->dm, sW, wLoc, fc.cell, &nw, &w)); // field 0 (w) first
    PetscCall(DMPlexVecGetClosure(disc_->dmVec, sD, dLoc, fc.cell, &nd, &dd));
    PetscCheck(nw >= nbW_ && nd == nbD_, PETSC_COMM_SELF, PETSC_ERR_PLIB, "wall shear stress: closure layout mismatch");
    for (size_t v = 0; v < fc.outOff.size(); ++v) {
      PetscScalar    Gu[9] = {0}, Gd[9] = {0};
      PetscReal      gu[9], n[3] = {0}, nn = 0, t[3] = {0}, tn = 0;
      kernels::AleMap m;
      for (PetscInt b = 0; b < nbW_; ++b)
        for (PetscInt c = 0; c < dim; ++c)
          for (PetscInt d = 0; d < dim; ++d) Gu[c * dim + d] += w[b] * fc.gradW[((v * nbW_ + b) * dim + c) * dim + d];
      for (PetscInt b = 0; b < nbD_; ++b)
        for (PetscInt c = 0; c < dim; ++c)
          for (PetscInt d = 0; d < dim; ++d) Gd[c * dim + d] += dd[b] * fc.gradD[((v * nbD_ + b) * dim + c) * dim + d];
      kernels::MakeAleMap(dim, Gd, m); // F = I + ∇_X d and F⁻¹, as in the step's kernels
      kernels::PhysGrad(dim, Gu, m, gu); // ∇_x u = ∇_X u F⁻¹
      for (PetscInt c = 0; c < dim; ++c) // n ∝ F⁻ᵀ N (Nanson)
        for (PetscInt d = 0; d < dim; ++d) n[c] += m.Finv[d * dim + c] * fc.N[d];
      for (PetscInt c = 0; c < dim; ++c) nn += n[c] * n[c];
      for (PetscInt c = 0; c < dim; ++c) n[c] /= std::sqrt(nn);
      for (PetscInt c = 0; c < dim; ++c)
        for (PetscInt d = 0; d < dim; ++d) t[c] += mu_ * (gu[c * dim + d] + gu[d * dim + c]) * n[d];
      for (PetscInt c = 0; c < dim; ++c) tn += t[c] * n[c];
      for (PetscInt c = 0; c < dim; ++c) {
        sum[fc.outOff[v] + c] += -(t[c] - tn * n[c]) * fc.area; // on the wall: minus the fluid's traction
        wgt[fc.outOff[v] + c] += fc.area;
      }
    }
    PetscCall(DMPlexVecRestoreClosure(disc_->dm, sW, wLoc, fc.cell, &nw, &w));
    PetscCall(DMPlexVecRestoreClosure(disc_->dmVec, sD, dLoc, fc.cell, &nd, &dd));
  }
  PetscCall(VecRestoreArray(sumLoc_, &sum));
  PetscCall(VecRestoreArray(wgtLoc_, &wgt));
  PetscCall(VecZeroEntries(out));
  PetscCall(VecZeroEntries(wgt_));
  PetscCall(DMLocalToGlobal(dmOut_, sumLoc_, ADD_VALUES, out));
  PetscCall(DMLocalToGlobal(dmOut_, wgtLoc_, ADD_VALUES, wgt_));
  {
    PetscScalar       *o;
    const PetscScalar *g;
    PetscInt           n;
    PetscCall(VecGetLocalSize(out, &n));
    PetscCall(VecGetArray(out, &o));
    PetscCall(VecGetArrayRead(wgt_, &g));
    for (PetscInt i = 0; i < n; ++i)
      if (PetscRealPart(g[i]) > 0) o[i] /= g[i];
    PetscCall(VecRestoreArrayRead(wgt_, &g));
    PetscCall(VecRestoreArray(out, &o));
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
