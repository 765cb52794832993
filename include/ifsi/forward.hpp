#pragma once
// `ifsi forward`: the time loop of the semi-implicit monolithic FSI solver.
#include <petscsys.h>

namespace ifsi {
PetscErrorCode RunForward(MPI_Comm comm);
}
