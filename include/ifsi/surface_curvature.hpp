#pragma once
// Discrete curvatures of a triangulated surface in 3D (the membrane's β on a 3D interface Σ,
// paper eq. 6.1: β = h_s/(1 − ν²)(4ρ₁² − 2(1 − ν)ρ₂), ρ₁ the mean and ρ₂ the Gaussian curvature).
//
// At each interior vertex v, from a least-squares fit over its 1-ring (the 2-ring when the 1-ring
// has fewer than 6 vertices) of the heights h of the neighbours over the tangent plane (normal: the
// incident faces' area-weighted normals), in tangent coordinates (u, w),
//   h = f_u u + f_w w + ½(f_uu u² + 2 f_uw u w + f_ww w²)·|d|²/ρ²,   ρ² = u² + w², |d|² = ρ² + h²,
// ρ₁ and ρ₂ are the mean and Gaussian curvatures of the graph of h at v. The factor |d|²/ρ² makes
// the fit exact on circles (2h/|d|² is the curvature of the circle through v and the neighbour,
// tangent to the plane): a sphere, and a cylinder's rings of vertices, are fitted to rounding.
// The linear terms absorb the error of the vertex normal, so the fit converges on irregular
// meshes (second order in the `surface_curvature` test on a jittered sphere) where the cotangent
// Laplacian and the angle defect do not converge pointwise. Rim vertices (the vessel's inlet and
// outlet edges: one-sided patches) and any vertex without a fit take the mean of their
// neighbours', the interior ones first. ρ₁ and ρ₂ of one fitted surface give
// 4ρ₁² − 2(1 − ν)ρ₂ = κ_a² + κ_b² + 2ν κ_a κ_b ≥ 0, so β ≥ 0.
#include <array>
#include <vector>

namespace ifsi {

struct SurfaceCurvature {
  std::vector<double> mean, gauss; // ρ₁ ≥ 0 and ρ₂ at each vertex
  std::vector<bool>   rim;         // the vertex lies on a boundary edge of the surface
  int                 unset = 0;   // vertices with neither a fit nor a neighbour with one (ρ = 0)
};

// xyz: 3 coordinates per vertex; tri: 3 vertex indices per triangle (each triangle once;
// orientation free)
SurfaceCurvature ComputeSurfaceCurvature(const std::vector<double> &xyz, const std::vector<std::array<int, 3>> &tri);

} // namespace ifsi
