#include "ifsi/observation.hpp"

#include "ifsi/measurement.hpp"

#include "ifsi/io/files.hpp"
#include "ifsi/log.hpp"

#include <hdf5.h>
#include <petscsf.h>

#include <algorithm>
#include <map>
#include <random>
#include <sstream>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <unistd.h>

namespace ifsi {

namespace {
// Byte copy of a file; false if either side failed (a missing source included).
bool CopyFile(const std::string &from, const std::string &to)
{
  std::ifstream in(from, std::ios::binary);
  if (!in) return false;
  std::ofstream out(to, std::ios::binary | std::ios::trunc);
  out << in.rdbuf();
  out.close();
  return bool(in) && bool(out);
}
} // namespace

PetscErrorCode InterfaceRecorder::Setup(Discretization &disc)
{
  DM           dm = disc.dmVec;
  PetscSection s;
  PetscSF      sf;
  PetscInt     pStart, pEnd, nleaves;
  const PetscInt *leaves;
  PetscMPIInt  size, rank;
  PetscFunctionBeginUser;
  comm_ = PetscObjectComm((PetscObject)dm);
  dim_  = disc.dim;
  PetscCallMPI(MPI_Comm_size(comm_, &size));
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  PetscCall(DMGetLocalSection(dm, &s));
  PetscCall(DMPlexGetChart(dm, &pStart, &pEnd));
  PetscCall(DMGetPointSF(dm, &sf));
  PetscCall(PetscSFGetGraph(sf, NULL, &nleaves, &leaves, NULL));
  std::vector<char> ghost(pEnd - pStart, 0);
  for (PetscInt i = 0; i < nleaves; ++i) ghost[(leaves ? leaves[i] : i) - pStart] = 1;

  // fluid→wall unit normals of the interface faces, summed on their closure points
  std::vector<PetscReal> nrm;
  std::vector<char>      onIface;
  PetscCall(InterfacePointNormals(dm, disc, nrm, onIface));

  Vec                coords;
  PetscSection       cs;
  DM                 cdm;
  const PetscScalar *ca;
  PetscCall(DMGetCoordinatesLocal(dm, &coords));
  PetscCall(DMGetCoordinateDM(dm, &cdm));
  PetscCall(DMGetLocalSection(cdm, &cs));
  PetscInt csStart, csEnd;
  PetscCall(PetscSectionGetChart(cs, &csStart, &csEnd));
  PetscCall(VecGetArrayRead(coords, &ca));
  std::vector<double> pack; // per owned point: coords(dim), normal(dim)
  localOffsets_.clear();
  for (PetscInt p = pStart; p < pEnd; ++p) {
    PetscInt dof, off;
    if (!onIface[p - pStart] || ghost[p - pStart]) continue;
    PetscCall(PetscSectionGetDof(s, p, &dof));
    if (dof == 0) continue;
    PetscCheck(dof == dim_, PETSC_COMM_SELF, PETSC_ERR_SUP, "interface observation needs one node per point (P2)");
    PetscCall(PetscSectionGetOffset(s, p, &off));
    localOffsets_.push_back(off);
    // node position: vertex, or mean of the vertices of an edge (P2 midpoint)
    double   X[3] = {0, 0, 0};
    PetscInt *cl = NULL, ncl, nv = 0;
    PetscCall(DMPlexGetTransitiveClosure(dm, p, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl; ++j) {
      PetscInt cdof, coff;
      if (cl[2 * j] < csStart || cl[2 * j] >= csEnd) continue;
      PetscCall(PetscSectionGetDof(cs, cl[2 * j], &cdof));
      if (!cdof) continue;
      PetscCall(PetscSectionGetOffset(cs, cl[2 * j], &coff));
      for (PetscInt d = 0; d < dim_; ++d) X[d] += PetscRealPart(ca[coff + d]);
      ++nv;
    }
    PetscCall(DMPlexRestoreTransitiveClosure(dm, p, PETSC_TRUE, &ncl, &cl));
    double nn = 0;
    for (PetscInt d = 0; d < dim_; ++d) nn += nrm[(p - pStart) * dim_ + d] * nrm[(p - pStart) * dim_ + d];
    nn = nn > 0 ? std::sqrt(nn) : 1.0;
    for (PetscInt d = 0; d < dim_; ++d) pack.push_back(X[d] / nv);
    for (PetscInt d = 0; d < dim_; ++d) pack.push_back(nrm[(p - pStart) * dim_ + d] / nn);
  }
  PetscCall(VecRestoreArrayRead(coords, &ca));

  int nloc = (int)localOffsets_.size();
  std::vector<int> nper(size);
  PetscCallMPI(MPI_Gather(&nloc, 1, MPI_INT, nper.data(), 1, MPI_INT, 0, comm_));
  counts_.assign(size, 0);
  displs_.assign(size, 0);
  std::vector<int> pc(size), pd(size);
  int total = 0;
  if (!rank)
    for (int r = 0; r < size; ++r) {
      counts_[r] = nper[r] * (int)dim_;
      displs_[r] = total * (int)dim_;
      pc[r]      = 2 * counts_[r];
      pd[r]      = 2 * displs_[r];
      total += nper[r];
    }
  std::vector<double> all(rank ? 0 : 2 * total * dim_);
  PetscCallMPI(MPI_Gatherv(pack.data(), (int)pack.size(), MPI_DOUBLE, all.data(), pc.data(), pd.data(), MPI_DOUBLE, 0, comm_));
  np_ = total;
  PetscCallMPI(MPI_Bcast(&np_, 1, MPIU_INT, 0, comm_));
  if (!rank) {
    order_.resize(total);
    std::iota(order_.begin(), order_.end(), 0);
    const PetscInt D = dim_;
    // node coordinates are computed identically on every partition: exact lexicographic order
    std::sort(order_.begin(), order_.end(), [&](PetscInt a, PetscInt b) {
      return std::lexicographical_compare(&all[2 * D * a], &all[2 * D * a + D], &all[2 * D * b], &all[2 * D * b + D]);
    });
    points_.resize(total * D);
    normals_.resize(total * D);
    for (PetscInt i = 0; i < total; ++i)
      for (PetscInt d = 0; d < D; ++d) {
        points_[i * D + d]  = all[2 * D * order_[i] + d];
        normals_[i * D + d] = all[2 * D * order_[i] + D + d];
      }
  }
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::Reserve(PetscInt n)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  if (!rank) {
    times_.reserve(n);
    data_.reserve((size_t)n * np_ * dim_);
  }
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::Record(PetscReal t, Vec etaLoc)
{
  const PetscScalar *e;
  PetscMPIInt        rank;
  PetscFunctionBeginUser;
  PetscCall(InStage(&LogStages::observe, [&]() -> PetscErrorCode {
    PetscCallMPI(MPI_Comm_rank(comm_, &rank));
    std::vector<double> v;
    PetscCall(VecGetArrayRead(etaLoc, &e));
    for (PetscInt off : localOffsets_)
      for (PetscInt d = 0; d < dim_; ++d) v.push_back(PetscRealPart(e[off + d]));
    PetscCall(VecRestoreArrayRead(etaLoc, &e));
    std::vector<double> all(rank ? 0 : np_ * dim_);
    PetscCallMPI(MPI_Gatherv(v.data(), (int)v.size(), MPI_DOUBLE, all.data(), counts_.data(), displs_.data(), MPI_DOUBLE, 0, comm_));
    std::vector<double> row(rank ? 0 : (size_t)np_ * dim_); // the instant in the sorted point order
    for (PetscInt i = 0; !rank && i < np_; ++i)
      for (PetscInt d = 0; d < dim_; ++d) row[i * dim_ + d] = all[order_[i] * dim_ + d];
    if (!rank && keepInMemory_) {
      times_.push_back(t);
      data_.insert(data_.end(), row.begin(), row.end());
    }
    int failed = 0;
    if (!rank && sfile_ >= 0) { // append the instant: displacement first, then its time (a reader trusts times)
      const hsize_t n = srows_ + 1, dd[3] = {n, (hsize_t)np_, (hsize_t)dim_}, start[3] = {srows_, 0, 0}, cnt[3] = {1, (hsize_t)np_, (hsize_t)dim_};
      failed |= H5Dset_extent(sdisp_, dd) < 0;
      hid_t fs = H5Dget_space(sdisp_), ms = H5Screate_simple(3, cnt, NULL);
      failed |= H5Sselect_hyperslab(fs, H5S_SELECT_SET, start, NULL, cnt, NULL) < 0 || H5Dwrite(sdisp_, H5T_NATIVE_DOUBLE, ms, fs, H5P_DEFAULT, row.data()) < 0;
      H5Sclose(fs), H5Sclose(ms);
      const hsize_t nt[1] = {n}, st1[1] = {srows_}, c1[1] = {1};
      failed |= H5Dset_extent(stimes_, nt) < 0;
      fs = H5Dget_space(stimes_), ms = H5Screate_simple(1, c1, NULL);
      failed |= H5Sselect_hyperslab(fs, H5S_SELECT_SET, st1, NULL, c1, NULL) < 0 || H5Dwrite(stimes_, H5T_NATIVE_DOUBLE, ms, fs, H5P_DEFAULT, &t) < 0;
      H5Sclose(fs), H5Sclose(ms);
      failed |= H5Fflush(sfile_, H5F_SCOPE_LOCAL) < 0;
      srows_ = n;
    }
    PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm_));
    PetscCheck(!failed, comm_, PETSC_ERR_FILE_WRITE, "cannot append to %s", spath_.c_str());
    return PetscErrorCode(0);
  }));
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::StreamTo(const std::string &path, const std::vector<std::pair<std::string, double>> &attrs, PetscInt keepSteps, bool keepInMemory)
{
  PetscMPIInt rank;
  int         err = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  keepInMemory_ = keepInMemory;
  spath_        = path;
  if (!keepInMemory) times_.clear(), times_.shrink_to_fit(), data_.clear(), data_.shrink_to_fit();
  if (!rank) {
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL); // failures are reported once, below, on comm_
    const hsize_t np = (hsize_t)np_, D = (hsize_t)dim_;
    if (keepSteps > 0) { // a resumed run: the instants up to its checkpoint stay, the rest go
      // from the checkpoint's consistent copy (Snapshot), when there is one
      if (std::ifstream(path + ".ckpt").good() && !CopyFile(path + ".ckpt", path)) err = 1;
      sfile_  = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
      stimes_ = sfile_ >= 0 ? H5Dopen2(sfile_, "times", H5P_DEFAULT) : -1;
      sdisp_  = sfile_ >= 0 ? H5Dopen2(sfile_, "displacement", H5P_DEFAULT) : -1;
      hsize_t dims[3] = {0, 0, 0}, nt = 0;
      if (stimes_ < 0 || sdisp_ < 0) err = 1;
      else {
        hid_t a = H5Dget_space(stimes_), b = H5Dget_space(sdisp_);
        H5Sget_simple_extent_dims(a, &nt, NULL);
        if (H5Sget_simple_extent_ndims(b) != 3) err = 2;
        else H5Sget_simple_extent_dims(b, dims, NULL);
        H5Sclose(a), H5Sclose(b);
        if (!err && (dims[1] != np || dims[2] != D || std::min(nt, dims[0]) < (hsize_t)keepSteps)) err = 2;
      }
      if (!err) {
        const hsize_t d3[3] = {(hsize_t)keepSteps, np, D}, d1[1] = {(hsize_t)keepSteps};
        if (H5Dset_extent(sdisp_, d3) < 0 || H5Dset_extent(stimes_, d1) < 0) err = 1;
        srows_ = (unsigned long long)keepSteps;
      }
    } else {
      // chunks of one instant; unlimited along time
      hid_t         fcpl = H5P_DEFAULT;
      const hsize_t d3[3] = {0, np, D}, m3[3] = {H5S_UNLIMITED, np, D}, c3[3] = {1, np, D};
      const hsize_t d1[1] = {0}, m1[1] = {H5S_UNLIMITED}, c1[1] = {1024};
      std::remove(path.c_str());
      sfile_ = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT);
      if (sfile_ < 0) err = 1;
      else {
        auto fixed = [&](const char *name, const std::vector<double> &v) {
          const hsize_t dims[2] = {np, D};
          hid_t         sp = H5Screate_simple(2, dims, NULL), ds = H5Dcreate2(sfile_, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
          if (ds < 0 || H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0) err = 1;
          if (ds >= 0) H5Dclose(ds);
          H5Sclose(sp);
        };
        fixed("points", points_);
        fixed("normals", normals_);
        auto growing = [&](const char *name, int rank, const hsize_t *d, const hsize_t *m, const hsize_t *c) -> hid_t {
          hid_t sp = H5Screate_simple(rank, d, m), pl = H5Pcreate(H5P_DATASET_CREATE);
          H5Pset_chunk(pl, rank, c);
          hid_t ds = H5Dcreate2(sfile_, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, pl, H5P_DEFAULT);
          H5Pclose(pl), H5Sclose(sp);
          if (ds < 0) err = 1;
          return ds;
        };
        stimes_ = growing("times", 1, d1, m1, c1);
        sdisp_  = growing("displacement", 3, d3, m3, c3);
        for (const auto &a : attrs) { // the same attributes as WriteObservationFile's
          hid_t sp = H5Screate(H5S_SCALAR), at = H5Acreate2(sfile_, a.first.c_str(), H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT);
          if (at < 0 || H5Awrite(at, H5T_NATIVE_DOUBLE, &a.second) < 0) err = 1;
          if (at >= 0) H5Aclose(at);
          H5Sclose(sp);
        }
        if (!err && H5Fflush(sfile_, H5F_SCOPE_LOCAL) < 0) err = 1;
        srows_ = 0;
      }
    }
  }
  PetscCallMPI(MPI_Bcast(&err, 1, MPI_INT, 0, comm_));
  PetscCheck(err != 1, comm_, PETSC_ERR_FILE_WRITE, "cannot stream the interface history to %s", path.c_str());
  PetscCheck(err != 2, comm_, PETSC_ERR_USER_INPUT, "the interface history %s does not match this run (another mesh, or fewer instants than its checkpoint)", path.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::EndStream(const std::string &finalPath)
{
  PetscMPIInt rank;
  int         err = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  if (!rank && sfile_ >= 0) {
    err |= H5Dclose((hid_t)stimes_) < 0;
    err |= H5Dclose((hid_t)sdisp_) < 0;
    err |= H5Fclose((hid_t)sfile_) < 0;
    sfile_ = stimes_ = sdisp_ = -1;
    if (!err && !finalPath.empty()) {
      err |= std::rename(spath_.c_str(), finalPath.c_str()) != 0;
      std::remove((spath_ + ".ckpt").c_str());
    }
  }
  PetscCallMPI(MPI_Bcast(&err, 1, MPI_INT, 0, comm_));
  PetscCheck(!err, comm_, PETSC_ERR_FILE_WRITE, "cannot finish %s (from %s)", finalPath.c_str(), spath_.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::Snapshot(const std::string &path)
{
  PetscMPIInt rank;
  int         err = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  if (!rank && sfile_ >= 0) {
    err = H5Fflush((hid_t)sfile_, H5F_SCOPE_LOCAL) < 0;
    if (!err) err = !CopyFile(spath_, path + ".tmp") || std::rename((path + ".tmp").c_str(), path.c_str()) != 0;
  }
  PetscCallMPI(MPI_Bcast(&err, 1, MPI_INT, 0, comm_));
  PetscCheck(!err, comm_, PETSC_ERR_FILE_WRITE, "cannot copy the interface history to %s", path.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode ReadSyntheticOptions(MPI_Comm comm, SyntheticOptions &so)
{
  char path[PETSC_MAX_PATH_LEN] = "", type[32], scale[32];
  PetscFunctionBeginUser;
  PetscCall(PetscStrncpy(type, so.type.c_str(), sizeof(type)));
  PetscCall(PetscStrncpy(scale, so.scale.c_str(), sizeof(scale)));
  PetscOptionsBegin(comm, "", "Synthetic measurements", "ifsi");
  PetscCall(PetscOptionsString("-synthetic_data", "write noisy, subsampled measurements to FILE", "", path, path, sizeof(path), NULL));
  {
    PetscReal lv[64];
    PetscInt  n = 64;
    PetscBool set;
    PetscCall(PetscOptionsRealArray("-noise_level", "noise level(s) P (fraction of the maximum displacement)", "", lv, &n, &set));
    if (set) so.levels.assign(lv, lv + n);
  }
  PetscCall(PetscOptionsString("-noise_type", "uniform (P M U(-1/2,1/2)) or gaussian (P M N(0,1))", "", type, type, sizeof(type), NULL));
  PetscCall(PetscOptionsString("-noise_scale", "M per instant or global (space and time)", "", scale, scale, sizeof(scale), NULL));
  {
    PetscInt  sd[64], n = 64;
    PetscBool set;
    PetscCall(PetscOptionsIntArray("-noise_seed", "random seed(s)", "", sd, &n, &set));
    if (set) so.seeds.assign(sd, sd + n);
  }
  PetscCall(PetscOptionsInt("-sample_points", "keep every p-th point along each wall", "", so.p, &so.p, NULL));
  PetscCall(PetscOptionsInt("-sample_steps", "keep every q-th instant", "", so.q, &so.q, NULL));
  PetscOptionsEnd();
  so.path = path, so.type = type, so.scale = scale;
  for (PetscReal l : so.levels) PetscCheck(l >= 0 && std::isfinite(l), comm, PETSC_ERR_USER_INPUT, "-noise_level must be >= 0");
  PetscCheck(!so.levels.empty() && !so.seeds.empty(), comm, PETSC_ERR_USER_INPUT, "-noise_level and -noise_seed need at least one value");
  PetscCheck(so.type == "uniform" || so.type == "gaussian", comm, PETSC_ERR_USER_INPUT, "-noise_type must be uniform or gaussian (got %s)", type);
  PetscCheck(so.scale == "instant" || so.scale == "global", comm, PETSC_ERR_USER_INPUT, "-noise_scale must be instant or global (got %s)", scale);
  PetscCheck(so.p >= 1 && so.q >= 1, comm, PETSC_ERR_USER_INPUT, "-sample_points and -sample_steps must be >= 1");
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::WriteSynthetic(const SyntheticOptions &so, const std::vector<std::pair<std::string, double>> &attrs) const
{
  PetscMPIInt rank;
  int         failed = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  if (!rank) {
    const PetscInt D = dim_, nt = (PetscInt)times_.size();
    // every p-th point along each wall: walls = groups of the normal's last component sign
    std::vector<PetscInt> keep;
    std::map<int, PetscInt> count;
    for (PetscInt i = 0; i < np_; ++i) {
      const double nz  = normals_[i * D + D - 1];
      const int    grp = nz > 1e-8 ? 1 : (nz < -1e-8 ? -1 : 0);
      if (count[grp]++ % so.p == 0) keep.push_back(i);
    }
    std::vector<double> pts, nrm;
    for (PetscInt i : keep)
      for (PetscInt d = 0; d < D; ++d) pts.push_back(points_[i * D + d]), nrm.push_back(normals_[i * D + d]);
    double Mglobal = 0;
    for (double v : data_) Mglobal = std::max(Mglobal, std::abs(v));
    const bool many = so.levels.size() * so.seeds.size() > 1;
    for (PetscReal level : so.levels)
      for (PetscInt seed : so.seeds) {
        std::vector<double>                    t, disp, sigma;
        std::mt19937_64                        gen((unsigned long long)seed);
        std::uniform_real_distribution<double> U(-0.5, 0.5);
        std::normal_distribution<double>       G(0.0, 1.0);
        for (PetscInt k = so.q - 1; k < nt; k += so.q) {
          double M = Mglobal;
          if (so.scale == "instant") {
            M = 0;
            for (PetscInt i = 0; i < np_ * D; ++i) M = std::max(M, std::abs(data_[k * np_ * D + i]));
          }
          if (level > 0 && M == 0) continue; // no motion yet: the noise model gives σ = 0, the instant carries nothing
          t.push_back(times_[k]);
          for (PetscInt i : keep) {
            for (PetscInt d = 0; d < D; ++d) disp.push_back(data_[(k * np_ + i) * D + d] + level * M * (so.type == "uniform" ? U(gen) : G(gen)));
            sigma.push_back(level * M * (so.type == "uniform" ? 1.0 / std::sqrt(12.0) : 1.0));
          }
        }
        std::vector<std::pair<std::string, double>> a(attrs);
        a.push_back({"noise_level", level});
        a.push_back({"noise_seed", (double)seed});
        a.push_back({"sample_points", (double)so.p});
        a.push_back({"sample_steps", (double)so.q});
        std::string path = so.path;
        if (many) { // <stem>_P<level>_s<seed>.h5
          std::ostringstream suffix;
          suffix << "_P" << level << "_s" << seed;
          const size_t dot = path.rfind(".h5");
          path             = dot == std::string::npos ? path + suffix.str() : path.substr(0, dot) + suffix.str() + ".h5";
        }
        PetscCall(PetscPushErrorHandler(PetscReturnErrorHandler, NULL));
        failed |= WriteObservationFile(path, D, pts, nrm, t, disp, a, level > 0 ? &sigma : nullptr) != 0;
        PetscCall(PetscPopErrorHandler());
      }
  }
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm_));
  PetscCheck(!failed, comm_, PETSC_ERR_FILE_WRITE, "cannot write %s", so.path.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode InterfaceRecorder::Restore(const std::string &path, PetscReal tMax)
{
  PetscMPIInt rank;
  int         err = 0;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm_, &rank));
  if (!rank) {
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0) err = 1;
    else {
      H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
      hid_t   dt = H5Dopen2(f, "times", H5P_DEFAULT), dd = H5Dopen2(f, "displacement", H5P_DEFAULT);
      hid_t   st = dt >= 0 ? H5Dget_space(dt) : -1, sd = dd >= 0 ? H5Dget_space(dd) : -1;
      hsize_t nt = 0, dims[3] = {0, 0, 0};
      if (st < 0 || sd < 0 || H5Sget_simple_extent_ndims(st) != 1 || H5Sget_simple_extent_ndims(sd) != 3) err = 2;
      else {
        H5Sget_simple_extent_dims(st, &nt, NULL);
        H5Sget_simple_extent_dims(sd, dims, NULL);
        if (dims[0] != nt || dims[1] != (hsize_t)np_ || dims[2] != (hsize_t)dim_) err = 2;
      }
      if (!err) {
        std::vector<double> t(nt), d(nt * np_ * dim_);
        if (H5Dread(dt, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, t.data()) < 0 || H5Dread(dd, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, d.data()) < 0) err = 1;
        times_.clear();
        data_.clear();
        for (hsize_t k = 0; k < nt && !err; ++k) {
          if (t[k] > tMax * (1 + 1e-12)) break;
          times_.push_back(t[k]);
          data_.insert(data_.end(), d.begin() + k * np_ * dim_, d.begin() + (k + 1) * np_ * dim_);
        }
      }
      if (st >= 0) H5Sclose(st);
      if (sd >= 0) H5Sclose(sd);
      if (dt >= 0) H5Dclose(dt);
      if (dd >= 0) H5Dclose(dd);
      H5Fclose(f);
    }
  }
  PetscCallMPI(MPI_Bcast(&err, 1, MPI_INT, 0, comm_));
  PetscCheck(err != 1, comm_, PETSC_ERR_FILE_OPEN, "cannot read the observations to restart from: %s", path.c_str());
  PetscCheck(err != 2, comm_, PETSC_ERR_USER_INPUT, "observations in %s do not match this mesh", path.c_str());
  PetscFunctionReturn(0);
}

PetscErrorCode WriteObservationFile(const std::string &path, PetscInt dim, const std::vector<double> &points, const std::vector<double> &normals, const std::vector<double> &times,
                                    const std::vector<double> &disp, const std::vector<std::pair<std::string, double>> &attrs, const std::vector<double> *sigma, const std::string &kind,
                                    const NamedValues &more)
{
  const unsigned long long np = points.size() / dim, nt = times.size(), D = dim;
  io::Hdf5Writer           h5;
  PetscFunctionBeginUser;
  for (const auto &[name, v] : more) PetscCheck(v.size() == disp.size(), PETSC_COMM_SELF, PETSC_ERR_PLIB, "%s: %zu values for %zu", name.c_str(), v.size(), disp.size());
  PetscCall(h5.Open(path));
  h5.Dataset("points", {np, D}, points.data());
  if (!normals.empty()) h5.Dataset("normals", {np, D}, normals.data());
  h5.Dataset("times", {nt}, times.data());
  // one value per point for the scalar kinds (measurement.hpp), named as their data files name it
  const std::vector<unsigned long long> shape = kind == "displacement" ? std::vector<unsigned long long>{nt, np, D} : std::vector<unsigned long long>{nt, np};
  h5.Dataset(kind == "displacement" ? "displacement" : kind == "normal" ? "normal_displacement" : kind == "surface" ? "surface_distance" : kind == "area" ? "area_change" : "diameter_change", shape, disp.data());
  for (const auto &[name, v] : more) h5.Dataset(name.c_str(), shape, v.data());
  if (sigma) h5.Dataset("sigma", {nt, np}, sigma->data());
  for (const auto &a : attrs) h5.Attribute(a.first.c_str(), a.second);
  PetscCall(h5.Close());
  PetscFunctionReturn(0);
}

} // namespace ifsi
