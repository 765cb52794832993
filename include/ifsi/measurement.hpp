#pragma once
// Measurements of the wall displacement (DESIGN.md §3) and the observation operator.
//
// File (HDF5): `points` (Np×d, reference coordinates on Σ or in the wall), `times` (Nt),
// `displacement` (Nt×Np×d), optional `mask` (Nt×Np; 1 observed, 0 missing) and `sigma`
// (Nt×Np; standard deviation per point). Read on rank 0, validated, broadcast.
//
// Observation operator: B_w maps the step velocity w (global vector of the FSI DM) to the
// displacement increment at the points, restricted to wall dofs, so that
//   B η^{n} = B η^{n−1} + Δt B_w w^{n}.
// Rows (point i, component c) → i·d + c live on rank 0; columns follow the FSI DM.
#include "ifsi/discretization.hpp"

#include <string>
#include <vector>

namespace ifsi {

struct Measurements {
  PetscInt            dim = 0, np = 0, nt = 0;
  std::vector<double> points, normals, times, disp, weight; // normals: optional (plots) // weight = mask / sigma² (Nt×Np), 1 by default
  std::string         path;
  bool                hasSigma = false; // weights include 1/σ² from the file
};

// Read and validate (dimension, shapes, NaN/Inf, mask/sigma values, times within (0, T]).
PetscErrorCode ReadMeasurements(MPI_Comm comm, const std::string &path, PetscInt dim, PetscReal T, Measurements *m);

class ObservationOperator {
public:
  // Locate the points; error if one is outside the mesh or not on the wall.
  PetscErrorCode Setup(Discretization &disc, const Measurements &m);
  Mat            Bw() const { return Bw_; }
  // vectors with the row layout (all entries on rank 0)
  PetscErrorCode CreateObservationVec(Vec *v) const;

private:
  MatHandle Bw_;
};

} // namespace ifsi
