#pragma once
// The library of model-gap effects (DESIGN.md §5, docs/diagnose.md). Each effect is a group of
// parameters γ that enter the step system affinely (AffinePiece), with γ = 0 the plain model:
//   tissue_stiffness      k_s  external tissue on -tissue_boundary (default wall_outer):
//                              traction −k_s (η·n) n                        [dyn/cm³]
//   tissue_damping        c_s  the same with ∂_tη: −c_s (∂_tη·n) n          [dyn s/cm³]
//   wall_viscosity        E_v  Kelvin–Voigt wall: E S_s(η) + E_v S_s(∂_tη), and the ring term
//                              E β0 η + E_v β0 ∂_tη                         [dyn s/cm²]
//   inlet_pressure_scale  s    the pressure of -pressure_scale_boundary (default inlet) is
//                              (1 + s) P(t): a miscalibrated pressure        [1]
//   stiffness_segments    δE_2..δE_K   E + δE_j on axial segment j of -stiffness_segments K
//                              (default 3) equal segments along -stiffness_segments_axis
//                              (default 0) of the mesh; segment 1 carries E alone   [dyn/cm²]
//   stiffness_patches     δE per patch: E + δE on patch (side s, axial bin b) of the wall, with
//                              -stiffness_patches_bins K (default 12) equal bins along
//                              -stiffness_patches_axis (default 0) and -stiffness_patches_sides
//                              S sides (2D: 2, top/bottom of the transverse coordinate's centre;
//                              3D: 4 angular sectors around the axis). In 3D,
//                              -stiffness_patches_regions a,b,... lays them along each named
//                              region's own axis instead (a branch's centreline: its wall's
//                              principal axis, s from its end nearer -stiffness_patches_origin,
//                              default inlet; the regions are -E_region_<name>, first match wins),
//                              K bins × S sectors per region. A located effect: diagnose
//                              does not test it as a group but scans the contiguous runs of
//                              patches along each side (and all sides of a region), so that it
//                              names where the wall differs (a plaque)             [dyn/cm²]
//   outlet_resistance     R    lumped downstream resistance on -resistance_boundary (default
//                              outlet, an open boundary): traction −R Q n, Q = ∫ u·n ds the flux
//                              through it, implicit (a rank-one piece)   [dyn s/cm⁴ in 2D]
// `-effects a,b,...` names the effects a command considers: `ifsi forward` switches them on with
// the values -<name> v (stiffness_segments: -stiffness_segments_values v2,...,vK), `ifsi diagnose`
// takes them as candidates. Adding an effect: one creator (an EffectModule: its description, its
// pieces, its own surface if it has one, its option values if not the scalar -<name>) registered
// by name (src/fsi/effects.cpp for the library, EffectRegister from elsewhere) and, if it needs
// one, a kernel weight in kernels/fsi.hpp. diagnose, forward and the tests see it from there.
#include "ifsi/discretization.hpp"
#include "ifsi/step_system.hpp"

#include <array>
#include <string>
#include <vector>

namespace ifsi {

struct EffectInfo {
  std::string name, symbol, unit, description;
  PetscReal   lower, upper; // bounds of each parameter (physical units)
  PetscReal   scale;        // a typical size: the optimiser's unit and the report's
  bool        nullAtBound;  // γ = 0 is the lower bound (k_s, c_s, E_v ≥ 0): one-sided score test
  bool        located = false;    // its parameters are patches of the wall (Effect::patches)
  bool        relativeToE = false; // a change of E (δE): bounded relative to E0 so that E + δE stays positive
};

// The patches of a located effect: parameter i acts on side side[i], bin bin[i] of that side's
// axis, x0[i] < (its coordinate) < x1[i]. Sides belong to groups (one, or one per region of
// -stiffness_patches_regions), each with its own axis: diagnose scans the runs of bins along each
// side and along all sides of a group at once.
struct PatchLayout {
  int                      axis = 0;
  std::vector<std::string> sides;  // names ("top", "bottom"; "sector1", ...; "ica_sector1", ...)
  std::vector<int>         group;  // per side: its group
  std::vector<std::string> coord;  // per group: the name of its coordinate ("x"; "s_ica": along the region's axis)
  std::vector<std::string> groups; // per group: its name ("" for the one group of the mesh's axis; a region's)
  // per group of a region: where its coordinate is 0 and its direction (the axis s runs along)
  std::vector<std::array<double, 3>> origin, direction;
  std::vector<int>         side, bin; // per parameter
  std::vector<double>      x0, x1;
  static constexpr const char *allSides = "all sides"; // the lane of every side at once (diagnose's scan)
  // the lane of every side of group g: "all sides" (one group), "ica all sides"
  std::string AllSides(int g) const { return groups.size() <= 1 ? std::string(allSides) : groups[g] + " " + allSides; }
  // "the top wall", "all sides of the wall", "all sides of the ica wall"
  static std::string Where(const std::string &lane);
  // a parameter's name: `prefix`_<lane>[x0,x1] (lane "all sides": "all"; "ica all sides": "ica_all")
  static std::string Name(const std::string &prefix, const std::string &lane, double x0, double x1);
};

struct Effect {
  EffectInfo               info;
  std::vector<AffinePiece> pieces; // one per parameter
  std::vector<std::string> names;  // parameter names for reports
  PatchLayout              patches; // a located effect's (info.located)
};

// What an effect of the library is, filled by its registered creator.
struct EffectModule {
  EffectInfo info;
  // kernels on a surface the effect acts on (called once per distinct function, before the DS
  // is used); nullptr: the effect acts through kernels that exist anyway
  PetscErrorCode (*setupBoundary)(Discretization &) = nullptr;
  // its affine pieces and parameter names on this discretisation (required)
  PetscErrorCode (*pieces)(Discretization &, Effect *) = nullptr;
  // its forward values (values sized to the pieces); nullptr: the one scalar option -<name>
  PetscErrorCode (*readValues)(MPI_Comm, const Effect &, std::vector<PetscReal> *) = nullptr;
  // whether the case's options give it something to act on (why not, in words); nullptr: always
  PetscErrorCode (*applies)(bool *, std::string *why) = nullptr;
};
using EffectCreator = PetscErrorCode (*)(EffectModule *);

// add (or replace) an effect of the library
PetscErrorCode EffectRegister(const std::string &name, EffectCreator create);
// every effect name of the library, in its order of registration
PetscErrorCode EffectLibrary(std::vector<std::string> *names);
// whether effect `name` applies to the case in the options (e.g. an inlet pressure scale needs an
// imposed-pressure boundary): diagnose's default candidate list leaves out the others, saying why
PetscErrorCode EffectApplies(MPI_Comm comm, const std::string &name, bool *applies, std::string *why);
// -effects (validated against the library; empty when not given)
PetscErrorCode ReadEffectList(MPI_Comm comm, std::vector<std::string> *names);
// kernels on the groups that effects in -effects need (the tissue boundary); before the DS is
// used, after the other boundary conditions. An error if such a group is missing from the mesh.
PetscErrorCode SetupEffectBoundaries(Discretization &disc);
PetscErrorCode CreateEffect(Discretization &disc, const std::string &name, Effect *e);
// forward values of an effect from its options (required)
PetscErrorCode ReadEffectValues(MPI_Comm comm, const Effect &e, std::vector<PetscReal> *values);

} // namespace ifsi
