#include "ifsi/surface_curvature.hpp"

#include <cmath>
#include <map>
#include <utility>

namespace ifsi {

namespace {
using V3 = std::array<double, 3>;
V3     Sub(const V3 &a, const V3 &b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double Dot(const V3 &a, const V3 &b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
V3     Cross(const V3 &a, const V3 &b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
double Norm(const V3 &a) { return std::sqrt(Dot(a, a)); }
} // namespace

SurfaceCurvature ComputeSurfaceCurvature(const std::vector<double> &xyz, const std::vector<std::array<int, 3>> &tri)
{
  const size_t        nv = xyz.size() / 3;
  std::vector<V3>     K(nv, V3{0, 0, 0});
  std::vector<double> area(nv, 0.0), angle(nv, 0.0);
  std::map<std::pair<int, int>, int> edgeFaces; // faces per edge: 1 on the rim
  auto               X = [&](int i) { return V3{xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]}; };
  for (const auto &t : tri) {
    const V3     p[3] = {X(t[0]), X(t[1]), X(t[2])};
    const double A    = 0.5 * Norm(Cross(Sub(p[1], p[0]), Sub(p[2], p[0])));
    double       ct[3], th[3]; // cotangent and angle at each corner
    for (int c = 0; c < 3; ++c) {
      const V3 a = Sub(p[(c + 1) % 3], p[c]), b = Sub(p[(c + 2) % 3], p[c]);
      ct[c] = Dot(a, b) / Norm(Cross(a, b)), th[c] = std::atan2(Norm(Cross(a, b)), Dot(a, b));
    }
    const bool obtuse = th[0] > M_PI / 2 || th[1] > M_PI / 2 || th[2] > M_PI / 2;
    for (int c = 0; c < 3; ++c) {
      const int i = t[c], j = t[(c + 1) % 3];
      // edge (i, j) is opposite corner c + 2, edge (i, c + 2) opposite corner c + 1
      const V3 eij = Sub(p[c], p[(c + 1) % 3]), eik = Sub(p[c], p[(c + 2) % 3]);
      for (int d = 0; d < 3; ++d) K[i][d] += ct[(c + 2) % 3] * eij[d] + ct[(c + 1) % 3] * eik[d];
      angle[i] += th[c];
      if (!obtuse) area[i] += (Dot(eij, eij) * ct[(c + 2) % 3] + Dot(eik, eik) * ct[(c + 1) % 3]) / 8;
      else area[i] += th[c] > M_PI / 2 ? A / 2 : A / 4;
      ++edgeFaces[{std::min(i, j), std::max(i, j)}];
    }
  }
  SurfaceCurvature sc;
  sc.mean.assign(nv, 0.0), sc.gauss.assign(nv, 0.0), sc.rim.assign(nv, false);
  std::vector<std::vector<int>> nbr(nv);
  for (const auto &[e, n] : edgeFaces) {
    nbr[e.first].push_back(e.second), nbr[e.second].push_back(e.first);
    if (n == 1) sc.rim[e.first] = sc.rim[e.second] = true;
  }
  for (size_t v = 0; v < nv; ++v)
    if (!sc.rim[v] && area[v] > 0) sc.mean[v] = Norm(K[v]) / (4 * area[v]), sc.gauss[v] = (2 * M_PI - angle[v]) / area[v];
  // rim vertices: the mean of their interior neighbours, then (a rim vertex with none, e.g. a
  // corner) of the rim neighbours already set
  std::vector<bool> set(nv);
  for (size_t v = 0; v < nv; ++v) set[v] = !sc.rim[v];
  for (int pass = 0; pass < 3; ++pass) {
    std::vector<bool> now(set);
    for (size_t v = 0; v < nv; ++v) {
      if (set[v]) continue;
      double m = 0, g = 0;
      int    n = 0;
      for (int w : nbr[v])
        if (set[w] && (pass > 0 || !sc.rim[w])) m += sc.mean[w], g += sc.gauss[w], ++n;
      if (n) sc.mean[v] = m / n, sc.gauss[v] = g / n, now[v] = true;
    }
    set.swap(now);
  }
  return sc;
}

} // namespace ifsi
