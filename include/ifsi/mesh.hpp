#pragma once
// Mesh input: gmsh file (or a .geo, or a lumen surface through scripts/mesh-vessel, meshed on first use), physical groups as labels,
// METIS (default) or any PetscPartitioner for distribution, refinement by options.
#include <petscdmplex.h>
#include <functional>
#include <string>

namespace ifsi {

struct MeshOptions {
  std::string file;            // -mesh
  double      h = -1.0;        // -mesh_h: size passed to gmsh when file is a .geo (<=0: .geo default)
  std::string geoArgs;         // from -mesh_geo_set NAME=VALUE,...: "-setnumber NAME VALUE ..." for gmsh
  std::string vesselArgs;      // -mesh_vessel_set/-mesh_vessel_names: scripts/mesh-vessel options for a lumen surface
  std::string partitioner = "metis"; // -mesh_partitioner metis|petsc (petsc: -petscpartitioner_type ...)
};

PetscErrorCode ReadMeshOptions(MPI_Comm comm, MeshOptions &opt);

// Create the distributed, refined mesh. The result has one label per gmsh physical group name.
PetscErrorCode CreateMesh(MPI_Comm comm, const MeshOptions &opt, DM *dm);

// A named label of the mesh (a gmsh physical group) and its single value; errors with a clear
// message if the mesh lacks it. `what` says why it is needed (e.g. "-bc_list").
struct LabelRef {
  DMLabel  label = nullptr;
  PetscInt value = -1;
};
PetscErrorCode GetRequiredLabel(DM dm, const std::string &name, const std::string &what, LabelRef *ref);

// The faces (height-1 points) of a face group. After refinement a face label also holds the
// new vertices (and in 3D edges) inside the labelled faces: they must not be taken for faces.
PetscErrorCode GetLabelFaces(DM dm, const LabelRef &ref, IS *faces);
// fn(face) for every local face of a face group (those of GetLabelFaces), in order
PetscErrorCode ForEachLabelFace(DM dm, const LabelRef &ref, const std::function<PetscErrorCode(PetscInt)> &fn);

// The reference coordinates (PETSc's cell, [−1, 1]^d) of n points x (n × d) in a cell: in a
// triangle or tetrahedron (the meshes' affine geometry) ξ = J⁻¹ (x − v0) − 1 from the cell's
// affine geometry, other cells by DMPlexCoordinatesToReference. (PETSc 3.18's
// DMPlexCoordinatesToReference sorts the cell-type label's stratum on every call: called per
// point, that was ≈ 30 s of an estimate's set-up on a 300 k-unknown mesh.)
PetscErrorCode ReferenceCoordinates(DM dm, PetscInt cell, PetscInt n, const PetscReal *x, PetscReal *ref);

} // namespace ifsi
