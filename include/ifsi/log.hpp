#pragma once
// -log_view stages of a time step, so that every benchmark line can split its time:
//   Step assembly  M0 and r0 (one pass), the M_i at setup      Step pieces  the r_i, flux terms
//   Step aux       loading the auxiliary fields                 Step solve   numeric LU + solve (MatLUFactorNum, MatSolve inside)
//   Step ALE       harmonic extension of the wall motion        Observation  recording the interface motion
//   Sensitivities  the inverse's tangents in a step: their right-hand sides (the geometric term by
//                  two residuals each), back-substitutions and commits (their ALE solves: Step ALE)
// and the events of the two assembly paths (IfsiCellAsm: the cell assembler, IfsiPetscFEAsm: the
// PetscFE reference; IfsiBdTerms: the natural boundaries' face integrals, inside IfsiCellAsm).
#include <petscsys.h>
#include <petsclog.h>

namespace ifsi {

struct LogStages {
  PetscLogStage assembly = -1, pieces = -1, aux = -1, solve = -1, ale = -1, observe = -1, sensitivities = -1;
  PetscLogEvent cellAssembly = -1, refAssembly = -1, boundaryTerms = -1;
};

// The stages and events, registered at the first call (after PetscInitialize).
PetscErrorCode GetLogStages(const LogStages **s);

// f() inside the stage `which` of LogStages
template <class F>
PetscErrorCode InStage(PetscLogStage LogStages::*which, F &&f)
{
  const LogStages *s;
  PetscFunctionBeginUser;
  PetscCall(GetLogStages(&s));
  PetscCall(PetscLogStagePush(s->*which));
  PetscCall(f());
  PetscCall(PetscLogStagePop());
  PetscFunctionReturn(0);
}

} // namespace ifsi
