#pragma once
// Observed order and Richardson extrapolation from three values of a quantity on a sequence of
// discretisations refined by a constant ratio (h, h/r, h/r²: -error_check's 2h, h, h/2 refits).
// Pure arithmetic, no PETSc: shared by `ifsi estimate -error_check` and its unit test.
#include <cmath>
#include <string>

namespace ifsi {

struct ObservedOrder {
  bool        established = false; // the two changes have one sign and shrink
  double      order       = NAN;   // p = log_r(|Δ_coarse| / |Δ_fine|)
  double      limit       = NAN;   // Richardson limit q_fine + Δ_fine/(r^p − 1)
  double      error       = NAN;   // limit − q_mid: the estimated discretisation error of q_mid
  std::string why;                 // when not established: what was seen
};

// q0, q1, q2 on the coarse, middle and fine discretisation, refined by `ratio` each time. The
// order is "established" when Δ1 = q1 − q0 and Δ2 = q2 − q1 have one sign and |Δ2| < |Δ1|
// (monotone, converging); otherwise `why` says which failed and the caller reports no order.
inline ObservedOrder ObserveOrder(double q0, double q1, double q2, double ratio = 2.0)
{
  ObservedOrder o;
  const double  d1 = q1 - q0, d2 = q2 - q1;
  if (!std::isfinite(d1) || !std::isfinite(d2)) {
    o.why = "a value is not finite";
  } else if (d2 == 0) {
    o.why = "the fine change is zero";
  } else if (d1 * d2 < 0) {
    o.why = "the changes alternate in sign";
  } else if (std::abs(d2) >= std::abs(d1)) {
    o.why = "the fine change is not smaller than the coarse one";
  } else {
    o.established = true;
    o.order       = std::log(d1 / d2) / std::log(ratio);
    const double f = std::pow(ratio, o.order) - 1;
    o.limit       = q2 + d2 / f;
    o.error       = o.limit - q1;
  }
  return o;
}

} // namespace ifsi
