#!/usr/bin/python3
"""3D straight tube (lumen + wall layer, no ring term): a few steps on 2 ranks show the same
qualitative pulse as the 2D pipe — the wall bulges outward near the inlet first, the bulge is
of the order P R²(1−ν²)/(E h) and it moves downstream; the moved mesh stays valid and the
fluid volume change matches the interface flux up to the O(|Δd|³) term of the 3D volume."""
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
finish()
