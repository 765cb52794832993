#include "ifsi/io/files.hpp"

#include <hdf5.h>

#include <cstdio>
#include <fstream>
#include <unistd.h>

namespace ifsi::io {

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), tmp_(path_ + ".tmp" + std::to_string(getpid())) { }

AtomicFile::AtomicFile(std::string path, MPI_Comm) : path_(std::move(path)), tmp_(path_ + ".tmp") { } // one name on every rank; a killed run's is overwritten by the next

AtomicFile::~AtomicFile()
{
  if (!committed_) unlink(tmp_.c_str()); // (absent on the ranks that did not write it)
}

PetscErrorCode AtomicFile::Commit()
{
  PetscFunctionBeginUser;
  PetscCheck(std::rename(tmp_.c_str(), path_.c_str()) == 0, PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "cannot rename %s to %s", tmp_.c_str(), path_.c_str());
  committed_ = true;
  PetscFunctionReturn(0);
}

PetscErrorCode AtomicFile::Commit(MPI_Comm comm)
{
  PetscMPIInt rank;
  int         failed = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) failed = std::rename(tmp_.c_str(), path_.c_str()) != 0;
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  PetscCheck(!failed, comm, PETSC_ERR_FILE_WRITE, "cannot rename %s to %s", tmp_.c_str(), path_.c_str());
  committed_ = true;
  PetscFunctionReturn(0);
}

PetscErrorCode WriteTextFile(const std::string &path, const std::string &text)
{
  AtomicFile file(path);
  PetscFunctionBeginUser;
  {
    std::ofstream f(file.tmp());
    f << text;
    f.flush();
    PetscCheck(f.good(), PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "writing %s failed", file.tmp().c_str());
  }
  PetscCall(file.Commit());
  PetscFunctionReturn(0);
}

PetscErrorCode Hdf5Writer::Open(const std::string &path)
{
  PetscFunctionBeginUser;
  PetscCheck(!file_, PETSC_COMM_SELF, PETSC_ERR_ORDER, "Hdf5Writer: %s is already open", file_->path().c_str());
  file_ = std::make_unique<AtomicFile>(path);
  id_   = H5Fcreate(file_->tmp().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ok_   = id_ >= 0;
  PetscCheck(ok_, PETSC_COMM_SELF, PETSC_ERR_FILE_OPEN, "cannot create %s", file_->tmp().c_str());
  PetscFunctionReturn(0);
}

void Hdf5Writer::Dataset(const char *name, const std::vector<unsigned long long> &dims, const double *data)
{
  if (id_ < 0) return;
  std::vector<hsize_t> d(dims.begin(), dims.end());
  const hid_t          sp = H5Screate_simple((int)d.size(), d.data(), NULL);
  const hid_t          ds = H5Dcreate2(id_, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  ok_                     = ok_ && sp >= 0 && ds >= 0 && H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0;
  if (ds >= 0) H5Dclose(ds);
  if (sp >= 0) H5Sclose(sp);
}

void Hdf5Writer::Attribute(const char *name, double value)
{
  if (id_ < 0) return;
  const hid_t sp = H5Screate(H5S_SCALAR);
  const hid_t at = H5Acreate2(id_, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT);
  ok_            = ok_ && sp >= 0 && at >= 0 && H5Awrite(at, H5T_NATIVE_DOUBLE, &value) >= 0;
  if (at >= 0) H5Aclose(at);
  if (sp >= 0) H5Sclose(sp);
}

PetscErrorCode Hdf5Writer::Close()
{
  PetscFunctionBeginUser;
  PetscCheck(file_, PETSC_COMM_SELF, PETSC_ERR_ORDER, "Hdf5Writer: nothing open");
  if (H5Fclose((hid_t)id_) < 0) ok_ = false; // the data are flushed here
  id_ = -1;
  PetscCheck(ok_, PETSC_COMM_SELF, PETSC_ERR_FILE_WRITE, "writing %s failed", file_->tmp().c_str());
  PetscCall(file_->Commit());
  file_.reset();
  PetscFunctionReturn(0);
}

Hdf5Writer::~Hdf5Writer()
{
  if (id_ >= 0) H5Fclose((hid_t)id_); // then file_ unlinks the uncommitted temporary
}

} // namespace ifsi::io
