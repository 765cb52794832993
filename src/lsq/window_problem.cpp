#include "ifsi/lsq/window_problem.hpp"

#include "ifsi/lsq/taylor.hpp"

namespace ifsi::lsq {

PetscErrorCode WindowTaylorTest(MPI_Comm comm, WindowProblem &prob, const std::vector<PetscReal> &theta, PetscInt n1, PetscReal J0, const std::vector<PetscReal> &dir, PetscReal gd)
{
  PetscFunctionBeginUser;
  PetscCall(TaylorTest(comm, J0, gd, [&](PetscReal h, PetscReal *Jh) {
    std::vector<PetscReal> th(theta);
    WindowEval             evh;
    PetscFunctionBeginUser;
    for (size_t i = 0; i < th.size(); ++i) th[i] += h * dir[i];
    PetscCall(prob.Evaluate(th, n1, evh));
    *Jh = evh.J;
    PetscFunctionReturn(0);
  }));
  PetscFunctionReturn(0);
}

} // namespace ifsi::lsq
