#include "ifsi/ale.hpp"

#include <algorithm>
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

} // namespace

PetscErrorCode AleExtension::Setup(Discretization &disc)
{
  DM        dm = disc.dmVec;
  VecHandle xLoc, slideLoc;
  PetscInt  dim = disc.dim;
  PetscFunctionBeginUser;
  PetscCall(DMCreateMatrix(dm, A0_.out()));
  PetscCall(DMCreateLocalVector(dm, xLoc.out()));
  PetscCall(VecZeroEntries(xLoc));
  PetscCall(DMPlexSNESComputeJacobianFEM(dm, xLoc, A0_, A0_, NULL));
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
    std::string       name;
    PetscSection      s;
    PetscScalar      *a;
    PetscCall(DMGetLocalSection(dm, &s));
    PetscCall(VecGetArray(slideLoc, &a));
    while (std::getline(ss, name, ',')) {
      if (name.empty()) continue;
      LabelRef lab;
      PetscInt comps[3] = {0, 1, 2}, nc = 3;
      PetscCall(GetRequiredLabel(dm, name, "-ale_bc_list", &lab));
      PetscCall(PetscOptionsGetIntArray(NULL, NULL, ("-ale_bc_" + name + "_components").c_str(), comps, &nc, &set));
      if (!set) nc = dim;
      IS              faces;
      const PetscInt *f;
      PetscInt        nf;
      PetscCall(DMLabelGetStratumIS(lab.label, lab.value, &faces));
      if (!faces) continue;
      PetscCall(ISGetLocalSize(faces, &nf));
      PetscCall(ISGetIndices(faces, &f));
      for (PetscInt i = 0; i < nf; ++i) {
        PetscInt *cl = NULL, ncl;
        PetscCall(DMPlexGetTransitiveClosure(dm, f[i], PETSC_TRUE, &ncl, &cl));
        for (PetscInt j = 0; j < ncl; ++j) {
          PetscInt dof, off;
          PetscCall(PetscSectionGetDof(s, cl[2 * j], &dof));
          PetscCall(PetscSectionGetOffset(s, cl[2 * j], &off));
          for (PetscInt k = 0; k < dof / dim; ++k)
            for (PetscInt c = 0; c < nc; ++c) a[off + k * dim + comps[c]] = 1.0;
        }
        PetscCall(DMPlexRestoreTransitiveClosure(dm, f[i], PETSC_TRUE, &ncl, &cl));
      }
      PetscCall(ISRestoreIndices(faces, &f));
      PetscCall(ISDestroy(&faces));
    }
    PetscCall(VecRestoreArray(slideLoc, &a));
  }
  PetscCall(RowsFromMask(dm, slideLoc, slideRows_, &wallRows_));

  std::vector<PetscInt> all(wallRows_);
  all.insert(all.end(), slideRows_.begin(), slideRows_.end());
  PetscCall(MatDuplicate(A0_, MAT_COPY_VALUES, A_.out()));
  PetscCall(MatZeroRowsColumns(A_, (PetscInt)all.size(), all.data(), 1.0, NULL, NULL));
  PetscCall(KSPCreate(PetscObjectComm((PetscObject)dm), ksp_.out()));
  PetscCall(KSPSetOptionsPrefix(ksp_, "ale_"));
  PetscCall(KSPSetType(ksp_, KSPPREONLY));
  {
    PC pc;
    PetscCall(KSPGetPC(ksp_, &pc));
    PetscCall(PCSetType(pc, PCLU));
    PetscCall(PCFactorSetMatSolverType(pc, MATSOLVERMUMPS));
  }
  PetscCall(KSPSetFromOptions(ksp_));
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
  PetscCall(MatMult(A0_, eta, b_));
  PetscCall(VecScale(b_, -1.0));
  PetscCall(VecGetOwnershipRange(b_, &rs, NULL));
  PetscCall(VecGetArrayRead(eta, &e));
  PetscCall(VecGetArray(b_, &b));
  for (PetscInt r : wallRows_) b[r - rs] = e[r - rs];
  for (PetscInt r : slideRows_) b[r - rs] = 0.0;
  PetscCall(VecRestoreArray(b_, &b));
  PetscCall(VecRestoreArrayRead(eta, &e));
  PetscCall(KSPSolve(ksp_, b_, d));
  PetscCall(KSPGetConvergedReason(ksp_, &reason));
  PetscCheck(reason >= 0, PetscObjectComm((PetscObject)ksp_.get()), PETSC_ERR_NOT_CONVERGED, "ALE extension solve failed: %s", KSPConvergedReasons[reason]);
  PetscFunctionReturn(0);
}

} // namespace ifsi
