#!/usr/bin/python3
"""Per-instant estimation with the shipped options (options/pipe2d.opts: BDF2, dt = 0.1 ms) from
the initial guesses of the paper's Table 5.1 and beyond (E0 = 1e4 ... 1e8), reduced: the
structured h = 0.1 mesh, the first 2 ms (20 instants), 2 ranks.
- noise-free data of the same mesh and dt at every step: E recovered to 1e-6 at every instant from
  every E0, every instant converged (the first instants' data are tiny: a gradient tolerance
  scaled by them alone stopped E0 = 1e4 at t = 0.1 ms on DIVERGED_MAXITS, issue 16);
- 5 % noise: every instant converged and the estimates do not depend on E0 (one optimum);
- an iteration limit that cannot be met does not abort the run: the best iterate is kept with
  converged = false in estimate.json and a warning."""
import json

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true = 1.3e6
case = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.1, "-dm_refine", 0, "-T", 2e-3]
bounds = ["-E_min", 1e3, "-E_max", 1e9]


def estimate(args):
    return run(case + bounds + ["-per_instant_horizon", 1] + args, ranks=2, command="estimate")[1]  # the paper's Problem 2 (the default fits 3 instants)


def instants(out):
    with open(f"{out}/estimate.json") as f:
        return json.load(f)["instants"]


d = outdir("t51")
run(case + ["-output_fields", 0, "-output_dir", d, "-synthetic_data", f"{d}/noisy.h5", "-noise_level", 0.05, "-noise_seed", 3], ranks=2)
clean, noisy = f"{d}/interface.h5", f"{d}/noisy.h5"

for E0 in (1e4, 1e5, 1e6, 1e7, 1e8):
    out = outdir("t51-est")
    so = estimate(["-data", clean, "-E0", E0, "-output_dir", out])
    rec = instants(out)
    err = max(abs(r["E"] / E_true - 1) for r in rec)
    its = [r["iterations"] for r in rec]
    print(f"noise-free, E0 = {E0:g}: max rel. error {err:.2e} over {len(rec)} instants; iterations {its[:3]}... (first instant {its[0]}, total {sum(its)})")
    check(len(rec) == 20 and all(r["converged"] for r in rec) and "WARNING" not in so, f"E0 = {E0:g}: every instant converged")
    check(err < 1e-6, f"E0 = {E0:g}: E recovered to 1e-6 at every instant")

fits = {}
for E0 in (1e4, 1e8): # run to the gradient tolerance (the statistical stop off): the optimum's independence of E0
    out = outdir("t51-noisy")
    estimate(["-data", noisy, "-E0", E0, "-estimate_stop_std", 0, "-output_dir", out])
    fits[E0] = instants(out)
    mean = sum(r["E"] for r in fits[E0]) / len(fits[E0])
    print(f"5 % noise, E0 = {E0:g}: mean E {mean:.6e} ({100 * (mean / E_true - 1):+.3f} %), iterations {[r['iterations'] for r in fits[E0]][:5]}...")
    check(all(r["converged"] for r in fits[E0]), f"5 % noise, E0 = {E0:g}: every instant converged")
spread = max(abs(a["E"] / b["E"] - 1) for a, b in zip(fits[1e4], fits[1e8]))
print(f"5 % noise: largest relative difference between the E0 = 1e4 and 1e8 estimates over the instants {spread:.2e}")
check(spread < 1e-6, "5 % noise: the per-instant estimates do not depend on E0")
out = outdir("t51-stop")
estimate(["-data", noisy, "-E0", 1e4, "-output_dir", out])
rule = instants(out)
# the rule bounds each fit from its start state; later instants inherit the earlier differences
# through the feedback gain (here up to 3: the drifting sequence of docs/inverse.md), the mean does not
diff = [(a["E"] - b["E"]) / b["laplace_std"] for a, b in zip(rule, fits[1e4])]
s_mean = sum(b["laplace_std"] for b in fits[1e4]) / len(fits[1e4])
d_mean = abs(sum(a["E"] for a in rule) - sum(b["E"] for b in fits[1e4])) / len(rule) / s_mean
ss = [sum(r["state_solves"] for r in x) for x in (rule, fits[1e4])]
print(f"5 % noise, E0 = 1e4, the default stop: state solves {ss[0]} (converged fit {ss[1]}); first instant {diff[0]:+.3f}, largest {max(diff, key=abs):+.3f} Laplace stds, mean E {d_mean:.4f} of the mean Laplace std from the converged fit")
check(len(rule) == 20 and abs(diff[0]) <= 0.1 and d_mean <= 0.1, "5 % noise: the statistical stop moves the first instant's E and the mean E by at most 0.1 of the Laplace std")

# an unreachable iteration limit: a warning and the best iterate, not an abort
out = outdir("t51-maxit")
so = estimate(["-data", clean, "-E0", 1e4, "-inv_tao_max_it", 3, "-output_dir", out])
rec = instants(out)
first = rec[0]
print(f"-inv_tao_max_it 3 from E0 = 1e4: first instant E = {first['E']:.6e}, converged {first['converged']}, stop '{first['stop']}'")
check(not first["converged"] and "MAXITS" in first["stop"] and "WARNING" in so, "iteration limit: converged false, why, and a warning")
check(1e4 < first["E"] < 1e9 and abs(first["J"]) >= 0, "iteration limit: the best iterate is reported")
check(len(rec) == 20, "iteration limit: the run goes on to the last instant")
finish()
