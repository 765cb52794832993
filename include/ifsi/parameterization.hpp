#pragma once
// Parameterisations of the wall Young modulus, E(x) = Σ_i θ_i φ_i(x), each φ_i a stiffness map
// (P0 auxiliary field) that the affine step system assembles into M_i, r_i:
//   -E_param constant                     φ_1 = 1 on the wall (the paper's case)
//   -E_param groups -E_groups a,b,...     φ_i = indicator of cell group i (must tile the wall)
//   -E_param regions -E_regions a,b,... -E_region_a "r(x,y,z)" ...   φ_i = indicator of named region i:
//                                         an expression of the wall cells' centroids (nonzero
//                                         inside; a cell is in the first region holding it; "1"
//                                         for the rest), e.g. the carotid's common, bulb, internal,
//                                         external segments; thick wall and membrane
//   -E_param hat -E_hat_axis 0 -E_hat_nodes x0,x1,...   piecewise-linear hat functions along an
//                                         axis (paper §6.2.2), sampled at cell centroids
//   -E_param cells                        one value per wall cell (φ_i = indicator of cell i),
//                                         numbered by centroid (x, then y, then z), so the same on
//                                         any number of ranks; no matrix per parameter (StepSystem)
//   -E_param profile -E_profile "p(x,y,z)"  one E, E(x) = E p(x) at the cell centroids (p > 0 on
//                                         the wall): a known heterogeneity, e.g. a plaque
//                                         "1 + 2*(y>0)*(x>2)*(x<3.5)" (E x3 on the top wall)
// The forward run takes θ from -E_values v1,v2,... (default: -E for every parameter).
#include "ifsi/expression.hpp"
#include "ifsi/step_system.hpp"

#include <memory>
#include <string>
#include <vector>

namespace ifsi {

struct Parameterization {
  std::string                 kind = "constant";
  std::vector<std::string>    names; // one per parameter (for reports)
  std::vector<StiffnessBasis> basis;     // affine kinds
  PetscInt                    nCells = 0; // cells: number of wall cells, the parameter of local
  std::vector<PetscInt>       cellIndex;  //   cell c is cellIndex[c − cStart] (−1 off the wall)
  std::vector<double>         centroids;  //   and its centroid is centroids[dim·i ...] (all ranks)
  std::vector<double>         hatNodes;   // hat: the node positions along the axis
  PetscInt size() const { return kind == "cells" ? nCells : (PetscInt)basis.size(); }
};

PetscErrorCode CreateParameterization(Discretization &disc, Parameterization *par);

// Named wall regions, each -E_region_<name> "r(x,y,z)" (nonzero inside, constant in time): the
// definitions shared by -E_param regions and -stiffness_patches_regions (`listOption`, for the
// messages). A point is in the first region whose expression is nonzero there.
struct WallRegions {
  std::vector<std::string>                       names;
  std::vector<std::shared_ptr<const Expression>> inside;
  // the region holding x: its index, −1 in none, −2 where an expression is not finite
  int Of(const PetscReal *x) const;
};
PetscErrorCode ReadWallRegions(MPI_Comm comm, const std::vector<std::string> &names, const char *listOption, WallRegions *regions);
// θ for a forward run: -E_values, else -E for every parameter
PetscErrorCode ReadParameterValues(MPI_Comm comm, const Parameterization &par, PetscReal E, std::vector<PetscReal> *theta);

} // namespace ifsi
