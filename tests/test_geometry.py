#!/usr/bin/python3
"""ALE geometric consistency on the 2D pipe (2 ranks): the moved mesh stays valid (no
inverted fluid volume) and the fluid volume change of each step equals the interface flux
Δt ∫_Σ w·cof(F(d_mid))N exactly (V is quadratic in d in 2D, the sections slide in their
plane, the wall ends are tethered axially). Also: the residual and Jacobian kernels agree
(random perturbation of the step unknowns) at every step. With free wall ends the wall's end
moves along the axis: the sections held in x leave a kink at the corner (the corner node moves,
its neighbours on the section do not), and with -ale_bc_<name>_follow the whole section moves
with the corner (a plane section that meets the wall's end, docs/theory.md §4).
"""
import re

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

# the exact identity needs wall ends that do not move along the axis (docs/theory.md §4): the
# axial tether, whatever the shipped pipe's wall-end condition is
TETHER = ["-bc_list", "inlet,outlet,wall_ends", "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0]

out = outdir("geometry")
_, so, _ = run(["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo"] + TETHER + [
                "-monitor_geometry", "-check_jacobian", "-output_fields", 0, "-output_dir", out], ranks=2)
geo = [l for l in so.splitlines() if l.startswith("geometry")]
jac = [float(l.split()[-1]) for l in so.splitlines() if "consistency" in l]
num = r"([-+0-9.eE]+)"
worst, worst_rel, inverted, dvmax = 0.0, 0.0, 0.0, 0.0
for l in geo:
    m = re.search(rf"dV = {num}\s+interface flux = {num}\s+mismatch = {num}\s+inverted = {num}", l)
    dv, fl, mis, inv = map(float, m.groups())
    worst, dvmax, inverted = max(worst, abs(mis)), max(dvmax, abs(dv)), max(inverted, inv)
print(f"{len(geo)} steps: max |dV| = {dvmax:.3e}, max |dV - flux| = {worst:.3e}, inverted volume {inverted:.1e}")
print(f"residual/Jacobian consistency: max {max(jac):.2e} over {len(jac)} steps")
check(len(geo) == 10, "geometry monitored at every step")
check(dvmax > 1e-3, "the wall moves (volume changes)")
check(worst < 1e-10 * max(dvmax, 1.0) + 1e-12, "fluid volume change equals the interface flux")
check(inverted == 0.0, "no inverted fluid cells")
check(max(jac) < 1e-10, "residual and Jacobian kernels consistent")

# after -dm_refine the face labels also hold the new vertices: faces must still be found right
import numpy as np
from ifsi_testlib import read_interface
out = outdir("geometry-refined")
_, so, _ = run(["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-dm_refine", 1, "-T", 0.003] + TETHER + [
                "-monitor_geometry", "-output_fields", 0, "-output_dir", out], ranks=2)
mis = [abs(float(re.search(rf"mismatch = {num}", l).group(1))) for l in so.splitlines() if l.startswith("geometry")]
N = read_interface(f"{out}/interface.h5")["normals"]
print(f"refined mesh: max |dV - flux| = {max(mis):.2e}, max |n_x| of the pipe's wall normals = {np.abs(N[:, 0]).max():.1e}")
check(len(mis) == 3 and max(mis) < 1e-12, "refined mesh: volume change equals interface flux")
check(np.abs(N[:, 0]).max() < 1e-12 and np.allclose(np.abs(N[:, 1]), 1.0), "refined mesh: interface normals are the walls' normals")

# free wall ends: the section kink, and the sections that follow their rims
from ifsi_testlib import read_fields
for follow in (False, True):
    out = outdir("geometry-follow")
    extra = ["-ale_bc_inlet_follow", "-ale_bc_outlet_follow"] if follow else []
    run(["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-T", 0.004, "-output_every", 4,
         "-checkpoint_every", 0, "-output_dir", out] + extra, ranks=2)
    f = read_fields(f"{out}/fields.h5")
    X, d = f["X"], f["mesh_displacement_vector"]
    inlet = np.where((np.abs(X[:, 0]) < 1e-12) & (np.abs(X[:, 1]) <= 0.5 + 1e-12))[0]
    corner = inlet[np.abs(np.abs(X[inlet, 1]) - 0.5) < 1e-12]
    inner = np.setdiff1d(inlet, corner)
    dc = d[corner, 0]
    print(f"follow = {follow}: corner x-displacement {dc}, inner inlet nodes x-displacement in [{d[inner, 0].min():.3e}, {d[inner, 0].max():.3e}]")
    check(len(corner) == 2 and np.abs(dc).min() > 1e-5, f"follow = {follow}: the free wall ends move the corners along the axis")
    if follow:  # symmetric pipe: the fit through the two corners is their common value
        check(np.abs(d[inner, 0] - dc.mean()).max() < 1e-9 * np.abs(dc).max() + np.abs(dc[0] - dc[1]), "follow: the inlet section moves with its corners (plane, no kink)")
    else:
        check(np.abs(d[inner, 0]).max() < 1e-14, "sections held in x: the inner inlet nodes stay, the corners move (the kink the follow option removes)")
finish()
