#include "ifsi/flow_inlet.hpp"

#include "ifsi/gather.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace ifsi {

static std::string Num(double v)
{
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}


PetscReal FlowWaveform::operator()(PetscReal time) const
{
  if (!fromFile) {
    const double q = expr(0, 0, 0, time);
    if (!std::isfinite(q)) throw std::runtime_error("flow rate Q(t) = " + expr.text() + " is not finite at t = " + Num(time));
    return scale * q;
  }
  PetscReal s = time;
  if (periodic) {
    const PetscReal T = t.back() - t.front();
    s                 = t.front() + std::fmod(time - t.front(), T);
    if (s < t.front()) s += T;
  }
  if (s <= t.front()) return scale * Q.front();
  if (s >= t.back()) return scale * Q.back();
  const size_t    j = (size_t)(std::upper_bound(t.begin(), t.end(), s) - t.begin()); // t[j-1] <= s < t[j]
  const PetscReal a = (s - t[j - 1]) / (t[j] - t[j - 1]);
  return scale * ((1 - a) * Q[j - 1] + a * Q[j]);
}

PetscErrorCode ReadFlowWaveform(MPI_Comm comm, const std::string &path, const std::string &what, bool periodic, FlowWaveform *w)
{
  PetscMPIInt            rank;
  std::string            err;
  std::vector<PetscReal> data; // t0, Q0, t1, Q1, ...
  PetscFunctionBeginUser;
  PetscCallMPI(MPI_Comm_rank(comm, &rank));
  if (!rank) {
    std::ifstream in(path);
    if (!in) err = "cannot open the flow-rate file '" + path + "' (" + what + ")";
    std::string line;
    for (int ln = 1; err.empty() && std::getline(in, line); ++ln) {
      const size_t hash = line.find('#');
      if (hash != std::string::npos) line.erase(hash);
      std::replace(line.begin(), line.end(), ',', ' ');
      std::istringstream ss(line);
      std::string        a, b, extra;
      if (!(ss >> a)) continue; // blank or comment
      double tv = NAN, qv = NAN;
      size_t na = 0, nb = 0;
      try {
        tv = std::stod(a, &na);
        if (ss >> b) qv = std::stod(b, &nb);
      } catch (const std::exception &) {
        na = 0;
      }
      if (na != a.size() || b.empty() || nb != b.size() || (ss >> extra)) err = path + ":" + std::to_string(ln) + ": expected two numbers (t Q), got '" + line + "' (" + what + ")";
      else if (!std::isfinite(tv) || !std::isfinite(qv)) err = path + ":" + std::to_string(ln) + ": value is not finite (" + what + ")";
      else if (!data.empty() && tv <= data[data.size() - 2]) err = path + ":" + std::to_string(ln) + ": times must increase strictly (" + Num(tv) + " after " + Num(data[data.size() - 2]) + ") (" + what + ")";
      else data.insert(data.end(), {tv, qv});
    }
    if (err.empty() && data.size() < 4) err = "flow-rate file '" + path + "' needs at least two rows (t Q) (" + what + ")";
    if (err.empty() && periodic) {
      const PetscReal q0 = data[1], q1 = data.back();
      PetscReal       qmax = 0;
      for (size_t i = 1; i < data.size(); i += 2) qmax = std::max(qmax, std::abs(data[i]));
      if (std::abs(q1 - q0) > 1e-6 * qmax) err = "periodic flow-rate file '" + path + "': its last Q (" + Num(q1) + ") must repeat its first (" + Num(q0) + ") at t0 + period";
    }
  }
  {
    PetscInt n[2] = {(PetscInt)err.size(), (PetscInt)data.size()};
    PetscCallMPI(MPI_Bcast(n, 2, MPIU_INT, 0, comm));
    err.resize(n[0]);
    data.resize(n[1]);
    if (n[0]) PetscCallMPI(MPI_Bcast(err.data(), (int)n[0], MPI_CHAR, 0, comm));
    if (n[1]) PetscCallMPI(MPI_Bcast(data.data(), (int)n[1], MPIU_REAL, 0, comm));
  }
  PetscCheck(err.empty(), comm, PETSC_ERR_USER_INPUT, "%s", err.c_str());
  w->t.clear(), w->Q.clear();
  for (size_t i = 0; i < data.size(); i += 2) w->t.push_back(data[i]), w->Q.push_back(data[i + 1]);
  w->periodic = periodic;
  w->fromFile = true;
  PetscFunctionReturn(0);
}

bool FlowInletBC::SectionRadius(const PetscReal x[], PetscReal *xi) const
{
  PetscReal r2 = 0, dn = 0;
  for (PetscInt c = 0; c < dim; ++c) {
    const PetscReal d = x[c] - centre[c];
    r2 += d * d, dn += d * normal[c];
  }
  r2 -= dn * dn; // distance² from the centroid within the section's plane
  const PetscReal tol = 1e-9 * radius;
  for (const auto &p : rim)
    if (std::abs(p[0] - x[0]) <= tol && std::abs(p[1] - x[1]) <= tol && (dim < 3 || std::abs(p[2] - x[2]) <= tol)) return false;
  *xi = std::sqrt(std::max((PetscReal)0.0, r2)) / radius;
  return true;
}

PetscReal FlowInletBC::Shape(const PetscReal x[]) const
{
  PetscReal xi;
  if (!SectionRadius(x, &xi)) return 0.0;
  return std::max((PetscReal)0.0, 1 - xi * xi);
}

PetscReal FlowInletBC::Speed(const PetscReal x[], PetscReal time) const
{
  PetscReal xi;
  if (!SectionRadius(x, &xi)) return 0.0;
  const PetscReal s = std::max((PetscReal)0.0, 1 - xi * xi);
  PetscReal       v = Q(time) * kappa * s;
  const bool      plane = dim == 2 && !axisymmetric;
  const Complex   e1    = std::polar(1.0, (double)(omega * (time - t0)));
  Complex         e     = 1.0; // e^{i n ω (t − t0)}
  // (per node and insertion N shapes of ≈ 40 series terms each: negligible against a step's solve)
  for (const Harmonic &h : harmonics) {
    e *= e1;
    v += std::real(h.Qhat * e * (h.kappa * WomersleyShape(h.alpha, xi, plane) - Complex(kappa * s)));
  }
  return v;
}

namespace {

// vertex coordinates of a simplex face (dim vertices), its area-scaled normal n oriented away from
// its cell and, if asked, its measure |n|
PetscErrorCode FaceVertices(DM dm, PetscInt f, PetscInt dim, std::array<std::array<PetscReal, 3>, 3> &X, PetscReal n[3], PetscReal *measure = nullptr)
{
  Vec                cLoc;
  PetscSection       cs;
  const PetscScalar *c;
  PetscInt          *cl = NULL, ncl, vStart, vEnd, nv = 0;
  PetscFunctionBeginUser;
  PetscCall(DMGetCoordinatesLocal(dm, &cLoc));
  PetscCall(DMGetCoordinateSection(dm, &cs));
  PetscCall(DMPlexGetDepthStratum(dm, 0, &vStart, &vEnd));
  PetscCall(VecGetArrayRead(cLoc, &c));
  PetscCall(DMPlexGetTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
  for (PetscInt j = 0; j < ncl; ++j) {
    const PetscInt q = cl[2 * j];
    if (q < vStart || q >= vEnd) continue;
    PetscInt off;
    PetscCheck(nv < dim, PETSC_COMM_SELF, PETSC_ERR_SUP, "flow-rate inlet: a face of the section is not a simplex");
    PetscCall(PetscSectionGetOffset(cs, q, &off));
    X[nv] = {0, 0, 0};
    for (PetscInt k = 0; k < dim; ++k) X[nv][k] = PetscRealPart(c[off + k]);
    ++nv;
  }
  PetscCall(DMPlexRestoreTransitiveClosure(dm, f, PETSC_TRUE, &ncl, &cl));
  PetscCall(VecRestoreArrayRead(cLoc, &c));
  PetscCheck(nv == dim, PETSC_COMM_SELF, PETSC_ERR_SUP, "flow-rate inlet: a face of the section is not a simplex");
  // area-scaled normal (length = the face's measure), oriented away from the support cell
  n[0] = n[1] = n[2] = 0;
  if (dim == 2) n[0] = X[1][1] - X[0][1], n[1] = -(X[1][0] - X[0][0]);
  else {
    PetscReal a[3], b[3];
    for (int k = 0; k < 3; ++k) a[k] = X[1][k] - X[0][k], b[k] = X[2][k] - X[0][k];
    n[0] = 0.5 * (a[1] * b[2] - a[2] * b[1]), n[1] = 0.5 * (a[2] * b[0] - a[0] * b[2]), n[2] = 0.5 * (a[0] * b[1] - a[1] * b[0]);
  }
  const PetscInt *supp;
  PetscInt        ns;
  PetscReal       vol, cc[3] = {0, 0, 0}, s = 0;
  PetscCall(DMPlexGetSupportSize(dm, f, &ns));
  PetscCheck(ns >= 1, PETSC_COMM_SELF, PETSC_ERR_PLIB, "boundary face without a cell");
  PetscCall(DMPlexGetSupport(dm, f, &supp));
  PetscCall(DMPlexComputeCellGeometryFVM(dm, supp[0], &vol, cc, NULL));
  for (PetscInt k = 0; k < dim; ++k) s += n[k] * (X[0][k] - cc[k]);
  if (s < 0)
    for (PetscInt k = 0; k < dim; ++k) n[k] = -n[k];
  if (measure) {
    *measure = 0;
    for (PetscInt k = 0; k < dim; ++k) *measure += n[k] * n[k];
    *measure = std::sqrt(*measure);
  }
  PetscFunctionReturn(0);
}

// ∫ f_h ω ds over the section, f_h the P2 interpolant of f (values at vertices and edge midpoints):
// on a segment Simpson's rule (exact for f_h ω, cubic at most), on a triangle the edge-midpoint
// rule (the P2 vertex functions integrate to zero there, the edge ones to A/3); collective
template <class Shape>
PetscErrorCode DiscreteFlux(DM dm, const LabelRef &label, const FlowInletBC &bc, Shape f, Complex *flux)
{
  const PetscInt dim = bc.dim;
  Complex        F   = 0;
  PetscFunctionBeginUser;
  PetscCall(ForEachLabelFace(dm, label, [&](PetscInt face) -> PetscErrorCode {
    std::array<std::array<PetscReal, 3>, 3> X;
    PetscReal                               n[3], a;
    PetscFunctionBeginUser;
    PetscCall(FaceVertices(dm, face, dim, X, n, &a));
    auto om = [&](const PetscReal *x) { return bc.axisymmetric ? 2 * PETSC_PI * x[1] : 1.0; };
    if (dim == 2) {
      PetscReal m[3];
      for (int k = 0; k < 3; ++k) m[k] = 0.5 * (X[0][k] + X[1][k]);
      F += a / 6 * (f(X[0].data()) * om(X[0].data()) + 4.0 * f(m) * om(m) + f(X[1].data()) * om(X[1].data()));
    } else
      for (int e = 0; e < 3; ++e) {
        PetscReal m[3];
        for (int k = 0; k < 3; ++k) m[k] = 0.5 * (X[e][k] + X[(e + 1) % 3][k]);
        F += a / 3 * f(m);
      }
    PetscFunctionReturn(0);
  }));
  double loc[2] = {F.real(), F.imag()}, glob[2];
  PetscCallMPI(MPIU_Allreduce(loc, glob, 2, MPI_DOUBLE, MPI_SUM, PetscObjectComm((PetscObject)dm)));
  *flux = Complex(glob[0], glob[1]);
  PetscFunctionReturn(0);
}

// (1/T) ∫_{t0}^{t0+T} Q(t) e^{−i k (t − t0)} dt of the piecewise-linear periodic waveform, exactly:
// on a segment [a, b] of length h, with θ = k h and E = e^{−i k (a − t0)},
//   ∫ Q e^{…} dt = E h [Q_a f0(θ) + (Q_b − Q_a) f1(θ)],  f0 = ∫₀¹ e^{−iθs} ds,  f1 = ∫₀¹ s e^{−iθs} ds
// (their series below |θ| = 1, where the closed forms lose digits)
Complex FourierCoefficient(const FlowWaveform &w, double k)
{
  const double T = w.t.back() - w.t.front();
  Complex      sum = 0;
  for (size_t j = 0; j + 1 < w.t.size(); ++j) {
    const double  h = w.t[j + 1] - w.t[j], th = k * h;
    const Complex mi(0, -th); // −iθ
    Complex       f0 = 0, f1 = 0;
    if (std::abs(th) < 1) {
      Complex p = 1; // (−iθ)^m/m!
      for (int m = 0; m < 25; ++m) {
        f0 += p / double(m + 1), f1 += p / double(m + 2);
        p *= mi / double(m + 1);
      }
    } else {
      const Complex e = std::exp(mi);
      f0 = (1.0 - e) / Complex(0, th), f1 = (f0 - e) / Complex(0, th);
    }
    sum += std::polar(1.0, -k * (w.t[j] - w.t.front())) * h * (w.Q[j] * f0 + (w.Q[j + 1] - w.Q[j]) * f1);
  }
  return w.scale * sum / T;
}

} // namespace

PetscErrorCode SetupFlowInletGeometry(DM dm, const LabelRef &label, FlowInletBC &bc)
{
  MPI_Comm  comm = PetscObjectComm((PetscObject)dm);
  PetscInt  dim;
  PetscReal sums[7] = {0, 0, 0, 0, 0, 0, 0}, g[7]; // ∫ ds, ∫ x ds (3), ∫ n ds (3)
  PetscFunctionBeginUser;
  PetscCall(DMGetDimension(dm, &dim));
  bc.dim = dim;
  // 1. area, centroid, mean outward normal (plain measure: the section's geometry)
  PetscCall(ForEachLabelFace(dm, label, [&](PetscInt f) -> PetscErrorCode {
    std::array<std::array<PetscReal, 3>, 3> X;
    PetscReal                               n[3], a;
    PetscFunctionBeginUser;
    PetscCall(FaceVertices(dm, f, dim, X, n, &a));
    sums[0] += a;
    for (PetscInt k = 0; k < dim; ++k) {
      PetscReal xc = 0;
      for (PetscInt v = 0; v < dim; ++v) xc += X[v][k] / dim;
      sums[1 + k] += a * xc, sums[4 + k] += n[k];
    }
    PetscFunctionReturn(0);
  }));
  PetscCall(MPIU_Allreduce(sums, g, 7, MPIU_REAL, MPIU_SUM, comm));
  PetscCheck(g[0] > 0, comm, PETSC_ERR_USER_INPUT, "flow-rate inlet '%s' has no area", bc.name.c_str());
  PetscReal nn = 0;
  for (PetscInt k = 0; k < dim; ++k) nn += g[4 + k] * g[4 + k];
  nn = std::sqrt(nn);
  PetscCheck(nn > 0.5 * g[0], comm, PETSC_ERR_USER_INPUT, "flow-rate inlet '%s' is not a section: its face normals do not share a direction", bc.name.c_str());
  for (PetscInt k = 0; k < dim; ++k) bc.centre[k] = g[1 + k] / g[0], bc.normal[k] = g[4 + k] / nn;
  if (bc.axisymmetric) bc.centre[1] = 0; // the section is a radius r ∈ [0, R] at z = const: centred on the axis
  // 2. R of the circle of the same area (axisymmetric: the section's extent in r, ∫ r dr = R²/2)
  if (bc.axisymmetric) {
    PetscReal A1 = 0, Ag;
    PetscCall(ForEachLabelFace(dm, label, [&](PetscInt f) -> PetscErrorCode {
      std::array<std::array<PetscReal, 3>, 3> X;
      PetscReal                               n[3];
      PetscFunctionBeginUser;
      PetscCall(FaceVertices(dm, f, dim, X, n));
      A1 += std::sqrt(n[0] * n[0] + n[1] * n[1]) * 0.5 * (X[0][1] + X[1][1]);
      PetscFunctionReturn(0);
    }));
    PetscCall(MPIU_Allreduce(&A1, &Ag, 1, MPIU_REAL, MPIU_SUM, comm));
    bc.radius = std::sqrt(2 * Ag);
  } else bc.radius = dim == 2 ? 0.5 * g[0] : std::sqrt(g[0] / PETSC_PI);
  // 3. the rim (3D): edges of the inlet faces met once over all ranks
  bc.rim.clear();
  if (dim == 3) {
    std::vector<double> mine, all;
    PetscCall(ForEachLabelFace(dm, label, [&](PetscInt f) -> PetscErrorCode {
      std::array<std::array<PetscReal, 3>, 3> X;
      PetscReal                               n[3];
      PetscFunctionBeginUser;
      PetscCall(FaceVertices(dm, f, dim, X, n));
      for (int e = 0; e < 3; ++e) {
        std::array<PetscReal, 3> a = X[e], b = X[(e + 1) % 3];
        if (b < a) std::swap(a, b); // one key per edge, whichever face lists it
        mine.insert(mine.end(), {a[0], a[1], a[2], b[0], b[1], b[2]});
      }
      PetscFunctionReturn(0);
    }));
    PetscCall(AllGatherConcat(comm, mine, all));
    std::vector<std::array<double, 6>> edges(all.size() / 6);
    for (size_t i = 0; i < edges.size(); ++i)
      for (int k = 0; k < 6; ++k) edges[i][k] = all[6 * i + k];
    std::sort(edges.begin(), edges.end());
    for (size_t i = 0; i < edges.size();) {
      size_t j = i;
      while (j < edges.size() && edges[j] == edges[i]) ++j;
      if (j - i == 1) {
        const auto &e = edges[i];
        bc.rim.push_back({e[0], e[1], e[2]});
        bc.rim.push_back({e[3], e[4], e[5]});
        bc.rim.push_back({0.5 * (e[0] + e[3]), 0.5 * (e[1] + e[4]), 0.5 * (e[2] + e[5])});
      }
      i = j;
    }
    std::sort(bc.rim.begin(), bc.rim.end());
    bc.rim.erase(std::unique(bc.rim.begin(), bc.rim.end()), bc.rim.end());
  }
  // 4. κ = 1/∫ s_h ω ds
  Complex F;
  PetscCall(DiscreteFlux(dm, label, bc, [&](const PetscReal *x) { return Complex(bc.Shape(x)); }, &F));
  PetscCheck(F.real() > 0, comm, PETSC_ERR_USER_INPUT, "flow-rate inlet '%s': the profile has no flux", bc.name.c_str());
  bc.kappa = 1 / F.real();
  bc.area  = bc.axisymmetric ? PETSC_PI * bc.radius * bc.radius : g[0];
  PetscFunctionReturn(0);
}

PetscErrorCode SetupWomersleyProfile(DM dm, const LabelRef &label, PetscInt N, FlowInletBC &bc)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)dm);
  PetscFunctionBeginUser;
  PetscCheck(bc.Q.fromFile && bc.Q.periodic, comm, PETSC_ERR_USER_INPUT, "-bc_%s_flow_profile womersley needs a periodic waveform: -bc_%s_flow_file FILE -bc_%s_flow_periodic", bc.name.c_str(), bc.name.c_str(), bc.name.c_str());
  PetscCheck(N >= 1, comm, PETSC_ERR_USER_INPUT, "-bc_%s_flow_harmonics must be at least 1 (got %" PetscInt_FMT ")", bc.name.c_str(), N);
  PetscCheck(bc.kinematicViscosity > 0 && std::isfinite(bc.kinematicViscosity), comm, PETSC_ERR_USER_INPUT, "-bc_%s_flow_profile womersley needs a fluid with mu > 0 and rho_f > 0 (its alpha = R sqrt(omega/nu))", bc.name.c_str());
  const bool plane = bc.dim == 2 && !bc.axisymmetric;
  bc.t0            = bc.Q.t.front();
  bc.omega         = 2 * PETSC_PI / (bc.Q.t.back() - bc.Q.t.front());
  bc.harmonics.assign(N, {});
  for (PetscInt n = 1; n <= N; ++n) {
    FlowInletBC::Harmonic &h = bc.harmonics[n - 1];
    h.Qhat                   = 2.0 * FourierCoefficient(bc.Q, n * bc.omega);
    h.alpha                  = bc.radius * std::sqrt(n * bc.omega / bc.kinematicViscosity);
    PetscCheck(h.alpha < 900, comm, PETSC_ERR_USER_INPUT, "-bc_%s_flow_harmonics %" PetscInt_FMT ": harmonic %" PetscInt_FMT " has Womersley number %g, beyond what its Bessel functions can represent (use fewer harmonics)", bc.name.c_str(), N, n, h.alpha);
    Complex F;
    PetscCall(DiscreteFlux(dm, label, bc, [&](const PetscReal *x) {
      PetscReal xi;
      return bc.SectionRadius(x, &xi) ? WomersleyShape(h.alpha, xi, plane) : Complex(0);
    }, &F));
    PetscCheck(std::abs(F) > 0, comm, PETSC_ERR_USER_INPUT, "flow-rate inlet '%s': Womersley's harmonic %" PetscInt_FMT " has no flux", bc.name.c_str(), n);
    h.kappa = 1.0 / F;
  }
  // how well N harmonics represent Q (the shape's truncation; the flux is Q itself)
  const double T = bc.Q.t.back() - bc.Q.t.front();
  double       worst = 0, qmax = 0;
  const Complex mean = FourierCoefficient(bc.Q, 0);
  for (int j = 0; j < 2000; ++j) {
    const double t = bc.t0 + T * j / 2000.0;
    Complex      q = mean;
    for (PetscInt n = 1; n <= N; ++n) q += bc.harmonics[n - 1].Qhat * std::polar(1.0, n * bc.omega * (t - bc.t0));
    worst = std::max(worst, std::abs(q.real() - bc.Q(t))), qmax = std::max(qmax, std::abs(bc.Q(t)));
  }
  PetscCall(PetscPrintf(comm, "ifsi: flow-rate inlet '%s': Womersley profile, period %g, nu %g, alpha_1 = %g, %" PetscInt_FMT " harmonics (alpha_%" PetscInt_FMT " = %g); their series is within %.2g of max|Q| of Q(t) (the imposed flux is Q(t))\n", bc.name.c_str(), T,
                        (double)bc.kinematicViscosity, bc.harmonics[0].alpha, N, N, bc.harmonics[N - 1].alpha, qmax > 0 ? worst / qmax : 0.0));
  PetscFunctionReturn(0);
}

PetscErrorCode FlowInletValue(PetscInt dim, PetscReal time, const PetscReal x[], PetscInt Nc, PetscScalar *u, void *ctx)
{
  const auto *bc = static_cast<const FlowInletBC *>(ctx);
  PetscReal   v;
  try { // no exception may unwind through PETSc's C code
    v = -bc->Speed(x, time);
  } catch (const std::exception &e) {
    return PetscError(PETSC_COMM_SELF, __LINE__, PETSC_FUNCTION_NAME, __FILE__, PETSC_ERR_USER_INPUT, PETSC_ERROR_INITIAL, "boundary '%s': %s", bc->name.c_str(), e.what());
  }
  for (PetscInt c = 0; c < Nc; ++c) u[c] = c < dim ? v * bc->normal[c] : 0.0;
  return 0;
}

} // namespace ifsi
