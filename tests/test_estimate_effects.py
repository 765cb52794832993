#!/usr/bin/python3
"""Effects fitted with E by ifsi estimate (issue 30: tissue support as an estimable parameter, not
only a diagnose candidate; docs/inverse.md "Effects fitted with E"), window mode, 2 ranks, the
paper's pipe (options/pipe2d-paper.opts) on the structured h = 0.2 mesh with an external tissue support
k_s = 4e5 dyn/cm³ on the wall's outer surface (-effects tissue_stiffness):
- the sensitivity gradient of (E, k_s) passes the Taylor test (at E0 = 1e6, -tissue_stiffness_0 2e5);
- same-mesh, noise-free data: E and k_s recovered to 1e-6 from E0 = 1e5, k_s = 0;
- the same with 5 % noise (σ in the file; k_s from the case's own -tissue_stiffness 2e5, the start
  without -tissue_stiffness_0): E and k_s within 3 Laplace std of the truth, χ² near
  1, and the fit without k_s biased by many std (the support is taken for stiffness);
- E in two named regions of the wall (-E_param regions: upstream and downstream of x = 3, 1.0e6
  and 1.6e6) with k_s: Taylor test of the three, noise-free recovery to 1e-6, each within 3 std
  at 5 % noise; a region without its expression, a region holding no cell and cells in no region
  are refused in one line;
- per-instant mode with -effects is refused in one line."""
import json

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true, ks_true = 1.3e6, 4e5
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2]  # (a coarse structured mesh: the suite's budget)
effect = ["-effects", "tissue_stiffness"]

d = outdir("data")
run(base + effect + ["-tissue_stiffness", ks_true, "-output_fields", 0, "-checkpoint_every", 0, "-output_dir", d, "-synthetic_data", f"{d}/noisy.h5", "-noise_level", 0.05, "-noise_seed", 2], ranks=2)


def estimate(data, extra, check_rc=True):
    o = outdir("est")
    rc, so, se = run(base + ["-data", data, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-checkpoint_every", 0, "-output_dir", o, *extra], ranks=2, command="estimate", check=check_rc)
    if not check_rc:
        return rc, se
    if "-taylor_test" in extra:
        return so
    with open(f"{o}/estimate.json") as f:
        j = json.load(f)
    return dict(j["windows"][0], _history=j.get("first_window_history"))


so = estimate(f"{d}/interface.h5", effect + ["-taylor_test", "-window_max_it", 1, "-E0", 1e6, "-tissue_stiffness_0", 2e5])  # (the test only: one iteration of its fit)
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("(E, k_s) Taylor remainder rates:", " ".join(f"{r:.3f}" for r in rates))
check(len(rates) >= 3 and min(rates) > 1.9 and "2 parameters" in so, "window sensitivities of E and k_s: Taylor remainder O(h^2)")

w = estimate(f"{d}/interface.h5", effect)
E, ks = w["theta"]
print(f"noise-free: E = {E:.8e} ({E / E_true - 1:+.1e}), k_s = {ks:.8e} ({ks / ks_true - 1:+.1e})")
check(abs(E / E_true - 1) < 1e-6 and abs(ks / ks_true - 1) < 1e-6, "same-mesh noise-free data: E and k_s recovered to 1e-6")

# (started from the case's own -tissue_stiffness, as an options file written for forward gives it)
w = estimate(f"{d}/noisy.h5", effect + ["-tissue_stiffness", 2e5])
start = (w["_history"] or [[None, None]])[0]
check(start[1] == 2e5, f"k_s's fit starts from the case's -tissue_stiffness when -tissue_stiffness_0 is not given (first iterate {start})")
(E, ks), (sE, sk) = w["theta"], w["theta_std"]
chi2 = w["chi2_per_datum"]
print(f"5 % noise: E = {E:.6e} +- {sE:.3g} ({(E - E_true) / sE:+.2f} std), k_s = {ks:.6e} +- {sk:.3g} ({(ks - ks_true) / sk:+.2f} std), chi2 per datum {chi2:.3f}")
check(abs(E - E_true) < 3 * sE and abs(ks - ks_true) < 3 * sk, "5 % noise: E and k_s within 3 Laplace std of the truth")
check(chi2 is not None and 0.8 < chi2 < 1.25, "5 % noise: chi2 per datum near 1")
w0 = estimate(f"{d}/noisy.h5", [])
print(f"5 % noise, E alone: E = {w0['E']:.6e} +- {w0['laplace_std']:.3g} ({(w0['E'] - E_true) / w0['laplace_std']:+.1f} std)")
check(abs(w0["E"] - E_true) > 10 * w0["laplace_std"], "the fit without k_s takes the support for stiffness (E biased by more than 10 std)")

# regional E and k_s together (the issue's regional fit): the wall upstream of x = 3 and the rest,
# E = 1.0e6 and 1.6e6, with k_s = 4e5
regions = ["-E_param", "regions", "-E_regions", "upstream,downstream", "-E_region_upstream", "x<3", "-E_region_downstream", 1]
truth = [1.0e6, 1.6e6, ks_true]
dr = outdir("data_regions")
run(base + regions + effect + ["-E_values", "1.0e6,1.6e6", "-tissue_stiffness", ks_true, "-output_fields", 0, "-checkpoint_every", 0, "-output_dir", dr, "-synthetic_data", f"{dr}/noisy.h5", "-noise_level", 0.05, "-noise_seed", 5], ranks=2)
so = estimate(f"{dr}/interface.h5", regions + effect + ["-taylor_test", "-window_max_it", 1, "-E0", 1.2e6, "-tissue_stiffness_0", 2e5])
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("(E_upstream, E_downstream, k_s) Taylor remainder rates:", " ".join(f"{r:.3f}" for r in rates))
check(len(rates) >= 3 and min(rates) > 1.9 and "3 parameters" in so, "window sensitivities of two regional E and k_s: Taylor remainder O(h^2)")
w = estimate(f"{dr}/interface.h5", regions + effect)
err = [abs(v / t - 1) for v, t in zip(w["theta"], truth)]
print("regions, noise-free:", ", ".join(f"{n} {v:.6e} ({e:.1e})" for n, v, e in zip(("E_upstream", "E_downstream", "k_s"), w["theta"], err)))
check(max(err) < 1e-6, "regions and k_s, same-mesh noise-free: each recovered to 1e-6")
w = estimate(f"{dr}/noisy.h5", regions + effect)
z = [(v - t) / sd for v, t, sd in zip(w["theta"], truth, w["theta_std"])]
print("regions, 5 % noise:", ", ".join(f"{n} {v:.5e} +- {sd:.3g} ({zz:+.2f} std)" for n, v, sd, zz in zip(("E_upstream", "E_downstream", "k_s"), w["theta"], w["theta_std"], z)), f"chi2 per datum {w['chi2_per_datum']:.3f}")
check(max(abs(x) for x in z) < 3, "regions and k_s, 5 % noise: each within 3 Laplace std of the truth")
for what, extra, msg in (
        ("a region without its expression", ["-E_param", "regions", "-E_regions", "a,b", "-E_region_a", "x<3"], "-E_regions names b: give its region with -E_region_b"),
        ("a region that holds no cell", ["-E_param", "regions", "-E_regions", "a,b", "-E_region_a", 1, "-E_region_b", "x<3"], "-E_region_b holds no wall cell"),
        ("cells in no region", ["-E_param", "regions", "-E_regions", "a", "-E_region_a", "x<3"], "wall cells lie in none of the regions")):
    rc, se = estimate(f"{d}/interface.h5", extra, check_rc=False)
    lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
    check(rc != 0 and len(lines) == 1 and msg in lines[0], f"-E_param regions, {what}: " + (lines[0] if lines else f"rc={rc}"))

rc, se = estimate(f"{d}/interface.h5", effect + ["-estimate_mode", "per-instant"], check_rc=False)
lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
check(rc != 0 and len(lines) == 1 and "fits -effects with E in window mode" in lines[0], "per-instant mode with -effects: refused in one line")
finish()
