// Womersley's profile (include/ifsi/womersley.hpp) against independent references:
// 1. J0 and J1 on the ray arg z = 3π/4 (the profile's) and at a general z, both sides of the
//    switch from the power series to Hankel's expansion at |z| = 22: SciPy 1.10's scipy.special.jv
//    (AMOS; it agrees with mpmath at 30 digits to 1e-15 there), to 2e-13 of |J| (the switch's
//    worst case, ≈ 1e-13 each way; with the switch at 20 Hankel's expansion was off by 9e-13);
// 2. the shape solves its ODE, ∇²_ξ w = i α² (w − 1) (circle: w'' + w'/ξ, channel: w''), by
//    central differences, and w(1) = 0, for α in both regimes;
// 3. the mean is the section's quadrature of the shape (composite Simpson), in both regimes;
// 4. as α → 0, w/w̄ tends to Poiseuille's 2(1 − ξ²) (circle) and 3/2 (1 − ξ²) (channel), with the
//    leading term w ≈ i α² (1 − ξ²)/4 (circle) kept to its digits at α = 1e-6 (where the naive
//    1 − J0(Λξ)/J0(Λ) keeps 3 of them: the series of the difference is what the check sees).
#include "ifsi/womersley.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

using ifsi::Complex;

static int  failures = 0;
static void check(bool ok, const char *what, double v)
{
  std::printf("%s %s (%.3g)\n", ok ? "PASS" : "FAIL", what, v);
  failures += !ok;
}

int main()
{
  // 1. x, J0(x e^{3πi/4}) (re, im), J1 (re, im): scipy.special.jv
  const double ref[][5] = {
    {0.5, 0.99902346399083819, 0.062493218382199463, -0.18224312375511212, 0.17119517971701537},
    {3.0, -0.22138024959869382, 1.9375867852660433, -1.7326442211284812, -0.48745417701607063},
    {10.0, 138.84046594163271, 56.370458553906559, -59.477610426263247, 131.878639175687},
    {19.9, 51825.582708806789, 103807.16596399227, -102901.87215728124, 49027.264234226692},
    {20.1, 42029.498342678096, 126161.28133269095, -124696.41858464753, 39031.186790018051},
    {21.9, -370318.27717478829, 263923.49267263443, -253587.15260599219, -368675.08132172847},
    {22.1, -463048.75184846675, 239736.20490797714, -228373.02877930409, -459543.72172098997},
    {35.0, 2693630831.1167231, -2660873055.3930969, 2606509847.4451222, 2693582832.8185239},
    {80.0, 1.5351532598029542e+23, -6.023968476830533e+22, 5.9291998016121732e+22, 1.5310431618771424e+23},
  };
  const Complex ray = std::polar(1.0, 0.75 * M_PI);
  double        worst = 0;
  for (const auto &r : ref) {
    const Complex z = r[0] * ray, j0(r[1], r[2]), j1(r[3], r[4]);
    worst = std::max({worst, std::abs(ifsi::BesselJ0(z) - j0) / std::abs(j0), std::abs(ifsi::BesselJ1(z) - j1) / std::abs(j1)});
  }
  check(worst < 2e-13, "J0, J1 on the ray arg z = 3pi/4 against SciPy (relative)", worst);
  {
    const Complex z(7, 2), j0(1.1143094233060726, -0.06312624439208547), j1(0.12786227854037546, 1.0526264484664747);
    const double  e = std::max(std::abs(ifsi::BesselJ0(z) - j0), std::abs(ifsi::BesselJ1(z) - j1));
    check(e < 1e-13, "J0, J1 at z = 7 + 2i against SciPy", e);
  }
  // 2. the ODE by central differences on the scale of the Stokes layer, and w(1) = 0
  for (bool plane : {false, true})
    for (double alpha : {0.7, 4.0, 12.0, 19.5, 21.0, 60.0}) {
      const double h = 2e-3 / std::max(alpha, 1.0);
      double       res = 0;
      for (double xi = 0.05; xi < 1 - 2 * h; xi += 0.0371) {
        const Complex wm = ifsi::WomersleyShape(alpha, xi - h, plane), w = ifsi::WomersleyShape(alpha, xi, plane), wp = ifsi::WomersleyShape(alpha, xi + h, plane);
        Complex       lap = (wp - 2.0 * w + wm) / (h * h);
        if (!plane) lap += (wp - wm) / (2 * h * xi);
        res = std::max(res, std::abs(lap - Complex(0, alpha * alpha) * (w - 1.0)) / (alpha * alpha));
      }
      const double end = std::abs(ifsi::WomersleyShape(alpha, 1 - 1e-15, plane));
      char         what[96];
      std::snprintf(what, sizeof what, "%s, alpha = %g: the shape solves lap w = i alpha^2 (w - 1), w(1) = 0", plane ? "channel" : "circle", alpha);
      check(res < 1e-5 && end < 1e-12, what, res);
      // 3. the mean by composite Simpson on 4000 intervals (ξ-weighted on the circle)
      const int n    = 4000;
      Complex   quad = 0;
      for (int i = 0; i <= n; ++i) {
        const double xi = double(i) / n, wgt = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        quad += wgt * ifsi::WomersleyShape(alpha, xi, plane) * (plane ? 1.0 : 2.0 * xi);
      }
      quad /= 3.0 * n;
      const double em = std::abs(quad - ifsi::WomersleyMean(alpha, plane)) / std::abs(ifsi::WomersleyMean(alpha, plane));
      std::snprintf(what, sizeof what, "%s, alpha = %g: the mean is the quadrature of the shape", plane ? "channel" : "circle", alpha);
      check(em < 1e-8, what, em);
    }
  // 4. the small-α limit
  {
    const double a = 1e-6, xi = 0.3; // the naive 1 − J0(Λξ)/J0(Λ) is off by 4e-4 here, the series by 3e-14
    const Complex w = ifsi::WomersleyShape(a, xi, false), lead(0, a * a * (1 - xi * xi) / 4);
    check(std::abs(w - lead) < 1e-10 * std::abs(lead), "circle, alpha = 1e-6: w = i alpha^2 (1 - xi^2)/4 to its digits", std::abs(w - lead) / std::abs(lead));
    const double ec = std::abs(w / ifsi::WomersleyMean(a, false) - 2 * (1 - xi * xi));
    const double ep = std::abs(ifsi::WomersleyShape(a, xi, true) / ifsi::WomersleyMean(a, true) - 1.5 * (1 - xi * xi));
    check(ec < 1e-10 && ep < 1e-10, "alpha = 1e-6: w/mean is Poiseuille's profile (circle 2(1 - xi^2), channel 3/2 (1 - xi^2))", std::max(ec, ep));
  }
  std::printf("%s\n", failures ? "FAILED" : "all passed");
  return failures != 0;
}
