#!/usr/bin/python3
"""The cell assembler (the default volume and face assembly, src/mesh/cell_assembler.cpp) against the
PetscFE reference path (DMPlexSNESComputeJacobianFEM/ResidualFEM with the same kernels), on 1
and 2 ranks, backward Euler and BDF2, with every effect of the diagnosis library switched on
(tissue support on wall_outer, wall viscosity, inlet-pressure scale, stiffness segments, outlet
resistance), both physics modules (fluid, thick wall) in plane and axisymmetric form, the open-boundary stabilisations, the
3D tube (with a tissue support on its outer wall), the 3D membrane and an RCR outlet: at every step, M0, r0 and every piece M_i, r_i (and the outlet flux functional) agree to
round-off (-check_assembly prints the largest relative difference of the matrices and vectors).
"""
import re

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

PIPE = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0]
EFFECTS = ["-effects", "tissue_stiffness,tissue_damping,wall_viscosity,inlet_pressure_scale,stiffness_segments,outlet_resistance",
           "-tissue_stiffness", 1e5, "-tissue_damping", 200, "-wall_viscosity", 300, "-inlet_pressure_scale", 0.1,
           "-stiffness_segments_values", "1e5,-2e5", "-outlet_resistance", 30]
TOL = 1e-12  # round-off: the two paths sum the same products in another order


def differences(so):
    rows = re.findall(r"assembly cell/petscfe relative difference: matrices ([-+0-9.eE]+)\s+vectors ([-+0-9.eE]+)", so)
    return [(float(m), float(v)) for m, v in rows]


cases = []
for scheme in ("be", "bdf2"):
    for ranks in (1, 2):
        cases.append((f"pipe {scheme}, all effects, {ranks} rank(s)", PIPE + EFFECTS + ["-time_scheme", scheme, "-T", 4e-4], ranks))
# the tangential-derivative stabilisation (boundary f1/g3 kernels) and a flow that re-enters
cases.append(("pipe, gradient backflow at both ends", PIPE + ["-bc_inlet_backflow", "gradient", "-bc_outlet_backflow", "gradient", "-T", 3e-4], 2))
# the axisymmetric forms (r weight, hoop terms, their own modules) with every effect
cases.append(("axisymmetric tube, all effects", ["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo",
                                                 "-mesh_h", 0.2, "-T", 5e-4] + EFFECTS, 2))
# 3D with a tissue support on the outer wall (the carotid's face terms), the 3D membrane (its
# Robin kernel on the interface), and an RCR outlet (its flux functional and impedance); the
# tubes 1 cm long (half the shipped): PetscFE's reference path is the cost, the kernels the same
cases.append(("tube3d, tissue support", ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-mesh_h", 0.45, "-mesh_geo_set", "L=1.0", "-T", 2e-4, "-dt", 1e-4,
                                         "-effects", "tissue_stiffness,tissue_damping", "-tissue_stiffness", 1e6, "-tissue_damping", 200], 2))
cases.append(("tube3d membrane", ["-options_file", f"{OPTIONS}/tube3d-membrane.opts", "-mesh", f"{MESHES}/tube3d.geo", "-mesh_h", 0.45, "-mesh_geo_set", "wall=0,L=1.0", "-T", 2e-3], 2))
cases.append(("channel, RCR outlet", ["-options_file", f"{OPTIONS}/channel2d-rcr.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-T", 0.1], 1))

for name, args, ranks in cases:
    _, so, _ = run(args + ["-check_assembly", "-output_fields", 0, "-output_dir", outdir("assembly")], ranks=ranks)
    d = differences(so)
    worst_m = max((m for m, _ in d), default=float("nan"))
    worst_v = max((v for _, v in d), default=float("nan"))
    print(f"{name}: {len(d)} steps, max relative difference matrices {worst_m:.2e}, vectors {worst_v:.2e}")
    check(len(d) >= 2, f"{name}: compared at every step")
    check(worst_m < TOL and worst_v < TOL, f"{name}: cell assembler = PetscFE to round-off (< {TOL:g})")
finish()
