#include "ifsi/parameterization.hpp"

#include "ifsi/expression.hpp"
#include "ifsi/gather.hpp"
#include "ifsi/options.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <sstream>

namespace ifsi {

namespace {

// one parameter per wall cell, numbered by centroid so that the numbering does not depend on
// the partition
PetscErrorCode CreateCellParameterization(Discretization &disc, Parameterization *par)
{
  MPI_Comm    comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscInt    cStart, cEnd;
  const int   dim = (int)disc.dim;
  PetscFunctionBeginUser;
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  std::vector<double>   mine;
  std::vector<PetscInt> local;
  PetscCheck(!disc.membrane, comm, PETSC_ERR_SUP, "-E_param cells is for the thick wall (its gradient is a wall-cell integral); the membrane takes constant, hat, profile");
  for (PetscInt c = cStart; c < cEnd; ++c) {
    const PetscInt k = disc.stiffnessCarrier[c - cStart];
    if (k < 0) continue;
    for (int d = 0; d < dim; ++d) mine.push_back(disc.stiffnessPoints[3 * k + d]);
    local.push_back(c);
  }
  // cells are not shared between ranks (no overlap): gather all centroids, sort, number
  std::vector<double> all;
  size_t              first; // where this rank's centroids start in all
  PetscCall(AllGatherConcat(comm, mine, all, &first));
  const PetscInt        n = all.size() / dim;
  PetscCheck(n > 0, comm, PETSC_ERR_USER_INPUT, "-E_param cells: the wall has no cells");
  std::vector<PetscInt> order(n);
  for (PetscInt i = 0; i < n; ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](PetscInt a, PetscInt b) {
    for (int d = 0; d < dim; ++d)
      if (all[a * dim + d] != all[b * dim + d]) return all[a * dim + d] < all[b * dim + d];
    return a < b;
  });
  std::vector<PetscInt> idOfGathered(n);
  for (PetscInt i = 0; i < n; ++i) idOfGathered[order[i]] = i;
  par->nCells = n;
  par->cellIndex.assign(cEnd - cStart, -1);
  for (size_t j = 0; j < local.size(); ++j) par->cellIndex[local[j] - cStart] = idOfGathered[first / dim + j];
  par->centroids.resize(all.size());
  for (PetscInt i = 0; i < n; ++i)
    for (int d = 0; d < dim; ++d) par->centroids[idOfGathered[i] * dim + d] = all[i * dim + d];
  for (PetscInt i = 0; i < n; ++i) par->names.push_back("E_cell" + std::to_string(i));
  PetscFunctionReturn(0);
}

// one E times a given profile p(x, y, z) > 0 at the wall cell centroids (a known heterogeneity:
// a plaque made for a test, a measured map)
PetscErrorCode CreateProfileParameterization(Discretization &disc, const std::string &text, Parameterization *par)
{
  MPI_Comm    comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscInt    cStart, cEnd, bad = 0, gbad;
  std::string why;
  PetscFunctionBeginUser;
  PetscCheck(!text.empty(), comm, PETSC_ERR_USER_INPUT, "-E_param profile needs -E_profile \"p(x,y,z)\" (E(x) = E p(x), p > 0 on the wall)");
  std::shared_ptr<const Expression> p;
  try {
    p = std::make_shared<const Expression>(Expression::parse(text, "-E_profile"));
  } catch (const std::exception &e) {
    why = e.what();
  }
  PetscCheck(why.empty(), comm, PETSC_ERR_USER_INPUT, "%s", why.c_str());
  PetscCheck(!p->dependsOnTime(), comm, PETSC_ERR_USER_INPUT, "-E_profile must not depend on t");
  auto value = [p](const PetscReal *x) { return (*p)(x[0], x[1], x[2], 0.0); };
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) { // positive and finite at every stiffness point
    const PetscInt k = disc.stiffnessCarrier[c - cStart];
    if (k < 0) continue;
    const double e = value(&disc.stiffnessPoints[3 * k]);
    bad += !(std::isfinite(e) && e > 0);
  }
  PetscCall(MPIU_Allreduce(&bad, &gbad, 1, MPIU_INT, MPI_SUM, comm));
  PetscCheck(gbad == 0, comm, PETSC_ERR_USER_INPUT, "-E_profile \"%s\" is not positive and finite at %d wall cell centroids", text.c_str(), (int)gbad);
  par->names = {"E"};
  par->basis = {[value](Discretization &d) { return SetStiffnessMap(d, [value](PetscInt, const PetscReal *cen) { return value(cen); }); }};
  PetscFunctionReturn(0);
}

// one E per named region of the wall, each region an expression r(x, y, z) (nonzero: inside) of
// the stiffness points (the wall cells' centroids); a point belongs to the first region that
// holds it, every point must belong to one and every region hold one (a mis-typed region is an
// error, not a parameter without data)
PetscErrorCode CreateRegionParameterization(Discretization &disc, const std::string &list, Parameterization *par)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)disc.dm.get());
  PetscInt cStart, cEnd;
  PetscFunctionBeginUser;
  const auto names = SplitList(list);
  PetscCheck(!names.empty(), comm, PETSC_ERR_USER_INPUT, "-E_param regions needs -E_regions a,b,... and -E_region_<name> \"r(x,y,z)\" for each (nonzero inside)");
  WallRegions in;
  PetscCall(ReadWallRegions(comm, names, "-E_regions", &in));
  auto region = [in](const PetscReal *x) { return in.Of(x); };
  std::vector<PetscInt> count(names.size() + 2, 0), gcount(names.size() + 2); // ..., none, not finite
  PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
  for (PetscInt c = cStart; c < cEnd; ++c) {
    const PetscInt k = disc.stiffnessCarrier[c - cStart];
    if (k < 0) continue;
    const int r = region(&disc.stiffnessPoints[3 * k]);
    ++count[r == -2 ? names.size() + 1 : r < 0 ? names.size() : (size_t)r];
  }
  PetscCallMPI(MPIU_Allreduce(count.data(), gcount.data(), (PetscMPIInt)count.size(), MPIU_INT, MPI_SUM, comm));
  PetscCheck(gcount[names.size() + 1] == 0, comm, PETSC_ERR_USER_INPUT, "-E_regions: a region's expression is not finite at %d wall cell centroids", (int)gcount[names.size() + 1]);
  PetscCheck(gcount[names.size()] == 0, comm, PETSC_ERR_USER_INPUT, "-E_regions: %d wall cells lie in none of the regions (end the list with a region \"1\" for the rest)", (int)gcount[names.size()]);
  for (size_t i = 0; i < names.size(); ++i) PetscCheck(gcount[i] > 0, comm, PETSC_ERR_USER_INPUT, "-E_region_%s holds no wall cell (or only cells an earlier region holds)", names[i].c_str());
  for (size_t i = 0; i < names.size(); ++i) {
    par->names.push_back("E_" + names[i]);
    par->basis.push_back([region, i](Discretization &d) { return SetStiffnessMap(d, [region, i](PetscInt, const PetscReal *cen) { return region(cen) == (int)i ? 1.0 : 0.0; }); });
  }
  PetscCall(PetscPrintf(comm, "ifsi: -E_param regions:"));
  for (size_t i = 0; i < names.size(); ++i) PetscCall(PetscPrintf(comm, " %s %d cells%s", names[i].c_str(), (int)gcount[i], i + 1 < names.size() ? "," : "\n"));
  PetscFunctionReturn(0);
}

} // namespace

int WallRegions::Of(const PetscReal *x) const
{
  for (size_t i = 0; i < inside.size(); ++i) {
    const double v = (*inside[i])(x[0], x[1], x[2], 0.0);
    if (!std::isfinite(v)) return -2;
    if (v != 0) return (int)i;
  }
  return -1;
}

PetscErrorCode ReadWallRegions(MPI_Comm comm, const std::vector<std::string> &names, const char *listOption, WallRegions *regions)
{
  PetscFunctionBeginUser;
  regions->names = names;
  regions->inside.clear();
  for (const std::string &n : names) {
    char        text[1024] = "";
    PetscBool   set;
    std::string why, opt = "-E_region_" + n;
    PetscCall(PetscOptionsGetString(NULL, NULL, opt.c_str(), text, sizeof(text), &set));
    PetscCheck(set && text[0], comm, PETSC_ERR_USER_INPUT, "%s names %s: give its region with %s \"r(x,y,z)\" (nonzero inside; 1: the rest of the wall)", listOption, n.c_str(), opt.c_str());
    try {
      regions->inside.push_back(std::make_shared<const Expression>(Expression::parse(text, opt)));
    } catch (const std::exception &e) {
      why = e.what();
    }
    PetscCheck(why.empty(), comm, PETSC_ERR_USER_INPUT, "%s", why.c_str());
    PetscCheck(!regions->inside.back()->dependsOnTime(), comm, PETSC_ERR_USER_INPUT, "%s must not depend on t", opt.c_str());
  }
  PetscFunctionReturn(0);
}

PetscErrorCode CreateParameterization(Discretization &disc, Parameterization *par)
{
  MPI_Comm comm = PetscObjectComm((PetscObject)disc.dm.get());
  char     kind[32] = "constant", groups[1024] = "", profile[1024] = "", regions[1024] = "";
  PetscFunctionBeginUser;
  PetscOptionsBegin(comm, "", "Parameterisation of E", "ifsi");
  PetscCall(PetscOptionsString("-E_param", "constant, groups, regions, hat, cells or profile", "", kind, kind, sizeof(kind), NULL));
  PetscCall(PetscOptionsString("-E_regions", "named wall regions with their own E, each -E_region_<name> \"r(x,y,z)\" (-E_param regions)", "", regions, regions, sizeof(regions), NULL));
  PetscCall(PetscOptionsString("-E_profile", "E(x) = E p(x): the profile p(x,y,z) (-E_param profile)", "", profile, profile, sizeof(profile), NULL));
  PetscCall(PetscOptionsString("-E_groups", "cell groups with their own E (-E_param groups)", "", groups, groups, sizeof(groups), NULL));
  PetscOptionsEnd();
  par->kind = kind;
  par->basis.clear();
  par->names.clear();
  if (par->kind == "constant") {
    par->names = {"E"};
    par->basis = {ConstantStiffness()};
  } else if (par->kind == "groups") {
    const auto names = SplitList(groups);
    PetscCheck(!names.empty(), comm, PETSC_ERR_USER_INPUT, "-E_param groups needs -E_groups a,b,...");
    PetscCheck(!disc.membrane, comm, PETSC_ERR_SUP, "-E_param groups takes wall-cell groups; the membrane has no wall cells (use hat or profile)");
    std::vector<LabelRef> labs(names.size());
    for (size_t i = 0; i < names.size(); ++i) PetscCall(GetRequiredLabel(disc.dm, names[i], "-E_groups", &labs[i]));
    // the groups must tile the wall: every wall cell in exactly one group
    PetscInt cStart, cEnd, bad = 0, gbad;
    PetscCall(DMPlexGetHeightStratum(disc.dm, 0, &cStart, &cEnd));
    for (PetscInt c = cStart; c < cEnd; ++c) {
      PetscInt v, n = 0;
      PetscCall(DMLabelGetValue(disc.wall.label, c, &v));
      if (v != disc.wall.value) continue;
      for (const auto &l : labs) {
        PetscCall(DMLabelGetValue(l.label, c, &v));
        n += v == l.value;
      }
      bad += n != 1;
    }
    PetscCall(MPIU_Allreduce(&bad, &gbad, 1, MPIU_INT, MPI_SUM, comm));
    PetscCheck(gbad == 0, comm, PETSC_ERR_USER_INPUT, "-E_groups must tile the wall: %d wall cells are in none or several of the groups", (int)gbad);
    for (size_t i = 0; i < names.size(); ++i) {
      const LabelRef l = labs[i];
      par->names.push_back("E_" + names[i]);
      par->basis.push_back([l](Discretization &d) {
        return SetStiffnessMap(d, [l](PetscInt c, const PetscReal *) {
          PetscInt v;
          DMLabelGetValue(l.label, c, &v);
          return v == l.value ? 1.0 : 0.0;
        });
      });
    }
  } else if (par->kind == "hat") {
    PetscInt  axis = 0, n = 64;
    PetscReal nodes[64];
    PetscBool set;
    PetscCall(PetscOptionsGetInt(NULL, NULL, "-E_hat_axis", &axis, NULL));
    PetscCall(PetscOptionsGetRealArray(NULL, NULL, "-E_hat_nodes", nodes, &n, &set));
    PetscCheck(set && n >= 2, comm, PETSC_ERR_USER_INPUT, "-E_param hat needs -E_hat_nodes x0,x1,... (at least 2)");
    PetscCheck(axis >= 0 && axis < disc.dim, comm, PETSC_ERR_USER_INPUT, "-E_hat_axis %d out of range", (int)axis);
    for (PetscInt i = 1; i < n; ++i) PetscCheck(nodes[i] > nodes[i - 1], comm, PETSC_ERR_USER_INPUT, "-E_hat_nodes must increase");
    auto xs = std::make_shared<std::vector<PetscReal>>(nodes, nodes + n);
    par->hatNodes.assign(nodes, nodes + n);
    for (PetscInt i = 0; i < n; ++i) {
      par->names.push_back("E_" + std::to_string(i));
      par->basis.push_back([xs, i, axis](Discretization &d) {
        return SetStiffnessMap(d, [xs, i, axis](PetscInt, const PetscReal *cen) {
          const auto     &x = *xs;
          const PetscReal p = PetscMin(PetscMax(cen[axis], x.front()), x.back()); // constant beyond the ends
          const PetscInt  m = (PetscInt)x.size();
          if (i > 0 && p >= x[i - 1] && p <= x[i]) return (p - x[i - 1]) / (x[i] - x[i - 1]);
          if (i < m - 1 && p >= x[i] && p <= x[i + 1]) return (x[i + 1] - p) / (x[i + 1] - x[i]);
          return 0.0;
        });
      });
    }
  } else if (par->kind == "cells") {
    PetscCall(CreateCellParameterization(disc, par));
  } else if (par->kind == "profile") {
    PetscCall(CreateProfileParameterization(disc, profile, par));
  } else if (par->kind == "regions") {
    PetscCall(CreateRegionParameterization(disc, regions, par));
  } else SETERRQ(comm, PETSC_ERR_USER_INPUT, "unknown -E_param '%s' (constant, groups, regions, hat, cells, profile)", kind);
  PetscFunctionReturn(0);
}

PetscErrorCode ReadParameterValues(MPI_Comm comm, const Parameterization &par, PetscReal E, std::vector<PetscReal> *theta)
{
  PetscReal v[64];
  PetscInt  n = 64;
  PetscBool set;
  PetscFunctionBeginUser;
  PetscCall(PetscOptionsGetRealArray(NULL, NULL, "-E_values", v, &n, &set));
  PetscCheck(!set || par.kind != "cells", comm, PETSC_ERR_USER_INPUT, "-E_values does not apply to -E_param cells (a forward run takes -E on every cell)");
  if (!set) theta->assign(par.size(), E);
  else {
    PetscCheck(n == (PetscInt)par.size(), comm, PETSC_ERR_USER_INPUT, "-E_values has %d values, the parameterisation has %d parameters", (int)n, (int)par.size());
    theta->assign(v, v + n);
  }
  for (PetscReal t : *theta) PetscCheck(std::isfinite(t) && t > 0, comm, PETSC_ERR_USER_INPUT, "wall moduli must be positive (got %g)", (double)t);
  PetscFunctionReturn(0);
}

} // namespace ifsi
