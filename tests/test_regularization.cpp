// Unit test of the regularisation terms (src/estimation/estimate_internal.hpp): the gradient of each term
// (Tikhonov 2.10, log-L∞ of Prop. 6, log-W^{1,∞} of Prop. 5) against central differences at
// points away from the kinks of the max, and the values against direct formulas; Prop. 6's smooth
// p-norm form (-reg_log_p): value, its bounds by the max, gradient and Hessian (in log θ) against
// central differences, also where two |log θ_i/E_reg| tie (the max's kink).
#include "../src/estimation/estimate_internal.hpp"

#include <cmath>
#include <cstdio>

using namespace ifsi;

static int failures = 0;

static void Check(bool ok, const char *what)
{
  std::printf("%s %s\n", ok ? "PASS" : "FAIL", what);
  failures += !ok;
}

static double GradientError(const Regularization &r, const std::vector<PetscReal> &th)
{
  std::vector<PetscReal> g(th.size(), 0.0), dummy(th.size());
  r.Add(th, g);
  double worst = 0, gmax = 0;
  for (PetscReal v : g) gmax = std::max(gmax, std::abs(v));
  for (size_t i = 0; i < th.size(); ++i) {
    const double           h = 1e-6 * th[i];
    std::vector<PetscReal> tp(th), tm(th);
    tp[i] += h, tm[i] -= h;
    const double fd = (r.Add(tp, dummy) - r.Add(tm, dummy)) / (2 * h);
    worst           = std::max(worst, std::abs(fd - g[i]) / gmax);
  }
  return worst;
}

int main()
{
  const std::vector<PetscReal> th    = {1.1e6, 2.3e6, 0.7e6, 1.9e6};
  const std::vector<double>    nodes = {0.0, 1.0, 2.5, 6.0};
  const PetscReal              Er    = 1e6;
  std::vector<PetscReal>       g(4);

  Regularization tik{2.0, 0, Er, 1.0, 0, {}};
  double         v = 0;
  for (PetscReal t : th) v += 0.5 * 2.0 * ((t - Er) / Er) * ((t - Er) / Er);
  Check(std::abs(tik.Add(th, g) - v) < 1e-12 * v, "Tikhonov: value");
  Check(GradientError(tik, th) < 1e-7, "Tikhonov: gradient vs central differences");

  Regularization lg{0, 3.0, Er, 1.0, 0, {}};
  const double   lmax = std::log(2.3); // the largest |log(θ/E_reg)|
  Check(std::abs(lg.Add(th, g) - 0.5 * 3.0 * lmax * lmax) < 1e-12, "log-Linf (Prop. 6): value");
  Check(GradientError(lg, th) < 1e-7, "log-Linf (Prop. 6): gradient vs central differences");

  Regularization w{0, 0, Er, 1.0, 5.0, nodes};
  std::vector<double> u;
  for (PetscReal t : th) u.push_back(std::log(t / Er) * std::log(t / Er));
  double umax = 0, smax = 0;
  for (size_t i = 0; i < u.size(); ++i) umax = std::max(umax, u[i]);
  for (size_t j = 0; j + 1 < u.size(); ++j) smax = std::max(smax, std::abs(u[j + 1] - u[j]) / (nodes[j + 1] - nodes[j]));
  Check(std::abs(w.Add(th, g) - 0.5 * 5.0 * (umax + smax)) < 1e-12, "log-W1inf (Prop. 5): value");
  Check(GradientError(w, th) < 1e-7, "log-W1inf (Prop. 5): gradient vs central differences");

  Regularization all{2.0, 3.0, Er, 0.25, 5.0, nodes};
  Check(GradientError(all, th) < 1e-7, "all terms, Morozov scale 0.25: gradient vs central differences");
  std::vector<PetscReal> g1(4, 0.0), g2(4, 0.0);
  Regularization         unscaled{2.0, 3.0, Er, 1.0, 5.0, nodes};
  Check(std::abs(all.Add(th, g1) - 0.25 * unscaled.Add(th, g2)) < 1e-12, "the Morozov scale multiplies every term");
  // Prop. 6 with the p-norm: R = ξ/2 (Σ|l_i|^p)^{2/p}, l = log(θ/E_reg)
  for (double p : {2.0, 8.0, 64.0}) {
    Regularization lp{0, 3.0, Er, 1.0, 0, {}};
    lp.pL       = p;
    double S    = 0;
    for (PetscReal t : th) S += std::pow(std::abs(std::log(t / Er)), p);
    const double R = lp.Add(th, g), Rmax = 0.5 * 3.0 * lmax * lmax;
    char         what[160];
    std::snprintf(what, sizeof what, "log-Lp, p = %g: value, and max <= it <= m^(2/p) max", p);
    Check(std::abs(R - 0.5 * 3.0 * std::pow(S, 2 / p)) < 1e-12 * R && R >= Rmax * (1 - 1e-14) && R <= Rmax * std::pow(4.0, 2 / p) * (1 + 1e-14), what);
    std::snprintf(what, sizeof what, "log-Lp, p = %g: gradient vs central differences", p);
    Check(GradientError(lp, th) < 1e-7, what);
    // Hessian in x = log θ (what the Gauss–Newton fit sees: θ_i θ_j H_ij) against differences of x-gradients θ_i g_i
    const std::vector<PetscReal> tie = {1.1e6, 2.3e6, 1e6 / 2.3, 1.9e6}; // |l_2| = |l_3|: the max's kink
    for (const auto *pt : {&th, &tie}) {
      const auto            &x0 = *pt;
      std::vector<PetscReal> g0(4, 0.0), H(16, 0.0);
      lp.Add(x0, g0, &H);
      double worst = 0, hmax = 0;
      for (size_t i = 0; i < 4; ++i)
        for (size_t j = 0; j < 4; ++j) hmax = std::max(hmax, std::abs(x0[i] * x0[j] * H[i * 4 + j]));
      for (size_t j = 0; j < 4; ++j) {
        std::vector<PetscReal> tp(x0), tm(x0), gp(4, 0.0), gm(4, 0.0);
        tp[j] *= std::exp(1e-5), tm[j] *= std::exp(-1e-5);
        lp.Add(tp, gp), lp.Add(tm, gm);
        for (size_t i = 0; i < 4; ++i) worst = std::max(worst, std::abs((tp[i] * gp[i] - tm[i] * gm[i]) / 2e-5 - x0[i] * x0[j] * H[i * 4 + j]) / hmax);
      }
      std::snprintf(what, sizeof what, "log-Lp, p = %g: Hessian in log θ vs central differences%s", p, pt == &tie ? " (at a tie of the max)" : "");
      Check(worst < 1e-6, what);
      if (pt == &tie) {
        std::snprintf(what, sizeof what, "log-Lp, p = %g: gradient at a tie of the max vs central differences", p);
        Check(GradientError(lp, tie) < 1e-7, what);
      }
    }
  }
  {
    // at θ = E_reg (the usual start) R = 0, no gradient, and the curvature of the lower bound m^{2/p−1}‖l‖₂²
    Regularization lp{0, 3.0, Er, 1.0, 0, {}};
    lp.pL = 8;
    const std::vector<PetscReal> at(4, Er);
    std::vector<PetscReal>       g0(4, 0.0), H(16, 0.0);
    const double                 R = lp.Add(at, g0, &H), want = 0.5 * 3.0 * 2 * std::pow(4.0, 2 / 8.0 - 1) / (Er * Er);
    bool                         ok = R == 0;
    for (size_t i = 0; i < 4; ++i) {
      ok = ok && g0[i] == 0;
      for (size_t j = 0; j < 4; ++j) ok = ok && std::abs(H[i * 4 + j] - (i == j ? want : 0.0)) < 1e-12 * want;
    }
    Check(ok, "log-Lp, p = 8, at theta = E_reg: R = 0, g = 0, H = the lower bound's curvature (positive definite)");
  }
  {
    Regularization lmaxTerm{0, 3.0, Er, 1.0, 0, {}}; // the max itself has a kink there: the check above can fail
    const std::vector<PetscReal> tie = {1.1e6, 2.3e6, 1e6 / 2.3, 1.9e6};
    Check(GradientError(lmaxTerm, tie) > 0.1, "log-Linf (the max) at a tie: its one-sided gradient differs from central differences (the check can fail)");
  }
  std::printf("%s\n", failures ? "FAILED" : "all checks passed");
  return failures ? 1 : 0;
}
