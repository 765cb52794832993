#pragma once
// How results reach the disk (every writer of the project): a file is written under a temporary
// name and renamed over its path only once complete, so a failed or killed run never destroys an
// earlier result; small serial HDF5 files (observations, estimate tables) through one writer.
#include <petscsys.h>

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace ifsi::io {

// `path` written through tmp(), renamed on Commit(); removed if never committed. The serial form
// belongs to the calling rank (temporary path.tmp<pid>); the collective one (a parallel HDF5
// viewer) has the same temporary path.tmp on every rank of comm and is committed with Commit(comm).
class AtomicFile {
public:
  explicit AtomicFile(std::string path);
  AtomicFile(std::string path, MPI_Comm comm);
  AtomicFile(const AtomicFile &)            = delete;
  AtomicFile &operator=(const AtomicFile &) = delete;
  ~AtomicFile();
  const std::string &tmp() const { return tmp_; }
  const std::string &path() const { return path_; }
  PetscErrorCode     Commit();              // rename tmp → path (this rank)
  PetscErrorCode     Commit(MPI_Comm comm); // rank 0 renames, every rank learns the outcome

private:
  std::string path_, tmp_;
  bool        committed_ = false;
};

// text (JSON, Markdown) to `path`, atomically (the calling rank)
PetscErrorCode WriteTextFile(const std::string &path, const std::string &text);

// A serial HDF5 file of double datasets and scalar attributes, written atomically: Close()
// checks every HDF5 call made since Open() and then renames.
class Hdf5Writer {
public:
  PetscErrorCode Open(const std::string &path);
  void           Dataset(const char *name, const std::vector<unsigned long long> &dims, const double *data);
  void           Attribute(const char *name, double value);
  PetscErrorCode Close();
  ~Hdf5Writer();

private:
  std::unique_ptr<AtomicFile> file_;
  long long   id_   = -1; // hid_t
  bool        ok_   = true;
};

} // namespace ifsi::io
