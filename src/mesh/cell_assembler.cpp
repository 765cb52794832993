#include "ifsi/cell_assembler.hpp"

#include "ifsi/mesh.hpp"
#include "ifsi/petsc_handle.hpp"

#include <petscdmfield.h>

#include <algorithm>
#include <cmath>

namespace ifsi {

namespace {

// Local offsets of a cell's closure in PETSc's closure order: the closure of a local vector
// whose entry i holds i (so the order is DMPlexVecGetClosure's, whatever the section).
PetscErrorCode ClosureOffsets(DM dm, Vec idxLoc, PetscInt cell, PetscInt expect, PetscInt *out)
{
  PetscSection s;
  PetscScalar *v = NULL;
  PetscInt     n = 0;
  PetscFunctionBeginUser;
  PetscCall(DMGetLocalSection(dm, &s));
  PetscCall(DMPlexVecGetClosure(dm, s, idxLoc, cell, &n, &v));
  PetscCheck(n == expect, PETSC_COMM_SELF, PETSC_ERR_PLIB, "cell %d: closure of %d dofs, the discretisation has %d", (int)cell, (int)n, (int)expect);
  for (PetscInt i = 0; i < n; ++i) out[i] = (PetscInt)std::lround(PetscRealPart(v[i]));
  PetscCall(DMPlexVecRestoreClosure(dm, s, idxLoc, cell, &n, &v));
  PetscFunctionReturn(0);
}

PetscErrorCode IndexVector(DM dm, Vec *v)
{
  PetscScalar *a;
  PetscInt     n;
  PetscFunctionBeginUser;
  PetscCall(DMCreateLocalVector(dm, v));
  PetscCall(VecGetLocalSize(*v, &n));
  PetscCall(VecGetArray(*v, &a));
  for (PetscInt i = 0; i < n; ++i) a[i] = (PetscScalar)i;
  PetscCall(VecRestoreArray(*v, &a));
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode ReadAssemblyKind(MPI_Comm comm, bool *reference)
{
  const char *kinds[] = {"fast", "petscfe"};
  PetscInt    kind    = 0;
  PetscFunctionBeginUser;
  PetscOptionsBegin(comm, NULL, "Assembly", "ifsi");
  PetscCall(PetscOptionsEList("-assembly", "volume terms: the cell assembler (fast) or PetscFE's (petscfe, the reference)", "", kinds, 2, kinds[kind], &kind, NULL));
  PetscOptionsEnd();
  *reference = kind == 1;
  PetscFunctionReturn(0);
}

PetscErrorCode RelativeDifference(Mat A, Mat B, PetscReal *rel)
{
  PetscReal nd, nr;
  PetscFunctionBeginUser;
  PetscCall(MatNorm(B, NORM_FROBENIUS, &nr));
  PetscCall(MatAXPY(A, -1.0, B, SAME_NONZERO_PATTERN));
  PetscCall(MatNorm(A, NORM_FROBENIUS, &nd));
  *rel = nr > 0 ? nd / nr : nd;
  PetscFunctionReturn(0);
}

PetscErrorCode CellAssembler::TabulateFields(PetscDS ds, PetscTabulation *T, PetscInt r, std::vector<ScalarSet> &sets, std::vector<Basis> &out)
{
  PetscInt Nf;
  PetscFunctionBeginUser;
  PetscCall(PetscDSGetNumFields(ds, &Nf));
  out.assign(Nf, Basis());
  for (PetscInt f = 0; f < Nf; ++f) {
    Basis         &b  = out[f];
    const PetscInt Np = T[f]->Np;
    PetscCall(PetscDSGetFieldOffset(ds, f, &b.off));
    b.Nb = T[f]->Nb, b.Nc = T[f]->Nc;
    PetscCheck(Np == T[0]->Np && r < T[f]->Nr && T[f]->cdim == dim_, PETSC_COMM_SELF, PETSC_ERR_SUP, "field %d: tabulated at %d points, field 0 at %d (every field must share one rule)", (int)f, (int)Np, (int)T[0]->Np);
    PetscCheck(b.Nb % b.Nc == 0, PETSC_COMM_SELF, PETSC_ERR_SUP, "field %d: %d basis functions for %d components (not a blocked Lagrange basis)", (int)f, (int)b.Nb, (int)b.Nc);
    const PetscReal *B = T[f]->T[0] + r * Np * b.Nb * b.Nc, *D = T[f]->T[1] + r * Np * b.Nb * b.Nc * dim_;
    const PetscInt   n = b.Nb / b.Nc;
    // a blocked basis: function i = (node i / Nc, component i % Nc), the same scalar function in
    // every component, zero in the others (checked: the contraction relies on it)
    auto at = [&](PetscInt q, PetscInt i, PetscInt c) { return (q * b.Nb + i) * b.Nc + c; };
    b.comp.resize(b.Nb), b.node.resize(b.Nb);
    for (PetscInt i = 0; i < b.Nb; ++i) b.comp[i] = i % b.Nc, b.node[i] = i / b.Nc;
    for (PetscInt q = 0; q < Np; ++q)
      for (PetscInt i = 0; i < b.Nb; ++i)
        for (PetscInt c = 0; c < b.Nc; ++c) {
          const PetscInt k = at(q, i, c), k0 = at(q, b.node[i] * b.Nc, 0);
          // (to round-off: PETSc computes each component's functions from the full vector space)
          auto           same = [](PetscReal x, PetscReal y) { return PetscAbsReal(x - y) <= 1e-12 * (1.0 + PetscAbsReal(y)); };
          bool           ok   = same(B[k], c == b.comp[i] ? B[k0] : 0.0);
          for (PetscInt e = 0; e < dim_; ++e) ok = ok && same(D[k * dim_ + e], c == b.comp[i] ? D[k0 * dim_ + e] : 0.0);
          PetscCheck(ok, PETSC_COMM_SELF, PETSC_ERR_SUP, "field %d: basis function %d is not component %d of a scalar Lagrange function", (int)f, (int)i, (int)b.comp[i]);
        }
    ScalarSet sc;
    sc.n = n;
    sc.B.resize(Np * n), sc.D.resize(Np * n * dim_);
    for (PetscInt q = 0; q < Np; ++q)
      for (PetscInt v = 0; v < n; ++v) {
        const PetscInt k = at(q, v * b.Nc, 0);
        sc.B[q * n + v]  = B[k];
        for (PetscInt e = 0; e < dim_; ++e) sc.D[(q * n + v) * dim_ + e] = D[k * dim_ + e];
      }
    b.set = -1;
    for (size_t k = 0; k < sets.size() && b.set < 0; ++k)
      if (sets[k].n == n && sets[k].B == sc.B && sets[k].D == sc.D) b.set = (PetscInt)k;
    if (b.set < 0) {
      sc.dpOff = sets.empty() ? 0 : sets.back().dpOff + sets.back().n * dim_;
      b.set    = (PetscInt)sets.size();
      sets.push_back(std::move(sc));
    }
  }
  PetscFunctionReturn(0);
}

void CellAssembler::PhysicalDerivatives(const std::vector<ScalarSet> &sets, PetscInt q, const PetscReal invJ[])
{
  const PetscInt dim = dim_;
  // ∂φ/∂x_d = Σ_e ∂φ/∂ξ_e invJ_ed
  for (const ScalarSet &sc : sets)
    for (PetscInt v = 0; v < sc.n; ++v) {
      const PetscReal *Dr = &sc.D[(q * sc.n + v) * dim];
      for (PetscInt d = 0; d < dim; ++d) {
        PetscReal t = 0;
        for (PetscInt e = 0; e < dim; ++e) t += Dr[e] * invJ[e * dim + d];
        Dp_[sc.dpOff + v * dim + d] = t;
      }
    }
}

void CellAssembler::Jets(const std::vector<ScalarSet> &sets, PetscInt q, const std::vector<Basis> &bases, const std::vector<PetscScalar> &coef, const std::vector<PetscInt> &off, unsigned gradMask, std::vector<PetscScalar> &val, std::vector<PetscScalar> &grad) const
{
  const PetscInt dim = dim_;
  std::fill(val.begin(), val.end(), 0.0);
  std::fill(grad.begin(), grad.end(), 0.0);
  for (size_t fi = 0; fi < bases.size(); ++fi) {
    const Basis     &b  = bases[fi];
    const ScalarSet &sc = sets[b.set];
    const PetscReal *Bq = &sc.B[q * sc.n], *Dp = &Dp_[sc.dpOff];
    const bool       wantGrad = (gradMask >> fi) & 1u;
    for (PetscInt i = 0; i < b.Nb; ++i) {
      const PetscScalar cf = coef[b.off + i];
      const PetscInt    v = b.node[i], cc = off[fi] + b.comp[i];
      val[cc] += Bq[v] * cf;
      if (wantGrad)
        for (PetscInt d = 0; d < dim; ++d) grad[cc * dim + d] += Dp[v * dim + d] * cf;
    }
  }
}

PetscErrorCode CellAssembler::Setup(DM dm, DM dmAux, std::vector<VolumeModule> modules, std::vector<PetscInt> moduleOf)
{
  MPI_Comm        comm = PetscObjectComm((PetscObject)dm);
  PetscDS         ds, dsAux;
  PetscFE         fe;
  PetscQuadrature quad;
  const PetscReal *pts, *wts;
  PetscInt        qdim, cStart, cEnd, Nf, NfAux;
  PetscFunctionBeginUser;
  modules_ = std::move(modules);
  module_  = std::move(moduleOf);
  sets_.clear();
  faces_.clear(); // (SetupFaces after this Setup: the faces refer to its cells)
  PetscCall(DMGetDimension(dm, &dim_));
  PetscCall(DMGetDS(dm, &ds));
  PetscCall(DMGetDS(dmAux, &dsAux));
  PetscCall(PetscDSGetDiscretization(ds, 0, (PetscObject *)&fe));
  PetscCall(PetscFEGetQuadrature(fe, &quad));
  PetscCall(PetscQuadratureGetData(quad, &qdim, NULL, &Nq_, &pts, &wts));
  qpts_.assign(pts, pts + Nq_ * qdim), qw_.assign(wts, wts + Nq_);
  {
    PetscTabulation *T, *TA;
    PetscCall(PetscDSGetTabulation(ds, &T));
    PetscCall(PetscDSGetTabulation(dsAux, &TA));
    PetscCheck(T[0]->Np == Nq_ && T[0]->Nr == 1, comm, PETSC_ERR_SUP, "field 0 is tabulated at %d points, its quadrature has %d", (int)T[0]->Np, (int)Nq_);
    PetscCall(TabulateFields(ds, T, 0, sets_, fields_));
    PetscCheck(TA[0]->Np == Nq_, comm, PETSC_ERR_SUP, "the auxiliary fields are tabulated at %d points, the fields at %d", (int)TA[0]->Np, (int)Nq_);
    PetscCall(TabulateFields(dsAux, TA, 0, sets_, aux_));
  }
  PetscCall(PetscDSGetNumFields(ds, &Nf));
  PetscCall(PetscDSGetNumFields(dsAux, &NfAux));
  PetscCheck(Nf <= 2, comm, PETSC_ERR_SUP, "the cell assembler handles at most two fields");
  PetscCall(PetscDSGetTotalDimension(ds, &totDim_));
  PetscCall(PetscDSGetTotalDimension(dsAux, &totDimAux_));
  {
    PetscInt *o, *ox;
    PetscCall(PetscDSGetComponentOffsets(ds, &o));
    PetscCall(PetscDSGetComponentDerivativeOffsets(ds, &ox));
    uOff_.assign(o, o + Nf + 1), uOffx_.assign(ox, ox + Nf + 1);
    PetscCall(PetscDSGetComponentOffsets(dsAux, &o));
    PetscCall(PetscDSGetComponentDerivativeOffsets(dsAux, &ox));
    aOff_.assign(o, o + NfAux + 1), aOffx_.assign(ox, ox + NfAux + 1);
  }
  // per-cell caches
  PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
  const PetscInt nc = cEnd - cStart;
  PetscCheck((PetscInt)module_.size() == nc, PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ, "%d module indices for %d cells", (int)module_.size(), (int)nc);
  for (PetscInt m : module_) PetscCheck(m >= 0 && m < (PetscInt)modules_.size(), PETSC_COMM_SELF, PETSC_ERR_ARG_OUTOFRANGE, "module index %d of %d", (int)m, (int)modules_.size());
  geomSize_ = dim_ + 2 * dim_ * dim_ + 1;
  lidx_.resize(nc * totDim_), gidx_.resize(nc * totDim_), aidx_.resize(nc * totDimAux_), geom_.resize(nc * geomSize_);
  {
    VecHandle    idx, idxAux;
    PetscSection s, gs;
    PetscCall(IndexVector(dm, idx.out()));
    PetscCall(IndexVector(dmAux, idxAux.out()));
    PetscCall(DMGetLocalSection(dm, &s));
    PetscCall(DMGetGlobalSection(dm, &gs));
    for (PetscInt c = cStart; c < cEnd; ++c) {
      const PetscInt k = c - cStart;
      PetscInt       n, *gi = NULL;
      PetscCall(ClosureOffsets(dm, idx, c, totDim_, &lidx_[k * totDim_]));
      PetscCall(ClosureOffsets(dmAux, idxAux, c, totDimAux_, &aidx_[k * totDimAux_]));
      PetscCall(DMPlexGetClosureIndices(dm, s, gs, c, PETSC_TRUE, &n, &gi, NULL, NULL));
      PetscCheck(n == totDim_, PETSC_COMM_SELF, PETSC_ERR_PLIB, "cell %d: %d closure indices, expected %d", (int)c, (int)n, (int)totDim_);
      std::copy(gi, gi + n, &gidx_[k * totDim_]);
      PetscCall(DMPlexRestoreClosureIndices(dm, s, gs, c, PETSC_TRUE, &n, &gi, NULL, NULL));
      PetscReal *g = &geom_[k * geomSize_], detJ;
      PetscCall(DMPlexComputeCellGeometryAffineFEM(dm, c, g, g + dim_, g + dim_ + dim_ * dim_, &detJ));
      PetscCheck(detJ > 0, PETSC_COMM_SELF, PETSC_ERR_USER_INPUT, "cell %d is inverted or degenerate (det J = %g)", (int)c, (double)detJ);
      g[geomSize_ - 1] = detJ;
    }
  }
  // work arrays
  PetscInt maxNc = 0;
  for (const Basis &b : fields_) maxNc = std::max(maxNc, b.Nc);
  coef_.resize(totDim_), coefA_.resize(totDimAux_);
  u_.resize(uOff_[Nf]), ux_.resize(uOffx_[Nf]), a_.resize(aOff_[NfAux]), ax_.resize(aOffx_[NfAux]);
  Ke_.resize(totDim_ * totDim_), Fe_.resize(totDim_);
  f0_.resize(maxNc), f1_.resize(maxNc * dim_);
  for (PetscInt k = 0; k < 4; ++k) g_[k].resize(maxNc * maxNc * dim_ * dim_);
  Dp_.resize(sets_.back().dpOff + sets_.back().n * dim_);
  H_.resize(maxNc * totDim_ * (1 + dim_));
  PetscFunctionReturn(0);
}

// Fe_ += the residual of point q (weight wq, at xq) from the module's f0, f1
void CellAssembler::AddResidualAt(PetscInt q, PetscReal wq, const PetscReal xq[], const VolumeModule &mod, PetscInt nc, const PetscScalar c[])
{
  const PetscInt dim = dim_, Nf = (PetscInt)fields_.size(), NfA = (PetscInt)aux_.size();
  for (PetscInt fi = 0; fi < Nf; ++fi) {
    if (!mod.f0[fi] && !mod.f1[fi]) continue;
    std::fill(f0_.begin(), f0_.end(), 0.0);
    std::fill(f1_.begin(), f1_.end(), 0.0);
    if (mod.f0[fi]) mod.f0[fi](dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, xq, nc, c, f0_.data());
    if (mod.f1[fi]) mod.f1[fi](dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, xq, nc, c, f1_.data());
    ContractResidual(sets_, fields_, q, wq, fi);
  }
}

void CellAssembler::ContractResidual(const std::vector<ScalarSet> &sets, const std::vector<Basis> &bases, PetscInt q, PetscReal wq, PetscInt fi)
{
  const PetscInt   dim = dim_;
  const Basis     &b   = bases[fi];
  const ScalarSet &sc  = sets[b.set];
  for (PetscInt i = 0; i < b.Nb; ++i) {
    const PetscInt   ci = b.comp[i];
    const PetscReal *dp = &Dp_[sc.dpOff + b.node[i] * dim];
    PetscScalar      s  = sc.B[q * sc.n + b.node[i]] * f0_[ci];
    for (PetscInt d = 0; d < dim; ++d) s += dp[d] * f1_[ci * dim + d];
    Fe_[b.off + i] += wq * s;
  }
}

// Ke_ += the Jacobian of point q from the module's g0..g3, field pair by field pair
void CellAssembler::AddJacobianAt(PetscInt q, PetscReal wq, const PetscReal xq[], const VolumeModule &mod, PetscInt nc, const PetscScalar c[])
{
  const PetscInt dim = dim_, Nf = (PetscInt)fields_.size(), NfA = (PetscInt)aux_.size();
  for (PetscInt fi = 0; fi < Nf; ++fi)
    for (PetscInt fj = 0; fj < Nf; ++fj) {
      PetscPointJac const *gk = mod.g[fi][fj];
      if (!gk[0] && !gk[1] && !gk[2] && !gk[3]) continue;
      for (PetscInt t = 0; t < 4; ++t) {
        if (!gk[t]) continue;
        std::fill(g_[t].begin(), g_[t].end(), 0.0);
        gk[t](dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, 0.0, xq, nc, c, g_[t].data());
      }
      ContractJacobian(sets_, fields_, q, wq, fi, fj, gk[0] ? g_[0].data() : NULL, gk[1] ? g_[1].data() : NULL, gk[2] ? g_[2].data() : NULL, gk[3] ? g_[3].data() : NULL);
    }
}

void CellAssembler::ContractJacobian(const std::vector<ScalarSet> &sets, const std::vector<Basis> &bases, PetscInt q, PetscReal wq, PetscInt fi, PetscInt fj, const PetscScalar *g0, const PetscScalar *g1, const PetscScalar *g2, const PetscScalar *g3)
{
  const PetscInt   dim = dim_;
  const Basis     &bI = bases[fi], &bJ = bases[fj];
  const ScalarSet &sI = sets[bI.set], &sJ = sets[bJ.set];
  const PetscInt   NcJ = bJ.Nc, st = 1 + dim;
  // H[ci][k][j], k = 0: g0 φ_j + g1·∇φ_j, k = 1 + m: (g2 φ_j + g3 ∇φ_j)_m, for test component
  // ci: the trial side once per point, so that each entry is a (1 + dim)-term product
  // with the test side, contiguous in j (the compiler vectorises the row update)
  const PetscInt NbJ = bJ.Nb;
  for (PetscInt j = 0; j < NbJ; ++j) {
    const PetscReal Bj = sJ.B[q * sJ.n + bJ.node[j]], *Dj = &Dp_[sJ.dpOff + bJ.node[j] * dim];
    for (PetscInt ci = 0; ci < bI.Nc; ++ci) {
      const PetscInt idx = ci * NcJ + bJ.comp[j];
      PetscScalar   *h   = &H_[ci * st * NbJ + j];
      PetscScalar    v0  = g0 ? g0[idx] * Bj : 0.0;
      if (g1)
        for (PetscInt l = 0; l < dim; ++l) v0 += g1[idx * dim + l] * Dj[l];
      h[0] = v0;
      for (PetscInt m = 0; m < dim; ++m) {
        PetscScalar v = g2 ? g2[idx * dim + m] * Bj : 0.0;
        if (g3)
          for (PetscInt l = 0; l < dim; ++l) v += g3[(idx * dim + m) * dim + l] * Dj[l];
        h[(1 + m) * NbJ] = v;
      }
    }
  }
  for (PetscInt i = 0; i < bI.Nb; ++i) {
    const PetscReal             Bi = wq * sI.B[q * sI.n + bI.node[i]], *Di = &Dp_[sI.dpOff + bI.node[i] * dim];
    const PetscScalar          *h   = &H_[bI.comp[i] * st * NbJ];
    PetscScalar *PETSC_RESTRICT row = &Ke_[(bI.off + i) * totDim_ + bJ.off];
    if (dim == 2) {
      const PetscReal    d0 = wq * Di[0], d1 = wq * Di[1];
      const PetscScalar *h0 = h, *h1 = h + NbJ, *h2 = h + 2 * NbJ;
      for (PetscInt j = 0; j < NbJ; ++j) row[j] += Bi * h0[j] + d0 * h1[j] + d1 * h2[j];
    } else {
      const PetscReal    d0 = wq * Di[0], d1 = wq * Di[1], d2 = wq * Di[2];
      const PetscScalar *h0 = h, *h1 = h + NbJ, *h2 = h + 2 * NbJ, *h3 = h + 3 * NbJ;
      for (PetscInt j = 0; j < NbJ; ++j) row[j] += Bi * h0[j] + d0 * h1[j] + d1 * h2[j] + d2 * h3[j];
    }
  }
}

PetscErrorCode CellAssembler::Assemble(Vec xLoc, Vec auxLoc, PetscInt nc, const PetscScalar c[], Mat J, Vec fLoc, const std::vector<char> *cells)
{
  const PetscScalar *x, *ax;
  PetscScalar       *f = NULL;
  const PetscInt     dim = dim_, nCells = (PetscInt)module_.size();
  const PetscInt     qdim = (PetscInt)(qpts_.size() / std::max<PetscInt>(Nq_, 1));
  PetscFunctionBeginUser;
  PetscCall(VecGetArrayRead(xLoc, &x));
  PetscCall(VecGetArrayRead(auxLoc, &ax));
  if (fLoc) PetscCall(VecGetArray(fLoc, &f));
  PetscCheck(!cells || (PetscInt)cells->size() == nCells, PETSC_COMM_SELF, PETSC_ERR_ARG_SIZ, "cell mask of %d cells for %d", (int)cells->size(), (int)nCells);
  for (PetscInt k = 0; k < nCells; ++k) {
    if (cells && !(*cells)[k]) continue;
    const VolumeModule &mod = modules_[module_[k]];
    if (mod.scaleConstant >= 0 && c[mod.scaleConstant] == 0.0) continue; // every term of the region vanishes
    const PetscInt  *li = &lidx_[k * totDim_], *ai = &aidx_[k * totDimAux_];
    const PetscReal *g = &geom_[k * geomSize_], *v0 = g, *Jc = g + dim, *invJ = g + dim + dim * dim, detJ = g[geomSize_ - 1];
    for (PetscInt i = 0; i < totDim_; ++i) coef_[i] = x[li[i]];
    for (PetscInt i = 0; i < totDimAux_; ++i) coefA_[i] = ax[ai[i]];
    if (J) std::fill(Ke_.begin(), Ke_.end(), 0.0);
    if (f) std::fill(Fe_.begin(), Fe_.end(), 0.0);
    for (PetscInt q = 0; q < Nq_; ++q) {
      PhysicalDerivatives(sets_, q, invJ);
      Jets(sets_, q, fields_, coef_, uOff_, ~0u, u_, ux_);
      Jets(sets_, q, aux_, coefA_, aOff_, mod.auxGradients, a_, ax_);
      PetscReal xq[3] = {0, 0, 0};
      for (PetscInt i = 0; i < dim; ++i) {
        xq[i] = v0[i];
        for (PetscInt j = 0; j < dim; ++j) xq[i] += Jc[i * dim + j] * (qpts_[q * qdim + j] + 1.0);
      }
      const PetscReal wq = detJ * qw_[q];
      if (f) AddResidualAt(q, wq, xq, mod, nc, c);
      if (J) AddJacobianAt(q, wq, xq, mod, nc, c);
    }
    if (f)
      for (PetscInt i = 0; i < totDim_; ++i) f[li[i]] += Fe_[i];
    if (J) PetscCall(MatSetValues(J, totDim_, &gidx_[k * totDim_], totDim_, &gidx_[k * totDim_], Ke_.data(), ADD_VALUES));
  }
  if (fLoc) PetscCall(VecRestoreArray(fLoc, &f));
  PetscCall(VecRestoreArrayRead(auxLoc, &ax));
  PetscCall(VecRestoreArrayRead(xLoc, &x));
  PetscFunctionReturn(0);
}

PetscErrorCode CellAssembler::SetupFaces(DM dm, DM dmAux, const std::map<std::string, std::vector<PetscInt>> &gates)
{
  PetscDS          ds, dsAux;
  PetscTabulation *Tf, *TfA;
  DMField          coordField;
  PetscInt         Nf, nb, cStart, cEnd;
  PetscFunctionBeginUser;
  PetscCheck(totDim_ > 0, PETSC_COMM_SELF, PETSC_ERR_ORDER, "SetupFaces after Setup");
  faces_.clear();
  PetscCall(DMGetDS(dm, &ds));
  PetscCall(DMGetDS(dmAux, &dsAux));
  PetscCall(PetscDSGetNumFields(ds, &Nf));
  PetscCall(PetscDSGetNumBoundary(ds, &nb));
  PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
  PetscCall(DMGetCoordinateField(dm, &coordField));
  bool tabulated = false;
  for (PetscInt bd = 0; bd < nb; ++bd) {
    PetscWeakForm           wf;
    DMBoundaryConditionType type;
    const char             *bname;
    DMLabel                 label;
    const PetscInt         *values;
    PetscInt                field, nv;
    PetscCall(PetscDSGetBoundary(ds, bd, &wf, &type, &bname, &label, &nv, &values, &field, NULL, NULL, NULL, NULL, NULL));
    if (type & DM_BC_ESSENTIAL) continue;
    if (!tabulated) { // PETSc's face tabulation: every field at the face quadrature of each reference face
      PetscCall(PetscDSGetFaceTabulation(ds, &Tf));
      PetscCall(PetscDSGetFaceTabulation(dsAux, &TfA));
      Nqf_ = Tf[0]->Np;
      PetscCheck(TfA[0]->Np == Nqf_ && TfA[0]->Nr == Tf[0]->Nr, PETSC_COMM_SELF, PETSC_ERR_SUP, "the auxiliary fields' face tabulation differs from the fields'");
      faceSets_.assign(Tf[0]->Nr, {}), faceFields_.assign(Tf[0]->Nr, {}), faceAux_.assign(Tf[0]->Nr, {});
      for (PetscInt r = 0; r < Tf[0]->Nr; ++r) {
        PetscCall(TabulateFields(ds, Tf, r, faceSets_[r], faceFields_[r]));
        PetscCall(TabulateFields(dsAux, TfA, r, faceSets_[r], faceAux_[r]));
        Dp_.resize(std::max(Dp_.size(), (size_t)(faceSets_[r].back().dpOff + faceSets_[r].back().n * dim_)));
      }
      tabulated = true;
    }
    PetscFE          fe;
    PetscQuadrature  fq;
    const PetscReal *fpts, *fwts;
    PetscInt         nqf;
    PetscCall(PetscDSGetDiscretization(ds, field, (PetscObject *)&fe));
    PetscCall(PetscFEGetFaceQuadrature(fe, &fq));
    PetscCall(PetscQuadratureGetData(fq, NULL, NULL, &nqf, &fpts, &fwts));
    PetscCheck(nqf == Nqf_, PETSC_COMM_SELF, PETSC_ERR_SUP, "boundary '%s': a face quadrature of %d points, the face tabulation has %d", bname, (int)nqf, (int)Nqf_);
    for (PetscInt v = 0; v < nv; ++v) {
      FaceSet fs;
      fs.name  = bname;
      fs.field = field;
      if (auto it = gates.find(fs.name); it != gates.end()) fs.gates = it->second;
      {
        PetscInt          n0, n1;
        PetscBdPointFunc *f0s, *f1s;
        PetscCall(PetscWeakFormGetBdResidual(wf, label, values[v], field, 0, &n0, &f0s, &n1, &f1s));
        PetscCheck(n0 <= 1 && n1 <= 1, PETSC_COMM_SELF, PETSC_ERR_SUP, "boundary '%s': more than one residual kernel per term", bname);
        fs.f0 = n0 ? f0s[0] : nullptr, fs.f1 = n1 ? f1s[0] : nullptr;
        for (PetscInt fj = 0; fj < Nf; ++fj) {
          PetscInt         n[4];
          PetscBdPointJac *gs[4];
          PetscCall(PetscWeakFormGetBdJacobian(wf, label, values[v], field, fj, 0, &n[0], &gs[0], &n[1], &gs[1], &n[2], &gs[2], &n[3], &gs[3]));
          for (PetscInt t = 0; t < 4; ++t) {
            PetscCheck(n[t] <= 1, PETSC_COMM_SELF, PETSC_ERR_SUP, "boundary '%s': more than one Jacobian kernel per term", bname);
            fs.g[fj][t] = n[t] ? gs[t][0] : nullptr;
          }
        }
      }
      // the boundary's faces (the label's points of height 1), as PETSc's face loop has them, and
      // their geometry from PETSc (the outward normal of the support cell, the face Jacobian)
      IS              faceIS;
      const PetscInt *pts;
      PetscInt        nFaces;
      PetscCall(GetLabelFaces(dm, LabelRef{label, values[v]}, &faceIS));
      PetscCall(ISGetLocalSize(faceIS, &nFaces));
      if (nFaces == 0) {
        PetscCall(ISDestroy(&faceIS));
        continue;
      }
      PetscQuadrature qGeom = NULL;
      PetscFEGeom    *fg;
      PetscInt        maxDegree;
      PetscCall(DMFieldGetDegree(coordField, faceIS, NULL, &maxDegree));
      if (maxDegree <= 1) PetscCall(DMFieldCreateDefaultQuadrature(coordField, faceIS, &qGeom));
      if (!qGeom) {
        qGeom = fq;
        PetscCall(PetscObjectReference((PetscObject)qGeom));
      }
      PetscCall(DMFieldCreateFEGeom(coordField, faceIS, qGeom, PETSC_TRUE, &fg));
      PetscCheck(fg->isAffine, PETSC_COMM_SELF, PETSC_ERR_SUP, "boundary '%s': the face assembler needs affine faces", bname);
      const PetscInt Np = fg->numPoints, dE = fg->dimEmbed;
      PetscCheck(dE == dim_, PETSC_COMM_SELF, PETSC_ERR_SUP, "boundary '%s': embedded in %dD, the cells are %dD", bname, (int)dE, (int)dim_);
      PetscCall(ISGetIndices(faceIS, &pts));
      for (PetscInt e = 0; e < nFaces; ++e) {
        const PetscInt *supp;
        PetscCall(DMPlexGetSupport(dm, pts[e], &supp));
        PetscCheck(supp[0] >= cStart && supp[0] < cEnd, PETSC_COMM_SELF, PETSC_ERR_PLIB, "boundary '%s': face %d has no local cell", bname, (int)pts[e]);
        fs.cell.push_back(supp[0] - cStart);
        fs.face.push_back(fg->face[e][0]);
        const PetscReal *v0 = &fg->v[e * Np * dE], *J = &fg->J[e * Np * dE * dE], *iJ = &fg->suppInvJ[0][e * Np * dE * dE];
        fs.n.insert(fs.n.end(), &fg->n[e * Np * dE], &fg->n[e * Np * dE] + dE);
        fs.invJ.insert(fs.invJ.end(), iJ, iJ + dE * dE);
        for (PetscInt q = 0; q < Nqf_; ++q) { // x = v0 + J (ξ_q − ξ_0), as PETSc's CoordinatesRefToReal
          for (PetscInt d = 0; d < dE; ++d) {
            PetscReal x = v0[d];
            for (PetscInt k = 0; k < dim_ - 1; ++k) x += J[d * dE + k] * (fpts[q * (dim_ - 1) + k] - fg->xi[k]);
            fs.x.push_back(x);
          }
          fs.w.push_back(fg->detJ[e * Np] * fwts[q]);
        }
      }
      PetscCall(ISRestoreIndices(faceIS, &pts));
      PetscCall(PetscFEGeomDestroy(&fg));
      PetscCall(PetscQuadratureDestroy(&qGeom));
      PetscCall(ISDestroy(&faceIS));
      faces_.push_back(std::move(fs));
    }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode CellAssembler::AssembleFaces(Vec xLoc, Vec auxLoc, PetscInt nc, const PetscScalar c[], Mat J, Vec fLoc)
{
  const PetscScalar *x, *ax;
  PetscScalar       *f   = NULL;
  const PetscInt     dim = dim_, Nf = (PetscInt)fields_.size(), NfA = (PetscInt)aux_.size();
  PetscFunctionBeginUser;
  if (faces_.empty()) PetscFunctionReturn(0);
  PetscCall(VecGetArrayRead(xLoc, &x));
  PetscCall(VecGetArrayRead(auxLoc, &ax));
  if (fLoc) PetscCall(VecGetArray(fLoc, &f));
  for (const FaceSet &fs : faces_) {
    bool on = fs.gates.empty();
    for (PetscInt g : fs.gates) on = on || c[g] != 0.0;
    if (!on) continue; // every term of the boundary vanishes
    bool anyJ = false;
    for (PetscInt fj = 0; fj < Nf; ++fj)
      for (PetscInt t = 0; t < 4; ++t) anyJ = anyJ || fs.g[fj][t];
    const bool wantF = f && (fs.f0 || fs.f1), wantJ = J && anyJ;
    if (!wantF && !wantJ) continue;
    const Basis &bI = fields_[fs.field];
    for (size_t e = 0; e < fs.cell.size(); ++e) {
      const PetscInt                 k = fs.cell[e], r = fs.face[e];
      const std::vector<ScalarSet> &sets = faceSets_[r];
      const PetscInt                *li = &lidx_[k * totDim_], *ai = &aidx_[k * totDimAux_];
      const PetscReal               *nq = &fs.n[e * dim];
      for (PetscInt i = 0; i < totDim_; ++i) coef_[i] = x[li[i]];
      for (PetscInt i = 0; i < totDimAux_; ++i) coefA_[i] = ax[ai[i]];
      if (wantJ) std::fill(Ke_.begin(), Ke_.end(), 0.0);
      if (wantF) std::fill(Fe_.begin(), Fe_.end(), 0.0);
      for (PetscInt q = 0; q < Nqf_; ++q) {
        const PetscReal *xq = &fs.x[(e * Nqf_ + q) * dim], wq = fs.w[e * Nqf_ + q];
        PhysicalDerivatives(sets, q, &fs.invJ[e * dim * dim]);
        Jets(sets, q, faceFields_[r], coef_, uOff_, ~0u, u_, ux_);
        Jets(sets, q, faceAux_[r], coefA_, aOff_, ~0u, a_, ax_);
        if (wantF) {
          std::fill(f0_.begin(), f0_.end(), 0.0);
          std::fill(f1_.begin(), f1_.end(), 0.0);
          if (fs.f0) fs.f0(dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, xq, nq, nc, c, f0_.data());
          if (fs.f1) fs.f1(dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, xq, nq, nc, c, f1_.data());
          ContractResidual(sets, faceFields_[r], q, wq, fs.field);
        }
        if (wantJ)
          for (PetscInt fj = 0; fj < Nf; ++fj) {
            PetscBdPointJac const *gk = fs.g[fj];
            if (!gk[0] && !gk[1] && !gk[2] && !gk[3]) continue;
            for (PetscInt t = 0; t < 4; ++t) {
              if (!gk[t]) continue;
              std::fill(g_[t].begin(), g_[t].end(), 0.0);
              gk[t](dim, Nf, NfA, uOff_.data(), uOffx_.data(), u_.data(), NULL, ux_.data(), aOff_.data(), aOffx_.data(), a_.data(), NULL, ax_.data(), 0.0, 0.0, xq, nq, nc, c, g_[t].data());
            }
            ContractJacobian(sets, faceFields_[r], q, wq, fs.field, fj, gk[0] ? g_[0].data() : NULL, gk[1] ? g_[1].data() : NULL, gk[2] ? g_[2].data() : NULL, gk[3] ? g_[3].data() : NULL);
          }
      }
      if (wantF)
        for (PetscInt i = 0; i < bI.Nb; ++i) f[li[bI.off + i]] += Fe_[bI.off + i];
      // the test field's rows only (the others are zero)
      if (wantJ) PetscCall(MatSetValues(J, bI.Nb, &gidx_[k * totDim_ + bI.off], totDim_, &gidx_[k * totDim_], &Ke_[bI.off * totDim_], ADD_VALUES));
    }
  }
  if (fLoc) PetscCall(VecRestoreArray(fLoc, &f));
  PetscCall(VecRestoreArrayRead(auxLoc, &ax));
  PetscCall(VecRestoreArrayRead(xLoc, &x));
  PetscFunctionReturn(0);
}

} // namespace ifsi
