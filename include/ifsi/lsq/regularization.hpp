#pragma once
// The regularisation term of the least-squares objective f(θ) = J(θ) + R(θ) (estimate's options
// -reg_*; paper (2.10), Props. 5 and 6).
#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace ifsi::lsq {

// Regularisation R(θ), relative to E_reg (both optional, added):
//   Tikhonov (paper 2.10)   ξ_T/2 Σ_i ((θ_i − E_reg)/E_reg)²
//   log-L∞ (paper Prop. 6)  ξ_L/2 max_i log²(θ_i/E_reg)   (nonsmooth where the maximiser switches;
//                           its gradient is taken at the first maximiser)
//                           or, with pL ≥ 2, ξ_L/2 ‖l‖_p² with l_i = log(θ_i/E_reg) and
//                           ‖l‖_p = (Σ_i |l_i|^p)^{1/p}: smooth (C¹, convex in l), ≥ max_i l_i² and
//                           within the factor m^{2/p} of it; its exact Hessian in l is given
//   log-W^{1,∞} (paper Prop. 5), hat functions only: with u_i = log²(θ_i/E_reg) at the nodes x_i,
//                           ξ_W/2 (max_i u_i + max_i |u_{i+1} − u_i|/(x_{i+1} − x_i))
//                           (the norm of the nodal interpolant of log²(E/E_reg); gradient at the
//                           first maximisers, no Gauss–Newton term)
// `scale` multiplies all: 1, or the factor chosen by Morozov's discrepancy principle.
struct Regularization {
  PetscReal           xiT = 0, xiL = 0, Ereg = 1, scale = 1, xiW = 0;
  std::vector<double> nodes;  // hat nodes (Prop. 5)
  PetscReal           pL = 0; // 0: Prop. 6's max; >= 2: its smooth p-norm form
  PetscReal           weight() const { return scale * (xiT + xiL + xiW); }
  // R(θ); adds dR/dθ to g and (if given) a Gauss–Newton Hessian to the m×m matrix H
  PetscReal Add(const std::vector<PetscReal> &th, std::vector<PetscReal> &g, std::vector<PetscReal> *H = nullptr) const
  {
    const size_t m = th.size();
    PetscReal    R = 0;
    if (xiT > 0)
      for (size_t i = 0; i < m; ++i) {
        const PetscReal r = (th[i] - Ereg) / Ereg;
        R += 0.5 * scale * xiT * r * r;
        g[i] += scale * xiT * r / Ereg;
        if (H) (*H)[i * m + i] += scale * xiT / (Ereg * Ereg);
      }
    if (xiL > 0 && m && pL > 0) {
      // with t = l/max|l| (no overflow at large p): ‖l‖_p² = max|l|² S^{2/p}, S = Σ|t_i|^p
      std::vector<PetscReal> l(m), t(m);
      PetscReal              lmax = 0, S = 0;
      for (size_t i = 0; i < m; ++i) l[i] = std::log(th[i] / Ereg), lmax = std::max(lmax, std::abs(l[i]));
      const PetscReal c = 0.5 * scale * xiL;
      if (lmax > 0) {
        for (size_t i = 0; i < m; ++i) t[i] = l[i] / lmax, S += std::pow(std::abs(t[i]), pL);
        R += c * lmax * lmax * std::pow(S, 2 / pL);
        for (size_t i = 0; i < m; ++i) {
          const PetscReal ti = std::pow(std::abs(t[i]), pL - 2) * t[i]; // |t_i|^{p−2} t_i
          g[i] += c * 2 * lmax * std::pow(S, 2 / pL - 1) * ti / th[i];
          if (H)
            for (size_t j = 0; j < m; ++j) { // d²‖l‖_p²/dl_i dl_j, put in θ so that the log variable sees it exactly
              const PetscReal tj  = std::pow(std::abs(t[j]), pL - 2) * t[j];
              PetscReal       hij = 2 * (2 - pL) * std::pow(S, 2 / pL - 2) * ti * tj;
              if (i == j) hij += 2 * (pL - 1) * std::pow(S, 2 / pL - 1) * std::pow(std::abs(t[i]), pL - 2);
              (*H)[i * m + j] += c * hij / (th[i] * th[j]);
            }
        }
      } else if (H) // θ = E_reg (the usual start): ‖l‖_p² is not twice differentiable at 0 for p ≠ 2;
                    // the curvature of its lower bound m^{2/p−1} ‖l‖₂² (exact for p = 2)
        for (size_t i = 0; i < m; ++i) (*H)[i * m + i] += c * 2 * std::pow((double)m, 2 / pL - 1) / (th[i] * th[i]);
    } else if (xiL > 0 && m) {
      size_t    imax = 0;
      PetscReal lmax = -1;
      for (size_t i = 0; i < m; ++i)
        if (std::abs(std::log(th[i] / Ereg)) > lmax) lmax = std::abs(std::log(th[i] / Ereg)), imax = i;
      const PetscReal l = std::log(th[imax] / Ereg);
      R += 0.5 * scale * xiL * l * l;
      g[imax] += scale * xiL * l / th[imax];
      if (H) (*H)[imax * m + imax] += scale * xiL / (th[imax] * th[imax]);
    }
    if (xiW > 0 && m >= 2 && nodes.size() == m) {
      std::vector<PetscReal> u(m), du(m);
      for (size_t i = 0; i < m; ++i) {
        const PetscReal l = std::log(th[i] / Ereg);
        u[i] = l * l, du[i] = 2 * l / th[i];
      }
      size_t iu = 0, js = 0;
      for (size_t i = 1; i < m; ++i)
        if (u[i] > u[iu]) iu = i;
      auto slope = [&](size_t j) { return (u[j + 1] - u[j]) / (nodes[j + 1] - nodes[j]); };
      for (size_t j = 1; j + 1 < m; ++j)
        if (std::abs(slope(j)) > std::abs(slope(js))) js = j;
      const PetscReal sj = slope(js), sg = sj > 0 ? 1.0 : (sj < 0 ? -1.0 : 0.0), dx = nodes[js + 1] - nodes[js];
      R += 0.5 * scale * xiW * (u[iu] + std::abs(sj));
      g[iu] += 0.5 * scale * xiW * du[iu];
      g[js + 1] += 0.5 * scale * xiW * sg * du[js + 1] / dx;
      g[js] -= 0.5 * scale * xiW * sg * du[js] / dx;
    }
    return R;
  }
};

} // namespace ifsi::lsq
