// ObserveOrder (include/ifsi/richardson.hpp) against sequences with a known answer:
// q(h) = q∞ + C h^p recovers p, q∞ and the middle value's error exactly; alternating or
// growing changes report no order.
#include "ifsi/richardson.hpp"

#include <cstdio>

static int failures = 0;
static void check(bool ok, const char *what, double v)
{
  std::printf("%s %s (%.6g)\n", ok ? "PASS" : "FAIL", what, v);
  failures += !ok;
}

int main()
{
  for (double p : {1.0, 1.5, 2.0, 3.0})
    for (double C : {-0.3, 0.02}) {
      const double         qinf = 1.3e6, h = 0.2;
      auto                 q = [&](double hh) { return qinf * (1 + C * std::pow(hh, p)); };
      const ifsi::ObservedOrder o = ifsi::ObserveOrder(q(h), q(h / 2), q(h / 4));
      char what[96];
      std::snprintf(what, sizeof what, "p = %g, C = %g: order recovered", p, C);
      check(o.established && std::abs(o.order - p) < 1e-9, what, o.order);
      std::snprintf(what, sizeof what, "p = %g, C = %g: limit and error of the middle value", p, C);
      check(std::abs(o.limit - qinf) < 1e-9 * qinf && std::abs(o.error - (qinf - q(h / 2))) < 1e-9 * qinf, what, o.limit);
    }
  // refinement ratio other than 2 (q = 1 + h², h = 0.3, 0.1, 1/30)
  const ifsi::ObservedOrder r3 = ifsi::ObserveOrder(1 + 0.09, 1 + 0.01, 1 + 1.0 / 900, 3.0);
  check(r3.established && std::abs(r3.order - 2) < 1e-9 && std::abs(r3.limit - 1) < 1e-12, "ratio 3: order 2, limit 1", r3.order);
  const ifsi::ObservedOrder alt = ifsi::ObserveOrder(1.0, 1.02, 1.01);
  check(!alt.established && !alt.why.empty() && std::isnan(alt.order), "alternating changes: no order", alt.order);
  const ifsi::ObservedOrder grow = ifsi::ObserveOrder(1.0, 1.01, 1.03);
  check(!grow.established && !grow.why.empty(), "growing changes: no order", 0);
  const ifsi::ObservedOrder flat = ifsi::ObserveOrder(1.0, 1.01, 1.01);
  check(!flat.established, "zero fine change: no order", 0);
  std::printf("%s\n", failures ? "FAILED" : "all passed");
  return failures != 0;
}
