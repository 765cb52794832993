#!/usr/bin/python3
"""A vessel from a surface (issue 28, item 1): scripts/mesh-vessel on lumen surfaces made with
numpy (a straight tube, open or capped, either orientation, binary or ASCII STL, VTP, VTU) and on the
shipped carotid (scripts/make-carotid), checked against the exact geometry; and the mesh reader:
a 3D .geo whose name lacks "3d" is meshed in 3D, negatively oriented cells are reoriented on
read (the same solution as the positively oriented mesh, 2D and 3D)."""
import math
import os
import re
import shutil
import subprocess
import sys

import numpy as np

from ifsi_testlib import ENV, MESHES, OPTIONS, ROOT, check, finish, outdir, read_interface, run

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vessel_surfaces as vs  # noqa: E402

PY = "/usr/bin/python3"
MV = os.path.join(ROOT, "scripts", "mesh-vessel")
work = outdir("mesh-vessel")


def mesh_vessel(args):
    p = subprocess.run([PY, MV] + [str(a) for a in args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stdout + p.stderr)
    return p


def groups_of(msh):
    """Per physical group: (dim, measure, node coordinates, cells as their vertices' coordinates)."""
    import gmsh
    gmsh.initialize(["t", "-nopopup"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    out = {}
    try:
        gmsh.open(msh)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        idx = np.zeros(int(tags.max()) + 1, np.int64)
        idx[tags] = np.arange(len(tags))
        xyz = xyz.reshape(-1, 3)
        for dim, tag in gmsh.model.getPhysicalGroups():
            name = gmsh.model.getPhysicalName(dim, tag)
            meas, nodes, cells = 0.0, [], []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
                types, _, conn = gmsh.model.mesh.getElements(dim, ent)
                for t, c in zip(types, conn):
                    k = {2: 3, 4: 4}[int(t)]
                    P = xyz[idx[np.asarray(c, np.int64)].reshape(-1, k)]
                    if k == 3:
                        meas += 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1).sum()
                    else:
                        meas += abs(np.einsum("ij,ij->i", P[:, 1] - P[:, 0], np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]))).sum() / 6
                    nodes.append(P.reshape(-1, 3))
                    cells.append(P)
            out[name] = (dim, meas, np.unique(np.vstack(nodes), axis=0), np.vstack(cells))
    finally:
        gmsh.finalize()
    return out


def max_eta(d):
    """Largest interface displacement of each step of a forward run in d."""
    f = read_interface(os.path.join(d, "interface.h5"))
    return np.linalg.norm(f["displacement"], axis=2).max(axis=1)


# ---------------------------------------------------------------- the reader
print("--- the mesh reader")
base3d = ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-T", 2e-3]
d_ref, d_name = outdir("tube-ref"), outdir("tube-name")
run(base3d + ["-output_dir", d_ref], ranks=2)
rc, so, _ = run(base3d + ["-mesh", f"{ROOT}/tests/data/straight_tube.geo", "-output_dir", d_name], ranks=2)
check("3-D" in so and np.allclose(max_eta(d_name), max_eta(d_ref), rtol=1e-10, atol=0),
      f"a 3D .geo named without '3d' is meshed in 3D (max|eta| {max_eta(d_name)[-1]:.6e} against {max_eta(d_ref)[-1]:.6e})")

# 3D: the tube3d mesh with every tetrahedron reversed
msh = os.path.join(work, "tube.msh")
subprocess.run(["gmsh", "-3", "-v", "0", "-format", "msh41", "-setnumber", "h", "0.3", f"{MESHES}/tube3d.geo", "-o", msh], check=True)
vs.reverse_tets(msh, os.path.join(work, "tube_reversed.msh"))
d_pos, d_neg = outdir("tube-pos"), outdir("tube-neg")
run(base3d + ["-mesh", msh, "-output_dir", d_pos], ranks=2)
rc, so, _ = run(base3d + ["-mesh", os.path.join(work, "tube_reversed.msh"), "-output_dir", d_neg], ranks=2)
check("negatively oriented cells reoriented" in so and np.allclose(max_eta(d_neg), max_eta(d_pos), rtol=1e-10, atol=0),
      f"3D: reversed tetrahedra are reoriented, same solution (max|eta| {max_eta(d_neg)[-1]:.6e} against {max_eta(d_pos)[-1]:.6e})")
# 2D: the paper's pipe with clockwise triangles
base2d = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-T", 2e-3]
d_pos2, d_neg2 = outdir("pipe-pos"), outdir("pipe-neg")
run(base2d + ["-output_dir", d_pos2], ranks=2)
rc, so, _ = run(base2d + ["-mesh", f"{ROOT}/tests/data/pipe2d_inverted.geo", "-output_dir", d_neg2], ranks=2)
check("negatively oriented cells reoriented" in so and np.allclose(max_eta(d_neg2), max_eta(d_pos2), rtol=1e-10, atol=0),
      f"2D: clockwise triangles are reoriented, same solution (max|eta| {max_eta(d_neg2)[-1]:.6e} against {max_eta(d_pos2)[-1]:.6e})")

# ---------------------------------------------------------------- a tube from its surface
print("--- mesh-vessel on a straight tube")
R, L, T, nth = 0.3, 2.0, 0.06, 48
bl = [0.01, 0.016, 0.0256]
opts = ["--h", 0.15, "--bl-first", bl[0], "--bl-layers", 3, "--bl-growth", 1.6, "--wall-thickness", T, "--wall-layers", 2]
stl_in = os.path.join(work, "tube_inward.stl")
vs.write_stl(stl_in, vs.tube(R, L, nth, 16)[:, [0, 2, 1]])  # inward normals: the script must flip them
out = os.path.join(work, "tube_mv.msh")
p = mesh_vessel([stl_in, "-o", out] + opts)
check(p.returncode == 0 and os.path.isfile(out), "mesh-vessel meshes a tube given with inward normals")
chk = subprocess.run([PY, f"{ROOT}/scripts/check_mesh.py", out, "--require", "fluid,wall,interface,inlet,outlet,wall_outer,wall_ends"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
check(chk.returncode == 0, "check_mesh: conforming interface, every boundary facet in one group, tetrahedra only" + ("" if chk.returncode == 0 else "\n" + chk.stdout[-1500:]))
g = groups_of(out)


def section_polygon_area(nodes, axis_point, normal, count=False):
    """Area of the polygon of Σ's nodes in an end plane (sorted by angle about their centroid);
    with count, also the number of its vertices."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    q = nodes[np.abs((nodes - axis_point) @ n) < 1e-6]
    c = q.mean(axis=0)
    u = np.cross(n, [0, 0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    x, y = (q - c) @ u, (q - c) @ v
    o = np.argsort(np.arctan2(y, x))
    x, y = x[o], y[o]
    A = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return (A, len(q)) if count else A


def ngon(n):
    """Area of a regular n-gon inscribed in the unit circle, over pi."""
    return n / (2 * math.pi) * math.sin(2 * math.pi / n)


rs = np.hypot(g["interface"][2][:, 1], g["interface"][2][:, 2])
check(rs.min() > R * math.cos(math.pi / nth) - 1e-6 and rs.max() < R + 1e-6,
      f"interface nodes on the input surface: radius {rs.min():.5f} .. {rs.max():.5f} (facets span {R * math.cos(math.pi / nth):.5f} .. {R})")
ro = np.hypot(g["wall_outer"][2][:, 1], g["wall_outer"][2][:, 2])
check(ro.min() > R * math.cos(math.pi / nth) + 0.97 * T and ro.max() < R + T + 1e-6,
      f"wall_outer nodes at the wall thickness {T} along the normals: radius {ro.min():.5f} .. {ro.max():.5f}")
for end, x in (("inlet", 0.0), ("outlet", L)):
    nodes = g[end][2]
    A_poly, n = section_polygon_area(g["interface"][2], [x, 0, 0], [1, 0, 0], count=True)
    check(np.allclose(nodes[:, 0], x, atol=1e-9) and abs(g[end][1] / A_poly - 1) < 1e-6 and abs(A_poly / (math.pi * R * R * ngon(n)) - 1) < 0.02,
          f"{end}: the plane x = {x}, area {g[end][1]:.6f} = the section bounded by the interface {A_poly:.6f}, its {n} rim nodes on the circle (regular {n}-gon {math.pi * R * R * ngon(n):.5f})")
# the boundary layer: fluid nodes at the layers' depths below Σ, none thinner than the first
fl = g["fluid"][2]
depth = R * math.cos(math.pi / nth) - np.hypot(fl[:, 1], fl[:, 2])  # below the facets' inner radius
near = depth[(depth > 0.002) & (depth < 0.5 * (bl[0] + bl[0] + bl[1]))]
check(len(near) > 0 and abs(np.median(near) / bl[0] - 1) < 0.2 and not np.any((depth > 0.002) & (depth < 0.7 * bl[0])),
      f"first boundary-layer nodes at depth {np.median(near) if len(near) else float('nan'):.4f} (asked {bl[0]}), none between 0.002 and {0.7 * bl[0]:.4f}")

# the same tube closed with flat caps (ASCII STL): the caps are found and removed
stl_cap = os.path.join(work, "tube_capped.stl")
vs.write_stl(stl_cap, vs.tube(R, L, nth, 16, caps=True), binary=False)
out_cap = os.path.join(work, "tube_capped.msh")
p = mesh_vessel([stl_cap, "-o", out_cap] + opts)
gc = groups_of(out_cap) if p.returncode == 0 else {}
check(p.returncode == 0 and abs(gc["interface"][1] / g["interface"][1] - 1) < 1e-3 and abs(gc["inlet"][1] / g["inlet"][1] - 1) < 1e-3,
      "a capped (closed) ASCII STL gives the same interface and inlet: its flat caps removed")

# the same tube as VTP (SimVascular's surface format, read through VTK: Debian's python3-vtk9) and as
# VTU (through meshio): the same interface and inlet as from the STL (to 1e-3, as the capped tube: the
# points come in another order, so gmsh's remeshing of the facets differs; measured 1.5e-4, inlet 2e-8)
soup = vs.tube(R, L, nth, 16)
pts, inv = np.unique(soup.reshape(-1, 3).round(12), axis=0, return_inverse=True)
tris = inv.reshape(-1, 3)
import vtk  # noqa: E402
from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray  # noqa: E402

pd = vtk.vtkPolyData()
vp = vtk.vtkPoints()
vp.SetData(numpy_to_vtk(pts, deep=True))
pd.SetPoints(vp)
ca = vtk.vtkCellArray()
ca.SetCells(len(tris), numpy_to_vtkIdTypeArray(np.column_stack([np.full(len(tris), 3), tris]).ravel().astype(np.int64), deep=True))
pd.SetPolys(ca)
vtp = os.path.join(work, "tube.vtp")
w = vtk.vtkXMLPolyDataWriter()
w.SetFileName(vtp)
w.SetInputData(pd)
w.Write()
import meshio  # noqa: E402

vtu = os.path.join(work, "tube.vtu")
meshio.write(vtu, meshio.Mesh(pts, [("triangle", tris)]))
for path in (vtp, vtu):
    m = path[:-4] + "_" + path[-3:] + ".msh"
    p = mesh_vessel([path, "-o", m] + opts)
    gx = groups_of(m) if p.returncode == 0 else {}
    check(p.returncode == 0 and abs(gx["interface"][1] / g["interface"][1] - 1) < 1e-3 and abs(gx["inlet"][1] / g["inlet"][1] - 1) < 1e-3,
          f"a {path[-3:].upper()} surface gives the STL's interface and inlet" + (f" ({gx['interface'][1]:.6f}, {gx['inlet'][1]:.6f} against {g['interface'][1]:.6f}, {g['inlet'][1]:.6f})" if gx else ""))

# radius-based sizing (--h-radius F: size min(h, F R)): a tube tapering from R = 0.3 to 0.15,
# whose interface edges at --h 0.15 are uniform without it and follow F R(x) with it (gmsh's
# edges come out a constant ~0.9 of the asked size: the ratio's spread along x is the check)
def iface_edge_lengths(msh):
    P = groups_of(msh)["interface"][3]  # triangles x 3 vertices x 3
    a, b = P, np.roll(P, -1, axis=1)
    return (0.5 * (a + b)[:, :, 0]).ravel(), np.linalg.norm(a - b, axis=2).ravel()


stl_taper = os.path.join(work, "taper.stl")
vs.write_stl(stl_taper, vs.tube(0.3, 3.0, 64, 30, radius=lambda x: 0.3 - 0.05 * x))
ratios = {}
for F in (0, 0.4):
    m_t = os.path.join(work, f"taper_{F}.msh")
    p = mesh_vessel([stl_taper, "-o", m_t, "--h", 0.15, "--h-radius", F])
    if p.returncode != 0:
        ratios[F] = np.array([np.nan])
        continue
    xm, le = iface_edge_lengths(m_t)
    ratios[F] = np.array([np.median(le[(xm > a) & (xm < a + 0.5)]) / (0.4 * (0.3 - 0.05 * (a + 0.25))) for a in np.arange(0, 3, 0.5)])
spread = {F: r.max() / r.min() for F, r in ratios.items()}
check(spread[0.4] < 1.15 and spread[0] > 1.5,
      f"--h-radius 0.4 on a taper R 0.3 -> 0.15: interface edges / (0.4 R) {np.round(ratios[0.4], 3).tolist()} (spread {spread[0.4]:.3f}; "
      f"without it {np.round(ratios[0], 3).tolist()}, spread {spread[0]:.3f})")

# forward: the surface-made mesh (boundary layer) and the structured tube3d.geo (one or two P2
# elements across the radius, no layer) against the converged axisymmetric model of the same
# tube (h = 0.02; at 0.01 it moves by 0.1 %): the wall's largest displacement after 2 steps of the
# 2e4 pulse. Measured: +1.7 % and -8.1 % (docs/verification.md §5b).
d_mv, d_st, d_ax = outdir("tube-mv"), outdir("tube-st"), outdir("tube-ax")
run(base3d + ["-mesh", out, "-output_dir", d_mv], ranks=2)
run(base3d + ["-mesh_h", 0.15, "-mesh_geo_set", f"R={R},hs={T},L={L}", "-output_dir", d_st], ranks=2)
run(["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_geo_set", f"R={R},hs={T},L={L}", "-mesh_h", 0.02,
     "-time_scheme", "be", "-dt", 1e-3, "-T", 2e-3, "-bdf_restart_times", 1, "-bc_inlet_value", "2e4*(t<=0.005)", "-bc_list", "axis,inlet,outlet,wall_ends",
     "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0, "-bc_inlet_backflow", "none", "-bc_outlet_backflow", "none", "-output_dir", d_ax], ranks=2)
e_mv, e_st, e_ax = max_eta(d_mv)[-1], max_eta(d_st)[-1], max_eta(d_ax)[-1]
err_mv, err_st = e_mv / e_ax - 1, e_st / e_ax - 1
check(abs(err_mv) < 0.04 and abs(err_mv) < 0.5 * abs(err_st),
      f"forward on the surface-made mesh: max|eta| {e_mv:.5e}, {100 * err_mv:+.1f} % from the axisymmetric {e_ax:.5e} (tube3d.geo without a layer: {100 * err_st:+.1f} %)")

# ---------------------------------------------------------------- the shipped carotid
print("--- the carotid")
stl = os.path.join(work, "carotid.stl")
# its STL at triangle size 0.06, not the shipped 0.03: the mesh at --h 0.25 is the same to the
# checks' precision, and mesh-vessel's ray-cast radius and gmsh's classification of 4x fewer
# triangles take 8 s against 28
subprocess.run([PY, f"{ROOT}/scripts/make-carotid", "-o", stl, "--size", "0.06"], check=True, env=ENV)
cmsh = os.path.join(work, "carotid.msh")
p = mesh_vessel([stl, "-o", cmsh, "--h", 0.25, "--names", "inlet,ica,eca"])
check(p.returncode == 0, "mesh-vessel meshes the carotid")
gc = groups_of(cmsh)
for name, r, x in (("inlet", 0.30, -3.0), ("ica", 0.21, None), ("eca", 0.18, None)):
    nodes = gc[name][2]
    x = nodes[:, 0].mean() if x is None else x
    A_poly, n = section_polygon_area(gc["interface"][2], [x, 0, 0], [1, 0, 0], count=True)
    check(np.allclose(nodes[:, 0], x, atol=1e-9) and abs(gc[name][1] / A_poly - 1) < 1e-6 and abs(A_poly / (math.pi * r * r * ngon(n)) - 1) < 0.02,
          f"carotid {name}: the plane x = {x:.4f}, area {gc[name][1]:.5f} = its section {A_poly:.5f}, {n} rim nodes on the circle of radius {r} (regular {n}-gon {math.pi * r * r * ngon(n):.5f})")
d_c = outdir("carotid")
# its steady start (pseudo-steps at the shipped -steady_dt) stopped early here, at a 25 % change (2
# pseudo-steps), and one step on a coarse mesh (--h 0.25: 59 k unknowns, 18 s against 67 s at 0.15), to keep the suite short: the start's own accuracy is test
# steady_start's
rc, so, se = run(["-options_file", f"{OPTIONS}/carotid3d.opts", "-mesh", cmsh, "-bc_inlet_flow_file", f"{OPTIONS}/carotid-flow.dat", "-T", 1e-3,
                  "-steady_rtol", 0.25, "-output_dir", d_c], ranks=2, check=False)
rcr = {l.split()[5]: float(l.split()[-1]) for l in so.splitlines() if l.startswith("rcr    1")}
rcr0 = {l.split()[5]: float(l.split()[-1]) for l in so.splitlines() if l.startswith("rcr    0")}
steady = re.search(r"steady state after (\d+) pseudo-steps", so)
# the pressures are gauged on the start's (P_d = -(R_p + R_d) Q_i(0)): the outlets start near 0,
# within the flow split's departure from 70:30 (a few 1e3 dyn/cm^2, against 9e4 ungauged)
check(rc == 0 and steady is not None and max_eta(d_c)[-1] > 0 and set(rcr) == {"ica", "eca"} and all(abs(v) < 5e3 for v in list(rcr.values()) + list(rcr0.values())),
      f"the carotid runs forward from options/carotid3d.opts on 2 ranks (steady start in {steady.group(1) if steady else '?'} pseudo-steps, flow-rate inlet, "
      f"RCR outlets: P at 0 and 1 ms {rcr0}, {rcr}; max|eta| {max_eta(d_c)[-1] if rc == 0 else float('nan'):.4e})" + ("" if rc == 0 else se[-800:]))

for d in (d_ref, d_name, d_pos, d_neg, d_pos2, d_neg2, d_mv, d_st, d_ax, d_c, work):
    shutil.rmtree(d, ignore_errors=True)
finish()
