#!/usr/bin/python3
"""3D straight tube (lumen + wall layer, no ring term): a few steps on 2 ranks show the same
qualitative pulse as the 2D pipe — the wall bulges outward near the inlet first, the bulge is
of the order P R²(1−ν²)/(E h) and it moves downstream; the moved mesh stays valid and the
fluid volume change matches the interface flux up to the O(|Δd|³) term of the 3D volume.
Against the axisymmetric model of the same tube (-axisymmetric, h = 0.1, the same boundary
conditions and steps): the radial interface displacement at z = 1 agrees within 10 % at t = 2, 3 ms
(measured 7.8 %, 5.4 % at the 3D h = 0.3; 1.2–0.8 % at h = 0.15 and 0.3–0.1 % at h = 0.1:
docs/verification.md §13).
The membrane wall on the 3D tube (options/tube3d-membrane.opts: the lumen alone, β from the
curvatures of the triangulated Σ) gives the cylinder's β = h_s/((1−ν²)R²) on every face to 1e-3
(measured 4.2e-4; +0.07 … +1.2 % on an unstructured Σ at h = 0.15, checked to 3 %) and its radial displacement at z = 1 is within 6 % of the axisymmetric membrane's at t = 1, 2, 3 ms
(measured −3.8, −4.8, −4.1 % at the 3D h = 0.3; −1.8, −1.4, −1.1 % at h = 0.15)."""
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

out = outdir("tube")
_, so, _ = run(["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-T", 0.003,
                "-monitor_geometry", "-output_fields", 0, "-output_dir", out], ranks=2)
d = read_interface(f"{out}/interface.h5")
P, N, t, D = d["points"], d["normals"], d["times"], d["displacement"]
r = np.linalg.norm(P[:, 1:], axis=1)
radial = np.einsum("ij,ij->i", N[:, 1:], P[:, 1:] / r[:, None])
# vertices lie on r = 0.5, P2 edge midpoints on the chords just inside it
check(r.max() < 0.5 + 1e-9 and r.min() > 0.48 and radial.min() > 0.9, f"interface nodes at r in [{r.min():.3f}, {r.max():.3f}], normals radial (min n.e_r = {radial.min():.3f})")
L = P[:, 0].max()
near, far = P[:, 0] < 0.25 * L, P[:, 0] > 0.75 * L
front = []  # furthest x where the bulge exceeds half its maximum: the pulse front
for k in range(len(t)):
    s = np.einsum("ij,ij->i", D[k], N)
    front.append(P[s > 0.5 * s.max(), 0].max())
    print(f"t = {t[k]:.4f}: mean eta_n inlet quarter {s[near].mean():.3e}, outlet quarter {s[far].mean():.3e}, "
          f"max {s.max():.3e}, half-maximum front at x = {front[-1]:.2f}")
s0 = np.einsum("ij,ij->i", D[0], N)
check(s0[near].min() > 0 and s0[near].mean() > 5 * abs(s0[far].mean()), "first step: wall bulges outward at the inlet, not yet at the outlet")
smax = max(np.einsum("ij,ij->i", D[k], N).max() for k in range(len(t)))
check(5e-3 < smax < 8e-2, f"peak bulge {smax:.3e} cm of the order P R^2(1-nu^2)/(E h) = 3.5e-2 cm")
check(all(b > a for a, b in zip(front, front[1:])), "the pulse front moves downstream")
num = r"([-+0-9.eE]+)"
geo = [tuple(map(float, re.search(rf"dV = {num}\s+interface flux = {num}\s+mismatch = {num}\s+inverted = {num}", l).groups()))
       for l in so.splitlines() if l.startswith("geometry")]
dvmax = max(abs(g[0]) for g in geo)
mis = max(abs(g[2]) for g in geo)
print(f"3D geometry: max |dV| {dvmax:.3e}, max |dV - flux| {mis:.3e}, inverted {max(g[3] for g in geo):.1e}")
check(max(g[3] for g in geo) == 0.0, "no inverted fluid cells")
check(mis < 1e-3 * dvmax, "volume change matches the interface flux (3D: up to the cubic term)")

# the axisymmetric model of the same tube (tube3d.opts' conditions: velocity backflow at both sections)
ax = outdir("tube-axi")
run(["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", 0.1, "-mesh_geo_set", "L=2",
     "-time_scheme", "be", "-dt", 1e-3, "-T", 0.003, "-bc_inlet_value", "2e4*(t<=0.005)", "-bc_list", "axis,inlet,outlet,wall_ends",
     "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0, "-bc_inlet_backflow", "velocity", "-bc_outlet_backflow", "velocity",
     "-output_fields", 0, "-output_dir", ax], ranks=2)
a = read_interface(f"{ax}/interface.h5")
sel3 = np.abs(P[:, 0] - 1.0) < 0.02
ur3 = np.mean(np.sum(D[:, sel3, 1:] * P[None, sel3, 1:], axis=2) / r[None, sel3], axis=1)
sela = np.abs(a["points"][:, 0] - 1.0) < 1e-6
ura = np.mean(a["displacement"][:, sela, 1], axis=1)
rel = [ur3[k] / ura[k] - 1 for k in range(len(t)) if t[k] > 1.5e-3]
print("3D vs axisymmetric, radial displacement at z = 1, t = 2, 3 ms: " + ", ".join(f"{x:+.2%}" for x in rel))
check(len(rel) == 2 and max(abs(x) for x in rel) < 0.10, "3D tube within 10 % of its axisymmetric model at z = 1 (t >= 2 ms)")

# the membrane wall on the 3D tube against the axisymmetric membrane of the same tube (L = 2, backward Euler)
m3 = outdir("tube-membrane")
_, so, _ = run(["-options_file", f"{OPTIONS}/tube3d-membrane.opts", "-mesh", f"{MESHES}/tube3d.geo", "-T", 0.003,
                "-output_fields", 0, "-output_dir", m3], ranks=2)
b = [float(x) for x in re.search(r"beta in \[([-+0-9.eE]+), ([-+0-9.eE]+)\]", so).groups()]
b0 = 0.1 / ((1 - 0.3 ** 2) * 0.5 ** 2)
check(max(abs(x / b0 - 1) for x in b) < 1e-3, f"3D membrane: beta in [{b[0]:.6g}, {b[1]:.6g}] on the cylinder, h/((1-nu^2) R^2) = {b0:.6g} (to 1e-3)")
# the same tube's Σ meshed unstructured (gmsh's OCC cylinder, h = 0.15): the curvature fit on an irregular mesh
_, so, _ = run(["-options_file", f"{OPTIONS}/tube3d-membrane.opts", "-mesh", f"{MESHES}/tube3d.geo", "-mesh_geo_set", "wall=0,structured=0",
                "-mesh_h", 0.15, "-T", 0.001, "-output_fields", 0, "-output_dir", outdir("tube-membrane-unstructured")], ranks=2)
b = [float(x) for x in re.search(r"beta in \[([-+0-9.eE]+), ([-+0-9.eE]+)\]", so).groups()]
check(max(abs(x / b0 - 1) for x in b) < 0.03, f"3D membrane, unstructured Sigma: beta in [{b[0]:.6g}, {b[1]:.6g}], within 3 % of {b0:.6g}")
ma = outdir("tube-membrane-axi")
run(["-options_file", f"{OPTIONS}/tube2d-axisymmetric-membrane.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_geo_set", "wall=0,L=2",
     "-time_scheme", "be", "-dt", 1e-3, "-T", 0.003, "-bc_inlet_value", "2e4*(t<=0.005)", "-bc_inlet_backflow", "velocity",
     "-bc_inlet_backflow_normal_beta", 0, "-output_fields", 0, "-output_dir", ma], ranks=2)
d3, da = read_interface(f"{m3}/interface.h5"), read_interface(f"{ma}/interface.h5")
P3 = d3["points"]
r3 = np.linalg.norm(P3[:, 1:], axis=1)
s3 = np.abs(P3[:, 0] - 1.0) < 0.02
u3 = np.mean(np.sum(d3["displacement"][:, s3, 1:] * P3[None, s3, 1:], axis=2) / r3[None, s3], axis=1)
sa = np.abs(da["points"][:, 0] - 1.0) < 1e-6
ua = np.mean(da["displacement"][:, sa, 1], axis=1)
rel = [u3[k] / ua[k] - 1 for k in range(len(ua))]
print("3D vs axisymmetric membrane, radial displacement at z = 1, t = 1, 2, 3 ms: " + ", ".join(f"{x:+.2%}" for x in rel))
check(len(rel) == 3 and max(abs(x) for x in rel) < 0.06, "3D membrane tube within 6 % of the axisymmetric membrane at z = 1")
finish()
