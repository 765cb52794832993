#!/usr/bin/python3
"""The outlet-resistance effect (traction −R Q n, a nonlocal rank-one piece of the step system) in
`ifsi diagnose`, 2 ranks, on a coarse pipe (h = 0.2) over 20 ms: the pressure wave reaches the
outlet after ≈ 15 ms, and before that R has nothing to act on.
1. Taylor test of the window sensitivities of E and R (-diagnose_taylor_test): the remainder
   J(θ + h δ) − J(θ) − h ∇J·δ falls at rate 2 (1.5 → 1 when the flux functional's dependence on
   the moving outlet is left out of the sensitivities).
2. A hidden resistance R = 30 (data on the refined mesh, 5 % noise): named first against the whole
   library, final misfit at the noise level, R recovered, and the E error much smaller than the
   E-only fit's (the factor is printed and must exceed 5).
"""

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_report, run

E_true, R_true = 1.3e6, 30.0
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", "0.2", "-T", "2e-2"]


d = outdir("res-data")
run(base + ["-dm_refine", 1, "-output_fields", 0, "-output_dir", d, "-synthetic_data", f"{d}/m.h5", "-noise_level", 0.05, "-noise_seed", 3,
            "-effects", "outlet_resistance", "-outlet_resistance", R_true], ranks=2)

# --- 1. Taylor test of the sensitivities
_, so, _ = run(base + ["-data", f"{d}/m.h5", "-effects", "outlet_resistance", "-diagnose_taylor_test", "-output_dir", outdir("res-taylor")], ranks=2, command="diagnose")
rates, current = {}, None
for line in so.splitlines():
    if line.startswith("taylor test of "):
        current = line.split()[3]
        rates[current] = []
    elif line.startswith("taylor ") and "rate" in line:
        rates[current].append(float(line.split("rate")[1]))
for name in ("E", "R"):
    r = rates.get(name, [])
    print(f"Taylor rates of {name}: " + " ".join(f"{x:.3f}" for x in r))
    check(len(r) >= 3 and min(r[-3:]) > 1.9, f"window sensitivity of {name}: Taylor remainder at rate 2")

# --- 2. hidden resistance
out = outdir("res-diag")
_, so, _ = run(base + ["-data", f"{d}/m.h5", "-diagnose_defect", "h", "-diagnose_plots", 0, "-output_dir", out], ranks=2, command="diagnose")
rep = read_report(out)
first, last = rep["rounds"][0], rep["rounds"][-1]
value = lambda rd, n: next(q["value"] for q in rd["parameters"] if q["name"] == n)
check(rep["effects_added"][:1] == ["outlet_resistance"], f"hidden outlet resistance named first (added {rep['effects_added']})")
check(last["misfit"]["p_value"] > 0.01, f"after adding it the misfit is at the noise level (chi2/dof {first['misfit']['chi2_per_dof']:.3f} -> {last['misfit']['chi2_per_dof']:.4f})")
R_fit = value(last, "R") if "outlet_resistance" in rep["effects_added"] else float("nan")
check(abs(R_fit / R_true - 1) < 0.1, f"R recovered: {R_fit:.4g} (true {R_true})")
err0, err1 = abs(value(first, "E") / E_true - 1), abs(value(last, "E") / E_true - 1)
check(err1 * 5 < err0, f"E error {100 * err0:.2f} % (E only) -> {100 * err1:.3f} % with the resistance: factor {err0 / max(err1, 1e-12):.0f} (> 5)")
finish()
