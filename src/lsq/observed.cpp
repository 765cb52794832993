#include "ifsi/lsq/observed.hpp"

#include <cmath>

namespace ifsi::lsq {

PetscErrorCode VecFromArray(Vec v, const double *a)
{
  PetscScalar *b;
  PetscInt     n;
  PetscFunctionBeginUser;
  PetscCall(VecGetLocalSize(v, &n));
  PetscCall(VecGetArray(v, &b));
  for (PetscInt i = 0; i < n; ++i) b[i] = a[i]; // obs-space vectors live on rank 0
  PetscCall(VecRestoreArray(v, &b));
  PetscFunctionReturn(0);
}

void InstantData(const Measurements &meas, PetscInt k, std::vector<double> &d, std::vector<double> &w)
{
  d.assign(meas.disp.begin() + k * meas.np * meas.ncomp, meas.disp.begin() + (k + 1) * meas.np * meas.ncomp);
  w.resize(meas.np * meas.ncomp);
  for (PetscInt i = 0; i < meas.np; ++i)
    for (PetscInt c = 0; c < meas.ncomp; ++c) w[i * meas.ncomp + c] = meas.weight[k * meas.np + i];
}

PetscReal DataNorm(const Measurements &meas, PetscInt k)
{
  std::vector<double> d, w;
  PetscReal           n = 0;
  InstantData(meas, k, d, w);
  for (size_t l = 0; l < d.size(); ++l) n += 0.5 * w[l] * d[l] * d[l]; // (the measurements are on every rank)
  return n;
}

void BuildInstantMap(const Measurements &meas, const Physics &ph, InstantMap *map, PetscInt *offGrid, PetscInt *skipped)
{
  *offGrid = *skipped = 0;
  map->clear();
  for (PetscInt k = 0; k < meas.nt; ++k) {
    const PetscReal s = meas.times[k] / ph.dt;
    PetscInt        n1 = (PetscInt)std::ceil(s - 1e-6);
    PetscReal       a  = s - (n1 - 1);
    if (a > 1) a = 1;
    if (std::abs(a - 1) > 1e-6) ++*offGrid;
    else a = 1;
    if (map->count(n1)) ++*skipped;
    (*map)[n1] = {k, a};
  }
}

} // namespace ifsi::lsq
