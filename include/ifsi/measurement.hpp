#pragma once
// Measurements of the wall (DESIGN.md §3, docs/inverse.md "Observation kinds") and the
// observation operator. One HDF5 file per data set, its kind told by the dataset it holds:
//   displacement  `points` (Np×d, reference coordinates on Σ or in the wall), `displacement`
//                 (Nt×Np×d): the wall's displacement at material points (registration, the
//                 paper's synthetic data);
//   normal        `points`, `normals` (Np×d, unit), `normal_displacement` (Nt×Np): its component
//                 along the given normals only (or -obs_component normal on a displacement file
//                 with normals);
//   surface       `surface_points` (N×d), `frame` (N, the frame of each point), `times` one per
//                 frame: segmented lumen surfaces, positions that are not material points; each is
//                 fitted by its signed distance to the model's deformed interface (linearised);
//                 optional `reference_points` (Nr×d): the lumen at rest (the segmentation the mesh
//                 was made from), whose distance to the model's wall at rest is subtracted;
//   diameter      `station_points` (Ns×d, a point on each station's line across the lumen),
//                 `station_axes` (Ns×d, the line's direction), `diameter` (Nt×Ns, the lumen's
//                 width along the line, absolute);
//   area          (3D) `station_points` (Ns×3, a point inside the lumen on each station's plane),
//                 `station_normals` (Ns×3, the plane's normal, along the vessel), `area` (Nt×Ns,
//                 the lumen's cross-section in that plane, absolute: cine or phase-contrast MRI).
//   (diameter, area: optional `station_names` (Ns strings), named in messages)
// All kinds: `times` (Nt), optional `mask` and `sigma` (per datum: Nt×Np, Nt×Ns; a surface's
// `sigma` is N, one per point). Read on rank 0, validated, broadcast.
//
// In the inverse every kind is values v (Nt × Np × ncomp, ncomp = d for displacement, 1 for the
// others) with weights (Nt × Np) and one row of the observation operator per value: B_w maps the
// step velocity w (global vector of the FSI DM) to the increment of the observed quantity,
// restricted to wall dofs, so that
//   B η^{n} = B η^{n−1} + Δt B_w w^{n}.
// Rows live on rank 0; columns follow the FSI DM. Where the values depend on the model's
// reference geometry (a surface point's distance to Σ, a station's diameter or area at rest), Setup
// computes them on its mesh from what was read (a surface's points are Np points observed at one
// frame each: weight 0 at the other frames).
#include "ifsi/discretization.hpp"

#include <string>
#include <vector>

namespace ifsi {

struct Measurements {
  std::string         kind = "displacement"; // displacement | normal | surface | diameter | area
  PetscInt            dim = 0, np = 0, nt = 0, ncomp = 0; // ncomp: values per point and instant
  std::vector<double> points, normals, times, disp, weight; // normals: optional for displacement (plots); weight = mask / sigma² (Nt×Np), 1 by default
  std::vector<double> axes;     // diameter: unit direction of each station's line; area: its plane's unit normal (Np×d)
  std::vector<double> stationValues; // diameter, area: the measured width or area (Nt×Np), as read (disp = it − the model's at rest)
  std::vector<std::string> stationNames; // diameter, area, optional (`station_names`): a name per station, for messages
  // "station 3" or "station 3 'ica-1'"
  std::string         StationLabel(PetscInt s) const { return "station " + std::to_string(s) + ((size_t)s < stationNames.size() ? " '" + stationNames[s] + "'" : ""); }
  std::vector<PetscInt> frame;  // surface: the frame (instant) of each point
  std::vector<double> reference; // surface, optional: the lumen at rest (Nr×d), whose distance to Σ is subtracted
  std::vector<double> shift;     // surface, optional: each point's tangential motion (N×d), undone before its foot on Σ is found (-obs_relinearise)
  std::string         path;
  bool                hasSigma = false; // weights include 1/σ² from the file
  bool                meshDependent() const { return kind == "surface" || kind == "diameter" || kind == "area"; }
};

// Read and validate (kind, dimension, shapes, NaN/Inf, mask/sigma values, times within (0, T]);
// -obs_component normal turns a displacement file with normals into the normal kind.
PetscErrorCode ReadMeasurements(MPI_Comm comm, const std::string &path, PetscInt dim, PetscReal T, Measurements *m);

// The interface's normals at the points of the mesh: on every copy of a point, the sum of the unit
// normals (fluid → wall) of the interface faces around it; onIface flags the points of Σ.
PetscErrorCode InterfacePointNormals(DM dm, const Discretization &disc, std::vector<PetscReal> &nrm, std::vector<char> &onIface);

class ObservationOperator {
public:
  // Locate the points (project them onto Σ where the kind asks); error if one is outside the
  // mesh or off the wall by more than the tolerance. Fills m->disp for the mesh-dependent kinds.
  PetscErrorCode Setup(Discretization &disc, Measurements &m);
  Mat            Bw() const { return Bw_; }
  // surface: each point's foot on Σ and the direction it is observed along (N×d, every rank)
  const std::vector<PetscReal> &Feet() const { return feet_; }
  const std::vector<PetscReal> &Directions() const { return directions_; }
  // vectors with the row layout (all entries on rank 0)
  PetscErrorCode CreateObservationVec(Vec *v) const;

private:
  MatHandle              Bw_;
  std::vector<PetscReal> feet_, directions_;
};

} // namespace ifsi
