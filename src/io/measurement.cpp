#include "ifsi/measurement.hpp"

#include "ifsi/mesh.hpp"

#include <hdf5.h>
#include <petscsf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdarg>
#include <cstring>
#include <map>
#include <unordered_map>

namespace ifsi {

namespace {

PetscReal Distance(const PetscReal *a, const PetscReal *b, PetscInt dim)
{
  PetscReal s = 0;
  for (PetscInt d = 0; d < dim; ++d) s += (a[d] - b[d]) * (a[d] - b[d]);
  return std::sqrt(s);
}

// the closest point y to p of the segment (nv = 2) or triangle (nv = 3) V (Ericson, Real-Time
// Collision Detection §5.1.5: the Voronoi regions of the vertices, edges and face)
void ClosestPointOnSimplex(const PetscReal *p, const PetscReal V[3][3], int nv, PetscInt dim, PetscReal *y)
{
  auto dot = [&](const PetscReal *u, const PetscReal *v) {
    PetscReal s = 0;
    for (PetscInt d = 0; d < dim; ++d) s += u[d] * v[d];
    return s;
  };
  PetscReal ab[3], ac[3], ap[3];
  for (PetscInt d = 0; d < dim; ++d) ab[d] = V[1][d] - V[0][d], ap[d] = p[d] - V[0][d];
  auto set = [&](PetscReal u, PetscReal v) { // y = a + u ab + v ac
    for (PetscInt d = 0; d < dim; ++d) y[d] = V[0][d] + u * ab[d] + v * (nv == 3 ? ac[d] : 0);
  };
  if (nv == 2) {
    const PetscReal L = dot(ab, ab);
    set(L > 0 ? PetscMin(1.0, PetscMax(0.0, dot(ap, ab) / L)) : 0, 0);
    return;
  }
  for (PetscInt d = 0; d < dim; ++d) ac[d] = V[2][d] - V[0][d];
  const PetscReal d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return set(0, 0);
  PetscReal bp[3], cp[3];
  for (PetscInt d = 0; d < dim; ++d) bp[d] = p[d] - V[1][d], cp[d] = p[d] - V[2][d];
  const PetscReal d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return set(1, 0);
  const PetscReal vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return set(d1 / (d1 - d3), 0);
  const PetscReal d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return set(0, 1);
  const PetscReal vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return set(0, d2 / (d2 - d6));
  const PetscReal va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const PetscReal w = (d4 - d3) / ((d4 - d3) + (d5 - d6)); // on BC: a + (1 − w) ab + w ac
    return set(1 - w, w);
  }
  const PetscReal den = 1 / (va + vb + vc);
  set(vb * den, vc * den);
}

// read a float64 dataset of the expected rank on rank 0; returns 0 ok, 1 missing, 2 wrong rank
int ReadDataset(hid_t f, const char *name, int rank, std::vector<hsize_t> &dims, std::vector<double> &data)
{
  if (H5Lexists(f, name, H5P_DEFAULT) <= 0) return 1;
  hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  hid_t sp = H5Dget_space(ds);
  int   r  = H5Sget_simple_extent_ndims(sp);
  int   st = 0;
  if (r != rank) st = 2;
  else {
    dims.resize(r);
    H5Sget_simple_extent_dims(sp, dims.data(), NULL);
    hsize_t n = 1;
    for (hsize_t d : dims) n *= d;
    data.resize(n);
    if (n && H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0) st = 3;
  }
  H5Sclose(sp);
  H5Dclose(ds);
  return st;
}

// a 1-D dataset of strings (variable-length, as h5py writes a list of str, or fixed-length):
// 0 read, 1 missing, 2 not 1-D, 3 not strings
int ReadStrings(hid_t f, const char *name, std::vector<std::string> &out)
{
  if (H5Lexists(f, name, H5P_DEFAULT) <= 0) return 1;
  hid_t   ds = H5Dopen2(f, name, H5P_DEFAULT), sp = H5Dget_space(ds), ft = H5Dget_type(ds);
  int     st = 0;
  hsize_t n  = 0;
  if (H5Sget_simple_extent_ndims(sp) != 1) st = 2;
  else if (H5Tget_class(ft) != H5T_STRING) st = 3;
  else {
    H5Sget_simple_extent_dims(sp, &n, NULL);
    out.assign(n, "");
    hid_t mt = H5Tcopy(H5T_C_S1);
    if (H5Tis_variable_str(ft) > 0) {
      std::vector<char *> v(n, nullptr);
      H5Tset_size(mt, H5T_VARIABLE);
      H5Tset_cset(mt, H5Tget_cset(ft));
      if (n && H5Dread(ds, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0) st = 3;
      for (hsize_t i = 0; i < n && !st; ++i) out[i] = v[i] ? v[i] : "";
      if (n && !st) H5Dvlen_reclaim(mt, sp, H5P_DEFAULT, v.data());
    } else {
      const size_t len = H5Tget_size(ft);
      std::vector<char> buf(n * len + 1, 0);
      H5Tset_size(mt, len);
      if (n && H5Dread(ds, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) < 0) st = 3;
      for (hsize_t i = 0; i < n && !st; ++i) out[i] = std::string(&buf[i * len], strnlen(&buf[i * len], len));
    }
    H5Tclose(mt);
  }
  H5Tclose(ft);
  H5Sclose(sp);
  H5Dclose(ds);
  return st;
}

} // namespace

namespace {
// what the reader found, before the broadcast
struct Found {
  char msg[512] = "";
  void Fail(const char *fmt, ...) __attribute__((format(printf, 2, 3)))
  {
    if (msg[0]) return; // the first error only
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
  }
};

// the weights mask/σ² of an Nt × Np table (mask, sigma optional); masked values are set to 0 so
// that they cannot reach the misfit (0·NaN); `values` holds `per` values per datum
void TableWeights(Found &f, const char *path, const char *what, PetscInt nt, PetscInt np, PetscInt per, const std::vector<double> &mask, const std::vector<double> &sigma, std::vector<double> &values, std::vector<double> &weight)
{
  weight.assign(nt * np, 1.0);
  for (PetscInt k = 0; k < nt && !f.msg[0]; ++k)
    for (PetscInt i = 0; i < np && !f.msg[0]; ++i) {
      const size_t ki = k * np + i;
      if (!mask.empty()) {
        if (!(mask[ki] == 0 || mask[ki] == 1)) f.Fail("%s: mask[%d][%d] = %g (must be 0 or 1)", path, (int)k, (int)i, mask[ki]);
        weight[ki] = mask[ki];
      }
      if (!sigma.empty() && weight[ki] > 0) {
        if (!(std::isfinite(sigma[ki]) && sigma[ki] > 0)) f.Fail("%s: sigma[%d][%d] = %g (must be positive)", path, (int)k, (int)i, sigma[ki]);
        else weight[ki] /= sigma[ki] * sigma[ki];
      }
      for (PetscInt c = 0; c < per && !f.msg[0] && weight[ki] > 0; ++c)
        if (!std::isfinite(values[ki * per + c])) f.Fail("%s: %s[%d][%d] is not finite (NaN/Inf; mask it out instead)", path, what, (int)k, (int)i);
      if (weight[ki] == 0)
        for (PetscInt c = 0; c < per; ++c) values[ki * per + c] = 0.0;
    }
}

// unit vectors, one per row of an n × dim table
void Normalise(Found &f, const char *path, const char *what, PetscInt dim, std::vector<double> &v)
{
  for (size_t i = 0; i * dim < v.size() && !f.msg[0]; ++i) {
    double s = 0;
    for (PetscInt c = 0; c < dim; ++c) s += v[i * dim + c] * v[i * dim + c];
    if (!(std::isfinite(s) && s > 0)) f.Fail("%s: %s[%d] is not a direction (zero or not finite)", path, what, (int)i);
    else
      for (PetscInt c = 0; c < dim; ++c) v[i * dim + c] /= std::sqrt(s);
  }
}

void ReadFile(const std::string &path, PetscInt dim, PetscReal T, const std::string &component, Measurements *m, Found &f)
{
  const char *P = path.c_str();
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL); // our own messages, not HDF5's stack dump
  hid_t file = H5Fopen(P, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) return f.Fail("cannot open measurement file %s", P);
  auto has = [&](const char *name) { return H5Lexists(file, name, H5P_DEFAULT) > 0; };
  const int nkinds = has("displacement") + has("normal_displacement") + has("surface_points") + has("diameter") + has("area");
  m->kind = has("surface_points") ? "surface" : has("diameter") ? "diameter" : has("area") ? "area" : has("normal_displacement") ? "normal" : "displacement";
  // read a dataset of the given rank; false (and the error) if missing, of another rank or unreadable
  auto need = [&](const char *name, int rank, std::vector<hsize_t> &dims, std::vector<double> &data) {
    const int st = ReadDataset(file, name, rank, dims, data);
    if (st == 1) f.Fail("%s: %s data need a dataset '%s' (%d-D)", P, m->kind.c_str(), name, rank);
    else if (st == 2) f.Fail("%s: '%s' must be %d-D", P, name, rank);
    else if (st == 3) f.Fail("%s: '%s' must be a numeric dataset", P, name);
    return st == 0;
  };
  auto optional = [&](const char *name, int rank, std::vector<hsize_t> &dims, std::vector<double> &data) {
    const int st = ReadDataset(file, name, rank, dims, data);
    if (st == 2) f.Fail("%s: '%s' must be %d-D", P, name, rank);
    else if (st == 3) f.Fail("%s: '%s' must be a numeric dataset", P, name);
    return st == 0;
  };
  std::vector<hsize_t> dp, dt, dd, dn, dmk, dsg, da, df;
  std::vector<double>  mask, sigma, frame;
  if (nkinds > 1) f.Fail("%s: holds more than one kind of data (displacement, normal_displacement, surface_points, diameter, area): one kind per file", P);
  else if (nkinds == 0) f.Fail("%s: no data: need 'displacement' (points), 'normal_displacement' (normal components), 'surface_points' (segmented surfaces), 'diameter' or 'area' (stations)", P);
  else if (need("times", 1, dt, m->times)) {
    m->nt = (PetscInt)dt[0];
    const PetscInt nt = m->nt;
    if (m->kind == "displacement" || m->kind == "normal") {
      const bool vec = m->kind == "displacement";
      if (need("points", 2, dp, m->points) && need(vec ? "displacement" : "normal_displacement", vec ? 3 : 2, dd, m->disp)) {
        m->np = (PetscInt)dp[0];
        const bool hasN = ReadDataset(file, "normals", 2, dn, m->normals) == 0 && dn[0] == dp[0] && dn[1] == dp[1]; // (for plots, unless normal components are fitted)
        if (!hasN) m->normals.clear();
        if ((PetscInt)dp[1] != dim) f.Fail("%s: points are %d-D, the mesh is %d-D", P, (int)dp[1], (int)dim);
        else if (vec && (dd[0] != dt[0] || dd[1] != dp[0] || (PetscInt)dd[2] != dim))
          f.Fail("%s: displacement is %dx%dx%d, expected %dx%dx%d (times x points x dim)", P, (int)dd[0], (int)dd[1], (int)dd[2], (int)nt, (int)m->np, (int)dim);
        else if (!vec && (dd[0] != dt[0] || dd[1] != dp[0])) f.Fail("%s: normal_displacement is %dx%d, expected %dx%d (times x points)", P, (int)dd[0], (int)dd[1], (int)nt, (int)m->np);
        else if (!vec && !hasN) f.Fail("%s: normal_displacement needs the normals it is the component along ('normals', Np x d)", P);
        m->ncomp = vec ? dim : 1;
      }
    } else if (m->kind == "surface") {
      if (need("surface_points", 2, dp, m->points) && need("frame", 1, df, frame)) {
        m->np = (PetscInt)dp[0];
        if ((PetscInt)dp[1] != dim) f.Fail("%s: surface_points are %d-D, the mesh is %d-D", P, (int)dp[1], (int)dim);
        else if (df[0] != dp[0]) f.Fail("%s: frame has %d entries, surface_points %d (one frame index per point)", P, (int)df[0], (int)dp[0]);
        std::vector<hsize_t> dr;
        if (optional("reference_points", 2, dr, m->reference) && (PetscInt)dr[1] != dim) f.Fail("%s: reference_points are %d-D, the mesh is %d-D", P, (int)dr[1], (int)dim);
        for (size_t i = 0; i < m->reference.size() && !f.msg[0]; ++i)
          if (!std::isfinite(m->reference[i])) f.Fail("%s: reference_points[%d] is not finite", P, (int)(i / dim));
        m->ncomp = 1;
      }
    } else { // diameter, area: stations
      const bool  area = m->kind == "area";
      const char *axes = area ? "station_normals" : "station_axes", *what = area ? "area" : "diameter";
      if (area && dim != 3) f.Fail("%s: area stations need a 3D model (in 2D and axisymmetric models the lumen's section is a width: 'diameter' data)", P);
      else if (need("station_points", 2, dp, m->points) && need(axes, 2, da, m->axes) && need(what, 2, dd, m->stationValues)) {
        m->np = (PetscInt)dp[0];
        if ((PetscInt)dp[1] != dim || da[0] != dp[0] || (PetscInt)da[1] != dim) f.Fail("%s: station_points and %s must be Ns x %d (the mesh's dimension)", P, axes, (int)dim);
        else if (dd[0] != dt[0] || dd[1] != dp[0]) f.Fail("%s: %s is %dx%d, expected %dx%d (times x stations)", P, what, (int)dd[0], (int)dd[1], (int)nt, (int)m->np);
        const int sn = ReadStrings(file, "station_names", m->stationNames);
        if (sn == 2 || sn == 3) f.Fail("%s: station_names must be a 1-D dataset of strings", P);
        else if (sn == 0 && (PetscInt)m->stationNames.size() != m->np) f.Fail("%s: station_names has %d names for %d stations", P, (int)m->stationNames.size(), (int)m->np);
        for (const std::string &n : m->stationNames)
          if (!f.msg[0] && (n.empty() || n.find_first_of("\n\t") != std::string::npos)) f.Fail("%s: station_names: an empty name, or one with a newline or tab", P);
        m->ncomp = 1;
      }
    }
    const bool perPoint = m->kind == "surface"; // a surface's sigma: one per point
    if (!f.msg[0]) {
      if (optional("mask", 2, dmk, mask) && (dmk[0] != dt[0] || (PetscInt)dmk[1] != m->np)) f.Fail("%s: mask must be Nt x Np (%d x %d)", P, (int)nt, (int)m->np);
      if (perPoint && !mask.empty()) f.Fail("%s: a surface's points are observed at their own frame only: no mask", P);
      m->hasSigma = optional("sigma", perPoint ? 1 : 2, dsg, sigma);
      if (m->hasSigma && (perPoint ? dsg[0] != dp[0] : (dsg[0] != dt[0] || (PetscInt)dsg[1] != m->np)))
        f.Fail(perPoint ? "%s: sigma must have one entry per surface point (%d)" : "%s: sigma must be Nt x Np (%d x %d)", P, perPoint ? (int)m->np : (int)nt, (int)m->np);
    }
  }
  H5Fclose(file);
  if (f.msg[0]) return;
  const PetscInt np = m->np, nt = m->nt;
  if (np == 0 || nt == 0) return f.Fail("%s: no points or no times", P);
  for (size_t i = 0; i < m->points.size() && !f.msg[0]; ++i)
    if (!std::isfinite(m->points[i])) {
      if (m->kind == "surface" && std::isfinite(frame[i / dim])) f.Fail("%s: frame %g: surface_points[%d] is not finite", P, frame[i / dim], (int)(i / dim));
      else f.Fail("%s: points[%d] is not finite", P, (int)(i / dim));
    }
  for (PetscInt k = 0; k < nt && !f.msg[0]; ++k) {
    if (!std::isfinite(m->times[k])) f.Fail("%s: times[%d] is not finite", P, (int)k);
    else if (m->times[k] <= 0 || m->times[k] > T * (1 + 1e-12)) f.Fail("%s: times[%d] = %g lies outside the run (0, T = %g]", P, (int)k, m->times[k], (double)T);
    else if (k && m->times[k] <= m->times[k - 1]) f.Fail("%s: times must increase (times[%d] = %g after %g: frames out of order?)", P, (int)k, m->times[k], m->times[k - 1]);
  }
  if (f.msg[0]) return;
  if (m->kind == "displacement" || m->kind == "normal") {
    if (!m->normals.empty() && (m->kind == "normal" || component == "normal")) Normalise(f, P, "normals", dim, m->normals);
    if (m->kind == "displacement" && component == "normal") { // the file's normal components
      if (m->normals.empty()) return f.Fail("%s: -obs_component normal needs the file's normals ('normals', Np x d)", P);
      std::vector<double> un(nt * np);
      for (PetscInt k = 0; k < nt; ++k)
        for (PetscInt i = 0; i < np; ++i) {
          double s = 0;
          for (PetscInt c = 0; c < dim; ++c) s += m->normals[i * dim + c] * m->disp[(k * np + i) * dim + c];
          un[k * np + i] = s;
        }
      m->disp.swap(un), m->kind = "normal", m->ncomp = 1;
    }
    TableWeights(f, P, m->kind == "normal" ? "normal_displacement" : "displacement", nt, np, m->ncomp, mask, sigma, m->disp, m->weight);
  } else if (m->kind == "surface") {
    m->frame.resize(np);
    std::vector<PetscInt> count(nt, 0);
    for (PetscInt j = 0; j < np && !f.msg[0]; ++j) {
      const double fr = frame[j];
      if (!(std::isfinite(fr) && fr == std::floor(fr) && fr >= 0 && fr < nt)) f.Fail("%s: frame[%d] = %g is not a frame index (0 .. %d)", P, (int)j, fr, (int)nt - 1);
      else m->frame[j] = (PetscInt)fr, ++count[(PetscInt)fr];
      if (m->hasSigma && !f.msg[0] && !(std::isfinite(sigma[j]) && sigma[j] > 0)) f.Fail("%s: frame %d: sigma[%d] = %g (must be positive)", P, (int)fr, (int)j, sigma[j]);
    }
    for (PetscInt k = 0; k < nt && !f.msg[0]; ++k)
      if (!count[k]) f.Fail("%s: frame %d (t = %g) has no points (an empty segmentation?)", P, (int)k, m->times[k]);
    if (f.msg[0]) return;
    m->weight.assign(nt * np, 0.0);
    m->disp.assign(nt * np, 0.0); // the distances to Σ: ObservationOperator::Setup
    for (PetscInt j = 0; j < np; ++j) m->weight[m->frame[j] * np + j] = m->hasSigma ? 1 / (sigma[j] * sigma[j]) : 1.0;
  } else {
    const char *what = m->kind == "area" ? "area" : "diameter";
    Normalise(f, P, m->kind == "area" ? "station_normals" : "station_axes", dim, m->axes);
    std::vector<double> d(m->stationValues);
    TableWeights(f, P, what, nt, np, 1, mask, sigma, d, m->weight);
    for (size_t i = 0; i < d.size() && !f.msg[0]; ++i)
      if (m->weight[i] > 0 && !(d[i] > 0)) f.Fail("%s: %s[%d][%d] = %g (must be positive)", P, what, (int)(i / np), (int)(i % np), d[i]);
    m->stationValues.swap(d);
    m->disp.assign(nt * np, 0.0); // the width against the model's at rest: ObservationOperator::Setup
  }
}

template <class T>
PetscErrorCode Broadcast(MPI_Comm comm, std::vector<T> &v)
{
  unsigned long long n = v.size();
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Bcast(&n, 1, MPI_UNSIGNED_LONG_LONG, 0, comm));
  v.resize(n);
  if (n) PetscCallMPI(MPI_Bcast(v.data(), (int)(n * sizeof(T)), MPI_BYTE, 0, comm));
  PetscFunctionReturn(0);
}
} // namespace

PetscErrorCode ReadMeasurements(MPI_Comm comm, const std::string &path, PetscInt dim, PetscReal T, Measurements *m)
{
  PetscMPIInt rank;
  Found       f;
  char        component[32] = "all";
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCall(PetscOptionsGetString(NULL, NULL, "-obs_component", component, sizeof(component), NULL));
  PetscCheck(!strcmp(component, "all") || !strcmp(component, "normal"), comm, PETSC_ERR_USER_INPUT, "-obs_component must be all or normal (got %s)", component);
  m->path = path;
  m->dim  = dim;
  if (!rank) ReadFile(path, dim, T, component, m, f);
  PetscCallMPI(MPI_Bcast(f.msg, sizeof(f.msg), MPI_CHAR, 0, comm));
  PetscCheck(!f.msg[0], comm, PETSC_ERR_USER_INPUT, "%s", f.msg);
  const char *kinds[] = {"displacement", "normal", "surface", "diameter", "area"};
  PetscInt    sz[4]   = {m->np, m->nt, m->hasSigma ? 1 : 0, m->ncomp}, code = 0;
  while (!rank && m->kind != kinds[code]) ++code;
  PetscCallMPI(MPI_Bcast(sz, 4, MPIU_INT, 0, comm));
  PetscCallMPI(MPI_Bcast(&code, 1, MPIU_INT, 0, comm));
  m->np = sz[0], m->nt = sz[1], m->hasSigma = sz[2] != 0, m->ncomp = sz[3], m->kind = kinds[code];
  PetscCheck(!strcmp(component, "all") || m->kind == "normal", comm, PETSC_ERR_USER_INPUT, "%s: -obs_component normal applies to displacement data, not to %s data", path.c_str(), m->kind.c_str());
  for (auto *v : {&m->points, &m->normals, &m->times, &m->disp, &m->weight, &m->axes, &m->stationValues, &m->reference}) PetscCall(Broadcast(comm, *v));
  PetscCall(Broadcast(comm, m->frame));
  {
    std::string joined;
    for (const std::string &n : m->stationNames) joined += n + "\n";
    std::vector<char> buf(joined.begin(), joined.end());
    PetscCall(Broadcast(comm, buf));
    m->stationNames.clear();
    std::string cur;
    for (char ch : buf)
      if (ch == '\n') m->stationNames.push_back(cur), cur.clear();
      else cur += ch;
  }
  PetscFunctionReturn(0);
}

PetscErrorCode ObservationOperator::CreateObservationVec(Vec *v) const
{
  PetscFunctionBeginUser;
  PetscCall(MatCreateVecs(Bw_, NULL, v));
  PetscFunctionReturn(0);
}


PetscErrorCode InterfacePointNormals(DM dm, const Discretization &disc, std::vector<PetscReal> &nrm, std::vector<char> &onIface)
{
  const PetscInt dim = disc.dim;
  PetscInt       pStart, pEnd;
  PetscSF        sf;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetChart(dm, &pStart, &pEnd));
  PetscCall(DMGetPointSF(dm, &sf));
  nrm.assign((pEnd - pStart) * dim, 0.0);
  onIface.assign(pEnd - pStart, 0);
  PetscCall(ForEachLabelFace(dm, disc.interface, [&](PetscInt f) -> PetscErrorCode {
    PetscReal       area, fc[3], n[3], cc[3], cvol;
    const PetscInt *supp;
    PetscInt        ns, fluidCell = -1;
    PetscFunctionBeginUser;
    PetscCall(DMPlexComputeCellGeometryFVM(dm, f, &area, fc, n));
    PetscCall(DMPlexGetSupportSize(dm, f, &ns));
    PetscCall(DMPlexGetSupport(dm, f, &supp));
    for (PetscInt k = 0; k < ns; ++k) {
      PetscInt v;
      PetscCall(DMLabelGetValue(disc.fluid.label, supp[k], &v));
      if (v == disc.fluid.value) fluidCell = supp[k];
    }
    // each face counts once, on the rank holding its fluid cell (overlap 0), oriented away from it
    if (fluidCell < 0) PetscFunctionReturn(0);
    PetscReal nn = 0, dot = 0;
    for (PetscInt d = 0; d < dim; ++d) nn += n[d] * n[d];
    nn = std::sqrt(nn);
    PetscCall(DMPlexComputeCellGeometryFVM(dm, fluidCell, &cvol, cc, NULL));
    for (PetscInt d = 0; d < dim; ++d) dot += n[d] * (fc[d] - cc[d]);
    const PetscReal sgn = dot >= 0 ? 1.0 : -1.0;
    PetscInt       *cl  = NULL, ncl;
    PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl; ++j) {
      const PetscInt p = cl[2 * j] - pStart;
      onIface[p]       = 1;
      for (PetscInt d = 0; d < dim; ++d) nrm[p * dim + d] += sgn * n[d] / nn;
    }
    PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    PetscFunctionReturn(0);
  }));
  // the sum over the copies of each point on its root, then on every copy
  MPI_Datatype           vt;
  std::vector<PetscReal> root(nrm);
  std::vector<PetscInt>  fl(onIface.begin(), onIface.end()), flRoot(fl);
  PetscCallMPI(MPI_Type_contiguous((int)dim, MPIU_REAL, &vt));
  PetscCallMPI(MPI_Type_commit(&vt));
  PetscCall(PetscSFReduceBegin(sf, vt, nrm.data(), root.data(), MPI_SUM));
  PetscCall(PetscSFReduceEnd(sf, vt, nrm.data(), root.data(), MPI_SUM));
  PetscCall(PetscSFReduceBegin(sf, MPIU_INT, fl.data(), flRoot.data(), MPI_MAX));
  PetscCall(PetscSFReduceEnd(sf, MPIU_INT, fl.data(), flRoot.data(), MPI_MAX));
  nrm = root, fl = flRoot;
  PetscCall(PetscSFBcastBegin(sf, vt, root.data(), nrm.data(), MPI_REPLACE));
  PetscCall(PetscSFBcastEnd(sf, vt, root.data(), nrm.data(), MPI_REPLACE));
  PetscCall(PetscSFBcastBegin(sf, MPIU_INT, flRoot.data(), fl.data(), MPI_REPLACE));
  PetscCall(PetscSFBcastEnd(sf, MPIU_INT, flRoot.data(), fl.data(), MPI_REPLACE));
  PetscCallMPI(MPI_Type_free(&vt));
  for (size_t i = 0; i < fl.size(); ++i) onIface[i] = (char)fl[i];
  PetscFunctionReturn(0);
}

namespace {

// an interface facet on this rank: vertices, their normals (InterfacePointNormals), longest edge,
// a cell of its support
struct Facet {
  PetscReal V[3][3] = {{0}}, N[3][3] = {{0}}, size = 0;
  PetscInt  cell = -1;
  int       nv   = 0;
  // the facet's unit normal, fluid → wall (the side its vertices' normals point to)
  void Normal(PetscInt dim, PetscReal *n) const
  {
    PetscReal a[3], b[3], s = 0, o = 0;
    for (PetscInt d = 0; d < dim; ++d) a[d] = V[1][d] - V[0][d], b[d] = dim == 3 ? V[2][d] - V[0][d] : 0;
    if (dim == 2) n[0] = a[1], n[1] = -a[0];
    else n[0] = a[1] * b[2] - a[2] * b[1], n[1] = a[2] * b[0] - a[0] * b[2], n[2] = a[0] * b[1] - a[1] * b[0];
    for (PetscInt d = 0; d < dim; ++d) s += n[d] * n[d], o += n[d] * (N[0][d] + N[1][d] + (nv == 3 ? N[2][d] : 0));
    s = (o < 0 ? -1 : 1) / (s > 0 ? std::sqrt(s) : 1);
    for (PetscInt d = 0; d < dim; ++d) n[d] *= s;
  }
  // the direction of growing distance from the facet at p, whose closest point on it is y at
  // distance dist: (p − y)/dist, oriented fluid → wall (the facet's normal when p is on it)
  void DistanceGradient(PetscInt dim, const PetscReal *p, const PetscReal *y, PetscReal dist, PetscReal *n) const
  {
    Normal(dim, n);
    if (!(dist > 1e-12 * size)) return;
    PetscReal o = 0;
    for (PetscInt d = 0; d < dim; ++d) o += n[d] * (p[d] - y[d]);
    for (PetscInt d = 0; d < dim; ++d) n[d] = (o < 0 ? -1 : 1) * (p[d] - y[d]) / dist;
  }
};

PetscErrorCode InterfaceFacets(DM dm, const Discretization &disc, std::vector<Facet> &facets)
{
  const PetscInt         dim = disc.dim;
  std::vector<PetscReal> nrm;
  std::vector<char>      onIface;
  DM                     cdm;
  PetscSection           csec;
  Vec                    coords;
  const PetscScalar     *xc;
  PetscInt               vStart, vEnd, pStart, pEnd;
  PetscFunctionBeginUser;
  PetscCall(InterfacePointNormals(dm, disc, nrm, onIface));
  PetscCall(DMPlexGetChart(dm, &pStart, &pEnd));
  PetscCall(DMGetCoordinateDM(dm, &cdm));
  PetscCall(DMGetLocalSection(cdm, &csec));
  PetscCall(DMGetCoordinatesLocal(dm, &coords));
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  PetscCall(VecGetArrayRead(coords, &xc));
  facets.clear();
  PetscCall(ForEachLabelFace(dm, disc.interface, [&](PetscInt f) -> PetscErrorCode {
    PetscInt       *cl = NULL, ncl, ns;
    const PetscInt *supp;
    Facet           F;
    PetscFunctionBeginUser;
    PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl && F.nv < 3; ++j) {
      const PetscInt p = cl[2 * j];
      if (p < vStart || p >= vEnd) continue;
      PetscInt coff;
      PetscCall(PetscSectionGetOffset(csec, p, &coff));
      for (PetscInt d = 0; d < dim; ++d) F.V[F.nv][d] = PetscRealPart(xc[coff + d]), F.N[F.nv][d] = nrm[(p - pStart) * dim + d];
      ++F.nv;
    }
    PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
    PetscCall(DMPlexGetSupportSize(dm, f, &ns));
    PetscCall(DMPlexGetSupport(dm, f, &supp));
    if (ns < 1 || F.nv != dim) PetscFunctionReturn(0);
    for (int a = 0; a < F.nv; ++a)
      for (int b = a + 1; b < F.nv; ++b) F.size = PetscMax(F.size, Distance(F.V[a], F.V[b], dim));
    F.cell = supp[0];
    facets.push_back(F);
    PetscFunctionReturn(0);
  }));
  PetscCall(VecRestoreArrayRead(coords, &xc));
  PetscFunctionReturn(0);
}

// the facets whose distance to a point may be within `reach`: a uniform grid (hashed) of cells of
// about a facet's size, each facet listed in the cells its bounding box grown by reach overlaps
class FacetGrid {
public:
  FacetGrid(const std::vector<Facet> &facets, PetscInt dim, PetscReal reach) : dim_(dim)
  {
    PetscReal mean = 0;
    for (const Facet &F : facets) mean += F.size;
    h_ = facets.empty() ? 1 : PetscMax(mean / facets.size(), reach);
    if (!(h_ > 0)) h_ = 1;
    for (size_t f = 0; f < facets.size(); ++f) {
      long lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
      for (PetscInt d = 0; d < dim; ++d) {
        PetscReal a = PETSC_MAX_REAL, b = -PETSC_MAX_REAL;
        for (int v = 0; v < facets[f].nv; ++v) a = PetscMin(a, facets[f].V[v][d]), b = PetscMax(b, facets[f].V[v][d]);
        lo[d] = Index(a - reach), hi[d] = Index(b + reach);
      }
      for (long i = lo[0]; i <= hi[0]; ++i)
        for (long j = lo[1]; j <= hi[1]; ++j)
          for (long k = lo[2]; k <= hi[2]; ++k) cells_[{i, j, k}].push_back((int)f);
    }
  }
  const std::vector<int> &Near(const PetscReal *x, const std::vector<int> &none) const
  {
    std::array<long, 3> key = {0, 0, 0};
    for (PetscInt d = 0; d < dim_; ++d) key[d] = Index(x[d]);
    const auto it = cells_.find(key);
    return it == cells_.end() ? none : it->second;
  }

private:
  struct Hash {
    size_t operator()(const std::array<long, 3> &k) const { return (size_t)(k[0] * 73856093L) ^ (size_t)(k[1] * 19349663L) ^ (size_t)(k[2] * 83492791L); }
  };
  long      Index(PetscReal x) const { return (long)std::floor(x / h_); }
  PetscInt  dim_;
  PetscReal h_ = 1;
  std::unordered_map<std::array<long, 3>, std::vector<int>, Hash> cells_;
};

// where the model's velocity is evaluated: on its owner rank, a cell and a position in it, and
// (for points on Σ found by projection or by a ray) the interface's normal there
struct Probe {
  PetscMPIInt owner = PETSC_MPI_INT_MAX;
  PetscInt    cell  = -1;
  PetscReal   x[3] = {0, 0, 0}, n[3] = {0, 0, 0};
};

// the P2 velocity basis at x in the cell, wall dofs only: (component, global column, value), and
// the fraction of the basis's weight on wall dofs (1: the point moves with the wall)
struct BasisEntry {
  PetscInt  comp, col;
  PetscReal v;
};
struct BasisContext {
  DM                 dm;
  PetscSection       ls, gs, vs;
  PetscFE            fe;
  PetscInt           Nb, dim;
  const PetscScalar *wm;
};

PetscErrorCode BasisAt(const BasisContext &bc, PetscInt cell, const PetscReal *x, std::vector<BasisEntry> &entries, PetscReal *wallFraction)
{
  DM              dm = bc.dm;
  PetscReal       ref[3];
  PetscTabulation T;
  PetscInt       *idx = NULL, nidx, offsets[3];
  PetscFunctionBeginUser;
  PetscCall(ReferenceCoordinates(dm, cell, 1, x, ref));
  PetscCall(PetscFECreateTabulation(bc.fe, 1, 1, ref, 0, &T));
  PetscCall(DMPlexGetClosureIndices(dm, bc.ls, bc.gs, cell, PETSC_TRUE, &nidx, &idx, offsets, NULL));
  // wall flag per closure dof of field 0, in closure order
  std::vector<char> wallDof;
  {
    PetscInt *cl = NULL, ncl;
    PetscCall(DMPlexGetTransitiveClosure(dm, cell, PETSC_TRUE, &ncl, &cl));
    for (PetscInt j = 0; j < ncl; ++j) {
      PetscInt dof, off;
      PetscCall(PetscSectionGetFieldDof(bc.ls, cl[2 * j], 0, &dof));
      PetscCall(PetscSectionGetOffset(bc.vs, cl[2 * j], &off));
      for (PetscInt k = 0; k < dof; ++k) wallDof.push_back(PetscRealPart(bc.wm[off]) > 0.5);
    }
    PetscCall(DMPlexRestoreTransitiveClosure(dm, cell, PETSC_TRUE, &ncl, &cl));
  }
  PetscCheck((PetscInt)wallDof.size() == bc.Nb && offsets[1] - offsets[0] == bc.Nb, PETSC_COMM_SELF, PETSC_ERR_PLIB, "closure layout mismatch");
  PetscReal onWall = 0, total = 0;
  entries.clear();
  for (PetscInt c = 0; c < bc.dim; ++c)
    for (PetscInt b = 0; b < bc.Nb; ++b) {
      const PetscReal v = T->T[0][b * bc.dim + c];
      total += PetscAbsReal(v);
      if (!wallDof[b]) continue;
      onWall += PetscAbsReal(v);
      const PetscInt col = idx[offsets[0] + b];
      if (col < 0 || v == 0.0) continue; // constrained (clamped: zero velocity)
      entries.push_back({c, col, v});
    }
  *wallFraction = total > 0 ? onWall / total : 0;
  PetscCall(DMPlexRestoreClosureIndices(dm, bc.ls, bc.gs, cell, PETSC_TRUE, &nidx, &idx, offsets, NULL));
  PetscCall(PetscTabulationDestroy(&T));
  PetscFunctionReturn(0);
}

struct DistRank {
  double v;
  int    r;
};

// The data points as probes. A point in the lumen or just outside the mesh (a segmented or image
// point scatters about Σ; a chord of a coarser Σ passes inside a finer one's vertex), and every
// point of a segmented surface (`projectAll`: not a material point), is observed at its nearest
// point of Σ, if that is within -obs_projection_tol times the nearest interface facet's size (0:
// refuse points off the wall); farther, it is refused with its distance (wrong units or
// registration). The others are observed where they are.
PetscErrorCode LocateProbes(MPI_Comm comm, const BasisContext &bc, const Measurements &m, const std::vector<Facet> &facets, PetscReal tol, bool projectAll, std::vector<Probe> &probes, PetscReal *worstOff, PetscInt *nOff)
{
  DM             dm  = bc.dm;
  const PetscInt dim = m.dim, np = m.np;
  PetscMPIInt    rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  probes.assign(np, Probe());
  for (PetscInt i = 0; i < np; ++i)
    for (PetscInt d = 0; d < dim; ++d) probes[i].x[d] = m.points[i * dim + d];
  std::vector<int> off(np, projectAll ? 1 : 0), offAll(np, projectAll ? 1 : 0);
  if (!projectAll) {
    std::vector<PetscInt> cellOf(np, -1);
    {
      Vec          pv;
      PetscSF      cellSF = NULL;
      PetscScalar *a;
      PetscCall(VecCreateSeq(PETSC_COMM_SELF, np * dim, &pv));
      PetscCall(VecSetBlockSize(pv, dim));
      PetscCall(VecGetArray(pv, &a));
      for (PetscInt i = 0; i < np * dim; ++i) a[i] = m.points[i];
      PetscCall(VecRestoreArray(pv, &a));
      PetscCall(DMLocatePoints(dm, pv, DM_POINTLOCATION_REMOVE, &cellSF)); // leaves = found points only
      const PetscSFNode *cells;
      const PetscInt    *found;
      PetscInt           nfound;
      PetscCall(PetscSFGetGraph(cellSF, NULL, &nfound, &found, &cells));
      for (PetscInt j = 0; j < nfound; ++j) {
        const PetscInt i = found ? found[j] : j;
        if (cells[j].index >= 0) cellOf[i] = cells[j].index;
      }
      PetscCall(PetscSFDestroy(&cellSF));
      PetscCall(VecDestroy(&pv));
    }
    // each point is owned by the lowest rank that found it
    std::vector<PetscMPIInt> mine(np), owner(np);
    for (PetscInt i = 0; i < np; ++i) mine[i] = cellOf[i] >= 0 ? rank : PETSC_MPI_INT_MAX;
    PetscCallMPI(MPIU_Allreduce(mine.data(), owner.data(), (PetscMPIInt)np, MPI_INT, MPI_MIN, comm));
    // points on a face between ranks can be missed by both (rounding in the inside test): take the
    // local cell with the smallest barycentric violation, the best over ranks, if it is ~0
    PetscInt cStart, cEnd;
    PetscCall(DMPlexGetHeightStratum(dm, 0, &cStart, &cEnd));
    for (PetscInt i = 0; i < np; ++i) {
      if (owner[i] != PETSC_MPI_INT_MAX) continue;
      DistRank best = {1e300, rank}, gbest;
      PetscInt bestCell = -1;
      for (PetscInt c = cStart; c < cEnd; ++c) {
        PetscReal ref[3], lam0 = 1, viol = 0;
        PetscCall(ReferenceCoordinates(dm, c, 1, &m.points[i * dim], ref));
        for (PetscInt d = 0; d < dim; ++d) {
          const PetscReal l = 0.5 * (ref[d] + 1);
          lam0 -= l;
          viol = PetscMax(viol, -l);
        }
        viol = PetscMax(viol, -lam0);
        if (viol < best.v) best.v = viol, bestCell = c;
      }
      PetscCallMPI(MPIU_Allreduce(&best, &gbest, 1, MPI_DOUBLE_INT, MPI_MINLOC, comm));
      if (gbest.v < 1e-8) {
        owner[i] = gbest.r;
        if (gbest.r == rank) cellOf[i] = bestCell;
      }
    }
    std::vector<BasisEntry> entries;
    for (PetscInt i = 0; i < np; ++i) {
      PetscReal frac = 0;
      probes[i].owner = owner[i], probes[i].cell = owner[i] == rank ? cellOf[i] : -1;
      if (owner[i] == rank) PetscCall(BasisAt(bc, cellOf[i], probes[i].x, entries, &frac));
      off[i] = owner[i] == PETSC_MPI_INT_MAX || (owner[i] == rank && frac < 1 - 1e-6);
    }
    PetscCallMPI(MPIU_Allreduce(off.data(), offAll.data(), (PetscMPIInt)np, MPI_INT, MPI_MAX, comm));
  }
  std::vector<PetscInt> offPts;
  for (PetscInt i = 0; i < np; ++i)
    if (offAll[i]) offPts.push_back(i);
  *nOff = (PetscInt)offPts.size(), *worstOff = 0;
  if (offPts.empty()) PetscFunctionReturn(0);
  // the nearest point on this rank's Σ facets, then the nearest over the ranks. A point is
  // accepted within tol × its facet's size ≤ reach = tol × the largest facet: a grid of the facets
  // within reach finds it among a few candidates; a point with none within reach on any rank is
  // refused, after a search over all facets for the distance its error line gives
  const size_t           K = offPts.size();
  std::vector<DistRank>  loc(K, {PETSC_MAX_REAL, (int)rank}), glob(K);
  std::vector<PetscReal> size(K, 0), gsizes(K);
  std::vector<Probe>     best(K);
  PetscReal              maxSize = 0, reach;
  for (const Facet &F : facets) maxSize = PetscMax(maxSize, F.size);
  PetscCallMPI(MPIU_Allreduce(&maxSize, &reach, 1, MPIU_REAL, MPI_MAX, comm));
  reach *= tol;
  const FacetGrid grid(facets, dim, reach);
  // where each point's foot is sought: the point, or (re-linearised) the point with the fitted
  // model's tangential motion undone, so that its foot is the material point that moved there
  std::vector<PetscReal> where(m.points.begin(), m.points.end());
  for (size_t i = 0; i < m.shift.size() && i < where.size(); ++i) where[i] -= m.shift[i];
  auto nearest = [&](size_t q, const std::vector<int> *cand) {
    const PetscReal *p = &where[offPts[q] * dim];
    const size_t     n = cand ? cand->size() : facets.size();
    for (size_t a = 0; a < n; ++a) {
      const Facet &F = facets[cand ? (*cand)[a] : a];
      PetscReal    y[3];
      ClosestPointOnSimplex(p, F.V, F.nv, dim, y);
      const PetscReal d = Distance(p, y, dim);
      if (d < loc[q].v && (cand == nullptr || d <= reach)) {
        loc[q].v = d, size[q] = F.size, best[q].cell = F.cell;
        for (PetscInt c = 0; c < dim; ++c) best[q].x[c] = y[c];
        F.DistanceGradient(dim, p, y, d, best[q].n);
      }
    }
  };
  static const std::vector<int> none;
  for (size_t q = 0; q < K; ++q) nearest(q, &grid.Near(&where[offPts[q] * dim], none));
  PetscCallMPI(MPIU_Allreduce(loc.data(), glob.data(), (PetscMPIInt)K, MPI_DOUBLE_INT, MPI_MINLOC, comm));
  { // those none was found for: every facet, for their distance
    int far = 0;
    for (size_t q = 0; q < K; ++q)
      if (glob[q].v == PETSC_MAX_REAL) nearest(q, nullptr), far = 1;
    if (far) PetscCallMPI(MPIU_Allreduce(loc.data(), glob.data(), (PetscMPIInt)K, MPI_DOUBLE_INT, MPI_MINLOC, comm));
  }
  for (size_t q = 0; q < K; ++q) size[q] = glob[q].r == rank ? size[q] : 0;
  PetscCallMPI(MPIU_Allreduce(size.data(), gsizes.data(), (PetscMPIInt)K, MPIU_REAL, MPI_MAX, comm));
  for (size_t q = 0; q < K; ++q) {
    const PetscInt i = offPts[q];
    if (!(glob[q].v <= tol * gsizes[q])) {
      char where[160] = "";
      if (m.kind == "surface") snprintf(where, sizeof(where), "frame %d (t = %g): surface ", (int)m.frame[i], m.times[m.frame[i]]);
      SETERRQ(comm, PETSC_ERR_USER_INPUT, "%s: %spoint %d (%g, %g%s) is not on the wall: %g from the interface (more than -obs_projection_tol %g x its facet size %g: wrong units or registration?)", m.path.c_str(), where, (int)i, m.points[i * dim], m.points[i * dim + 1], dim > 2 ? ", ..." : "", glob[q].v, (double)tol, (double)gsizes[q]);
    }
    probes[i]       = glob[q].r == rank ? best[q] : Probe();
    probes[i].owner = glob[q].r;
    *worstOff       = PetscMax(*worstOff, (PetscReal)glob[q].v);
  }
  PetscFunctionReturn(0);
}

// Each station's line c + t e meets Σ at t_B > 0 (the nearest crossing ahead) and t_A < 0 (the
// nearest behind): probes 2s (A) and 2s + 1 (B), width at rest t_B − t_A. On the axis of an
// axisymmetric model the line meets the wall once: A is B's mirror image (owner none).
// (reversed[s]: the axis's single crossing was behind, so the line runs along −e for that station)
PetscErrorCode CastStationRays(MPI_Comm comm, const Discretization &disc, const Measurements &m, const std::vector<Facet> &facets, std::vector<Probe> &probes, std::vector<PetscReal> &width, std::vector<char> &reversed)
{
  const PetscInt dim = m.dim, ns = m.np;
  PetscMPIInt    rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  probes.assign(2 * ns, Probe());
  width.assign(ns, 0), reversed.assign(ns, 0);
  std::vector<DistRank> loc(2 * ns, {PETSC_MAX_REAL, (int)rank}), glob(2 * ns);
  std::vector<Probe>    hit(2 * ns);
  for (PetscInt s = 0; s < ns; ++s) {
    const PetscReal *c = &m.points[s * dim], *e = &m.axes[s * dim];
    for (const Facet &F : facets) {
      PetscReal t, u, v = 0; // c + t e = V0 + u (V1 − V0) + v (V2 − V0)
      PetscReal a[3], b[3], w[3];
      for (PetscInt d = 0; d < dim; ++d) a[d] = F.V[1][d] - F.V[0][d], b[d] = dim == 3 ? F.V[2][d] - F.V[0][d] : 0, w[d] = c[d] - F.V[0][d];
      const PetscReal eps = 1e-10;
      if (dim == 2) {
        const PetscReal det = -e[0] * a[1] + e[1] * a[0];
        if (std::abs(det) < 1e-12 * F.size) continue;
        t = (w[0] * a[1] - a[0] * w[1]) / det, u = (w[0] * e[1] - e[0] * w[1]) / det;
        if (u < -eps || u > 1 + eps) continue;
      } else { // Möller–Trumbore
        const PetscReal h[3] = {e[1] * b[2] - e[2] * b[1], e[2] * b[0] - e[0] * b[2], e[0] * b[1] - e[1] * b[0]};
        const PetscReal det  = a[0] * h[0] + a[1] * h[1] + a[2] * h[2];
        if (std::abs(det) < 1e-12 * F.size * F.size) continue;
        const PetscReal q[3] = {w[1] * a[2] - w[2] * a[1], w[2] * a[0] - w[0] * a[2], w[0] * a[1] - w[1] * a[0]};
        u = (w[0] * h[0] + w[1] * h[1] + w[2] * h[2]) / det, v = (e[0] * q[0] + e[1] * q[1] + e[2] * q[2]) / det, t = (b[0] * q[0] + b[1] * q[1] + b[2] * q[2]) / det;
        if (u < -eps || v < -eps || u + v > 1 + eps) continue;
      }
      const int side = t > 0; // 0: A (behind), 1: B (ahead)
      if (std::abs(t) < loc[2 * s + side].v) {
        Probe &P = hit[2 * s + side];
        loc[2 * s + side].v = std::abs(t), P.cell = F.cell;
        for (PetscInt d = 0; d < dim; ++d) P.x[d] = c[d] + t * e[d];
        F.Normal(dim, P.n);
      }
    }
  }
  PetscCallMPI(MPIU_Allreduce(loc.data(), glob.data(), (PetscMPIInt)(2 * ns), MPI_DOUBLE_INT, MPI_MINLOC, comm));
  for (PetscInt s = 0; s < ns; ++s) {
    const PetscReal *c = &m.points[s * dim];
    // on the axis of an axisymmetric model the line meets the wall once, ahead or behind: B
    const bool mirror = disc.axisymmetric && std::abs(c[1]) < 1e-12 && /* (x, y) = (z, r) */ (glob[2 * s].v == PETSC_MAX_REAL) != (glob[2 * s + 1].v == PETSC_MAX_REAL);
    if (mirror && glob[2 * s + 1].v == PETSC_MAX_REAL) std::swap(glob[2 * s], glob[2 * s + 1]), std::swap(hit[2 * s], hit[2 * s + 1]), reversed[s] = 1;
    PetscCheck(glob[2 * s + 1].v < PETSC_MAX_REAL && (glob[2 * s].v < PETSC_MAX_REAL || mirror), comm, PETSC_ERR_USER_INPUT,
               "%s: %s (%g, %g%s): its line along station_axes does not cross the wall on both sides (is the point inside the lumen?%s)", m.path.c_str(), m.StationLabel(s).c_str(), c[0], c[1], dim > 2 ? ", ..." : "",
               disc.axisymmetric ? " an axisymmetric station on the axis, r = 0, needs only one crossing" : "");
    width[s] = glob[2 * s + 1].v + (mirror ? glob[2 * s + 1].v : glob[2 * s].v);
    for (int side = 0; side < 2; ++side) {
      if (side == 0 && mirror) continue;
      Probe &P = probes[2 * s + side];
      P        = glob[2 * s + side].r == rank ? hit[2 * s + side] : Probe();
      P.owner  = glob[2 * s + side].r;
    }
  }
  PetscFunctionReturn(0);
}

// Each area station's plane (c, e) cuts the interface's facets in segments; those of the closed
// curve around c (the innermost loop whose winding number about c is ±1) bound the lumen's
// section. The section's area at rest is that polygon's; its first-order change under the wall's
// motion is ∮ (n·η)/|P n| dl (n the facet's normal, fluid → wall; P the projection onto the
// plane: P n/|P n| is the curve's outward normal in the plane, and a wall point moving by η
// moves the curve by (n·η)/|P n| along it), integrated by 2-point Gauss on each segment (exact
// for the P2 motion on a straight facet). Probes: the Gauss points (on the rank that holds the
// facet), each with its weight times n/|P n| in `dirs`, its station in `rows`.
PetscErrorCode StationSections(MPI_Comm comm, const Measurements &m, const std::vector<Facet> &facets, std::vector<Probe> &probes, std::vector<PetscInt> &rows, std::vector<std::array<PetscReal, 3>> &dirs, std::vector<PetscReal> &areaRest)
{
  const PetscInt ns = m.np;
  PetscMPIInt    rank, size;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscCallMPI(MPI_Comm_size(comm, &size));
  // this rank's segments: station, rank, facet index, ends (6), facet normal (3), the facet's vertices in coordinate order (9)
  constexpr int          W = 21;
  std::vector<PetscReal> mine;
  for (PetscInt s = 0; s < ns; ++s) {
    const PetscReal *c = &m.points[3 * s], *e = &m.axes[3 * s];
    for (size_t fi = 0; fi < facets.size(); ++fi) {
      const Facet &F = facets[fi];
      PetscReal    phi[3];
      for (int v = 0; v < 3; ++v) phi[v] = (F.V[v][0] - c[0]) * e[0] + (F.V[v][1] - c[1]) * e[1] + (F.V[v][2] - c[2]) * e[2];
      PetscReal X[2][3];
      int       nx = 0;
      for (int a = 0; a < 3; ++a) {
        int i = a, j = (a + 1) % 3;
        if ((phi[i] < 0) == (phi[j] < 0)) continue; // (a vertex on the plane counts as ahead: each edge decided once, the same in every facet)
        // a vertex on the plane is its own cut (exactly: the facets around it meet there); else
        // the crossing from the edge's lexicographically first vertex, bit-identical in the
        // facets that share the edge
        if (std::lexicographical_compare(F.V[j], F.V[j] + 3, F.V[i], F.V[i] + 3)) std::swap(i, j);
        const PetscReal t = phi[i] / (phi[i] - phi[j]);
        for (int d = 0; d < 3; ++d) X[nx][d] = phi[i] == 0 ? F.V[i][d] : phi[j] == 0 ? F.V[j][d] : F.V[i][d] + t * (F.V[j][d] - F.V[i][d]);
        ++nx;
      }
      if (nx != 2) continue;
      PetscReal n[3];
      F.Normal(3, n);
      int o[3] = {0, 1, 2}; // the facet's vertices in coordinate order: the same facet on another rank has the same
      std::sort(o, o + 3, [&](int a, int b) { return std::lexicographical_compare(F.V[a], F.V[a] + 3, F.V[b], F.V[b] + 3); });
      mine.insert(mine.end(), {(PetscReal)s, (PetscReal)rank, (PetscReal)fi, X[0][0], X[0][1], X[0][2], X[1][0], X[1][1], X[1][2], n[0], n[1], n[2]});
      for (int v : o) mine.insert(mine.end(), F.V[v], F.V[v] + 3);
    }
  }
  // every rank gets every segment (a station's section is a few hundred at most)
  std::vector<int> counts(size), displs(size, 0);
  const int        nmine = (int)mine.size();
  PetscCallMPI(MPI_Allgather(&nmine, 1, MPI_INT, counts.data(), 1, MPI_INT, comm));
  for (int r = 1; r < size; ++r) displs[r] = displs[r - 1] + counts[r - 1];
  std::vector<PetscReal> all(displs[size - 1] + counts[size - 1]);
  PetscCallMPI(MPI_Allgatherv(mine.data(), nmine, MPIU_REAL, all.data(), counts.data(), displs.data(), MPIU_REAL, comm));
  const size_t nseg = all.size() / W;
  probes.clear(), rows.clear(), dirs.clear();
  areaRest.assign(ns, 0.0);
  using Point = std::array<PetscReal, 3>;
  for (PetscInt s = 0; s < ns; ++s) {
    const PetscReal *c = &m.points[3 * s], *e = &m.axes[3 * s];
    // the plane's basis (u, v)
    PetscReal u[3] = {std::abs(e[0]) < 0.9 ? 1.0 : 0.0, std::abs(e[0]) < 0.9 ? 0.0 : 1.0, 0.0}, v[3];
    {
      const PetscReal ue = u[0] * e[0] + u[1] * e[1] + u[2] * e[2];
      for (int d = 0; d < 3; ++d) u[d] -= ue * e[d];
      const PetscReal un = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
      for (int d = 0; d < 3; ++d) u[d] /= un;
      v[0] = e[1] * u[2] - e[2] * u[1], v[1] = e[2] * u[0] - e[0] * u[2], v[2] = e[0] * u[1] - e[1] * u[0];
    }
    // a facet on two ranks (fluid and wall cells apart) gives the same segment twice: kept once
    // (by the facet's vertices), the lower rank's
    std::map<std::array<PetscReal, 9>, size_t> unique;
    for (size_t q = 0; q < nseg; ++q) {
      const PetscReal *g = &all[q * W];
      if ((PetscInt)g[0] != s) continue;
      if (g[3] == g[6] && g[4] == g[7] && g[5] == g[8]) continue; // (a facet touching the plane at one vertex)
      std::array<PetscReal, 9> key;
      std::copy(g + 12, g + 21, key.begin());
      auto it = unique.find(key);
      if (it == unique.end()) unique[key] = q;
      else if (g[1] < all[it->second * W + 1]) it->second = q;
    }
    std::vector<size_t> seg;
    std::map<Point, std::vector<size_t>> at; // segments (index into seg) at each end
    for (const auto &[key, q] : unique) {
      const PetscReal *g = &all[q * W];
      at[Point{g[3], g[4], g[5]}].push_back(seg.size()), at[Point{g[6], g[7], g[8]}].push_back(seg.size());
      seg.push_back(q);
    }
    for (const auto &[p, list] : at)
      PetscCheck(list.size() <= 2, comm, PETSC_ERR_USER_INPUT, "%s: %s: its plane meets the wall in %d pieces at (%g, %g, %g) (a fold of the wall on the plane?): move the station", m.path.c_str(), m.StationLabel(s).c_str(), (int)list.size(), (double)p[0], (double)p[1], (double)p[2]);
    // the closed loops, each as its segments in order; the innermost one around c. Open pieces
    // (where the plane leaves through an end section, here or at another branch) are walked and
    // set aside first
    std::vector<char> used(seg.size(), 0);
    std::vector<size_t> best;
    PetscReal           bestArea = PETSC_MAX_REAL;
    bool                open = false;
    Point               openAt{0, 0, 0};
    auto end = [&](size_t k, int which) { const PetscReal *g = &all[seg[k] * W + 3 + 3 * which]; return Point{g[0], g[1], g[2]}; };
    for (const auto &[p, list] : at) {
      if (list.size() != 1 || used[list[0]]) continue;
      if (!open) open = true, openAt = p;
      Point  cur = p;
      size_t k   = list[0];
      while (!used[k]) { // along the chain to its other end
        used[k] = 1;
        cur = end(k, 0) == cur ? end(k, 1) : end(k, 0);
        const std::vector<size_t> &nb = at[cur];
        if (nb.size() < 2) break;
        k = nb[0] == k ? nb[1] : nb[0];
      }
    }
    auto plane = [&](const Point &p, PetscReal *xy) {
      xy[0] = (p[0] - c[0]) * u[0] + (p[1] - c[1]) * u[1] + (p[2] - c[2]) * u[2];
      xy[1] = (p[0] - c[0]) * v[0] + (p[1] - c[1]) * v[1] + (p[2] - c[2]) * v[2];
    };
    for (size_t k0 = 0; k0 < seg.size(); ++k0) {
      if (used[k0]) continue;
      std::vector<size_t> loop;
      Point               start = end(k0, 0), cur = end(k0, 1);
      size_t              k = k0;
      PetscReal           wind = 0, area2 = 0;
      auto                walk = [&](const Point &a, const Point &b) {
        PetscReal pa[2], pb[2];
        plane(a, pa), plane(b, pb);
        wind += std::atan2(pa[0] * pb[1] - pa[1] * pb[0], pa[0] * pb[0] + pa[1] * pb[1]);
        area2 += pa[0] * pb[1] - pa[1] * pb[0];
      };
      walk(start, cur);
      used[k] = 1, loop.push_back(k);
      while (cur != start) {
        const std::vector<size_t> &nb = at[cur];
        k = nb[0] == k ? nb[1] : nb[0];
        if (used[k]) break;
        const Point next = end(k, 0) == cur ? end(k, 1) : end(k, 0);
        walk(cur, next);
        used[k] = 1, loop.push_back(k), cur = next;
      }
      if (cur == start && std::abs(std::abs(wind) - 2 * PETSC_PI) < 1e-6 && 0.5 * std::abs(area2) < bestArea) best = loop, bestArea = 0.5 * std::abs(area2);
    }
    PetscCheck(!best.empty() || !open, comm, PETSC_ERR_USER_INPUT, "%s: %s: its plane cuts the wall in an open curve at (%g, %g, %g) and no closed section encloses the station point (through an end section, or along the vessel?): move the station", m.path.c_str(), m.StationLabel(s).c_str(), (double)openAt[0], (double)openAt[1], (double)openAt[2]);
    PetscCheck(!best.empty(), comm, PETSC_ERR_USER_INPUT, "%s: %s (%g, %g, %g): its plane's section of the wall does not enclose the station point (is it inside the lumen, and station_normals along the vessel?)", m.path.c_str(), m.StationLabel(s).c_str(), c[0], c[1], c[2]);
    areaRest[s] = bestArea;
    PetscReal worst = 1;
    for (size_t k : best) {
      const PetscReal *g = &all[seg[k] * W], *n = g + 9;
      const PetscReal  ne = n[0] * e[0] + n[1] * e[1] + n[2] * e[2];
      const PetscReal  pn = std::sqrt(PetscMax(0.0, 1 - ne * ne)); // |P n|
      worst = PetscMin(worst, pn);
      const PetscReal len = Distance(g + 3, g + 6, 3);
      for (int gp = 0; gp < 2; ++gp) {
        const PetscReal xi = 0.5 + (gp ? 0.5 : -0.5) / std::sqrt(3.0);
        Probe           P;
        P.owner = (PetscMPIInt)g[1];
        if (P.owner == rank) P.cell = facets[(size_t)g[2]].cell;
        for (int d = 0; d < 3; ++d) P.x[d] = g[3 + d] + xi * (g[6 + d] - g[3 + d]), P.n[d] = n[d];
        probes.push_back(P), rows.push_back(s);
        dirs.push_back({0.5 * len * n[0] / pn, 0.5 * len * n[1] / pn, 0.5 * len * n[2] / pn});
      }
    }
    PetscCheck(worst > 0.1, comm, PETSC_ERR_USER_INPUT, "%s: %s: its plane meets the wall at %.0f degrees from the wall's normal: choose station_normals along the vessel", m.path.c_str(), m.StationLabel(s).c_str(), std::acos(worst) * 180 / PETSC_PI);
  }
  PetscFunctionReturn(0);
}

} // namespace

PetscErrorCode ObservationOperator::Setup(Discretization &disc, Measurements &m)
{
  DM             dm   = disc.dm;
  MPI_Comm       comm = PetscObjectComm((PetscObject)dm);
  const PetscInt dim = disc.dim, np = m.np, ncomp = m.ncomp;
  PetscMPIInt    rank;
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  PetscReal tol = 0.5;
  PetscInt  refine = 0;
  PetscCall(PetscOptionsGetReal(NULL, NULL, "-obs_projection_tol", &tol, NULL));
  PetscCheck(tol >= 0 && std::isfinite(tol), comm, PETSC_ERR_USER_INPUT, "-obs_projection_tol must be >= 0 (a fraction of the interface facet size; 0: refuse points off the wall), got %g", (double)tol);
  // the facet size of the mesh before -dm_refine: a point accepted on a mesh stays accepted on its
  // refinements (the h/2 refits of -error_check, diagnose's defect), whose facets are smaller
  PetscCall(PetscOptionsGetInt(NULL, NULL, "-dm_refine", &refine, NULL));
  tol *= std::ldexp(1.0, (int)PetscMax(0, PetscMin(refine, 20)));
  BasisContext bc;
  bc.dm = dm, bc.dim = dim;
  PetscCall(DMGetLocalSection(dm, &bc.ls));
  PetscCall(DMGetGlobalSection(dm, &bc.gs));
  PetscCall(DMGetLocalSection(disc.dmVec, &bc.vs));
  PetscCall(DMGetField(dm, 0, NULL, (PetscObject *)&bc.fe));
  PetscCall(PetscFEGetDimension(bc.fe, &bc.Nb));
  std::vector<Facet> facets;
  PetscCall(InterfaceFacets(dm, disc, facets));

  // the probes, and each row of B as a sum of terms: a direction times the velocity at a probe
  struct Term {
    PetscInt  row, probe;
    PetscReal dir[3];
  };
  std::vector<Probe> probes;
  std::vector<Term>  terms;
  std::vector<PetscReal> value(m.kind == "surface" ? np : 0, 0.0), width;
  PetscCall(VecGetArrayRead(disc.wallMaskLoc, &bc.wm));
  if (m.kind == "diameter") {
    double            grazing = -1, anyGrazing;
    std::vector<char> reversed;
    PetscCall(CastStationRays(comm, disc, m, facets, probes, width, reversed));
    // the crossing of the fixed line moves by n·η/(n·e) at each end (B ahead, A behind)
    for (PetscInt s = 0; s < np; ++s)
      for (int side = 0; side < 2; ++side) {
        const Probe &P = probes[2 * s + side];
        if (P.owner != rank) continue;
        const PetscReal *e = &m.axes[s * dim];
        PetscReal        ne = 0;
        for (PetscInt d = 0; d < dim; ++d) ne += (reversed[s] ? -1 : 1) * P.n[d] * e[d];
        if (std::abs(ne) <= 0.1) grazing = PetscMax(grazing, (double)s + std::acos(std::min(1.0, std::abs((double)ne))) / M_PI); // s + angle/180° (< 0.5)
        const bool mirrored = side == 1 && probes[2 * s].owner == PETSC_MPI_INT_MAX;
        Term       t{s, 2 * s + side, {0, 0, 0}};
        for (PetscInt d = 0; d < dim; ++d) t.dir[d] = (side ? 1.0 : -1.0) * (mirrored ? 2.0 : 1.0) * P.n[d] / ne;
        terms.push_back(t);
      }
    PetscCallMPI(MPIU_Allreduce(&grazing, &anyGrazing, 1, MPI_DOUBLE, MPI_MAX, comm));
    PetscCheck(anyGrazing < 0, comm, PETSC_ERR_USER_INPUT, "%s: station %d: its line meets the wall at %.0f degrees from the wall's normal: choose a line across the lumen", m.path.c_str(), (int)anyGrazing, (anyGrazing - std::floor(anyGrazing)) * 180);
  } else if (m.kind == "area") {
    std::vector<PetscInt>                  rows;
    std::vector<std::array<PetscReal, 3>> dirs;
    PetscCall(StationSections(comm, m, facets, probes, rows, dirs, width));
    for (size_t q = 0; q < probes.size(); ++q)
      if (probes[q].owner == rank) terms.push_back(Term{rows[q], (PetscInt)q, {dirs[q][0], dirs[q][1], dirs[q][2]}});
  } else {
    PetscReal worst;
    PetscInt  nOff;
    PetscCall(LocateProbes(comm, bc, m, facets, tol, m.kind == "surface", probes, &worst, &nOff));
    if (m.kind == "surface") {
      // the lumen at rest, if given: its distance to Σ at each point's foot, from the k nearest
      // feet of its own points, is the part of the distance that is not motion (the mesh's
      // faceting, another segmentation of the same wall)
      const PetscInt         nr = (PetscInt)(m.reference.size() / dim);
      std::vector<PetscReal> refFoot(nr * dim, 0.0), refDist(nr, 0.0);
      PetscInt               kNear = 1;
      PetscCall(PetscOptionsGetInt(NULL, NULL, "-obs_reference_neighbours", &kNear, NULL));
      PetscCheck(kNear >= 1, comm, PETSC_ERR_USER_INPUT, "-obs_reference_neighbours must be >= 1, got %d", (int)kNear);
      if (nr) {
        Measurements r;
        r.kind = "reference", r.dim = dim, r.np = nr, r.points = m.reference, r.path = m.path + " (reference_points)";
        std::vector<Probe> rp;
        PetscReal          w;
        PetscInt           no;
        PetscCall(LocateProbes(comm, bc, r, facets, tol, true, rp, &w, &no));
        std::vector<PetscReal> loc((dim + 1) * nr, 0.0), all((dim + 1) * nr);
        for (PetscInt i = 0; i < nr; ++i) {
          if (rp[i].owner != rank) continue;
          for (PetscInt d = 0; d < dim; ++d) loc[i * (dim + 1) + d] = rp[i].x[d], loc[i * (dim + 1) + dim] += rp[i].n[d] * (m.reference[i * dim + d] - rp[i].x[d]);
        }
        PetscCallMPI(MPIU_Allreduce(loc.data(), all.data(), (PetscMPIInt)all.size(), MPIU_REAL, MPI_SUM, comm));
        for (PetscInt i = 0; i < nr; ++i) {
          for (PetscInt d = 0; d < dim; ++d) refFoot[i * dim + d] = all[i * (dim + 1) + d];
          refDist[i] = all[i * (dim + 1) + dim];
        }
      }
      PetscReal s2[3] = {0, 0, 0}, g2[3];
      std::vector<std::pair<PetscReal, PetscInt>> near;
      for (PetscInt j = 0; j < np; ++j) {
        if (probes[j].owner != rank) continue;
        for (PetscInt d = 0; d < dim; ++d) value[j] += probes[j].n[d] * (m.points[j * dim + d] - probes[j].x[d]);
        if (nr) {
          near.clear();
          for (PetscInt i = 0; i < nr; ++i) near.push_back({Distance(&refFoot[i * dim], probes[j].x, dim), i});
          const PetscInt k = PetscMin(kNear, nr);
          std::partial_sort(near.begin(), near.begin() + k, near.end());
          PetscReal o = 0;
          for (PetscInt q = 0; q < k; ++q) o += refDist[near[q].second] / k;
          value[j] -= o, s2[2] = PetscMax(s2[2], PetscAbsReal(o));
        }
        s2[0] += value[j] * value[j], s2[1] = PetscMax(s2[1], PetscAbsReal(value[j]));
      }
      PetscCallMPI(MPIU_Allreduce(s2, g2, 1, MPIU_REAL, MPI_SUM, comm));
      PetscCallMPI(MPIU_Allreduce(&s2[1], &g2[1], 2, MPIU_REAL, MPI_MAX, comm));
      PetscCall(PetscPrintf(comm, "ifsi: %s: %d surface points in %d frames, their distance to the model's wall at rest%s: rms %.3g, largest %.3g\n", m.path.c_str(), (int)np, (int)m.nt, nr ? " less the reference surface's" : "", (double)std::sqrt(g2[0] / np), (double)g2[1]));
      if (nr) PetscCall(PetscPrintf(comm, "ifsi: %s: the reference surface (%d points) lies within %.3g of the model's wall at rest (subtracted, from the %d nearest of its points)\n", m.path.c_str(), (int)nr, (double)g2[2], (int)kNear));
    } else if (nOff)
      PetscCall(PetscPrintf(comm, "ifsi: %s: %d of %d observation points lie off the wall (in the lumen or outside the mesh) by at most %.3g: each is observed at its nearest point of the interface\n", m.path.c_str(), (int)nOff, (int)np, (double)worst));
    for (PetscInt i = 0; i < np; ++i) {
      if (probes[i].owner != rank) continue;
      for (PetscInt c = 0; c < ncomp; ++c) {
        Term t{i * ncomp + c, i, {0, 0, 0}};
        for (PetscInt d = 0; d < dim; ++d) t.dir[d] = m.kind == "displacement" ? (d == c) : m.kind == "normal" ? m.normals[i * dim + d] : probes[i].n[d];
        terms.push_back(t);
      }
    }
  }

  // B_w
  PetscInt nLoc;
  {
    Vec g;
    PetscCall(DMGetGlobalVector(dm, &g));
    PetscCall(VecGetLocalSize(g, &nLoc));
    PetscCall(DMRestoreGlobalVector(dm, &g));
  }
  PetscCall(MatCreateAIJ(comm, rank ? 0 : np * ncomp, nLoc, np * ncomp, PETSC_DETERMINE, 0, NULL, 0, NULL, Bw_.out()));
  PetscCall(MatSetOption(Bw_, MAT_NEW_NONZERO_ALLOCATION_ERR, PETSC_FALSE));
  PetscCall(MatSetUp(Bw_));
  std::vector<BasisEntry> entries;
  PetscInt                lastProbe = -1;
  int                     badLocal = -1, bad; // (checked on every rank before the collective assembly)
  std::stable_sort(terms.begin(), terms.end(), [](const Term &a, const Term &b) { return a.probe < b.probe; });
  for (const Term &t : terms) {
    if (t.probe != lastProbe) {
      PetscReal frac;
      PetscCall(BasisAt(bc, probes[t.probe].cell, probes[t.probe].x, entries, &frac));
      if (frac < 1 - 1e-6 && badLocal < 0) badLocal = (int)(m.kind == "area" ? t.row : t.probe); // (an area's probes are its stations' Gauss points)
      lastProbe = t.probe;
    }
    for (const BasisEntry &e : entries)
      if (t.dir[e.comp] != 0) PetscCall(MatSetValue(Bw_, t.row, e.col, t.dir[e.comp] * e.v, ADD_VALUES));
  }
  PetscCall(VecRestoreArrayRead(disc.wallMaskLoc, &bc.wm));
  PetscCallMPI(MPIU_Allreduce(&badLocal, &bad, 1, MPI_INT, MPI_MAX, comm));
  PetscCheck(bad < 0, comm, PETSC_ERR_USER_INPUT, "%s: %s %d: its nearest interface facet is not in the wall's closure (a mislabelled interface?)", m.path.c_str(), m.kind == "area" ? "station" : "observation point", bad);
  PetscCall(MatAssemblyBegin(Bw_, MAT_FINAL_ASSEMBLY));
  PetscCall(MatAssemblyEnd(Bw_, MAT_FINAL_ASSEMBLY));

  // the values that depend on the model's reference geometry
  if (m.kind == "surface") {
    std::vector<PetscReal> all(np), fd(2 * np * dim, 0.0);
    PetscCallMPI(MPIU_Allreduce(value.data(), all.data(), (PetscMPIInt)np, MPIU_REAL, MPI_SUM, comm));
    for (PetscInt j = 0; j < np; ++j)
      for (PetscInt d = 0; d < dim && probes[j].owner == rank; ++d) fd[j * dim + d] = probes[j].x[d], fd[(np + j) * dim + d] = probes[j].n[d];
    feet_.resize(np * dim), directions_.resize(np * dim);
    PetscCallMPI(MPIU_Allreduce(fd.data(), feet_.data(), (PetscMPIInt)(np * dim), MPIU_REAL, MPI_SUM, comm));
    PetscCallMPI(MPIU_Allreduce(fd.data() + np * dim, directions_.data(), (PetscMPIInt)(np * dim), MPIU_REAL, MPI_SUM, comm));
    m.disp.assign(m.nt * np, 0.0);
    for (PetscInt j = 0; j < np; ++j) m.disp[m.frame[j] * np + j] = all[j];
  } else if (m.kind == "diameter" || m.kind == "area") {
    m.disp.assign(m.nt * np, 0.0);
    for (PetscInt k = 0; k < m.nt; ++k)
      for (PetscInt s = 0; s < np; ++s)
        if (m.weight[k * np + s] > 0) m.disp[k * np + s] = m.stationValues[k * np + s] - width[s];
    for (PetscInt s = 0; s < np; ++s) {
      PetscInt k = 0;
      while (k < m.nt - 1 && m.weight[k * np + s] == 0) ++k;
      PetscCall(PetscPrintf(comm, "ifsi: %s: %s: the model's %s at rest %.10g, the data's at t = %g: %.10g\n", m.path.c_str(), m.StationLabel(s).c_str(), m.kind == "area" ? "section area" : "width", (double)width[s], m.times[k], m.stationValues[k * np + s]));
    }
  }
  PetscFunctionReturn(0);
}

} // namespace ifsi
