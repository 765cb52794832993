// Unit test of the discrete curvatures of a triangulated surface (src/mesh/surface_curvature.cpp,
// the membrane's β on a 3D interface) against the analytical mean and Gaussian curvatures:
// a torus (ρ₂ of both signs, ρ₁ varying; valence 6, and valence 4 and 8 where the diagonals
// alternate), a sphere (icosahedron subdivided, projected; also with its vertices jittered along
// it: an irregular mesh) and an open cylinder (the vessel: its rim vertices take their
// neighbours' values, β = h/((1 − ν²)R²)); second-order convergence under refinement.
#include "ifsi/surface_curvature.hpp"

#include <cmath>
#include <cstdio>
#include <map>

using namespace ifsi;

static int failures = 0;

static void Check(bool ok, const char *what)
{
  std::printf("%s %s\n", ok ? "PASS" : "FAIL", what);
  failures += !ok;
}

struct Surf {
  std::vector<double>             xyz;
  std::vector<std::array<int, 3>> tri;
};

// a (u, v) grid with nu × nv quads, each split into two triangles along one diagonal direction or
// alternating ones; periodic in u and/or v
template <class F>
static Surf Grid(int nu, int nv, bool perU, bool perV, bool alternate, F map)
{
  Surf       s;
  const int  mu = perU ? nu : nu + 1, mv = perV ? nv : nv + 1;
  for (int j = 0; j < mv; ++j)
    for (int i = 0; i < mu; ++i) {
      const auto p = map((double)i / nu, (double)j / nv);
      s.xyz.insert(s.xyz.end(), p.begin(), p.end());
    }
  auto id = [&](int i, int j) { return (j % mv) * mu + (i % mu); };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const int a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if (!alternate || (i + j) % 2) s.tri.push_back({a, b, c}), s.tri.push_back({a, c, d});
      else s.tri.push_back({a, b, d}), s.tri.push_back({b, c, d});
    }
  return s;
}

static Surf Icosphere(int levels, double R)
{
  const double t = (1 + std::sqrt(5.0)) / 2;
  Surf         s;
  s.xyz = {-1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, 0, 0, -1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, t, 0, -1, t, 0, 1, -t, 0, -1, -t, 0, 1};
  s.tri = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
           {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8}, {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto                               m = [&](int a, int b) {
      const auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto       it  = mid.find(key);
      if (it != mid.end()) return it->second;
      for (int d = 0; d < 3; ++d) s.xyz.push_back(0.5 * (s.xyz[3 * a + d] + s.xyz[3 * b + d]));
      return mid[key] = (int)s.xyz.size() / 3 - 1;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto &f : s.tri) {
      const int a = m(f[0], f[1]), b = m(f[1], f[2]), c = m(f[2], f[0]);
      next.push_back({f[0], a, c}), next.push_back({f[1], b, a}), next.push_back({f[2], c, b}), next.push_back({a, b, c});
    }
    s.tri.swap(next);
  }
  for (size_t v = 0; v < s.xyz.size() / 3; ++v) {
    const double n = std::sqrt(s.xyz[3 * v] * s.xyz[3 * v] + s.xyz[3 * v + 1] * s.xyz[3 * v + 1] + s.xyz[3 * v + 2] * s.xyz[3 * v + 2]);
    for (int d = 0; d < 3; ++d) s.xyz[3 * v + d] *= R / n;
  }
  return s;
}

int main()
{
  const double pi = M_PI;
  // torus, R = 2, r = 0.7: ρ₂ = cos u/(r(R + r cos u)), ρ₁ = (R + 2r cos u)/(2r(R + r cos u))
  for (bool alternate : {false, true}) {
    const double R = 2, r = 0.7;
    double       eH[3], eK[3];
    for (int l = 0; l < 3; ++l) {
      const int n = 16 << l;
      Surf      s = Grid(n, 2 * n, true, true, alternate, [&](double u, double v) {
        return std::array<double, 3>{(R + r * std::cos(2 * pi * u)) * std::cos(2 * pi * v), (R + r * std::cos(2 * pi * u)) * std::sin(2 * pi * v), r * std::sin(2 * pi * u)};
      });
      const auto sc = ComputeSurfaceCurvature(s.xyz, s.tri);
      eH[l] = eK[l] = 0;
      for (size_t v = 0; v < sc.mean.size(); ++v) {
        const double cu = (std::hypot(s.xyz[3 * v], s.xyz[3 * v + 1]) - R) / r;
        eH[l]           = std::max(eH[l], std::abs(sc.mean[v] - (R + 2 * r * cu) / (2 * r * (R + r * cu))));
        eK[l]           = std::max(eK[l], std::abs(sc.gauss[v] - cu / (r * (R + r * cu))));
      }
      std::printf("torus %3d x %3d (%s diagonals): max |error| of the mean curvature %.3e, of the Gaussian %.3e\n", n, 2 * n, alternate ? "alternating" : "parallel", eH[l], eK[l]);
    }
    const double rH = std::log2(eH[1] / eH[2]), rK = std::log2(eK[1] / eK[2]), want = 1.8;
    char         what[200];
    std::snprintf(what, sizeof what, "torus, %s diagonals: mean curvature converges at rate %.2f, Gaussian at %.2f (>= %.1f)", alternate ? "alternating" : "parallel", rH, rK, want);
    Check(rH >= want && rK >= want, what);
    std::snprintf(what, sizeof what, "torus, %s diagonals: finest errors %.1e, %.1e below 1 %% of the largest curvature (%.2f)", alternate ? "alternating" : "parallel", eH[2], eK[2], 1 / (r * (R - r)));
    Check(eH[2] < 0.01 / (r * (R - r)) && eK[2] < 0.01 / (r * (R - r)), what);
  }
  // sphere R = 1.5: ρ₁ = 1/R, ρ₂ = 1/R²; the subdivided icosahedron, and the same with every vertex
  // moved along the sphere by up to 0.3 of the edge length (an irregular mesh, as gmsh makes)
  for (double jitter : {0.0, 0.3}) {
    const double R = 1.5;
    double       eH[3], eK[3];
    unsigned     seed = 12345;
    auto         rnd  = [&]() { return (seed = seed * 1103515245u + 12345u, (seed >> 8) / double(1u << 24)) - 0.5; };
    for (int l = 0; l < 3; ++l) {
      Surf         s = Icosphere(3 + l, R);
      const double h = R * 1.05 / (1 << (3 + l)); // ≈ the edge length
      for (size_t v = 0; v < s.xyz.size() / 3; ++v) {
        double *x = &s.xyz[3 * v], nn = 0;
        for (int d = 0; d < 3; ++d) x[d] += 2 * jitter * h * rnd();
        for (int d = 0; d < 3; ++d) nn += x[d] * x[d];
        for (int d = 0; d < 3; ++d) x[d] *= R / std::sqrt(nn);
      }
      const auto sc = ComputeSurfaceCurvature(s.xyz, s.tri);
      eH[l] = eK[l] = 0;
      for (size_t v = 0; v < sc.mean.size(); ++v) eH[l] = std::max(eH[l], std::abs(sc.mean[v] * R - 1)), eK[l] = std::max(eK[l], std::abs(sc.gauss[v] * R * R - 1));
      std::printf("sphere, %d subdivisions, jitter %.1f h (%zu vertices): max relative error of rho_1 %.2e, of rho_2 %.2e\n", 3 + l, jitter, sc.mean.size(), eH[l], eK[l]);
    }
    const double rH = std::log2(eH[1] / eH[2]), rK = std::log2(eK[1] / eK[2]);
    char         what[200];
    // regular: the fit is exact on the sphere up to the vertex normal's error
    const double want = jitter > 0 ? 1.5 : 1.0, tol = jitter > 0 ? 1e-3 : 1e-5;
    std::snprintf(what, sizeof what, "sphere, jitter %.1f h: rho_1 converges at rate %.2f, rho_2 at %.2f (>= %.1f); finest errors %.1e, %.1e (< %.0e)", jitter, rH, rK, want, eH[2], eK[2], tol);
    Check(rH >= want && rK >= want && eH[2] < tol && eK[2] < tol, what);
  }
  // open cylinder (the vessel), radius a = 0.5, length 2: ρ₁ = 1/(2a), ρ₂ = 0, rims at both ends;
  // 12 and 24 vertices around (h/a = 0.52, 0.26: the 3D tube's h = 0.3 is the first)
  for (bool alternate : {false, true}) {
    double eb[2];
    for (int l = 0; l < 2; ++l) {
      const int    n = 12 << l;
      const double a = 0.5, nu = 0.3, hs = 0.1;
      Surf         s = Grid(n, n, true, false, alternate, [&](double u, double v) { return std::array<double, 3>{2 * v, a * std::cos(2 * pi * u), a * std::sin(2 * pi * u)}; });
      const auto   sc = ComputeSurfaceCurvature(s.xyz, s.tri);
      int          nrim = 0;
      double       bmin = 1e300;
      eb[l]           = 0;
      for (size_t v = 0; v < sc.mean.size(); ++v) {
        nrim += sc.rim[v];
        const double beta = hs / (1 - nu * nu) * (4 * sc.mean[v] * sc.mean[v] - 2 * (1 - nu) * sc.gauss[v]);
        eb[l] = std::max(eb[l], std::abs(beta / (hs / ((1 - nu * nu) * a * a)) - 1)), bmin = std::min(bmin, beta);
      }
      // parallel diagonals: valence 6, the 1-ring on the rings and axial lines, fitted almost exactly;
      // alternating: the valence-4 vertices take their 2-ring
      const double tol = alternate ? 0.1 / (1 << 2 * l) : 1e-3 / (1 << 3 * l);
      char         what[200];
      std::snprintf(what, sizeof what, "cylinder %d x %d (%s diagonals): %d rim vertices (expected %d); beta / (h/((1-nu^2) a^2)) - 1 at most %.1e (< %.1e), beta > 0", n, n, alternate ? "alternating" : "parallel", nrim, 2 * n, eb[l], tol);
      Check(nrim == 2 * n && eb[l] < tol && bmin > 0, what);
    }
    char what[200];
    std::snprintf(what, sizeof what, "cylinder (%s diagonals): beta's error converges at rate %.2f (>= 1.8)", alternate ? "alternating" : "parallel", std::log2(eb[0] / eb[1]));
    Check(std::log2(eb[0] / eb[1]) >= 1.8, what);
  }
  std::printf("%s\n", failures ? "FAILED" : "all checks passed");
  return failures ? 1 : 0;
}
