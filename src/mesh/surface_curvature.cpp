#include "ifsi/surface_curvature.hpp"

#include "ifsi/lsq/dense.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <utility>

namespace ifsi {

namespace {
using V3 = std::array<double, 3>;
V3     Sub(const V3 &a, const V3 &b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double Dot(const V3 &a, const V3 &b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
V3     Cross(const V3 &a, const V3 &b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
double Norm(const V3 &a) { return std::sqrt(Dot(a, a)); }
V3     Unit(const V3 &a)
{
  const double n = Norm(a);
  return {a[0] / n, a[1] / n, a[2] / n};
}

// the vertices within `depth` edges of v (v excluded)
std::vector<int> Ring(const std::vector<std::vector<int>> &nbr, int v, int depth)
{
  std::set<int>    seen = {v};
  std::vector<int> front = {v}, out;
  for (int d = 0; d < depth; ++d) {
    std::vector<int> next;
    for (int a : front)
      for (int b : nbr[a])
        if (seen.insert(b).second) next.push_back(b), out.push_back(b);
    front.swap(next);
  }
  return out;
}
} // namespace

SurfaceCurvature ComputeSurfaceCurvature(const std::vector<double> &xyz, const std::vector<std::array<int, 3>> &tri)
{
  const size_t                       nv = xyz.size() / 3;
  auto                               X  = [&](int i) { return V3{xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]}; };
  std::map<std::pair<int, int>, int> edgeFaces; // faces per edge: 1 on the rim
  std::vector<std::vector<V3>>       faceNormals(nv); // area-weighted, as oriented by the triangle
  for (const auto &t : tri) {
    const V3 nf = Cross(Sub(X(t[1]), X(t[0])), Sub(X(t[2]), X(t[0])));
    for (int c = 0; c < 3; ++c) {
      const int i = t[c], j = t[(c + 1) % 3];
      ++edgeFaces[{std::min(i, j), std::max(i, j)}];
      faceNormals[i].push_back(nf);
    }
  }
  SurfaceCurvature sc;
  sc.mean.assign(nv, 0.0), sc.gauss.assign(nv, 0.0), sc.rim.assign(nv, false);
  std::vector<std::vector<int>> nbr(nv);
  for (const auto &[e, n] : edgeFaces) {
    nbr[e.first].push_back(e.second), nbr[e.second].push_back(e.first);
    if (n == 1) sc.rim[e.first] = sc.rim[e.second] = true;
  }
  std::vector<bool> set(nv, false);
  for (size_t v = 0; v < nv; ++v) {
    if (faceNormals[v].empty()) continue;
    // vertex normal: the incident faces' normals, each turned to agree with the first (the
    // triangles' orientation is free)
    V3 n = {0, 0, 0};
    for (const V3 &nf : faceNormals[v]) {
      const double s = Dot(nf, faceNormals[v][0]) < 0 ? -1.0 : 1.0;
      for (int d = 0; d < 3; ++d) n[d] += s * nf[d];
    }
    n = Unit(n);
    const V3 a  = std::abs(n[0]) < 0.9 ? V3{1, 0, 0} : V3{0, 1, 0};
    const V3 t1 = Unit(Cross(n, a)), t2 = Cross(n, t1);
    // the heights h of the 1-ring over the tangent plane, fitted by h = f_u u + f_v w +
    // ½(f_uu u² + 2 f_uw u w + f_ww w²)·|d|²/ρ² (ρ² = u² + w²): the factor makes the fit exact on a
    // sphere and along circles (a circle through v tangent to the plane has 2h/|d|² = κ), so a
    // cylinder's rings and a sphere are fitted to rounding; the linear terms absorb the error of
    // the vertex normal. Coordinates scaled by the mean edge length s; rim vertices are left to
    // their neighbours (one-sided patches).
    if (sc.rim[v]) continue;
    std::vector<int> ring = Ring(nbr, (int)v, 1);
    if (ring.size() < 6) ring = Ring(nbr, (int)v, 2); // (a vertex of valence < 6)
    double s = 0;
    for (int j : nbr[v]) s += Norm(Sub(X(j), X((int)v)));
    s /= nbr[v].size();
    const int           m = 5;
    std::vector<double> A(m * m, 0.0), b(m, 0.0);
    for (int j : ring) {
      const V3     d = Sub(X(j), X((int)v));
      const double u = Dot(d, t1) / s, w = Dot(d, t2) / s, h = Dot(d, n) / s, r = (u * u + w * w + h * h) / (u * u + w * w);
      const double phi[m] = {u, w, u * u * r, u * w * r, w * w * r};
      for (int p = 0; p < m; ++p) {
        b[p] += phi[p] * h;
        for (int q = 0; q < m; ++q) A[p * m + q] += phi[p] * phi[q];
      }
    }
    if (ring.size() < (size_t)m || !lsq::Solve(A, m, b)) continue; // (filled from the neighbours below)
    const double fu = b[0], fv = b[1], fuu = 2 * b[2], fuv = b[3], fvv = 2 * b[4], g = 1 + fu * fu + fv * fv;
    // curvatures of the graph at its origin, back to physical units (÷ s, ÷ s²)
    sc.mean[v]  = std::abs((1 + fv * fv) * fuu - 2 * fu * fv * fuv + (1 + fu * fu) * fvv) / (2 * std::pow(g, 1.5)) / s;
    sc.gauss[v] = (fuu * fvv - fuv * fuv) / (g * g) / (s * s);
    set[v]      = true;
  }
  // a rim vertex, or one without a fit: the mean of its neighbours that have one (the interior
  // ones first, as the sweep goes outward from them)
  for (bool changed = true; changed;) {
    changed = false;
    std::vector<bool> now(set);
    for (size_t v = 0; v < nv; ++v) {
      if (set[v]) continue;
      double hm = 0, km = 0;
      int    k = 0;
      for (int w : nbr[v])
        if (set[w]) hm += sc.mean[w], km += sc.gauss[w], ++k;
      if (k) sc.mean[v] = hm / k, sc.gauss[v] = km / k, now[v] = changed = true;
    }
    set.swap(now);
  }
  for (size_t v = 0; v < nv; ++v) sc.unset += !set[v];
  return sc;
}

} // namespace ifsi
