#include "ifsi/output.hpp"

#include <petscviewerhdf5.h>

#include <cstdio>
#include <fstream>
#include <unistd.h>

namespace ifsi {

namespace {
PetscErrorCode VertexDM(DM mesh, PetscInt Nc, const char *name, DM *dm)
{
  PetscFE  fe;
  PetscInt dim;
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(mesh, &dim));
  PetscCall(DMClone(mesh, dm));
  PetscCall(PetscFECreateLagrange(PETSC_COMM_SELF, dim, Nc, PETSC_TRUE, 1, PETSC_DETERMINE, &fe));
  PetscCall(PetscObjectSetName((PetscObject)fe, name));
  PetscCall(DMSetField(*dm, 0, NULL, (PetscObject)fe));
  PetscCall(DMCreateDS(*dm));
  PetscCall(PetscFEDestroy(&fe));
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode FieldWriter::Setup(Discretization &disc, const std::string &dir, PetscReal mu)
{
  PetscFunctionBeginUser;
  disc_ = &disc;
  dir_  = dir;
  PetscCall(VertexDM(disc.dmVec, disc.dim, "vector", dmV_.out()));
  PetscCall(VertexDM(disc.dmVec, 1, "scalar", dmS_.out()));
  PetscCall(DMCreateLocalVector(dmV_, vLoc_.out()));
  PetscCall(DMCreateLocalVector(dmS_, sLoc_.out()));
  PetscCall(DMCreateGlobalVector(dmV_, vGlob_.out()));
  PetscCall(DMCreateGlobalVector(dmS_, sGlob_.out()));
  PetscCall(wss_.Setup(disc, mu, dmV_));
  // written under a temporary name, renamed by Finish(): a failed run never clobbers earlier results
  PetscCall(PetscViewerHDF5Open(PetscObjectComm((PetscObject)disc.dm.get()), (dir + "/fields.h5.partial").c_str(), FILE_MODE_WRITE, viewer_.out()));
  PetscCall(PetscViewerPushFormat(viewer_, PETSC_VIEWER_HDF5_VIZ));
  PetscCall(DMView(dmV_, viewer_));
  PetscCall(PetscViewerHDF5PushTimestepping(viewer_));
  PetscFunctionReturn(0);
}

PetscErrorCode FieldWriter::Write(PetscInt step, PetscReal t, Vec wLoc, Vec etaLoc, Vec dLoc)
{
  PetscFunctionBeginUser;
  PetscCall(PetscViewerHDF5SetTimestep(viewer_, (PetscInt)times_.size()));
  times_.push_back(t);
  auto put = [&](DM from, Vec loc, PetscInt field, DM to, Vec toLoc, Vec toGlob, const char *name) {
    PetscFunctionBeginUser;
    PetscCall(CopyFieldLocal(from, loc, field, to, toLoc, 0));
    PetscCall(DMLocalToGlobal(to, toLoc, INSERT_VALUES, toGlob));
    PetscCall(PetscObjectSetName((PetscObject)toGlob, name));
    PetscCall(VecView(toGlob, viewer_));
    PetscFunctionReturn(0);
  };
  PetscCall(put(disc_->dm, wLoc, 0, dmV_, vLoc_, vGlob_, "velocity"));
  PetscCall(put(disc_->dm, wLoc, 1, dmS_, sLoc_, sGlob_, "pressure"));
  PetscCall(put(disc_->dmVec, etaLoc, 0, dmV_, vLoc_, vGlob_, "wall_displacement"));
  PetscCall(put(disc_->dmVec, dLoc, 0, dmV_, vLoc_, vGlob_, "mesh_displacement"));
  PetscCall(wss_.Compute(wLoc, dLoc, vGlob_));
  PetscCall(PetscObjectSetName((PetscObject)vGlob_.get(), "wall_shear_stress"));
  PetscCall(VecView(vGlob_, viewer_));
  PetscFunctionReturn(0);
}

PetscErrorCode FieldWriter::Finish()
{
  MPI_Comm    comm = PetscObjectComm((PetscObject)disc_->dm.get());
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  // the time of each output step, as /time (read by petsc_gen_xdmf.py for the XDMF time series)
  {
    VecHandle   tv;
    PetscScalar *a;
    PetscCall(PetscViewerHDF5PopTimestepping(viewer_));
    PetscCall(VecCreateMPI(comm, rank ? 0 : (PetscInt)times_.size(), PETSC_DETERMINE, tv.out()));
    PetscCall(PetscObjectSetName((PetscObject)tv.get(), "time"));
    PetscCall(VecGetArray(tv, &a));
    if (!rank)
      for (size_t i = 0; i < times_.size(); ++i) a[i] = times_[i];
    PetscCall(VecRestoreArray(tv, &a));
    PetscCall(VecView(tv, viewer_));
  }
  {
    PetscViewer v = viewer_.release(); // destroyed here, with error checking
    PetscCall(PetscViewerPopFormat(v));
    PetscCall(PetscViewerDestroy(&v)); // flushes: an error here must not publish the file
  }
  int failed = 0;
  if (!rank) {
    failed = std::rename((dir_ + "/fields.h5.partial").c_str(), (dir_ + "/fields.h5").c_str()) != 0;
    // XDMF written by PETSc's own generator (reads the HDF5 layout it wrote)
    std::string cmd = "cd '" + dir_ + "' && /usr/bin/python3 /usr/lib/petsc/lib/petsc/bin/petsc_gen_xdmf.py fields.h5 > /dev/null 2>&1";
    if (!failed && std::system(cmd.c_str()) != 0) PetscCall(PetscPrintf(PETSC_COMM_SELF, "warning: XDMF generation failed (%s)\n", cmd.c_str()));
  }
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot rename %s/fields.h5.partial", dir_.c_str());
  PetscFunctionReturn(0);
}

} // namespace ifsi
