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
// a per-rank array as two plain vectors: "length_<name>" (one entry per rank) and
// "array_<name>" (each rank's values and one pad entry: no rank's part, and no dataset, is empty)
PetscErrorCode ArrayVecs(MPI_Comm comm, const std::string &name, PetscInt n, Vec *len, Vec *arr)
{
  PetscFunctionBeginUser;
  PetscCall(VecCreateMPI(comm, 1, PETSC_DETERMINE, len));
  PetscCall(PetscObjectSetName((PetscObject)*len, ("length_" + name).c_str()));
  if (n >= 0) {
    PetscCall(VecCreateMPI(comm, n + 1, PETSC_DETERMINE, arr));
    PetscCall(PetscObjectSetName((PetscObject)*arr, ("array_" + name).c_str()));
  }
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode WriteCheckpoint(MPI_Comm comm, const std::string &path, const CheckpointHeader &h, const std::vector<std::pair<std::string, Vec>> &vecs, const NamedArrays &arrays)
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
    for (const NamedArray &na : arrays) {
      const PetscScalar *a;
      PetscInt           n;
      VecHandle          len, arr;
      PetscScalar       *p;
      if (na.local) {
        PetscCall(VecGetLocalSize(na.local, &n));
        PetscCall(VecGetArrayRead(na.local, &a));
      } else n = (PetscInt)na.values->size();
      PetscCall(ArrayVecs(comm, na.name, n, len.out(), arr.out()));
      PetscCall(VecSet(len, (PetscScalar)n));
      PetscCall(VecGetArray(arr, &p));
      for (PetscInt i = 0; i < n; ++i) p[i] = na.local ? a[i] : (*na.values)[i];
      p[n] = 0;
      PetscCall(VecRestoreArray(arr, &p));
      if (na.local) PetscCall(VecRestoreArrayRead(na.local, &a));
      PetscCall(VecView(len, v));
      PetscCall(VecView(arr, v));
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

PetscErrorCode ReadCheckpoint(MPI_Comm comm, const std::string &path, CheckpointHeader *h, const std::vector<std::pair<std::string, Vec>> &vecs, const NamedArrays &arrays)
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
  for (const NamedArray &na : arrays) {
    VecHandle          len, arr;
    const PetscScalar *p;
    PetscBool          has;
    PetscCall(PetscViewerHDF5HasDataset(v, ("array_" + na.name).c_str(), &has));
    PetscCheck(has, comm, PETSC_ERR_USER_INPUT, "checkpoint %s does not match this run (no %s)", path.c_str(), na.name.c_str());
    PetscCall(ArrayVecs(comm, na.name, -1, len.out(), NULL));
    PetscCall(VecLoad(len, v));
    PetscCall(VecGetArrayRead(len, &p));
    const PetscInt n = (PetscInt)PetscRealPart(p[0]);
    PetscCall(VecRestoreArrayRead(len, &p));
    PetscInt nHere = n, bad = 0;
    if (na.local) PetscCall(VecGetLocalSize(na.local, &nHere));
    bad = nHere != n;
    PetscCallMPI(MPI_Allreduce(MPI_IN_PLACE, &bad, 1, MPIU_INT, MPI_MAX, comm));
    PetscCheck(!bad, comm, PETSC_ERR_USER_INPUT, "checkpoint %s does not match this run (%s has another layout): same mesh, options and ranks needed", path.c_str(), na.name.c_str());
    PetscCall(ArrayVecs(comm, na.name, n, len.out(), arr.out()));
    PetscCall(VecLoad(arr, v)); // (the global size is checked against the file's)
    PetscCall(VecGetArrayRead(arr, &p));
    if (na.local) {
      PetscScalar *q;
      PetscCall(VecGetArray(na.local, &q));
      for (PetscInt i = 0; i < n; ++i) q[i] = p[i];
      PetscCall(VecRestoreArray(na.local, &q));
    } else {
      na.values->assign(n, 0.0);
      for (PetscInt i = 0; i < n; ++i) (*na.values)[i] = PetscRealPart(p[i]);
    }
    PetscCall(VecRestoreArrayRead(arr, &p));
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
