#!/usr/bin/python3
"""Every effect of the library (src/fsi/effects.cpp; the list is read from the binary, so an effect
added there without a test value below makes this test fail), under backward Euler and BDF2, on 2
ranks, on a short coarse pipe (the structured pipe2d.geo, h = 0.2, -dm_refine 0, L = 1.5 so that the
pressure wave reaches the outlet within the 4-step window and the outlet resistance acts):
1. `ifsi forward -effects NAME -NAME v -check_jacobian`: the residual/Jacobian consistency
   ‖r(θ; x + δ) − r(θ; x) − M(θ) δ‖ / ‖M(θ) δ‖ of the step system with the effect switched on is at
   roundoff at every step. Correct kernels give 3.0-3.7e-16 on this case; a factor 2 or a sign in
   one effect's Jacobian term only gives 7.7e-5 (2 b b^T for the outlet resistance) to 1.06 (the
   sign of E_v in the wall Jacobian, BDF2). The bound, 1e-12, is far from both.
2. `ifsi diagnose -effects NAME -diagnose_taylor_test` on noisy synthetic data: the window
   sensitivities of E and of each parameter of the effect pass the Taylor test, i.e. the remainder
   J(θ + h s e_i) − J(θ) − h s g_i falls at rate 2 (within 0.1) over the three smallest steps
   (correct: 1.998-2.003). A wrong parameter derivative gives rate 1.00. For the located
   stiffness patches also a run of patches as one combined parameter (the sum of its pieces'
   derivatives, one sensitivity solve: diagnose's located run). A Jacobian-only break is
   invisible here (the forward solve and the sensitivities share M), except the resistance's.
docs/verification.md ("Effects: Jacobian consistency and Taylor tests") lists the breaks that were
made in each effect's terms to see these checks fail."""
import re

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

case = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0,
        "-mesh_geo_set", "L=1.5", "-T", 4e-3]
forward_only = ["-output_fields", 0, "-checkpoint_every", 0]
STEPS = 4
JACOBIAN_TOL = 1e-12

# the value each effect is switched on with (a typical size: its scale in the library)
VALUES = {
    "tissue_stiffness": ["-tissue_stiffness", 1e5],
    "tissue_damping": ["-tissue_damping", 200],
    "wall_viscosity": ["-wall_viscosity", 300],
    "inlet_pressure_scale": ["-inlet_pressure_scale", 0.1],
    "stiffness_segments": ["-stiffness_segments_values", "1e5,2e5"],
    "stiffness_patches": ["-stiffness_patches_values", "1e5,-1e5,2e5,5e4"],  # top, then bottom
    "outlet_resistance": ["-outlet_resistance", 30],
}

# what an effect is made of, for the forward and the diagnose runs alike: 2 bins x 2 sides of
# stiffness patches (the default 12 x 2 would be 24 Taylor tests)
SETUP = {"stiffness_patches": ["-stiffness_patches_bins", 2]}
# parameters the Taylor test has beyond the effect's own: a located effect's run of patches as one
# combined parameter (as diagnose adds a located run), here all the top patches
COMBINED = {"stiffness_patches": ["dE_top[0,1.5]"]}

# the library, from the unknown-effect error
rc, _, se = run(case + forward_only + ["-effects", "no_such_effect", "-output_dir", outdir("effects-list")], ranks=1, check=False)
m = re.search(r"unknown effect 'no_such_effect' in -effects \(([^)]*)\)", se)
library = m.group(1).split("|") if m else []
print("library:", ", ".join(library))
check(rc != 0 and len(library) >= 6, "the library lists its effects (%d)" % len(library))
for name in library:
    check(name in VALUES, f"{name}: has a test value")

# data for the Taylor tests: the plain model with 5 % noise (sigma in the file)
ddir = outdir("effects-data")
run(case + forward_only + ["-output_dir", ddir, "-synthetic_data", f"{ddir}/m.h5", "-noise_level", 0.05, "-noise_seed", 3], ranks=2)


def taylor_rates(so):
    """{parameter: [rates]} from the diagnose Taylor test's output"""
    rates, current = {}, None
    for line in so.splitlines():
        if line.startswith("taylor test of "):
            current = line.split()[3]
            rates[current] = []
        elif line.startswith("taylor ") and "rate" in line and current is not None:
            rates[current].append(float(line.split("rate")[1]))
    return rates


for name in [n for n in library if n in VALUES]:
    for scheme in ("be", "bdf2"):
        tag = f"{name}, {scheme}"
        opts = case + ["-time_scheme", scheme, "-effects", name] + SETUP.get(name, []) + VALUES[name]
        # 1. residual/Jacobian consistency at every step
        _, so, _ = run(opts + forward_only + ["-check_jacobian", "-output_dir", outdir("effects-jac")], ranks=2)
        errs = [float(x) for x in re.findall(r"^step +\d+ +residual/Jacobian consistency (\S+)", so, re.M)]
        params = re.findall(rf"^effect {name}: (\S+) = ", so, re.M)
        print(f"{tag}: parameters {params}; consistency per step " + " ".join(f"{e:.2e}" for e in errs))
        check(len(errs) == STEPS and max(errs) < JACOBIAN_TOL, f"{tag}: residual/Jacobian consistency at roundoff (max {max(errs, default=float('nan')):.2e} < {JACOBIAN_TOL:g})")
        # 2. Taylor test of the window sensitivities of E and of the effect's parameters
        _, so, _ = run(case + ["-time_scheme", scheme, "-data", f"{ddir}/m.h5", "-effects", name, *SETUP.get(name, []), "-diagnose_taylor_test",
                               "-output_dir", outdir("effects-taylor")], ranks=2, command="diagnose")
        rates = taylor_rates(so)
        tested = params + COMBINED.get(name, [])
        check(len(params) >= 1 and set(rates) == {"E", *tested}, f"{tag}: Taylor tests of E and {', '.join(tested)} (got {', '.join(rates)})")
        for p in ["E"] + tested:
            r = rates.get(p, [])
            print(f"  {p}: rates " + " ".join(f"{x:.3f}" for x in r))
            check(len(r) >= 3 and all(abs(x - 2) < 0.1 for x in r[-3:]), f"{tag}: window sensitivity of {p}, Taylor remainder at rate 2")
finish()
