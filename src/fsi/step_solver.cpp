#include "ifsi/step_solver.hpp"

#include "ifsi/petsc_handle.hpp"

#include <string>
#include <vector>

namespace ifsi {

namespace {

PetscErrorCode IsSchurFieldSplit(PC pc, PetscBool *schur)
{
  PetscBool fs;
  PetscFunctionBeginUser;
  *schur = PETSC_FALSE;
  PetscCall(PetscObjectTypeCompare((PetscObject)pc, PCFIELDSPLIT, &fs));
  if (fs) {
    PCCompositeType type;
    PetscCall(PCFieldSplitGetType(pc, &type));
    *schur = type == PC_COMPOSITE_SCHUR ? PETSC_TRUE : PETSC_FALSE;
  }
  PetscFunctionReturn(0);
}

// The velocity block's PC of a fieldsplit solver split by the DM's fields, with that block's IS,
// when it is itself a fieldsplit (NULL otherwise: another solver, or splits of the user's own).
// The outer PC must have been set up (its sub-KSPs exist from then on).
PetscErrorCode VelocitySplitPC(KSP ksp, PC *pcV, IS *isV)
{
  PC        pc;
  PetscBool fs;
  KSP      *sub;
  PetscInt  nsub;
  PetscFunctionBeginUser;
  *pcV = NULL;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscCall(PCFieldSplitGetIS(pc, "velocity", isV));
  if (!*isV) PetscFunctionReturn(0);
  PetscCall(PCFieldSplitGetSubKSP(pc, &nsub, &sub));
  PetscCall(KSPGetPC(sub[0], pcV));
  PetscCall(PetscFree(sub));
  PetscCall(PetscObjectTypeCompare((PetscObject)*pcV, PCFIELDSPLIT, &fs));
  if (!fs) *pcV = NULL;
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode ConfigureVelocitySplit(KSP ksp, const Discretization &disc)
{
  PC        pc, pcV;
  PetscBool fs;
  IS        isV;
  PetscFunctionBeginUser;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscCall(PetscObjectTypeCompare((PetscObject)pc, PCFIELDSPLIT, &fs));
  if (!fs) PetscFunctionReturn(0);
  // the outer setup makes the sub-KSPs and reads their options; their PCs are set up at their
  // first apply, so the inner splits can still be given here
  PetscCall(KSPSetUp(ksp));
  PetscCall(VelocitySplitPC(ksp, &pcV, &isV));
  if (!pcV) PetscFunctionReturn(0);

  VecHandle          mark;
  const PetscInt    *gidx;
  const PetscScalar *m;
  PetscInt           nV, rstart, blockStart = 0;
  MPI_Comm           comm = PetscObjectComm((PetscObject)ksp);
  PetscCall(CreateWallVelocityMark(disc, mark.out()));
  PetscCall(VecGetOwnershipRange(mark, &rstart, NULL));
  PetscCall(ISGetLocalSize(isV, &nV));
  PetscCallMPI(MPI_Exscan(&nV, &blockStart, 1, MPIU_INT, MPI_SUM, comm));
  int rank;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (rank == 0) blockStart = 0; // MPI_Exscan leaves rank 0's result undefined
  std::vector<PetscInt> wall, fluid;
  PetscCall(ISGetIndices(isV, &gidx));
  PetscCall(VecGetArrayRead(mark, &m));
  for (PetscInt k = 0; k < nV; ++k) (PetscRealPart(m[gidx[k] - rstart]) > 0 ? wall : fluid).push_back(blockStart + k);
  PetscCall(VecRestoreArrayRead(mark, &m));
  PetscCall(ISRestoreIndices(isV, &gidx));
  IS isW, isF;
  PetscCall(ISCreateGeneral(comm, (PetscInt)wall.size(), wall.data(), PETSC_COPY_VALUES, &isW));
  PetscCall(ISCreateGeneral(comm, (PetscInt)fluid.size(), fluid.data(), PETSC_COPY_VALUES, &isF));
  PetscCall(PCFieldSplitSetIS(pcV, "wall", isW));
  PetscCall(PCFieldSplitSetIS(pcV, "fluid", isF));
  PetscCall(ISDestroy(&isW));
  PetscCall(ISDestroy(&isF));
  PetscFunctionReturn(0);
}

PetscErrorCode GetWallSplitKSP(KSP ksp, KSP *wall)
{
  PC          pc, pcV;
  PetscBool   fs;
  KSP        *subV;
  PetscInt    nsubV;
  IS          isV;
  const char *prefix;
  PetscFunctionBeginUser;
  *wall = NULL;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscCall(PetscObjectTypeCompare((PetscObject)pc, PCFIELDSPLIT, &fs));
  if (!fs) PetscFunctionReturn(0);
  PetscCall(VelocitySplitPC(ksp, &pcV, &isV));
  if (!pcV) PetscFunctionReturn(0);
  PetscCall(PCFieldSplitGetSubKSP(pcV, &nsubV, &subV)); // (the splits ConfigureVelocitySplit set)
  if (nsubV > 0) {
    PetscCall(KSPGetOptionsPrefix(subV[0], &prefix));
    if (prefix && std::string(prefix).find("fieldsplit_wall_") != std::string::npos) *wall = subV[0];
  }
  PetscCall(PetscFree(subV));
  PetscFunctionReturn(0);
}

PetscErrorCode SolverNeedsExplicitTranspose(KSP ksp, PetscBool *explicitTranspose)
{
  PC pc;
  PetscFunctionBeginUser;
  PetscCall(KSPGetPC(ksp, &pc));
  PetscCall(IsSchurFieldSplit(pc, explicitTranspose));
  PetscFunctionReturn(0);
}

} // namespace ifsi
