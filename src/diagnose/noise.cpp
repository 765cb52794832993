#include "noise.hpp"

#include "ifsi/lsq/dense.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace ifsi::diagnose {

double NoiseFromRoughness(const Measurements &meas)
{
  const PetscInt np = meas.np, dim = meas.dim, nc = meas.ncomp; // nc values per point
  double         sum = 0;
  long           count = 0;
  auto           X = [&](PetscInt i, PetscInt c) { return meas.points[i * dim + c]; };
  if (np < 5) return 0;
  // a surface's points are observed at their own frame: its neighbours are of the same frame
  const bool                         byFrame = meas.kind == "surface";
  std::vector<std::vector<PetscInt>> members(byFrame ? meas.nt : 1);
  for (PetscInt i = 0; i < np; ++i) members[byFrame ? meas.frame[i] : 0].push_back(i);
  std::vector<PetscInt> nb;
  for (PetscInt j = 0; j < np; ++j) {
    nb = members[byFrame ? meas.frame[j] : 0];
    if (nb.size() < 5) continue;
    auto dist2 = [&](PetscInt i) {
      double s = 0;
      for (PetscInt c = 0; c < dim; ++c) s += (X(i, c) - X(j, c)) * (X(i, c) - X(j, c));
      return s;
    };
    std::partial_sort(nb.begin(), nb.begin() + 5, nb.end(), [&](PetscInt a, PetscInt b) { // ties by index: the same neighbours on any machine
      const double da = dist2(a), db = dist2(b);
      return da < db || (da == db && a < b);
    });
    if (nb[0] != j) continue; // another point at j's place
    // local coordinate s along the direction to the nearest neighbour; quadratic p(s) by least
    // squares through the four neighbours, residual e = d_j − p(0) = d_j − Σ c_i d_i
    double t[3] = {0, 0, 0}, tn = 0, s[4];
    for (PetscInt c = 0; c < dim; ++c) t[c] = X(nb[1], c) - X(j, c), tn += t[c] * t[c];
    int below = 0, above = 0;
    for (int q = 0; q < 4; ++q) {
      s[q] = 0;
      for (PetscInt c = 0; c < dim; ++c) s[q] += (X(nb[q + 1], c) - X(j, c)) * t[c] / std::sqrt(tn);
      below += s[q] < 0, above += s[q] > 0;
    }
    if (!below || !above) continue; // an end point: the quadratic would extrapolate
    // normal equations of [1 s s²]: weights of the value at 0 = first row of (VᵀV)⁻¹Vᵀ
    double              V[4][3];
    std::vector<double> N(9, 0.0), Ni;
    for (int q = 0; q < 4; ++q) V[q][0] = 1, V[q][1] = s[q], V[q][2] = s[q] * s[q];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        for (int q = 0; q < 4; ++q) N[a * 3 + b] += V[q][a] * V[q][b];
    if (!lsq::Invert(N, 3, Ni)) continue; // neighbours too close to one another
    double cw[4], factor = 1;
    for (int q = 0; q < 4; ++q) {
      cw[q] = 0;
      for (int b = 0; b < 3; ++b) cw[q] += Ni[b] * V[q][b]; // first row of (VᵀV)⁻¹
      factor += cw[q] * cw[q];
    }
    for (PetscInt k = 0; k < meas.nt; ++k) {
      bool ok = meas.weight[k * np + j] > 0;
      for (int q = 0; q < 4; ++q) ok = ok && meas.weight[k * np + nb[q + 1]] > 0;
      if (!ok) continue;
      for (PetscInt c = 0; c < nc; ++c) {
        double e = meas.disp[(k * np + j) * nc + c];
        for (int q = 0; q < 4; ++q) e -= cw[q] * meas.disp[(k * np + nb[q + 1]) * nc + c];
        sum += e * e / factor, ++count;
      }
    }
  }
  return count ? std::sqrt(sum / count) : 0.0;
}

PetscErrorCode SetNoiseWeights(MPI_Comm comm, PetscReal noiseStd, Measurements &meas, NoiseInfo &info)
{
  PetscFunctionBeginUser;
  if (noiseStd <= 0 && meas.hasSigma) {
    double s = 0;
    long   n = 0;
    for (double w : meas.weight)
      if (w > 0) s += 1 / w, ++n;
    info.sigma = n ? std::sqrt(s / n) : 0, info.source = "data file (sigma dataset; rms shown)";
    PetscFunctionReturn(0);
  }
  double sigma = noiseStd;
  if (noiseStd > 0) info.source = "-noise_std";
  else {
    sigma       = NoiseFromRoughness(meas);
    info.source = "estimated from the data (roughness between neighbouring points; the file has no sigma)";
    PetscCheck(sigma > 0, comm, PETSC_ERR_USER_INPUT, "%s: no sigma in the file and too few points to estimate the noise: give -noise_std", meas.path.c_str());
  }
  if (meas.hasSigma) // -noise_std replaces the file's σ: keep the mask only
    for (double &w : meas.weight) w = w > 0 ? 1.0 : 0.0;
  for (double &w : meas.weight) w /= sigma * sigma;
  meas.hasSigma = true;
  info.sigma    = sigma;
  PetscFunctionReturn(0);
}

} // namespace ifsi::diagnose
