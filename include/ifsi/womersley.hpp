#pragma once
// Womersley's oscillating flow in a rigid straight tube (docs/theory.md §2.8): one harmonic n ω of
// a periodic flow rate drives the fully developed axial velocity
//   u_n(ρ) e^{i n ω t} ∝ w(ρ/R) e^{i n ω t},  ∇²_ξ w = i α² (w − 1),  w(1) = 0,
// with α = R √(n ω/ν) Womersley's number of the harmonic. Circular section (3D, axisymmetric):
//   w(ξ) = 1 − J0(Λ ξ)/J0(Λ),  Λ = i^{3/2} α;
// plane channel of half-width R (2D):
//   w(ξ) = 1 − cosh(λ ξ)/cosh(λ),  λ = i^{1/2} α.
// As α → 0, w/w̄ tends to Poiseuille's 2(1 − ξ²) (circle) or 3/2 (1 − ξ²) (channel).
#include <complex>

namespace ifsi {

using Complex = std::complex<double>;

// Bessel functions of the first kind of complex argument: the power series for |z| ≤ 22, Hankel's
// asymptotic expansion beyond; made for the profile's ray arg z = 3π/4, where both are good to
// 6e-14 relative or better (src/core/womersley.cpp). Off that ray the series loses up to e^{|z|}
// ulps to cancellation (1.2e-8 relative at z = 21.9 on the real axis); |Im z| must stay below
// ≈ 700 (overflow).
Complex BesselJ0(Complex z);
Complex BesselJ1(Complex z);

// the shape w(ξ) above at ξ = ρ/R ∈ [0, 1] (0 beyond), for α ≥ 0; the series forms of the
// differences J0(Λ) − J0(Λξ) and cosh λ − cosh λξ for small arguments, so that w keeps its
// digits as α → 0 (w ≈ i α² (1 − ξ²)/4 on the circle)
Complex WomersleyShape(double alpha, double xi, bool plane);
// the shape's mean over the section: 2 ∫₀¹ w ξ dξ = 1 − 2 J1(Λ)/(Λ J0(Λ)) (circle), or
// ∫₀¹ w dξ = 1 − tanh(λ)/λ (channel)
Complex WomersleyMean(double alpha, bool plane);

} // namespace ifsi
