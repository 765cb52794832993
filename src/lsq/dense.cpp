#include "ifsi/lsq/dense.hpp"

#include <petscsys.h>
#include <petscblaslapack.h> // after petscsys.h

#include <algorithm>
#include <cmath>

namespace ifsi::lsq {

namespace {

// LU of the row-major M in place (LAPACK sees Mᵀ, whose LU serves M by the transposed solve);
// false when a pivot is below 1e-13 of the largest entry
bool Factor(std::vector<double> &M, int n, std::vector<PetscBLASInt> &piv)
{
  double scale = 0;
  for (double v : M) {
    if (!std::isfinite(v)) return false;
    scale = std::max(scale, std::abs(v));
  }
  if (n <= 0 || !(scale > 0)) return false;
  PetscBLASInt nb = n, info = 0;
  piv.resize(n);
  LAPACKREALgetrf_(&nb, &nb, M.data(), &nb, piv.data(), &info);
  if (info < 0) return false;
  for (int i = 0; i < n; ++i)
    if (!(std::abs(M[i * n + i]) > 1e-13 * scale)) return false;
  return true;
}

} // namespace

bool Invert(std::vector<double> M, int n, std::vector<double> &inv)
{
  std::vector<PetscBLASInt> piv;
  if (!Factor(M, n, piv)) return false;
  PetscBLASInt nb = n, lwork = std::max(1, 4 * n), info = 0;
  std::vector<double> work(lwork);
  LAPACKREALgetri_(&nb, M.data(), &nb, piv.data(), work.data(), &lwork, &info);
  if (info != 0) return false;
  inv = std::move(M); // (Mᵀ)⁻¹ in column-major is M⁻¹ in row-major
  return true;
}

bool Solve(std::vector<double> M, int n, std::vector<double> &b)
{
  std::vector<PetscBLASInt> piv;
  if ((int)b.size() != n || !Factor(M, n, piv)) return false;
  PetscBLASInt nb = n, one = 1, info = 0;
  std::vector<double> x(b);
  LAPACKgetrs_("T", &nb, &one, M.data(), &nb, piv.data(), x.data(), &nb, &info); // Mᵀ's factors solve M x = b
  if (info != 0) return false;
  b = std::move(x);
  return true;
}

} // namespace ifsi::lsq
