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

// Per-rank arrays beside the vectors, by name (the same names on every rank): each rank's own
// values, of any length (an evaluation's partial sums, its parameters), or the local part of a
// vector of any communicator (a local vector with its ghosts: restored bit for bit, boundary
// values included, on the same partition).
struct NamedArray {
  std::string          name;
  std::vector<double> *values = nullptr; // resized on read
  Vec                  local  = nullptr; // or this vector's local part (its length checked on read)
};
using NamedArrays = std::vector<NamedArray>;

// Write `vecs` (named) and `arrays` to path (temporary file, then rename).
PetscErrorCode WriteCheckpoint(MPI_Comm comm, const std::string &path, const CheckpointHeader &h, const std::vector<std::pair<std::string, Vec>> &vecs, const NamedArrays &arrays = {});
// Read them back into existing vectors of the same layout (arrays: resized to what this rank
// wrote); errors if the file does not match. Any subset of the names may be read.
PetscErrorCode ReadCheckpoint(MPI_Comm comm, const std::string &path, CheckpointHeader *h, const std::vector<std::pair<std::string, Vec>> &vecs, const NamedArrays &arrays = {});

} // namespace ifsi
