#include "ifsi/lsq/taylor.hpp"

#include <cmath>
#include <string>

namespace ifsi::lsq {

PetscErrorCode TaylorTest(MPI_Comm comm, PetscReal J0, PetscReal gd, const std::function<PetscErrorCode(PetscReal, PetscReal *)> &Jh)
{
  PetscReal prev = -1;
  PetscFunctionBeginUser;
  for (PetscReal h = 1e-2; h >= 1e-5; h /= 4) {
    PetscReal J;
    PetscCall(Jh(h, &J));
    const PetscReal r = PetscAbsReal(J - J0 - h * gd);
    PetscCall(PetscPrintf(comm, "taylor  h = %.3e  |J(E+h) - J(E)| = %.3e  |J(E+h) - J(E) - h dJ| = %.3e%s\n", (double)h, (double)PetscAbsReal(J - J0), (double)r,
                          prev > 0 ? ("  rate " + std::to_string(std::log(prev / r) / std::log(4.0))).c_str() : ""));
    prev = r;
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi::lsq
