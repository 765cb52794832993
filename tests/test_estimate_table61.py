#!/usr/bin/python3
"""Reduced Tables 6.1–6.2 (the paper's §6.2.1: the membrane tube, per-instant mode, backward Euler
at Δt = 1 ms, the first 10 ms; options/tube2d-axisymmetric-membrane.opts), 2 ranks:
- noise-free data on the inversion's own mesh (a consistency check): from E_guess = 1e4 and 1e8
  every instant converges and E comes back to < 1e-6; the first instant's state solves are
  reported (the paper's Table 6.1: 8 and 6 on average); `-estimate_cold_start` (every instant
  from E_guess) gives the same estimates at more solves per instant;
- one realisation of P = 0.1 noise (M = max |η| in space and time) on data from the mesh refined
  once: the time-averaged E within 2 % of 1.3e6 (the paper: 1.302 ± 0.027e6 over 10), the same
  from E0 = 1e7 and 1e5 (Table 6.2's two rows, run to the gradient tolerance: -estimate_stop_std 0),
  and the default statistical stop within 0.1 of the mean Laplace std of that. The full tables: scripts/sweep table61, table62
  (docs/results.md).
"""
import json

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E = 1.3e6
CASE = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric-membrane.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-time_scheme", "be", "-dt", 1e-3, "-T", 1e-2]


def estimate(data, E0, extra=()):
    out = outdir("est61")
    run(CASE + ["-per_instant_horizon", 1, "-data", data, "-E0", E0, "-E_min", 1e3, "-E_max", 1e9, "-output_dir", out, *extra], ranks=2, command="estimate")
    with open(f"{out}/estimate.json") as f:
        return json.load(f)


same = outdir("d61")
run(CASE + ["-output_fields", 0, "-output_dir", same], ranks=2)
for E0 in (1e4, 1e8):
    j = estimate(f"{same}/interface.h5", E0)
    inst = j["instants"]
    err = max(abs(i["E"] / E - 1) for i in inst)
    print(f"E_guess = {E0:g}: first instant {inst[0]['state_solves']} state / {inst[0]['adjoint_solves']} adjoint solves, {inst[0]['iterations']} iterations; max |E/E_true - 1| = {err:.1e}")
    check(all(i["converged"] for i in inst) and err < 1e-6, f"E_guess = {E0:g}: every instant converged, E to {err:.1e}")

# -estimate_cold_start (every instant from E_guess, the paper's Table 6.1 counts): the same
# estimates as the warm-started run, each later instant at least as dear as the warm one
warm, cold = estimate(f"{same}/interface.h5", 1e4)["instants"], estimate(f"{same}/interface.h5", 1e4, ["-estimate_cold_start"])["instants"]
dE = max(abs(c["E"] / w["E"] - 1) for w, c in zip(warm, cold))
sw, sc = [i["state_solves"] for i in warm[1:]], [i["state_solves"] for i in cold[1:]]
print(f"cold start from 1e4: state solves per later instant {sum(sc) / len(sc):.1f} (warm {sum(sw) / len(sw):.1f}); max |E_cold/E_warm - 1| = {dE:.1e}")
check(dE < 1e-6 and all(c >= w for w, c in zip(sw, sc)) and sum(sc) > sum(sw), "cold start: the warm-started estimates, every later instant fitted from E_guess (more solves)")

noisy = outdir("d61n")
run(CASE + ["-dm_refine", 1, "-output_fields", 0, "-output_dir", noisy, "-synthetic_data", f"{noisy}/m.h5", "-noise_level", 0.1, "-noise_scale", "global", "-noise_seed", 1], ranks=2)
means = {}
for E0 in (1e7, 1e5): # the paper's Table 6.2: fits run to the gradient tolerance (the statistical stop off)
    j = estimate(f"{noisy}/m.h5", E0, ["-estimate_stop_std", 0])
    means[E0] = j["E_mean"]
    print(f"P = 0.1, E0 = {E0:g}: mean E over {len(j['instants'])} instants = {j['E_mean']:.5e} ({j['E_mean'] / E - 1:+.2%})")
check(abs(means[1e7] / E - 1) < 0.02, f"P = 0.1: E within 2 % ({means[1e7] / E - 1:+.2%})")
check(abs(means[1e7] / means[1e5] - 1) < 1e-6, "P = 0.1: the same estimate from E0 = 1e7 and 1e5")
# the default stop (a Gauss-Newton step below 0.1 of the Laplace std) costs at most that fraction
j = estimate(f"{noisy}/m.h5", 1e5)
s_mean = sum(i["laplace_std"] for i in j["instants"]) / len(j["instants"])
print(f"P = 0.1, E0 = 1e5, the default stop: mean E {j['E_mean']:.5e}, {abs(j['E_mean'] - means[1e5]) / s_mean:.3f} Laplace stds from the converged fit")
check(abs(j["E_mean"] - means[1e5]) <= 0.1 * s_mean, "P = 0.1: the statistical stop moves the mean E by at most 0.1 of its Laplace std")
finish()
