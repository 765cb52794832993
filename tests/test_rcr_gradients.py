#!/usr/bin/python3
"""The Windkessel (RCR) outlet in the inverse problem: the flexible 2D pipe (the structured
pipe2d.geo, h = 0.2, L = 1.5, 4 steps of the paper's pressure pulse) with an RCR outlet strong
enough to matter (R_p = 200, C = 1e-6, R_d = 2000: time constant 2 steps, outlet pressure ≈ the
inlet's 2e4 by step 4), 2 ranks, backward Euler and BDF2:
1. `ifsi forward -check_jacobian`: the residual/Jacobian consistency of the step with the
   rank-one Windkessel term Z b bᵀ is at round-off at every step.
2. `ifsi diagnose -effects outlet_resistance -diagnose_taylor_test` on noisy synthetic data made
   with the RCR outlet: the window sensitivities of E and of the outlet resistance R (which acts in
   series with the Windkessel) pass the Taylor test, the remainder falling at rate 2 (within 0.1)
   over the three smallest steps. The sensitivities carry ∂P_c/∂θ from step to step (its
   explicit load in D_s F and its update from ∂Q, including the flux functional's geometric
   part): without ∂P_c in the perturbed state the rates drop to 1.29 (E) and 1.00 (R); without the
   geometric part of ∂Q, R's drops to 1.06 (docs/verification.md §14).
   With a flow-rate inlet instead, diagnose's default candidate list leaves out the inlet pressure
   scale (nothing to scale) and says so, and the others pass through the Taylor test's set-up.
3. `ifsi estimate` per-instant (one-step adjoint: P_c^n is part of the fixed state s^n) and window
   (forward sensitivities) recover E = 1.3e6 from E0 = 1e6 on noise-free data made with the RCR."""
import json
import re

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

case = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0,
        "-mesh_geo_set", "L=1.5", "-T", 4e-3,
        "-bc_outlet_type", "rcr", "-bc_outlet_rcr_Rp", 200, "-bc_outlet_rcr_C", 1e-6, "-bc_outlet_rcr_Rd", 2000]
forward_only = ["-output_fields", 0, "-checkpoint_every", 0]
E = 1.3e6


def taylor_rates(so):
    rates, current = {}, None
    for line in so.splitlines():
        if line.startswith("taylor test of "):
            current = line.split()[3]
            rates[current] = []
        elif line.startswith("taylor ") and "rate" in line and current is not None:
            rates[current].append(float(line.split("rate")[1]))
    return rates


noisy, clean = outdir("rcr-data"), outdir("rcr-data0")
run(case + forward_only + ["-output_dir", noisy, "-synthetic_data", f"{noisy}/m.h5", "-noise_level", 0.05, "-noise_seed", 3], ranks=2)
_, so, _ = run(case + forward_only + ["-output_dir", clean, "-synthetic_data", f"{clean}/m.h5"], ranks=2)
P = [float(x) for x in re.findall(r"^rcr +\d+ .* P = (\S+)", so, re.M)]
print("outlet pressure per step: " + " ".join(f"{p:.4g}" for p in P))
check(len(P) == 4 and P[-1] > 1e4, "the Windkessel's outlet pressure is of the inlet's size by the last step")

for scheme in ("be", "bdf2"):
    _, so, _ = run(case + forward_only + ["-time_scheme", scheme, "-check_jacobian", "-output_dir", outdir("rcr-jac")], ranks=2)
    errs = [float(x) for x in re.findall(r"^step +\d+ +residual/Jacobian consistency (\S+)", so, re.M)]
    print(f"{scheme}: consistency per step " + " ".join(f"{e:.2e}" for e in errs))
    check(len(errs) == 4 and max(errs) < 1e-12, f"{scheme}: residual/Jacobian consistency at round-off with the RCR outlet")
    _, so, _ = run(case + ["-time_scheme", scheme, "-data", f"{noisy}/m.h5", "-effects", "outlet_resistance", "-diagnose_taylor_test",
                           "-output_dir", outdir("rcr-taylor")], ranks=2, command="diagnose")
    rates = taylor_rates(so)
    check(set(rates) == {"E", "R"}, f"{scheme}: Taylor tests of E and R (got {', '.join(rates)})")
    for p in ("E", "R"):
        r = rates.get(p, [])
        print(f"  {scheme} {p}: rates " + " ".join(f"{x:.3f}" for x in r))
        check(len(r) >= 3 and all(abs(x - 2) < 0.1 for x in r[-3:]), f"{scheme}: window sensitivity of {p} through the Windkessel, Taylor remainder at rate 2")

# diagnose's default candidates on a case with a flow-rate inlet: the inlet pressure scale has no
# imposed pressure to scale (it stopped the run before), so it is left out and said so; the rest run
_, so, _ = run(case + ["-time_scheme", "be", "-bc_inlet_type", "flow", "-bc_inlet_flow_value", 20, "-bc_inlet_value", "",
                       "-allow_unused_options", "-stiffness_patches_bins", 1, "-stiffness_patches_sides", 1, "-stiffness_segments", 2,
                       "-data", f"{noisy}/m.h5", "-diagnose_taylor_test", "-output_dir", outdir("rcr-flow-diagnose")],
               ranks=2, command="diagnose")
rates = taylor_rates(so)
print("flow inlet, default candidates: Taylor tests of " + ", ".join(rates))
check("candidate inlet_pressure_scale left out: 'inlet' (-pressure_scale_boundary) is a flow boundary" in so and "s" not in rates and "R" in rates,
      "diagnose's default candidates on a flow inlet: the inlet pressure scale left out with its reason, the outlet resistance kept")

for mode in ("per-instant", "window"):
    d = outdir("rcr-estimate")
    run(case + ["-data", f"{clean}/m.h5", "-estimate_mode", mode, "-E0", 1e6, "-output_dir", d], ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        est = json.load(f)
    e = abs(est["E_mean"] - E) / E
    print(f"estimate {mode}: E = {est['E_mean']:.8e} (relative error {e:.1e})")
    check(e < 1e-6, f"estimate {mode} with the RCR outlet recovers E on noise-free data ({e:.1e})")
finish()
