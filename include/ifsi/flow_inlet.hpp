#pragma once
// Flow-rate inlet (-bc_<name>_type flow; docs/theory.md §2.8, docs/usage.md): a Dirichlet velocity
//   u(x, t) = −Q(t) κ s(x) n      (n the section's outward unit normal, Q > 0 flows in)
// with the Poiseuille shape s = max(0, 1 − ρ²/R²) of the circular section of the inlet's area and
// centroid (ρ the distance from the centroid in the section's plane; plane 2D: the parabola over the
// segment; -axisymmetric: over the radius, R from ∫ r dr), and κ = 1/∫ s_h ω ds the discrete
// normalisation (ω = 2π r under -axisymmetric, else 1; s_h the P2 interpolant of s, integrated
// exactly), so that the imposed flux ∫ u_h·(−n) ω ds equals Q(t) to round-off on the reference section.
// Q(t) from a two-column file (t, Q; -bc_<name>_flow_file, optionally periodic) or an expression
// of t (-bc_<name>_flow_value), times -bc_<name>_flow_scale.
// Womersley's profile (-bc_<name>_flow_profile womersley, a periodic file; docs/theory.md §2.8):
//   u = −[Q(t) κ s(x) + Re Σ_{n=1..N} Q̂_n e^{i n ω (t − t0)} (κ_n w_n(ξ) − κ s(x))] n,
// Q̂_n the exact Fourier coefficients of the file's piecewise-linear Q (Q ≈ Q̄ + Re Σ Q̂_n e^{…}),
// w_n Womersley's shape of harmonic n at ξ = ρ/R (include/ifsi/womersley.hpp; α_n = R √(n ω/ν)),
// κ_n = 1/∫ (w_n)_h ω ds its discrete normalisation: each correction carries no discrete flux, so
// the imposed flux is Q(t) itself, as with Poiseuille's profile, whatever N (-bc_<name>_flow_harmonics).
#include "ifsi/expression.hpp"
#include "ifsi/mesh.hpp"
#include "ifsi/womersley.hpp"

#include <array>
#include <string>
#include <vector>

namespace ifsi {

struct FlowWaveform {
  std::vector<PetscReal> t, Q;        // from a file: strictly increasing times, linear interpolation
  bool                   periodic = false; // period t.back() − t.front(); the last row repeats the first
  bool                   fromFile = false;
  Expression             expr;        // otherwise Q(t) from an expression
  PetscReal              scale = 1;
  // Q(time): before the first row its Q, after the last its Q (unless periodic). Throws on a
  // non-finite expression value.
  PetscReal operator()(PetscReal time) const;
};

// Read a two-column file on rank 0 and broadcast it: '#' starts a comment, columns separated by
// blanks or a comma. Errors (one line, collective): missing file, a row that is not two numbers,
// a non-finite value, fewer than two rows, times not strictly increasing, a periodic waveform
// whose last Q differs from the first.
PetscErrorCode ReadFlowWaveform(MPI_Comm comm, const std::string &path, const std::string &what, bool periodic, FlowWaveform *w);

struct FlowInletBC {
  std::string  name;
  FlowWaveform Q;
  PetscInt     dim = 0;
  bool         axisymmetric = false;
  PetscReal    centre[3] = {0, 0, 0}, normal[3] = {0, 0, 0}; // centroid, outward unit normal
  PetscReal    radius = 0, kappa = 0, area = 0;              // R, κ, ∫ ω ds
  // 3D: the nodes on the section's rim (vertices and edge midpoints of the edges of one inlet
  // face only), where s = 0 whatever the circle's R: the profile meets the wall's no-slip there
  // whichever of the two conditions is inserted last, and κ counts exactly the imposed values
  std::vector<std::array<PetscReal, 3>> rim;
  // Womersley's profile: the harmonics n = 1..N of Q (none: Poiseuille's profile)
  struct Harmonic {
    Complex Qhat, kappa; // Q̂_n and κ_n
    double  alpha;       // α_n
  };
  std::vector<Harmonic> harmonics;
  PetscReal             omega = 0, t0 = 0;     // 2π/period, the waveform's first time
  PetscReal             kinematicViscosity = 0; // ν = μ/ρ_f (Womersley's α)
  // ξ = ρ/R of x in the section; false on the rim (every shape is 0 there)
  bool      SectionRadius(const PetscReal x[], PetscReal *xi) const;
  PetscReal Shape(const PetscReal x[]) const; // s(x)
  // the imposed speed along −n: Q(t) κ s(x) (+ Womersley's corrections); throws as Q does
  PetscReal Speed(const PetscReal x[], PetscReal time) const;
};


// The section's geometry and κ from the faces of `label` (reference coordinates; collective): the
// area-weighted mean outward normal and centroid (a section that is not planar is taken in the
// plane of that normal). Errors if the section is empty.
PetscErrorCode SetupFlowInletGeometry(DM dm, const LabelRef &label, FlowInletBC &bc);

// Womersley's profile for a periodic waveform file: its exact Fourier coefficients n = 1..N and
// each harmonic's discrete κ_n (after SetupFlowInletGeometry; collective). Prints α_1 and how far the
// truncated series is from Q(t) (only the profile's shape is truncated, not its flux).
PetscErrorCode SetupWomersleyProfile(DM dm, const LabelRef &label, PetscInt N, FlowInletBC &bc);

// The DMAddBoundary callback of the velocity field (ctx: a FlowInletBC).
PetscErrorCode FlowInletValue(PetscInt dim, PetscReal time, const PetscReal x[], PetscInt Nc, PetscScalar *u, void *ctx);

} // namespace ifsi
