#pragma once
// Small dense linear algebra of the least-squares layer (Gauss–Newton matrices of a few
// parameters, row-major), through LAPACK (petscblaslapack.h). Plain C++ interface, no PETSc types.
#include <vector>

namespace ifsi::lsq {

// M⁻¹ by LU with partial pivoting (getrf/getri); false when M is singular to 1e-13 relative to
// its largest entry (a pivot below that) or has a non-finite entry, or n = 0.
bool Invert(std::vector<double> M, int n, std::vector<double> &inv);

// b ← M⁻¹ b (getrf/getrs) under the same singularity rule; b is left unchanged on false.
bool Solve(std::vector<double> M, int n, std::vector<double> &b);

} // namespace ifsi::lsq
