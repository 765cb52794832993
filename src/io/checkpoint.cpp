#include "ifsi/checkpoint.hpp"

#include "ifsi/io/files.hpp"

#include "ifsi/petsc_handle.hpp"

#include <petscviewerhdf5.h>

#include <cstdio>
#include <sys/stat.h>
#include <unistd.h>

namespace ifsi {

namespace {
// a plain Vec with the layout of v: viewed as a bare dataset, not through the DM's HDF5 layout
PetscErrorCode PlainLike(Vec v, const std::string &name, Vec *plain)
{
  PetscInt n;
  PetscFunctionBeginUser;
  PetscCall(VecGetLocalSize(v, &n));
  PetscCall(VecCreateMPI(PetscObjectComm((PetscObject)v), n, PETSC_DETERMINE, plain));
  PetscCall(PetscObjectSetName((PetscObject)*plain, name.c_str()));
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode WriteCheckpoint(MPI_Comm comm, const std::string &path, const CheckpointHeader &h, const std::vector<std::pair<std::string, Vec>> &vecs)
{
  PetscMPIInt size, rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  io::AtomicFile file(path, comm); // one name on every rank (the writer is collective)
  {
    ViewerHandle v; // closed on every path (an error mid-way leaves no open file behind)
    PetscCall(PetscViewerHDF5Open(comm, file.tmp().c_str(), FILE_MODE_WRITE, v.out()));
    for (const auto &nv : vecs) {
      VecHandle p;
      PetscCall(PlainLike(nv.second, nv.first, p.out()));
      PetscCall(VecCopy(nv.second, p));
      PetscCall(VecView(p, v));
      PetscInt n;
      PetscCall(VecGetSize(nv.second, &n));
      PetscCall(PetscViewerHDF5WriteAttribute(v, "/", ("size_" + nv.first).c_str(), PETSC_INT, &n));
    }
    PetscInt ranks = size;
    PetscCall(PetscViewerHDF5WriteAttribute(v, "/", "step", PETSC_INT, &h.step));
    PetscCall(PetscViewerHDF5WriteAttribute(v, "/", "time", PETSC_REAL, &h.time));
    PetscCall(PetscViewerHDF5WriteAttribute(v, "/", "ranks", PETSC_INT, &ranks));
    PetscViewer raw = v.release(); // closed (and its error seen) before the rename
    PetscCall(PetscViewerDestroy(&raw));
  }
  PetscCall(file.Commit(comm));
  PetscFunctionReturn(0);
}

PetscErrorCode ReadCheckpoint(MPI_Comm comm, const std::string &path, CheckpointHeader *h, const std::vector<std::pair<std::string, Vec>> &vecs)
{
  PetscMPIInt size;
  struct stat st;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(comm, &size));
  PetscCheck(stat(path.c_str(), &st) == 0, comm, PETSC_ERR_FILE_OPEN, "no checkpoint to restart from: %s", path.c_str());
  ViewerHandle v;
  PetscCall(PetscViewerHDF5Open(comm, path.c_str(), FILE_MODE_READ, v.out()));
  PetscInt ranks = -1;
  PetscCall(PetscViewerHDF5ReadAttribute(v, "/", "step", PETSC_INT, NULL, &h->step));
  PetscCall(PetscViewerHDF5ReadAttribute(v, "/", "time", PETSC_REAL, NULL, &h->time));
  PetscCall(PetscViewerHDF5ReadAttribute(v, "/", "ranks", PETSC_INT, NULL, &ranks));
  PetscCheck(ranks == size, comm, PETSC_ERR_USER_INPUT, "checkpoint %s was written on %d ranks; restart on the same number (got %d)", path.c_str(), (int)ranks, (int)size);
  for (const auto &nv : vecs) {
    VecHandle p;
    PetscInt  nFile, nHere;
    PetscCall(PlainLike(nv.second, nv.first, p.out()));
    PetscCall(VecGetSize(nv.second, &nHere));
    PetscCall(PetscViewerHDF5ReadAttribute(v, "/", ("size_" + nv.first).c_str(), PETSC_INT, NULL, &nFile));
    PetscCheck(nFile == nHere, comm, PETSC_ERR_USER_INPUT, "checkpoint %s does not match this run (%s: %d unknowns, here %d): same mesh and options needed", path.c_str(), nv.first.c_str(), (int)nFile, (int)nHere);
    PetscCall(VecLoad(p, v));
    PetscCall(VecCopy(p, nv.second));
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
