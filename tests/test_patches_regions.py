#!/usr/bin/python3
"""Stiffness patches along each region's own axis (-stiffness_patches_regions, 3D; issue 30 item 3:
a located stiffer region as sectors x axial bins along each branch's centreline), 2 ranks, the 3D
tube (R 0.3, wall 0.06, 2.4 cm, h = 0.45: 6 layers of 0.4 cm along x), two regions "x<1.2" and the
rest, forward runs with every patch's dE set:
1. on the straight tube the regions' patches (2 regions x 4 sectors x 3 bins) are the mesh axis's
   (4 sectors x 6 bins along x): each region's axis is x from the inlet, its bins the same 0.4 cm
   layers, its sectors the same quadrants: the same solution to round-off;
2. on the tube turned by an arbitrary rotation Q (the mesh rotated, every boundary condition
   invariant: ends held in all components), the regions' patches (1 sector, 3 bins) give the
   straight tube's axis patches' solution rotated (Q^T eta(Q X) = eta(X)): the principal axis,
   its orientation from the inlet and its extent found from the cells alone; the printed axes are
   Q e_x and the lengths 1.2;
   the straight frames turned by Q and given (-stiffness_patches_frame_<name>) give, with 4
   sectors, the straight tube's 4-sector axis patches' solution turned;
3. bad input: regions on a 2D mesh, a region about as wide as it is long, -stiffness_patches_axis
   beside regions, a region without its -E_region_<name>, a non-finite region expression, a given
   frame whose axes are not orthonormal;
4. diagnose on a plaque (E x2 on one sector of the far region, 0.4 < s < 0.8; data of the same mesh,
   2 % noise: the scan's and the report's consistency): named in round 1 on that lane and those
   bins, along the far region's axis, then the misfit at the noise level and dE, E within 3 std.
The accuracy run (data of the refined mesh) is in docs/diagnose.md."""
import os
import re
import subprocess

import numpy as np

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, read_report, run

work = outdir("patch-regions")
GEO = ["-setnumber", "R", "0.3", "-setnumber", "hs", "0.06", "-setnumber", "L", "2.4", "-setnumber", "h", "0.45"]
straight = os.path.join(work, "tube.msh")
subprocess.run(["gmsh", "-3", "-v", "0", "-format", "msh41"] + GEO + [f"{MESHES}/tube3d.geo", "-o", straight], check=True)

# a rotation about an arbitrary axis through the inlet's centre (the origin)
ax = np.array([0.3, -0.5, 0.8])
ax /= np.linalg.norm(ax)
th = 0.9
K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
Q = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
turned = os.path.join(work, "tube_turned.msh")
import gmsh  # noqa: E402

gmsh.initialize(["t", "-nopopup"], readConfigFiles=False)
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(straight)
tags, xyz, _ = gmsh.model.mesh.getNodes()  # (gmsh 4.8 has no mesh.affineTransform)
for t, x in zip(tags, (xyz.reshape(-1, 3) @ Q.T)):
    gmsh.model.mesh.setNode(int(t), list(x), [])
gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
gmsh.write(turned)
gmsh.finalize()

# every boundary condition invariant under the rotation: the pressure pulse on the inlet, the outlet
# free, the wall ends and the ALE ends held in every component
CASE = ["-options_file", f"{OPTIONS}/tube3d.opts", "-T", 2e-3, "-output_fields", 0, "-checkpoint_every", 0,
        "-bc_wall_ends_components", "0,1,2", "-ale_bc_inlet_components", "0,1,2", "-ale_bc_outlet_components", "0,1,2", "-effects", "stiffness_patches"]
rng = np.random.default_rng(7)
dE = rng.uniform(-0.5, 1.5, size=(4, 6)) * 1.3e6  # [sector, bin along x]: the plaque map of the axis patches


def values(a):
    return ",".join(f"{v:.6e}" for v in np.ravel(a))


def forward(mesh, extra, name):
    d = outdir(name)
    _, so, _ = run(CASE + ["-mesh", mesh, "-output_dir", d] + extra, ranks=2)
    return read_interface(f"{d}/interface.h5"), so


def regions(first, S):
    return ["-stiffness_patches_regions", "near,far", "-E_region_near", first, "-E_region_far", "1", "-stiffness_patches_bins", 3, "-stiffness_patches_sides", S]


# 1. the straight tube: the axis's 4 x 6 patches against the regions' 2 x 4 x 3 (region, sector, bin)
ref, _ = forward(straight, ["-stiffness_patches_bins", 6, "-stiffness_patches_sides", 4, "-stiffness_patches_values", values(dE)], "axis")
by_region = np.stack([dE[:, :3], dE[:, 3:]])  # [region, sector, bin]
reg, so = forward(straight, regions("x<1.2", 4) + ["-stiffness_patches_values", values(by_region)], "regions")
AXES = r"stiffness patches along region (\w+): from \(([^)]*)\) along \(([^)]*)\), length ([^,]+),"


def axes(so):
    """each region's (origin, direction, length) as printed"""
    return [(np.array([float(v) for v in o.split(",")]), np.array([float(v) for v in a.split(",")]), float(n)) for _, o, a, n in re.findall(AXES, so)]


ax_straight = axes(so)
print("straight tube, the regions' axes (origin, direction, length):", ax_straight)
check(len(ax_straight) == 2 and all(np.allclose(a, [1, 0, 0], atol=1e-6) and abs(n - 1.2) < 1e-6 and np.allclose(o, [1.2 * i, 0, 0], atol=1e-6) for i, (o, a, n) in enumerate(ax_straight)),
      "straight tube: both regions' axes along +x from the inlet, from x = 0 and 1.2, each 1.2 long")
scale = np.abs(ref["displacement"]).max()
diff = np.abs(reg["displacement"] - ref["displacement"]).max() / scale
check(np.array_equal(ref["points"], reg["points"]) and scale > 0 and diff < 1e-10,
      f"straight tube: the regions' sectors x bins are the axis's quadrants x layers: the same solution (max difference {diff:.1e} of max|eta| {scale:.3e})")

# 2. turned: the regions' 1-sector patches (3 bins each) against the straight tube's axis patches (6 bins)
row = dE.mean(axis=0)  # one value per bin along the axis
ref1, _ = forward(straight, ["-stiffness_patches_bins", 6, "-stiffness_patches_sides", 1, "-stiffness_patches_values", values(row)], "axis-1")
q = Q[:, 0]  # the turned axis
near = f"({q[0]:.17g})*x+({q[1]:.17g})*y+({q[2]:.17g})*z<1.2"
rot, so = forward(turned, regions(near, 1) + ["-stiffness_patches_values", values(row)], "turned")
ax_turned = axes(so)
print("turned tube, the regions' axes:", ax_turned)
check(len(ax_turned) == 2 and all(np.allclose(o1, Q @ o0, atol=2e-6) and np.allclose(a1, Q @ a0, atol=2e-6) and abs(n1 - n0) < 2e-6 for (o0, a0, n0), (o1, a1, n1) in zip(ax_straight, ax_turned)),
      "turned tube: each region's origin and axis are the straight tube's turned by Q, its length the same (found from the cells alone)")
X = rot["points"] @ Q  # Q^T x, row-wise
key = lambda P: np.lexsort(np.round(P, 9).T[::-1])
i_ref, i_rot = key(ref1["points"]), key(X)
same_points = np.allclose(X[i_rot], ref1["points"][i_ref], atol=1e-12)
back = np.einsum("tpj,jk->tpk", rot["displacement"], Q)  # Q^T eta
scale = np.abs(ref1["displacement"]).max()
diff = np.abs(back[:, i_rot] - ref1["displacement"][:, i_ref]).max() / scale
check(same_points and diff < 1e-8, f"turned tube: its patches along the regions' own axes give the straight solution turned (max difference {diff:.1e} of max|eta| {scale:.3e})")

# 2b. the frames given (-stiffness_patches_frame_<name> c,a,u,s0,s1, as each run sets them for its
# later models): the straight tube's, turned by Q, on the turned tube with 4 sectors against the
# straight tube's axis patches (the sectors' reference u and v = a x u off the mesh axes)
def frame(c, a, u, s0, s1):
    return ",".join(f"{v:.17g}" for v in list(c) + list(a) + list(u) + [s0, s1])


ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
pins = []
for name, cx in (("near", 0.6), ("far", 1.8)):
    pins += [f"-stiffness_patches_frame_{name}", frame(Q @ (cx * ex), Q @ ex, Q @ ey, -0.6, 0.6)]
rot4, so = forward(turned, regions(near, 4) + pins + ["-stiffness_patches_values", values(by_region)], "turned-4")
back = np.einsum("tpj,jk->tpk", rot4["displacement"], Q)
scale = np.abs(ref["displacement"]).max()
i_ref4 = key(ref["points"])
diff = np.abs(back[:, i_rot] - ref["displacement"][:, i_ref4]).max() / scale
check(diff < 1e-8, f"turned tube, the straight frames turned and given: its 4 sectors x 3 bins per region give the straight axis patches' solution turned (max difference {diff:.1e})")

# 4. diagnose scans the regions' lanes: a plaque E x2 on the far region's third sector (y > 0,
# z > 0) for 0.4 < s_far < 0.8 (1.6 < x < 2), data on the same mesh (a consistency check of the scan
# and the naming; the accuracy run, data of the refined mesh, is in docs/diagnose.md), 2 % noise
dd = outdir("plaque-data")
plain = ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", straight, "-T", 5e-3]
run(plain + ["-output_fields", 0, "-E_param", "profile", "-E_profile", "1 + 1*(x>1.6)*(x<2.0)*(y>0)*(z>0)", "-output_dir", dd, "-synthetic_data", f"{dd}/m.h5", "-noise_level", 0.02, "-noise_seed", 3], ranks=2)
dg = outdir("plaque-diagnose")
run(plain + ["-data", f"{dd}/m.h5", "-effects", "stiffness_patches", "-stiffness_patches_regions", "near,far", "-E_region_near", "x<1.2", "-E_region_far", "1",
             "-stiffness_patches_bins", 3, "-diagnose_defect", "none", "-diagnose_plots", 0, "-output_dir", dg], ranks=2, command="diagnose")
rep = read_report(dg)
r1, last = rep["rounds"][0], rep["rounds"][-1]
loc = next(c for c in r1["candidates"] if c["name"] == "stiffness_patches").get("location", {})
print(f"round 1 location: {loc}")
check(r1["added"] == "stiffness_patches" and loc.get("side") == "far_sector3" and np.allclose(loc.get("x", [0, 0]), [0.4, 0.8], atol=1e-9) and loc.get("coordinate") == "s_far"
      and np.allclose(loc.get("axis_origin", [0, 0, 0]), [1.2, 0, 0], atol=1e-9) and np.allclose(loc.get("axis_direction", [0, 0, 0]), [1, 0, 0], atol=1e-9),
      "diagnose: the plaque named in round 1 on the far region's third sector, 0.4 < s_far < 0.8, along the far region's axis from x = 1.2")
q = {p["name"]: p for p in last["parameters"]}
dE_fit = q.get("dE_far_sector3[0.4,0.8]", {"value": float("nan"), "std": float("nan")})
check(last["misfit"]["p_value"] > 0.01 and abs(dE_fit["value"] - 1.3e6) < 3 * dE_fit["std"] and abs(q["E"]["value"] - 1.3e6) < 3 * q["E"]["std"],
      f"diagnose: then at the noise level (chi2/dof {r1['misfit']['chi2_per_dof']:.3f} -> {last['misfit']['chi2_per_dof']:.4f}), dE = {dE_fit['value']:.5g} +- {dE_fit['std']:.2g} and E = {q['E']['value']:.6g} within 3 std of 1.3e6")

# 3. bad input
bad = [
    (["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.4, "-T", 1e-3, "-output_fields", 0, "-effects", "stiffness_patches",
      "-stiffness_patches_regions", "a", "-E_region_a", "1"], "this mesh is 2D"),
    (CASE + ["-mesh", straight] + regions("x<0.5", 1), "region near is not elongated"),
    (CASE + ["-mesh", straight] + regions("x<1.2", 1) + ["-stiffness_patches_axis", 0], "leave -stiffness_patches_axis out"),
    (CASE + ["-mesh", straight, "-stiffness_patches_regions", "near,far", "-E_region_near", "x<1.2"], "give its region with -E_region_far"),
    (CASE + ["-mesh", straight] + regions("(x<1.2)/(x-x)", 1), "expression is not finite at"),
    (CASE + ["-mesh", straight] + regions("x<1.2", 1) + ["-stiffness_patches_frame_near", "0.6,0,0,1,0,0,1,0,0,-0.6,0.6"], "a and u must be orthonormal"),
]
for args, want in bad:
    rc, _, se = run(args + ["-output_dir", outdir("bad")], ranks=2, check=False)
    line = next((l for l in se.splitlines() if l.startswith("ifsi: error:")), "")
    check(rc != 0 and want in line, f"bad input refused: {line or se[-300:]}")
finish()
