#pragma once
// Discrete curvatures of a triangulated surface in 3D (the membrane's β on a 3D interface Σ,
// paper eq. 6.1: β = h_s/(1 − ν²)(4ρ₁² − 2(1 − ν)ρ₂), ρ₁ the mean and ρ₂ the Gaussian curvature).
//
// At each vertex v (Meyer, Desbrun, Schröder, Barr 2003, "Discrete differential-geometry
// operators for triangulated 2-manifolds"):
//   mean curvature    ρ₁ = |K(v)|/2, K(v) = 1/(2 A_v) Σ_j (cot α_vj + cot β_vj)(x_v − x_j)
//                     (the cotangent Laplacian of the position: K = 2ρ₁ n; its sign is dropped,
//                     β needs ρ₁²);
//   Gaussian          ρ₂ = (2π − Σ_faces θ_v)/A_v (the angle defect);
// A_v the mixed Voronoi area (the Voronoi region of v in each non-obtuse triangle; a half or a
// quarter of an obtuse one). Both converge on well-shaped meshes; on the rim of an open surface
// (the vessel's inlet and outlet) the formulas do not hold, and a rim vertex takes the mean of
// its interior neighbours' values (or, when it has none, of its rim neighbours' once those are set).
#include <array>
#include <vector>

namespace ifsi {

struct SurfaceCurvature {
  std::vector<double> mean, gauss; // ρ₁ ≥ 0 and ρ₂ at each vertex
  std::vector<bool>   rim;         // the vertex lies on a boundary edge of the surface
};

// xyz: 3 coordinates per vertex; tri: 3 vertex indices per triangle (each triangle once;
// orientation free)
SurfaceCurvature ComputeSurfaceCurvature(const std::vector<double> &xyz, const std::vector<std::array<int, 3>> &tri);

} // namespace ifsi
