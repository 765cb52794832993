#pragma once
// The Taylor test of a gradient (one place for estimate's and diagnose's checks).
#include <petscsys.h>

#include <functional>

namespace ifsi::lsq {

// Taylor test along a direction: prints |J(θ+hδ) − J(θ) − h gd| and its rate for h = 1e-2 … 4e-5
// (the lines the tests parse); Jh(h, &J) evaluates the objective at θ + hδ.
PetscErrorCode TaylorTest(MPI_Comm comm, PetscReal J0, PetscReal gd, const std::function<PetscErrorCode(PetscReal, PetscReal *)> &Jh);

} // namespace ifsi::lsq
