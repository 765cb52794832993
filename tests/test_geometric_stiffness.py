#!/usr/bin/python3
"""The thick wall's geometric stiffness (-wall_geometric_stiffness; docs/theory.md §4, "A rotation
the linear wall does not resist"), 2 ranks, the 3D tube (options/tube3d.opts, h = 0.3):
1. the rotation it is for: under a pressure held on both ends (1e3 dyn/cm^2, backward Euler,
   dt = 20 ms, the wall ends held axially only, as shipped), the linear wall's rigid rotation about
   the axis grows from round-off by a factor ~6.5 per step (the follower pressure's torque, nothing
   opposing it); with the geometric stiffness it is neutral (its mean tangential displacement stays
   within a factor 2 of its first step's) while the hoop distension stays within 2 %;
2. its kernels: the cell assembler against PetscFE's path (-check_assembly) and the Jacobian
   against the residual (-check_jacobian) at round-off on the tube (BDF2; h = 0.45 and 1 cm long:
   PetscFE's reference path is the cost) and the plane pipe;
3. its E sensitivity (the E piece now moves with the state every step): the window Taylor test's
   remainder at rate 2 on the plane pipe's pulse (the kernels are the same in 2D and 3D)."""
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

TUBE = ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-checkpoint_every", 0]
QUIET = ["-output_fields", 0]
PIPE = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0, "-output_fields", 0, "-checkpoint_every", 0]
GEOM = ["-wall_geometric_stiffness"]


def rotation(geom):
    d = outdir("geom-rotation")
    run(TUBE + QUIET + ["-time_scheme", "be", "-dt", 0.02, "-T", 0.16, "-bc_inlet_value", 1e3, "-bc_outlet_type", "pressure", "-bc_outlet_value", 1e3,
                "-output_dir", d] + (GEOM if geom else []), ranks=2)
    f = read_interface(f"{d}/interface.h5")
    t, X, D = f["times"], f["points"], f["displacement"]
    r = np.hypot(X[:, 1], X[:, 2])  # the tube's axis is x
    e_t = np.stack([0 * r, -X[:, 2] / r, X[:, 1] / r], 1)
    e_r = np.stack([0 * r, X[:, 1] / r, X[:, 2] / r], 1)
    return t, (D * e_t[None]).sum(2).mean(1), (D * e_r[None]).sum(2).mean(1)


t, tan0, rad0 = rotation(False)
_, tan1, rad1 = rotation(True)
print("t/ms              " + " ".join(f"{1e3 * x:9.0f}" for x in t))
print("rotation, linear  " + " ".join(f"{x:9.2e}" for x in tan0))
print("rotation, geometric " + " ".join(f"{x:9.2e}" for x in tan1))
print(f"hoop distension at the end: linear {rad0[-1]:.4e}, geometric {rad1[-1]:.4e} cm")
check(abs(tan0[-1]) > 1e3 * abs(tan0[0]), "the linear wall's rigid rotation grows under the held pressure (the failure the term is for)")
check(abs(tan1[-1]) < 2 * abs(tan1[0]) + 1e-12, "with the geometric stiffness the rotation is neutral: it does not grow")
check(abs(rad1[-1] / rad0[-1] - 1) < 0.02, "the hoop distension moves by less than 2 %")

for name, args in (("tube3d, bdf2", TUBE + QUIET + ["-mesh_h", 0.45, "-mesh_geo_set", "L=1.0", "-time_scheme", "bdf2", "-T", 2e-3]), ("pipe2d, be", PIPE + ["-time_scheme", "be", "-T", 3e-4])):
    _, so, _ = run(args + GEOM + ["-check_assembly", "-check_jacobian", "-output_dir", outdir("geom-check")], ranks=2)
    asm = [max(float(m), float(v)) for m, v in re.findall(r"assembly cell/petscfe relative difference: matrices ([-+0-9.eE]+)\s+vectors ([-+0-9.eE]+)", so)]
    jac = [float(x) for x in re.findall(r"^step +\d+ +residual/Jacobian consistency (\S+)", so, re.M)]
    print(f"{name}: cell/petscfe {max(asm, default=float('nan')):.2e}, residual/Jacobian {max(jac, default=float('nan')):.2e} over {len(jac)} steps")
    check(len(asm) >= 2 and max(asm) < 1e-12, f"{name}: the cell assembler = PetscFE with the geometric stiffness")
    check(len(jac) >= 2 and max(jac) < 1e-11, f"{name}: its Jacobian is its residual's")

dd = outdir("geom-data")
run(PIPE + GEOM + ["-T", 2e-3, "-output_dir", dd, "-synthetic_data", f"{dd}/m.h5", "-noise_level", 0.05, "-noise_seed", 1, "-sample_steps", 5], ranks=2)
_, so, _ = run(PIPE[:-4] + GEOM + ["-T", 2e-3, "-data", f"{dd}/m.h5", "-E0", 1.2e6, "-E_min", 1e4, "-E_max", 1e8, "-estimate_mode", "window",
               "-taylor_test", "-window_max_it", 1, "-output_dir", outdir("geom-taylor")], ranks=2, command="estimate")
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("Taylor rates " + " ".join(f"{x:.3f}" for x in rates))
check(len(rates) >= 3 and all(abs(x - 2) < 0.1 for x in rates[-3:]), "the window sensitivity of E with the geometric stiffness: remainder at rate 2")
finish()
