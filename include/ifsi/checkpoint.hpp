#pragma once
// Restart files of the forward run: the step state (w on the FSI DM; η, d, d^{n-1}, w_mesh on
// the vector DM) as plain HDF5 datasets in the global ordering, with the step, time, rank count
// and sizes as attributes. A restart needs the same mesh options and rank count (the METIS
// partition is seeded, so the distribution is the same); both are checked.
#include <petscvec.h>

#include <string>
#include <vector>

namespace ifsi {

struct CheckpointHeader {
  PetscInt  step = 0;
  PetscReal time = 0;
};

// Write `vecs` (named) to path (temporary file, then rename).
PetscErrorCode WriteCheckpoint(MPI_Comm comm, const std::string &path, const CheckpointHeader &h, const std::vector<std::pair<std::string, Vec>> &vecs);
// Read them back into existing vectors of the same layout; errors if the file does not match.
PetscErrorCode ReadCheckpoint(MPI_Comm comm, const std::string &path, CheckpointHeader *h, const std::vector<std::pair<std::string, Vec>> &vecs);

} // namespace ifsi
