#!/usr/bin/python3
"""Flow-rate inlet (-bc_<name>_type flow) in 3D and under -axisymmetric, rigid tubes (interface at
no-slip), Stokes flow with ρ = 1e-3 (quasi-steady), an RCR outlet that measures the flux with the
step system's flux functional Q = ∫ u_h·n ds (2π ∫ u_h·n r dr), 2 ranks, 2 steps each:
1. 3D tube (meshes/tube3d.geo, h = 0.3, a faceted circle): the imposed flux reaches the outlet
   equal to Q to round-off, with the inlet listed before and after the no-slip interface (the
   profile vanishes on the rim's nodes, so the order of the two essential conditions does not
   matter; before the rim was zeroed, the rim's edge midpoints carried 0.6 % of the flux, which
   the interface's no-slip removed).
2. Axisymmetric tube (meshes/tube2d-axisymmetric.geo, L = 1, h = 0.1): Q to round-off, the
   velocity is Poiseuille's 2Q/(πR²)(1 − r²/R²) and the pressure falls by 8μLQ/(πR⁴) from the
   Windkessel's P at the outlet (the physical flux 2π ∫ u r dr, not ∫ u r dr).
"""
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_fields, run

RCR = re.compile(r"^rcr +(\d+) +t = (\S+) +outlet +Q = (\S+) +P_c = (\S+) +P = (\S+)", re.M)
Q0, mu = 0.7, 1.0
common = ["-rho_f", 1e-3, "-mu", mu, "-convection", 0, "-moving_mesh", 0, "-time_scheme", "be", "-dt", 0.05, "-T", 0.1,
          "-bc_inlet_type", "flow", "-bc_inlet_flow_value", Q0, "-bc_inlet_value", "",
          "-bc_interface_type", "noslip", "-bc_outlet_type", "rcr", "-bc_outlet_rcr_Rp", 10, "-bc_outlet_rcr_C", 0.01,
          "-bc_outlet_rcr_Rd", 100, "-bc_outlet_backflow", "none", "-output_every", 100, "-allow_unused_options"]


def forward(opts):
    out = outdir("flow-inlet")
    _, so, _ = run(opts + common + ["-output_dir", out], ranks=2)
    return out, np.array([[float(x) for x in m[1:]] for m in RCR.findall(so)])


for order in ("inlet,outlet,interface,wall_ends", "interface,wall_ends,inlet,outlet"):
    _, h = forward(["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-bc_list", order])
    e = np.max(np.abs(h[:, 1] - Q0)) / Q0 if len(h) == 2 else np.inf
    print(f"3D tube, -bc_list {order}: outlet flux {', '.join(f'{q:.12f}' for q in h[:, 1])} (Q = {Q0}), relative error {e:.1e}")
    check(e < 1e-10, f"3D, -bc_list {order}: the imposed flux Q reaches the outlet to round-off")

R, L = 0.5, 1.0
out, h = forward(["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", 0.1,
                  "-mesh_geo_set", f"L={L}", "-bc_list", "axis,inlet,outlet,interface", "-bc_inlet_backflow", "none",
                  "-bc_outlet_fix_components", 1, "-bdf_restart_times", 1])
e = np.max(np.abs(h[:, 1] - Q0)) / Q0 if len(h) == 2 else np.inf
f = read_fields(f"{out}/fields.h5")
X, p, u = f["X"], f["pressure_scalar"], f["velocity_vector"]
fl = X[:, 1] <= R + 1e-12
outl, inl = fl & (np.abs(X[:, 0] - L) < 1e-9), fl & (np.abs(X[:, 0]) < 1e-9)
P = h[-1, 3]
ep = max(np.max(np.abs(p[outl] - P)), np.max(np.abs(p[inl] - P - 8 * mu * L * Q0 / (np.pi * R**4)))) / P
umax = 2 * Q0 / (np.pi * R**2)
eu = np.max(np.abs(u[fl, 0] - umax * (1 - X[fl, 1] ** 2 / R**2))) / umax
print(f"axisymmetric tube: outlet flux error {e:.1e}; pressure against P + Poiseuille drop {ep:.1e}; velocity against Poiseuille {eu:.1e}")
check(e < 1e-10, "axisymmetric: the imposed flux 2 pi int u r dr = Q reaches the outlet to round-off")
check(ep < 1e-6 and eu < 1e-6, "axisymmetric: Poiseuille velocity and pressure drop 8 mu L Q/(pi R^4) from the Windkessel's P")
finish()
