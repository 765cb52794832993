#!/usr/bin/python3
"""Reduced Tables 6.3 and 6.4 (the paper's §6.2.2 aneurysm; scripts/sweep table63|table64 make the
full ones, docs/results.md): the membrane aneurysm on a coarse mesh (h = 0.4), its first 50 ms,
data every 10th step (5 instants) on the same mesh, E piecewise linear (E_a, E_b, E_c) =
(4, 10, 5)e6.
  - 6.3, consistency: from the paper's E0 = 2e7, per-instant Gauss–Newton (the sweeps' mode) and
    one window of all 5 instants recover the three moduli from noise-free data to 1e-5;
  - 6.4, the Prop. 6 term ξ/2 max_i log²(E_i/E_ref), E_ref = E0 = 1e7, on 10 %-noise data: at the
    first instant (the same state history for every fit) what an exact minimiser of J + ξR must
    do — a larger misfit and a smaller R than the unregularised fit, and for ξ = 5 < 50 a larger
    misfit and a smaller R at 50 (a sign error in the term's gradient or Hessian breaks it) — for
    the max at ξ = 5 and for the smooth p-norm form (-reg_log_p 8) at ξ = 5 and 50 (the max at
    ξ = 50 stalls on the iteration limit at its kink, 3 of the first 10 instants: docs/results.md);
    and the estimates move towards E_ref on average over the instants."""
import json
import math

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

case = ["-options_file", f"{OPTIONS}/aneurysm2d-membrane.opts", "-mesh", f"{MESHES}/aneurysm2d-axisymmetric.geo", "-mesh_h", 0.4, "-T", 0.05]
truth = np.array([4e6, 1e7, 5e6])
data = outdir("data")
run(case + ["-output_fields", 0, "-output_dir", data, "-synthetic_data", f"{data}/meas.h5", "-noise_level", "0,0.1",
            "-noise_seed", 1, "-noise_scale", "global", "-sample_steps", 10], ranks=2)
gn = ["-estimate_mode", "window", "-window_instants", 1, "-estimate_variable", "log", "-E_min", 1e3, "-E_max", 1e9]


def estimate(name, opts):
    d = outdir(name)
    run(case + gn + opts + ["-output_dir", d], ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        return json.load(f)["windows"]


# 6.3: noise-free data, from E0 = 2e7
for name, extra in (("instant-gn", []), ("window", ["-window_instants", 0])):
    w = estimate(f"t63-{name}", ["-data", f"{data}/meas_P0_s1.h5", "-E0", 2e7] + extra)
    err = max(np.max(np.abs(np.array(r["theta"]) / truth - 1)) for r in w)
    print(f"6.3 noise-free, {name}: {len(w)} fit(s), max relative error of (E_a, E_b, E_c) {err:.1e}")
    check(len(w) == (5 if name == "instant-gn" else 1) and err < 1e-5, f"6.3 noise-free, {name}: the three moduli recovered from E0 = 2e7 (to 1e-5)")

# 6.4: 10 % noise, E0 = E_ref = 1e7; R = max_i l_i² (Prop. 6) or (Σ|l_i|^8)^{1/4}, l = log(E/E_ref)
noisy = ["-data", f"{data}/meas_P0.1_s1.h5", "-E0", 1e7, "-reg_E_ref", 1e7]
ell = lambda th: [abs(math.log(t / 1e7)) for t in th]
R = {"max": lambda th: max(ell(th)) ** 2, "p8": lambda th: sum(l ** 8 for l in ell(th)) ** 0.25}
runs = {"none": estimate("t64-none", noisy)}
for form, xi in (("max", 5), ("p8", 5), ("p8", 50)):
    runs[(form, xi)] = estimate(f"t64-{form}-xi{xi}", noisy + ["-reg_log", xi] + (["-reg_log_p", 8] if form == "p8" else []))
J0, th0 = runs["none"][0]["J"], runs["none"][0]["theta"]
for (form, xi), w in ((k, v) for k, v in runs.items() if k != "none"):
    J, th = w[0]["J"], w[0]["theta"]
    print(f"6.4 first instant, {form}, xi = {xi}: misfit {J:.6f} (unregularised {J0:.6f}), R {R[form](th):.5f} (at the unregularised fit {R[form](th0):.5f}), converged {w[0]['converged']}")
    check(J > J0 and R[form](th) < R[form](th0), f"6.4 first instant, {form}, xi = {xi}: a larger misfit and a smaller term than the unregularised fit")
a, b = runs[("p8", 5)][0], runs[("p8", 50)][0]
check(b["J"] > a["J"] and R["p8"](b["theta"]) < R["p8"](a["theta"]), "6.4 first instant, p-norm: xi = 50 against 5, a larger misfit and a smaller term")
mean_l = {k: np.mean([max(ell(r["theta"])) for r in w]) for k, w in runs.items()}
print("6.4 mean over the instants of max |log(E_i/E_ref)|: " + ", ".join(f"{k}: {v:.4f}" for k, v in mean_l.items()))
check(mean_l["none"] > mean_l[("p8", 5)] > mean_l[("p8", 50)], "6.4: the estimates move towards E_ref as xi grows (mean over the instants)")
finish()
