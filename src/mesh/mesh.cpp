#include "ifsi/mesh.hpp"
#include "ifsi/options.hpp"

#include <metis.h>
#include <petscsf.h>

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <sstream>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

namespace ifsi {

namespace {

bool FileExists(const std::string &p)
{
  struct stat st;
  return stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool IsSurface(const std::string &f)
{
  for (const char *ext : {".stl", ".STL", ".vtp", ".vtu", ".ply", ".obj"})
    if (EndsWith(f, ext)) return true;
  return false;
}

// The first line of a log that starts with prefix (the generator's one-line error), or "".
std::string FirstLineWith(const std::string &path, const std::string &prefix)
{
  FILE *f = std::fopen(path.c_str(), "r");
  if (!f) return "";
  char        buf[2048];
  std::string found;
  while (std::fgets(buf, sizeof(buf), f)) {
    std::string l(buf);
    if (l.compare(0, prefix.size(), prefix) == 0) {
      found = l.substr(0, l.find_last_not_of("\r\n") + 1);
      break;
    }
  }
  std::fclose(f);
  return found;
}

// Generate <dir>/<stem>[_h<h>][_<hash>].msh on rank 0 (cached): from a .geo with gmsh, or from a
// lumen surface with scripts/mesh-vessel. Written to a temporary name and renamed, so a crash
// never leaves a partial mesh behind.
PetscErrorCode MeshFromGeo(MPI_Comm comm, const MeshOptions &opt, std::string *msh)
{
  PetscMPIInt rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  const bool  surface = IsSurface(opt.file);
  std::string stem    = opt.file.substr(0, opt.file.find_last_of('.'));
  std::string base    = stem.substr(stem.find_last_of('/') + 1);
  std::ostringstream tag, key;
  key.precision(17);
  key << opt.h << "|" << opt.geoArgs << "|" << opt.vesselArgs;
  if (opt.h > 0) tag << "_h" << opt.h;
  if (!opt.geoArgs.empty() || !opt.vesselArgs.empty()) tag << "_" << std::hex << std::hash<std::string>{}(key.str()); // exact parameters, no collisions by rounding
  const char *cache = std::getenv("IFSI_MESH_CACHE");
  std::string dir   = cache ? cache : "ifsi-meshes";
  *msh              = dir + "/" + base + tag.str() + ".msh";
  int failed        = 0;
  // stale: the input (or, for a surface, mesh-vessel itself) is newer than the cached mesh
  struct stat sg, sm, ss;
  const bool  haveMesh = stat(msh->c_str(), &sm) == 0;
  const bool  stale    = haveMesh && ((stat(opt.file.c_str(), &sg) == 0 && sg.st_mtime > sm.st_mtime) ||
                                  (surface && stat(IFSI_SCRIPTS_DIR "/mesh-vessel", &ss) == 0 && ss.st_mtime > sm.st_mtime));
  std::string log = *msh + ".log";
  if (!rank && surface && (!FileExists(*msh) || stale)) {
    std::ostringstream cmd, hs;
    hs.precision(17);
    hs << opt.h;
    cmd << "mkdir -p '" << dir << "' && /usr/bin/python3 '" << IFSI_SCRIPTS_DIR << "/mesh-vessel' '" << opt.file << "' -o '" << *msh << "'";
    if (opt.h > 0) cmd << " --h " << hs.str();
    if (!opt.vesselArgs.empty()) cmd << " " << opt.vesselArgs;
    cmd << " > '" << log << "' 2>&1 && rm -f '" << log << "'";
    failed = std::system(cmd.str().c_str()) != 0;
  }
  if (!rank && !surface && (!FileExists(*msh) || stale)) {
    std::string   tmp = *msh + ".tmp" + std::to_string(getpid());
    std::ostringstream cmd;
    // "-3" meshes up to the geometry's own dimension: a 2D .geo gives the same mesh as with -2
    // (checked on every shipped 2D .geo), so the dimension never comes from the file's name
    cmd << "mkdir -p '" << dir << "' && '" << IFSI_GMSH << "' -3 -v 1 -format msh41";
    if (opt.h > 0) cmd << " -setnumber h " << opt.h;
    if (!opt.geoArgs.empty()) cmd << " " << opt.geoArgs;
    cmd << " '" << opt.file << "' -o '" << tmp << "' > '" << tmp << ".log' 2>&1 && mv '" << tmp << "' '" << *msh << "' && rm -f '" << tmp << ".log'";
    failed = std::system(cmd.str().c_str()) != 0;
  }
  PetscCallMPI(MPI_Bcast(&failed, 1, MPI_INT, 0, comm));
  if (surface) { // mesh-vessel's own one-line reason, on rank 0 (where the log is)
    std::string why = failed && !rank ? FirstLineWith(log, "mesh-vessel: error: ") : "";
    PetscCheck(!failed, comm, PETSC_ERR_USER_INPUT, "cannot mesh the surface %s: %s (log %s)", opt.file.c_str(), why.empty() ? "see the log" : why.substr(20).c_str(), log.c_str());
  }
  PetscCheck(!failed, comm, PETSC_ERR_FILE_UNEXPECTED, "gmsh failed to mesh %s (see %s.tmp*.log)", opt.file.c_str(), msh->c_str());
  PetscFunctionReturn(0);
}

// Partition the cell graph (held on rank 0 after reading) with libmetis and hand the result to a
// shell partitioner: Debian's PETSc has no ParMETIS.
PetscErrorCode SetMetisPartition(DM dm)
{
  PetscMPIInt      size;
  PetscPartitioner part;
  PetscInt         nv, *offsets = nullptr, *adj = nullptr;
  IS               globalNumbering;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_size(PetscObjectComm((PetscObject)dm), &size));
  PetscCall(DMPlexGetPartitioner(dm, &part));
  PetscCall(PetscPartitionerSetType(part, PETSCPARTITIONERSHELL));
  PetscCall(DMPlexCreatePartitionerGraph(dm, 0, &nv, &offsets, &adj, &globalNumbering));
  std::vector<PetscInt> sizes(size, 0), points;
  if (nv > 0) {
    std::vector<idx_t> xadj(nv + 1), adjncy(offsets[nv]), partOf(nv, 0);
    for (PetscInt i = 0; i <= nv; ++i) xadj[i] = (idx_t)offsets[i];
    for (PetscInt i = 0; i < offsets[nv]; ++i) adjncy[i] = (idx_t)adj[i];
    if (size > 1) {
      idx_t nvtx = (idx_t)nv, ncon = 1, nparts = (idx_t)size, objval;
      idx_t metisOpts[METIS_NOPTIONS];
      METIS_SetDefaultOptions(metisOpts);
      metisOpts[METIS_OPTION_SEED] = 17; // reproducible partitions
      int st = METIS_PartGraphKway(&nvtx, &ncon, xadj.data(), adjncy.data(), nullptr, nullptr, nullptr, &nparts, nullptr, nullptr, metisOpts, &objval, partOf.data());
      PetscCheck(st == METIS_OK, PETSC_COMM_SELF, PETSC_ERR_LIB, "METIS_PartGraphKway failed (%d)", st);
    }
    for (PetscInt p = 0; p < size; ++p)
      for (PetscInt i = 0; i < nv; ++i)
        if (partOf[i] == p) {
          points.push_back(i);
          ++sizes[p];
        }
  }
  PetscCall(PetscPartitionerShellSetPartition(part, size, sizes.data(), points.empty() ? nullptr : points.data()));
  PetscCall(PetscFree(offsets));
  PetscCall(PetscFree(adj));
  PetscCall(ISDestroy(&globalNumbering));
  PetscFunctionReturn(0);
}

// PETSc integrates with the signed Jacobian determinant, so a negatively oriented cell would enter
// the system with the wrong sign. gmsh writes such cells (a .geo whose surfaces run clockwise, an
// extrusion along an inward normal): reflect them (DMPlexOrientPoint with the reflection -1
// reverses the cell's vertex order and updates the orientation of its faces in its cone).
PetscErrorCode ReorientCells(DM dm, const std::string &msh)
{
  PetscInt cStart, cEnd, flipped = 0, gflipped;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscReal v0[3], J[9], invJ[9], detJ;
    PetscCall(DMPlexComputeCellGeometryAffineFEM(dm, c, v0, J, invJ, &detJ));
    if (detJ < 0) {
      PetscCall(DMPlexOrientPoint(dm, c, -1));
      ++flipped;
    }
  }
  PetscCall(MPIU_Allreduce(&flipped, &gflipped, 1, MPIU_INT, MPI_SUM, PetscObjectComm((PetscObject)dm)));
  if (gflipped) PetscCall(PetscInfo(dm, "%s: reoriented %d negatively oriented cells\n", msh.c_str(), (int)gflipped));
  if (gflipped) PetscCall(PetscPrintf(PetscObjectComm((PetscObject)dm), "ifsi: %s: %d negatively oriented cells reoriented\n", msh.c_str(), (int)gflipped));
  PetscFunctionReturn(0);
}

// After ReorientCells every cell has detJ > 0 unless it is degenerate (flat): refuse those.
PetscErrorCode CheckCellOrientation(DM dm, const std::string &msh)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)dm);
  PetscInt cStart, cEnd, bad = 0, gbad, first = -1;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    PetscReal v0[3], J[9], invJ[9], detJ;
    PetscCall(DMPlexComputeCellGeometryAffineFEM(dm, c, v0, J, invJ, &detJ));
    if (detJ <= 0) {
      if (!bad) first = c;
      ++bad;
    }
  }
  PetscCall(MPIU_Allreduce(&bad, &gbad, 1, MPIU_INT, MPI_SUM, comm));
  PetscCheck(gbad == 0, comm, PETSC_ERR_USER_INPUT, "mesh %s has %d degenerate (zero-volume) or inverted cells, e.g. cell %d", msh.c_str(), (int)gbad, (int)first);
  PetscFunctionReturn(0);
}

// NAME=VALUE[,NAME=VALUE] of option `what` → "<flag>NAME VALUE ..." for a mesher's command line
// (names and values of letters, digits and _ . - + only: the result goes through a shell)
PetscErrorCode NameValueArgs(MPI_Comm comm, const char *what, const std::string &list, const std::string &flag, std::string *out)
{
  std::stringstream ss(list);
  std::string       item;
  PetscFunctionBeginUser;
  out->clear();
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    const size_t eq = item.find('=');
    PetscCheck(eq != std::string::npos && eq > 0, comm, PETSC_ERR_USER_INPUT, "%s expects NAME=VALUE, got '%s'", what, item.c_str());
    const std::string name = item.substr(0, eq), value = item.substr(eq + 1);
    for (char c : name + value) PetscCheck(std::isalnum((unsigned char)c) || std::strchr("_.-+", c), comm, PETSC_ERR_USER_INPUT, "%s: bad character in '%s'", what, item.c_str());
    *out += flag + name + " " + value;
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode ReadMeshOptions(MPI_Comm comm, MeshOptions &opt)
{
  char      file[PETSC_MAX_PATH_LEN] = "", args[PETSC_MAX_PATH_LEN] = "", vset[PETSC_MAX_PATH_LEN] = "", vnames[PETSC_MAX_PATH_LEN] = "", part[64] = "metis";
  PetscBool set;
  PetscFunctionBeginUser;
  PetscOptionsBegin(comm, "", "Mesh options", "ifsi");
  PetscCall(PetscOptionsString("-mesh", "gmsh mesh (.msh), geometry (.geo) or lumen surface (.stl, .vtp, .vtu, .ply, .obj; scripts/mesh-vessel), meshed on first use", "", file, file, sizeof(file), &set));
  PetscCall(PetscOptionsString("-mesh_vessel_set", "scripts/mesh-vessel options for a lumen surface, NAME=VALUE[,NAME=VALUE] (e.g. bl-layers=3,wall-thickness=0.06; -mesh_h gives h)", "", vset, vset, sizeof(vset), NULL));
  PetscCall(PetscOptionsString("-mesh_vessel_names", "names of a lumen surface's open ends in decreasing order of area (mesh-vessel --names)", "", vnames, vnames, sizeof(vnames), NULL));
  PetscCall(PetscOptionsReal("-mesh_h", "mesh size: gmsh's for a .geo, mesh-vessel's --h for a surface (.stl, .vtu, ...)", "", opt.h, &opt.h, NULL));
  PetscCall(PetscOptionsString("-mesh_geo_set", "gmsh parameters for a .geo, NAME=VALUE[,NAME=VALUE] (e.g. L=30)", "", args, args, sizeof(args), NULL));
  PetscCall(PetscOptionsString("-mesh_partitioner", "metis (libmetis on the cell graph) or petsc (-petscpartitioner_type)", "", part, part, sizeof(part), NULL));
  PetscOptionsEnd();
  PetscCheck(set && file[0], comm, PETSC_ERR_USER_INPUT, "no mesh given: use -mesh FILE.msh, -mesh FILE.geo or -mesh FILE.stl (a lumen surface)");
  opt.file        = file;
  PetscCall(NameValueArgs(comm, "-mesh_geo_set", args, " -setnumber ", &opt.geoArgs)); // → gmsh -setnumber NAME VALUE ...
  PetscCall(NameValueArgs(comm, "-mesh_vessel_set", vset, " --", &opt.vesselArgs));  // → mesh-vessel --NAME VALUE ...
  for (const char *c = vnames; *c; ++c) PetscCheck(std::isalnum((unsigned char)*c) || std::strchr("_,", *c), comm, PETSC_ERR_USER_INPUT, "-mesh_vessel_names: bad character '%c' in '%s'", *c, vnames);
  if (vnames[0]) opt.vesselArgs += std::string(" --names ") + vnames;
  opt.partitioner = part;
  PetscCheck(opt.partitioner == "metis" || opt.partitioner == "petsc", comm, PETSC_ERR_USER_INPUT, "unknown -mesh_partitioner '%s' (metis or petsc)", part);
  PetscFunctionReturn(0);
}

PetscErrorCode CreateMesh(MPI_Comm comm, const MeshOptions &opt, DM *dm)
{
  std::string msh = opt.file;
  PetscFunctionBeginUser;
  PetscCheck(FileExists(opt.file), comm, PETSC_ERR_FILE_OPEN, "mesh file not found: %s", opt.file.c_str());
  if (EndsWith(opt.file, ".geo") || IsSurface(opt.file)) PetscCall(MeshFromGeo(comm, opt, &msh));
  PetscCall(PetscOptionsSetValue(NULL, "-dm_plex_gmsh_use_regions", "true"));
  PetscCall(DMPlexCreateFromFile(comm, msh.c_str(), "ifsi", PETSC_TRUE, dm));
  PetscCall(PetscObjectSetName((PetscObject)*dm, "mesh"));
  PetscCall(ReorientCells(*dm, msh)); // before distribution: the serial mesh is whole on rank 0
  // Distribution is ours (METIS shell partition by default); refinement comes from options.
  PetscCall(DMPlexDistributeSetDefault(*dm, PETSC_FALSE));
  if (opt.partitioner == "metis") PetscCall(SetMetisPartition(*dm));
  else {
    PetscPartitioner part;
    PetscCall(DMPlexGetPartitioner(*dm, &part));
    PetscCall(PetscPartitionerSetFromOptions(part));
  }
  {
    DM dist = nullptr;
    PetscCall(DMPlexDistribute(*dm, 0, NULL, &dist));
    if (dist) {
      PetscCall(DMDestroy(dm));
      *dm = dist;
      PetscCall(DMPlexDistributeSetDefault(*dm, PETSC_FALSE));
    }
  }
  { // point location by PETSc's grid hash (the observation operator locates every data point: by
    // testing every cell without it, 2.3 s for 1922 points on the README job's fit mesh); kept by
    // -dm_refine's meshes; -dm_plex_hash_location 0 tests every cell
    // (PETSc 3.18's grid hash reads a rank's first vertex: not on a rank without cells)
    PetscBool has;
    PetscInt  vStart, vEnd, nLocal, nMin;
    PetscCall(DMPlexGetDepthStratum(*dm, 0, &vStart, &vEnd));
    nLocal = vEnd - vStart;
    PetscCall(MPIU_Allreduce(&nLocal, &nMin, 1, MPIU_INT, MPI_MIN, comm));
    PetscCall(PetscOptionsHasName(NULL, NULL, "-dm_plex_hash_location", &has));
    const bool ours = !has && nMin > 0; // (set for this mesh only, so the check holds for every mesh)
    if (ours) PetscCall(PetscOptionsSetValue(NULL, "-dm_plex_hash_location", "1"));
    PetscCall(DMSetFromOptions(*dm));
    if (ours) PetscCall(PetscOptionsClearValue(NULL, "-dm_plex_hash_location"));
  }
  {
    PetscInt overlap;
    PetscCall(DMPlexGetOverlap(*dm, &overlap));
    PetscCheck(overlap == 0, comm, PETSC_ERR_SUP, "overlapping distributions are not supported (got overlap %d)", (int)overlap);
  }
  PetscCall(CheckCellOrientation(*dm, msh));
  PetscCall(DMViewFromOptions(*dm, NULL, "-dm_view"));
  PetscFunctionReturn(0);
}

PetscErrorCode GetRequiredLabel(DM dm, const std::string &name, const std::string &what, LabelRef *ref)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)dm);
  PetscBool has;
  PetscInt  nv = 0, value = -1, gvalue;
  PetscFunctionBeginUser;
  PetscCall(DMHasLabel(dm, name.c_str(), &has));
  PetscCheck(has, comm, PETSC_ERR_USER_INPUT, "mesh has no physical group '%s' (needed by %s)", name.c_str(), what.c_str());
  PetscCall(DMGetLabel(dm, name.c_str(), &ref->label));
  PetscCall(DMLabelGetNumValues(ref->label, &nv));
  if (nv > 0) {
    IS              vis;
    const PetscInt *vals;
    PetscCall(DMLabelGetValueIS(ref->label, &vis));
    PetscCall(ISGetIndices(vis, &vals));
    value = vals[0];
    PetscCall(ISRestoreIndices(vis, &vals));
    PetscCall(ISDestroy(&vis));
  }
  PetscCall(MPIU_Allreduce(&value, &gvalue, 1, MPIU_INT, MPI_MAX, comm));
  PetscCheck(gvalue >= 0, comm, PETSC_ERR_USER_INPUT, "physical group '%s' (needed by %s) is empty", name.c_str(), what.c_str());
  ref->value = gvalue;
  PetscFunctionReturn(0);
}

PetscErrorCode GetLabelFaces(DM dm, const LabelRef &ref, IS *faces)
{
  IS       pts;
  PetscInt fStart, fEnd, n = 0;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(dm, 1, &fStart, &fEnd));
  PetscCall(DMLabelGetStratumIS(ref.label, ref.value, &pts));
  std::vector<PetscInt> f;
  if (pts) {
    const PetscInt *p;
    PetscCall(ISGetLocalSize(pts, &n));
    PetscCall(ISGetIndices(pts, &p));
    for (PetscInt i = 0; i < n; ++i)
      if (p[i] >= fStart && p[i] < fEnd) f.push_back(p[i]);
    PetscCall(ISRestoreIndices(pts, &p));
    PetscCall(ISDestroy(&pts));
  }
  PetscCall(ISCreateGeneral(PETSC_COMM_SELF, (PetscInt)f.size(), f.data(), PETSC_COPY_VALUES, faces));
  PetscFunctionReturn(0);
}

PetscErrorCode ForEachLabelFace(DM dm, const LabelRef &ref, const std::function<PetscErrorCode(PetscInt)> &fn)
{
  IS              faces;
  const PetscInt *f;
  PetscInt        nf;
  PetscFunctionBeginUser;
  PetscCall(GetLabelFaces(dm, ref, &faces));
  PetscCall(ISGetLocalSize(faces, &nf));
  PetscCall(ISGetIndices(faces, &f));
  for (PetscInt i = 0; i < nf; ++i) PetscCall(fn(f[i]));
  PetscCall(ISRestoreIndices(faces, &f));
  PetscCall(ISDestroy(&faces));
  PetscFunctionReturn(0);
}

PetscErrorCode ReferenceCoordinates(DM dm, PetscInt cell, PetscInt n, const PetscReal *x, PetscReal *ref)
{
  DMPolytopeType ct;
  PetscInt       dim, cdim;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetCellType(dm, cell, &ct));
  PetscCall(DMGetDimension(dm, &dim));
  PetscCall(DMGetCoordinateDim(dm, &cdim));
  if ((ct == DM_POLYTOPE_TRIANGLE || ct == DM_POLYTOPE_TETRAHEDRON) && cdim == dim) {
    PetscReal v0[3], J[9], invJ[9], detJ;
    PetscCall(DMPlexComputeCellGeometryAffineFEM(dm, cell, v0, J, invJ, &detJ));
    for (PetscInt p = 0; p < n; ++p)
      for (PetscInt i = 0; i < dim; ++i) {
        ref[p * dim + i] = -1.0;
        for (PetscInt j = 0; j < dim; ++j) ref[p * dim + i] += invJ[i * dim + j] * (x[p * dim + j] - v0[j]);
      }
  } else PetscCall(DMPlexCoordinatesToReference(dm, cell, n, x, ref));
  PetscFunctionReturn(0);
}

} // namespace ifsi
