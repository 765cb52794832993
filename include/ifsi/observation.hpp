#pragma once
// Wall-interface displacement in the mesh-independent observation format (DESIGN.md §3):
// HDF5 datasets `points` (Np×d, reference coordinates), `normals` (Np×d, unit, fluid → wall),
// `times` (Nt), `displacement` (Nt×Np×d). The points are the interface nodes of the velocity
// space (P2: vertices and edge midpoints), sorted lexicographically so the file does not depend
// on the partition.
#include "ifsi/discretization.hpp"

#include <string>
#include <vector>

namespace ifsi {

// Synthetic measurements from a forward run (paper §5): η_meas = η + P·M·U(−½, ½) per component
// (or P·M·N(0, 1)), M = max |η| over the points at each instant ("instant") or over all
// instants ("global"); every p-th point along each wall and every q-th instant; seeded.
struct SyntheticOptions {
  std::string path;             // -synthetic_data FILE ("" = none)
  std::vector<PetscReal> levels = {0}; // -noise_level P[,P2,...] (fraction)
  std::string type  = "uniform"; // -noise_type uniform|gaussian
  std::string scale = "instant"; // -noise_scale instant|global
  std::vector<PetscInt>  seeds  = {1}; // -noise_seed s[,s2,...]: one file per (level, seed) if several
  PetscInt    p = 1, q = 1;     // -sample_points p, -sample_steps q
};
PetscErrorCode ReadSyntheticOptions(MPI_Comm comm, SyntheticOptions &so);

class InterfaceRecorder {
public:
  PetscErrorCode Setup(Discretization &disc);
  // Room for n instants (rank 0): a run of known length records without the vector's doubling,
  // which would keep up to twice the history (and three times while it moves)
  PetscErrorCode Reserve(PetscInt n);
  // Record η (dmVec local vector) at time t.
  PetscErrorCode Record(PetscReal t, Vec etaLoc);
  // Restart: take back the instants t <= tMax recorded in an earlier file of the same run.
  PetscErrorCode Restore(const std::string &path, PetscReal tMax);
  // Write synthetic measurements (rank 0) from everything recorded.
  PetscErrorCode WriteSynthetic(const SyntheticOptions &so, const std::vector<std::pair<std::string, double>> &attrs) const;
  PetscInt numPoints() const { return np_; }

  // Streaming (issue 28: a 3D history no longer fits in memory): every later Record also appends
  // its instant to `path` (rank 0; extendable datasets, flushed each instant), so a killed run
  // leaves a readable file of the instants so far. keepSteps > 0 reopens the file of a resumed
  // run and keeps its first keepSteps instants; keepInMemory keeps the history in memory as well
  // (synthetic data need all of it). EndStream closes the file and renames it to finalPath ("": keeps its name).
  PetscErrorCode StreamTo(const std::string &path, const std::vector<std::pair<std::string, double>> &attrs, PetscInt keepSteps, bool keepInMemory);
  PetscErrorCode EndStream(const std::string &finalPath);
  // A consistent copy of the streamed file at a checkpoint (flushed, copied to a temporary name,
  // renamed): a kill during an append can leave the streamed file unreadable, never this copy.
  PetscErrorCode Snapshot(const std::string &path);

private:
  MPI_Comm              comm_ = MPI_COMM_NULL;
  PetscInt              dim_ = 0, np_ = 0;
  std::vector<PetscInt> localOffsets_;     // offsets of owned interface points in the local dmVec vector
  std::vector<int>      counts_, displs_;  // gather layout (rank 0), in doubles
  std::vector<PetscInt> order_;            // rank 0: sorted position → gathered index
  std::vector<double>   points_, normals_; // rank 0, sorted
  std::vector<double>   times_, data_;
  // rank 0, while streaming: the file, its times and displacement datasets, instants written
  long long   sfile_ = -1, stimes_ = -1, sdisp_ = -1;
  unsigned long long srows_ = 0;
  std::string spath_;
  bool        keepInMemory_ = true;
};

// HDF5 helpers shared by the writers
// (kind: of Measurements; the scalar kinds write Nt × Np values: normal_displacement, surface_distance
// (the model's displacement along its normal at each surface point's nearest point of Σ, or the
// data's signed distance there), diameter_change, area_change); `more`: further datasets of the values' shape
// (Nt × Np, × d for displacements), e.g. fit.h5's residual
using NamedValues = std::vector<std::pair<std::string, std::vector<double>>>;
PetscErrorCode WriteObservationFile(const std::string &path, PetscInt dim, const std::vector<double> &points, const std::vector<double> &normals, const std::vector<double> &times,
                                    const std::vector<double> &disp, const std::vector<std::pair<std::string, double>> &attrs, const std::vector<double> *sigma = nullptr,
                                    const std::string &kind = "displacement", const NamedValues &more = {});

} // namespace ifsi
