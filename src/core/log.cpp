#include "ifsi/log.hpp"

namespace ifsi {

PetscErrorCode GetLogStages(const LogStages **s)
{
  static LogStages st;
  static bool      done = false;
  PetscFunctionBeginUser;
  if (!done) {
    PetscClassId id;
    PetscCall(PetscLogStageRegister("Step assembly", &st.assembly));
    PetscCall(PetscLogStageRegister("Step pieces", &st.pieces));
    PetscCall(PetscLogStageRegister("Step aux", &st.aux));
    PetscCall(PetscLogStageRegister("Step solve", &st.solve));
    PetscCall(PetscLogStageRegister("Step ALE", &st.ale));
    PetscCall(PetscLogStageRegister("Observation", &st.observe));
    PetscCall(PetscLogStageRegister("Sensitivities", &st.sensitivities));
    PetscCall(PetscClassIdRegister("ifsi", &id));
    PetscCall(PetscLogEventRegister("IfsiCellAsm", id, &st.cellAssembly));
    PetscCall(PetscLogEventRegister("IfsiPetscFEAsm", id, &st.refAssembly));
    PetscCall(PetscLogEventRegister("IfsiBdTerms", id, &st.boundaryTerms));
    done = true;
  }
  *s = &st;
  PetscFunctionReturn(0);
}

} // namespace ifsi
