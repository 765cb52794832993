#include "ifsi/womersley.hpp"

#include <cmath>

namespace ifsi {

namespace {

// |z| up to which the power series is summed: on the ray arg z = 3π/4 it loses ≈ e^{(1 − 1/√2)|z|} ulps
// to cancellation, while Hankel's expansion misses the subdominant exponential, e^{−√2 |z|} relative;
// at 22 (against mpmath) the series is good to 1.1e-14, Hankel's to 6e-14 (at 20 it was 9e-13)
constexpr double kSeriesLimit = 22.0;
const Complex    kI(0.0, 1.0);

// Σ_{k≥k0} t_k from t_{k0} = first and the ratios t_k/t_{k−1} = ratio(k), until a term is below
// 1e-18 of the sum
template <class Ratio>
Complex SumSeries(Complex first, int k0, Ratio ratio)
{
  Complex sum = first, t = first;
  for (int k = k0 + 1; k < 400; ++k) {
    t *= ratio(k);
    sum += t;
    if (std::abs(t) <= 1e-18 * std::abs(sum) && k > 4) break;
  }
  return sum;
}

// Hankel's expansion: J_ν(z) ≈ √(2/(π z)) (P cos χ − Q sin χ), χ = z − (ν/2 + 1/4) π,
// P = Σ (−1)^k a_{2k}/z^{2k}, Q = Σ (−1)^k a_{2k+1}/z^{2k+1}, a_k = Π_{j=1..k} (4ν² − (2j−1)²)/(k! 8^k)
Complex BesselHankel(int nu, Complex z)
{
  const double mu = 4.0 * nu * nu;
  Complex      P = 1, Q = 0, a = 1; // a = a_k / z^k
  double       last = 1e300;
  for (int k = 1; k < 60; ++k) {
    a *= (mu - (2.0 * k - 1) * (2.0 * k - 1)) / (8.0 * k) / z;
    const double m = std::abs(a);
    if (m > last) break; // the asymptotic series starts to diverge: stop at its smallest term
    last = m;
    const int sign = ((k / 2) % 2) ? -1 : 1;
    if (k % 2) Q += double(sign) * a;
    else P += double(sign) * a;
    if (m < 1e-18) break;
  }
  const Complex chi = z - (0.5 * nu + 0.25) * M_PI;
  return std::sqrt(2.0 / (M_PI * z)) * (P * std::cos(chi) - Q * std::sin(chi));
}

} // namespace

Complex BesselJ0(Complex z)
{
  if (std::abs(z) > kSeriesLimit) return BesselHankel(0, z);
  const Complex q = -0.25 * z * z; // J0 = Σ q^k/(k!)²
  return SumSeries(1.0, 0, [&](int k) { return q / double(k * k); });
}

Complex BesselJ1(Complex z)
{
  if (std::abs(z) > kSeriesLimit) return BesselHankel(1, z);
  const Complex q = -0.25 * z * z; // J1 = (z/2) Σ q^k/(k!(k+1)!)
  return 0.5 * z * SumSeries(1.0, 0, [&](int k) { return q / double(k * (k + 1)); });
}

Complex WomersleyShape(double alpha, double xi, bool plane)
{
  if (xi >= 1.0) return 0.0;
  if (xi < 0) xi = 0;
  if (plane) {
    const Complex l = std::sqrt(kI) * alpha, l2 = l * l;
    if (alpha > kSeriesLimit) return 1.0 - std::cosh(l * xi) / std::cosh(l);
    // cosh λ − cosh λξ = Σ_{k≥1} λ^{2k} (1 − ξ^{2k})/(2k)!
    Complex diff = 0, t = 1;
    double  x2k = 1;
    for (int k = 1; k < 400; ++k) {
      t *= l2 / double((2 * k - 1) * (2 * k));
      x2k *= xi * xi;
      const Complex d = t * (1 - x2k);
      diff += d;
      if (std::abs(t) <= 1e-18 * std::abs(diff) && k > 4) break;
    }
    return diff / std::cosh(l);
  }
  const Complex L = std::pow(kI, 1.5) * alpha;
  if (alpha > kSeriesLimit) return 1.0 - BesselJ0(L * xi) / BesselJ0(L);
  // J0(Λ) − J0(Λξ) = Σ_{k≥1} q^k (1 − ξ^{2k})/(k!)², q = −Λ²/4 = i α²/4
  const Complex q = -0.25 * L * L;
  Complex       diff = 0, t = 1;
  double        x2k = 1;
  for (int k = 1; k < 400; ++k) {
    t *= q / double(k * k);
    x2k *= xi * xi;
    diff += t * (1 - x2k);
    if (std::abs(t) <= 1e-18 * std::abs(diff) && k > 4) break;
  }
  return diff / BesselJ0(L);
}

Complex WomersleyMean(double alpha, bool plane)
{
  if (plane) {
    const Complex l = std::sqrt(kI) * alpha, l2 = l * l;
    if (alpha > kSeriesLimit) return 1.0 - std::tanh(l) / l;
    // cosh λ − sinh λ/λ = Σ_{k≥1} λ^{2k} 2k/(2k+1)!
    Complex sum = 0, t = 1; // t = λ^{2k}/(2k+1)!
    for (int k = 1; k < 400; ++k) {
      t *= l2 / double((2 * k) * (2 * k + 1));
      const Complex d = t * double(2 * k);
      sum += d;
      if (std::abs(d) <= 1e-18 * std::abs(sum) && k > 4) break;
    }
    return sum / std::cosh(l);
  }
  const Complex L = std::pow(kI, 1.5) * alpha;
  if (alpha > kSeriesLimit) return 1.0 - 2.0 * BesselJ1(L) / (L * BesselJ0(L));
  // J0(Λ) − 2 J1(Λ)/Λ = Σ_{k≥1} q^k k/((k+1)(k!)²)
  const Complex q = -0.25 * L * L;
  Complex       sum = 0, t = 1; // t = q^k/(k!)²
  for (int k = 1; k < 400; ++k) {
    t *= q / double(k * k);
    const Complex d = t * (double(k) / (k + 1));
    sum += d;
    if (std::abs(d) <= 1e-18 * std::abs(sum) && k > 4) break;
  }
  return sum / BesselJ0(L);
}

} // namespace ifsi
