#include "estimate_internal.hpp"

#include <cmath>

namespace ifsi {

PetscErrorCode MorozovWeight(PetscReal target, const std::function<PetscErrorCode(PetscReal, PetscReal *)> &fit, PetscReal *scale)
{
  PetscReal twoJ, lo = 0, hi = 0, last;
  PetscFunctionBeginUser;
  PetscCall(fit(0.0, &twoJ));
  last = 0;
  if (twoJ < target) {
    for (PetscReal s = 1e-10; s <= 1e12; s *= 10) {
      PetscCall(fit(s, &twoJ));
      last = s;
      if (twoJ > target) {
        hi = s;
        break;
      }
      lo = s;
    }
    if (hi > 0 && lo > 0)
      for (int b = 0; b < 8; ++b) {
        const PetscReal mid = std::sqrt(lo * hi);
        PetscCall(fit(mid, &twoJ));
        last = mid;
        (twoJ > target ? hi : lo) = mid;
      }
  }
  *scale = lo; // the largest weight found within the level (0: none)
  if (last != lo) PetscCall(fit(lo, &twoJ));
  PetscFunctionReturn(0);
}

} // namespace ifsi
