#pragma once
// Every rank's values concatenated in rank order, on every rank (MPI_Allgatherv with the counts
// gathered first): small replicated tables (the interface's nodes or faces, wall-cell centroids,
// a boundary's dofs).
#include <petscsys.h>

#include <type_traits>
#include <vector>

namespace ifsi {

template <class T>
PetscErrorCode AllGatherConcat(MPI_Comm comm, const std::vector<T> &mine, std::vector<T> &all, size_t *first = nullptr)
{
  static_assert(std::is_same_v<T, double> || std::is_same_v<T, PetscInt>, "AllGatherConcat: double or PetscInt");
  const MPI_Datatype type = std::is_same_v<T, double> ? MPI_DOUBLE : MPIU_INT;
  PetscMPIInt        size, rank, n = (PetscMPIInt)mine.size(), total = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  std::vector<PetscMPIInt> counts(size), displs(size);
  PetscCallMPI(MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, comm));
  for (PetscMPIInt r = 0; r < size; ++r) displs[r] = total, total += counts[r];
  all.resize(total);
  PetscCallMPI(MPI_Allgatherv(mine.data(), n, type, all.data(), counts.data(), displs.data(), type, comm));
  if (first) *first = displs[rank];
  PetscFunctionReturn(0);
}

} // namespace ifsi
