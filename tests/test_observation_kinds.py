#!/usr/bin/python3
"""Observation kinds (issue 30; docs/inverse.md "Observation kinds") on the 2D pipe, 2 ranks, the
paper's case (options/pipe2d-paper.opts) fitted on its default mesh (h = 0.1):
- normal components (`normal_displacement` along the file's normals), segmented surfaces
  (`surface_points` per frame, fitted by their signed distance to the model's wall) and diameters
  (`diameter` along fixed lines across the lumen), each Taylor-tested (the adjoint gradient
  through its observation operator: remainder O(h²));
- same-mesh, noise-free data of each kind made through its linearised observation of the model's
  motion (consistency): E to 1e-6 at every instant, and `-obs_component normal` on the
  displacement file the same E as the normal_displacement file to 1e-9;
- surfaces and diameters of the walls' deformed positions (the full motion, as an image shows
  it: the measured points are not material points): the linearised distance leaves a term of
  second order in the motion (the tangential motion times the slope of the normal one), so E's
  error is of first order in the motion's size: halved with the inlet pressure (ratio 1.7–2.3);
  in one window, re-linearised about the fit (the default there), it falls at least tenfold;
- data of another, finer mesh (h = 0.05: an independent triangulation of the wall): its motion as
  normal components at its nodes, as surfaces re-triangulated (points midway between the deformed
  nodes) and as diameters of the deformed lumen (the exact crossings of each station's line),
  fitted in window mode with σ = 2 % of the largest displacement: the surface's E and the
  diameters' E equal the normal components' E within the noise std of the less informative of
  the two (the issue's target: the same motion gives the same E whatever the kind);
- a static offset between the data's wall at rest and the model's (30 % of the largest
  displacement, varying along the pipe) leaves E within 0.1 noise std of the offset-free
  surfaces' when the lumen at rest is given (`reference_points`), and moves it by more than 3
  std when it is not;
- diameters of the axisymmetric tube from stations on its axis (one crossing, the line along +r or
  −r): E to 1e-6;
- scripts/surface-frames: per-frame contour files (CSV) give the same file as written directly;
  STL frames give their vertices."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, ROOT, check, finish, outdir, run

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vessel_surfaces as vs  # noqa: E402

E_true = 1.3e6
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo"]
bounds = ["-E_min", 1e3, "-E_max", 1e8]


def forward(h, name, extra=()):
    d = outdir(name)
    run(base + ["-mesh_h", h, "-output_fields", 0, "-checkpoint_every", 0, "-output_dir", d, *extra], ranks=2)
    with h5py.File(f"{d}/interface.h5") as f:
        return {k: f[k][...] for k in ("points", "normals", "times", "displacement")}, d


def estimate(data, extra=()):  # per instant: each instant alone (the observation is what is tested, not the horizon)
    d = outdir("est")
    horizon = [] if "window" in extra else ["-per_instant_horizon", 1]
    _, so, _ = run(base + ["-data", data, "-E0", 1e5, *bounds, "-checkpoint_every", 0, "-output_dir", d, *horizon, *extra], ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:  # (a -taylor_test run fits on after its test: its estimates too)
        s = json.load(f)
    s["_stdout"] = so
    with h5py.File(f"{d}/fit.h5", "r") as f:  # the residual d − Bη it writes, in units of σ
        s["_residual"] = {k: f[k][...] for k in ("residual", "residual_over_sigma") if k in f}
    return s


def rates(so):
    return [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]


def write(path, **datasets):
    with h5py.File(path, "w") as f:
        for k, v in datasets.items():
            f[k] = v
    return path


def normal_file(path, D, sigma=None):
    un = np.einsum("tpd,pd->tp", D["displacement"], D["normals"])
    extra = {} if sigma is None else {"sigma": np.full(un.shape, sigma)}
    return write(path, points=D["points"], normals=D["normals"], times=D["times"], normal_displacement=un, **extra)


def walls(D):
    """each wall's nodes in axial order: (indices, side +1 top / -1 bottom)"""
    P = D["points"]
    for side in (1, -1):
        idx = np.where(np.sign(P[:, 1]) == side)[0]
        yield idx[np.argsort(P[idx, 0])], side


def normal_part(D):
    """the motion along the wall's normals only (what the linearised distance sees)"""
    un = np.einsum("tpd,pd->tp", D["displacement"], D["normals"])
    return dict(D, displacement=un[:, :, None] * D["normals"][None])


def deformed_surface(D, midway, sigma=None):
    """per frame, the deformed wall's points: the nodes themselves, or points midway between
    consecutive deformed nodes (another triangulation of the same curve)"""
    pts, frame = [], []
    for k in range(len(D["times"])):
        for idx, _ in walls(D):
            Y = D["points"][idx] + D["displacement"][k, idx]
            if midway:
                Y = 0.5 * (Y[1:] + Y[:-1])
            pts.append(Y)
            frame.append(np.full(len(Y), k))
    pts, frame = np.concatenate(pts), np.concatenate(frame)
    extra = {} if sigma is None else {"sigma": np.full(len(pts), sigma)}
    return dict(surface_points=pts, frame=frame.astype(float), times=D["times"], **extra)


def diameters(D, xs):
    """the deformed lumen's width along the vertical lines x = xs (exact crossings of the deformed
    walls, linear between their nodes)"""
    out = np.zeros((len(D["times"]), len(xs)))
    for k in range(len(D["times"])):
        y = {}
        for idx, side in walls(D):
            Y = D["points"][idx] + D["displacement"][k, idx]
            y[side] = np.interp(xs, Y[:, 0], Y[:, 1])
        out[k] = y[1] - y[-1]
    return out


def stations(xs):
    return dict(station_points=np.column_stack([xs, np.zeros_like(xs)]), station_axes=np.tile([0.0, 1.0], (len(xs), 1)))


# same-mesh data: consistency
same, dsame = forward(0.1, "same")
xs_nodes = np.array([1.0, 2.0, 3.0, 4.0, 5.0])  # nodes of the h = 0.1 walls
lin = normal_part(same)
files = {  # the model's own motion as each kind, through the linearised observation (exact data)
    "normal": normal_file(f"{dsame}/normal.h5", same),
    "surface": write(f"{dsame}/surface.h5", **deformed_surface(lin, midway=False)),
    "diameter": write(f"{dsame}/diameter.h5", times=same["times"], diameter=diameters(lin, xs_nodes), **stations(xs_nodes)),
}
# ... and as an image shows it: the walls' deformed positions, tangential motion included
full = {
    "surface": write(f"{dsame}/surface_full.h5", **deformed_surface(same, midway=False)),
    "diameter": write(f"{dsame}/diameter_full.h5", times=same["times"], diameter=diameters(same, xs_nodes), **stations(xs_nodes)),
}
# the same surfaces as one contour file per frame, through scripts/surface-frames (--dim 2)
with h5py.File(files["surface"]) as f:
    Ys, frs, ts = f["surface_points"][...], f["frame"][...], f["times"][...]
csvs = []
for k in range(len(ts)):
    csvs.append(f"{dsame}/frame{k:02d}.csv")
    np.savetxt(csvs[-1], Ys[frs == k], delimiter=",", fmt="%.17g")
conv = f"{dsame}/surface_frames.h5"
p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/surface-frames", *csvs, "-o", conv, "--dim", "2", "--times", ",".join(f"{t:.17g}" for t in ts)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
with h5py.File(conv) as f:
    same_file = p.returncode == 0 and np.array_equal(f["surface_points"][...], Ys) and np.array_equal(f["frame"][...], frs) and np.array_equal(f["times"][...], ts)
check(same_file, "scripts/surface-frames: one CSV contour per frame gives the surface file written directly (points, frames, times)")
# ... and reads a 3D frame as a surface's vertices (an STL tube of 24 x 13 vertices)
stl = f"{dsame}/tube.stl"
vs.write_stl(stl, vs.tube(0.3, 2.0, 24, 12))
p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/surface-frames", stl, stl, "-o", f"{dsame}/tube.h5", "--dt", "0.01", "--sigma", "0.002", "--reference", stl], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
with h5py.File(f"{dsame}/tube.h5") as f:
    ok = p.returncode == 0 and f["surface_points"].shape == (2 * 24 * 13, 3) and list(f["times"][...]) == [0.01, 0.02] and np.all(f["sigma"][...] == 0.002) and f["reference_points"].shape == (24 * 13, 3)
check(ok, "scripts/surface-frames: STL frames become their vertices, times from --dt, sigma per point, --reference the lumen at rest")

taylor_fits = {}  # each Taylor run's own fit (from the same E0), reused as the kind's consistency fit below
for kind, path in files.items():
    taylor_fits[kind] = estimate(path, ["-taylor_test"])
    r = rates(taylor_fits[kind]["_stdout"])
    print(f"{kind}: Taylor remainder rates {' '.join(f'{v:.3f}' for v in r)}")
    check(len(r) >= 3 and min(r) > 1.9, f"{kind} data: adjoint gradient through the observation operator, Taylor remainder O(h^2)")


def max_err(path, extra=(), fit=None):
    E = [i["E"] for i in (fit or estimate(path, extra))["instants"]]
    return max(abs(e / E_true - 1) for e in E), E, len(E)


err, E, n = {}, {}, {}
for kind, path in list(files.items()) + [(k + " (full motion)", p) for k, p in full.items()]:
    err[kind], E[kind], n[kind] = max_err(path, fit=taylor_fits.get(kind))
    print(f"{kind}, same-mesh noise-free: max rel. error {err[kind]:.2e} over {n[kind]} instants")
E_comp = max_err(f"{dsame}/interface.h5", ["-obs_component", "normal"])[1]
for kind in files:
    check(n[kind] == 10 and err[kind] < 1e-6, f"{kind}, same-mesh noise-free, the linearised observation of the model's motion: E to 1e-6 at every instant")
check(max(abs(a / b - 1) for a, b in zip(E_comp, E["normal"])) < 1e-9, "-obs_component normal on the displacement file: the same E as the normal_displacement file")
# the full motion's data depart from the linearised observation by a term of second order in the
# motion (the tangential motion times the slope of the normal one): E's error is of first order
# in the motion's size, halved when the inlet pressure is (a wrong sign or normal gives O(1))
half_p = ["-bc_inlet_value", "1e4*(t<=0.005)"]
half, dhalf = forward(0.1, "half", half_p)
for kind in full:
    err_half = max_err(write(f"{dhalf}/{kind}_full.h5", **(deformed_surface(half, midway=False) if kind == "surface" else
                                                          dict(times=half["times"], diameter=diameters(half, xs_nodes), **stations(xs_nodes)))), half_p)[0]
    ratio = err[kind + " (full motion)"] / err_half
    print(f"{kind} of the full motion: E error {err[kind + ' (full motion)']:.2e}, at half the pressure {err_half:.2e}: ratio {ratio:.2f} (first order: 2)")
    check(1.7 < ratio < 2.3, f"{kind} of the full motion (tangential included): E's error of first order in the motion's size (the linearised distance's second-order term)")

# diameters of an axisymmetric tube ((x, y) = (z, r)): a station on the axis meets the wall once,
# its width twice that radius, its line along +r or -r (the model's own motion, linearised)
axi = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-T", 2.5e-3, "-checkpoint_every", 0]
da = outdir("axi")
run(axi + ["-output_fields", 0, "-output_dir", da], ranks=2)
with h5py.File(f"{da}/interface.h5") as f:
    Pa, Ua, Ta = f["points"][...], f["displacement"][...], f["times"][...]
zs = np.array([1.5, 3.0, 4.5])  # (nodes; away from the inlet, where one radial datum at the first instants has a second, softer fit)
ia = [int(np.argmin(np.abs(Pa[:, 0] - z) + np.abs(Pa[:, 1] - Pa[:, 1].max()))) for z in zs]
Da = np.array([2 * (Pa[ia, 1] + Ua[k, ia, 1]) for k in range(len(Ta))])
for sgn in (1, -1):
    path = write(f"{da}/d{sgn:+d}.h5", station_points=np.column_stack([zs, 0 * zs]), station_axes=np.tile([0.0, float(sgn)], (len(zs), 1)), diameter=Da, times=Ta)
    _, so, _ = run(axi + ["-data", path, "-E0", 1e6, *bounds, "-output_dir", outdir("est")], ranks=2, command="estimate")
    Ea = float(so.split("estimates = ")[1].split(";")[0])
    print(f"axisymmetric diameters, station axes along {'+' if sgn > 0 else '-'}r: mean E {Ea:.8e}")
    check(abs(Ea / E_true - 1) < 1e-6, f"axisymmetric diameters on the axis (one crossing, axis along {'+' if sgn > 0 else '-'}r): E to 1e-6")

# the same full-motion surfaces in one window, linearised about the wall at rest, then (the default
# for surfaces in one window) re-linearised once about the fit: each point's foot moved by the
# fitted tangential motion, which removes the first-order error
# (the linearised fit is the re-linearised run's first fit: its first "window 1/1:" line)
s1 = estimate(full["surface"], ["-estimate_mode", "window"])
W1 = s1["windows"][0]["E"]
first = [l for l in s1["_stdout"].splitlines() if l.startswith("window 1/1:")]
W0 = float(first[0].split(" E = ")[1].split()[0]) if len(first) == 2 else float("nan")
e0, e1 = abs(W0 / E_true - 1), abs(W1 / E_true - 1)
print(f"surface of the full motion, one window: E error {e0:.2e} linearised at rest, {e1:.2e} re-linearised about the fit (the default)")
check(e1 < 0.1 * e0, "surfaces in one window: re-linearised about the fit, E's error of the linearised distance falls tenfold")

# another mesh's motion, as each kind, one window fit each
fine, dfine = forward(0.05, "fine")
sigma = 0.02 * np.abs(fine["displacement"]).max()
xs = np.array([1.25, 2.15, 3.05, 3.95, 4.85])  # not nodes of either mesh
D_fine = diameters(fine, xs)
other = {
    "normal": normal_file(f"{dfine}/normal.h5", fine, sigma),
    "surface": write(f"{dfine}/surface.h5", **deformed_surface(fine, midway=True, sigma=sigma)),
    "diameter": write(f"{dfine}/diameter.h5", times=fine["times"], diameter=D_fine, sigma=np.full(D_fine.shape, sigma), **stations(xs)),
}
# a static offset between the data's wall at rest and the model's (another segmentation, the mesh's
# faceting): 30 % of the largest displacement, outwards, varying along the pipe; given the lumen at
# rest (reference_points, offset alike) it is subtracted, without it E takes it for motion
bump = 0.3 * np.abs(fine["displacement"]).max()
surf = deformed_surface(fine, midway=True, sigma=sigma)
Yb = surf["surface_points"].copy()
Yb[:, 1] += np.sign(Yb[:, 1]) * bump * (1 + np.sin(2 * np.pi * Yb[:, 0] / 6.0)) / 2
Rb = fine["points"].copy()
Rb[:, 1] += np.sign(Rb[:, 1]) * bump * (1 + np.sin(2 * np.pi * Rb[:, 0] / 6.0)) / 2
other["surface, offset, with its reference"] = write(f"{dfine}/surface_ref.h5", **dict(surf, surface_points=Yb, reference_points=Rb))
other["surface, offset"] = write(f"{dfine}/surface_off.h5", **dict(surf, surface_points=Yb))
W, half_rr = {}, {}
for kind, path in other.items():
    s = estimate(path, ["-estimate_mode", "window"] + (["-obs_reference_neighbours", 2] if "reference" in kind else []))
    w = s["windows"][0]
    W[kind] = (w["E"], w["laplace_std"])
    rs = s["_residual"].get("residual_over_sigma")
    half_rr[kind] = (0.5 * float(np.nansum(rs**2)) if rs is not None else float("nan"), w["J"])
    print(f"{kind}, h = 0.05 data on the h = 0.1 fit, window: E = {w['E']:.6e} ({100 * (w['E'] / E_true - 1):+.3f} % against the truth), Laplace std {w['laplace_std']:.3g} at 2 % noise")
for kind in ("surface", "diameter"):  # against the noise std of the less informative of the two
    d, std = abs(W[kind][0] - W["normal"][0]), max(W[kind][1], W["normal"][1])
    print(f"{kind} vs normal components: |dE| = {d:.3g} = {d / std:.3f} x the noise std ({std:.3g})")
    check(d < std, f"{kind} data of an independent triangulation give the normal components' E within the noise std")
# fit.h5's residual (each kind's d − Bη at the fit, the surfaces' of the final linearisation, NaN
# off a point's frame) is the fit's own: ½ Σ (r/σ)² = J
worst = max(abs(a / b - 1) for a, b in half_rr.values())
print("fit.h5 residual: ½ Σ (r/σ)² against J: " + ", ".join(f"{k} {a:.6g} / {b:.6g}" for k, (a, b) in half_rr.items()))
check(worst < 1e-9, "fit.h5 holds each kind's residual d − Bη: ½ Σ (r/σ)² equals the fit's J (relative 1e-9)")
d_ref, d_off = (abs(W[k][0] - W["surface"][0]) / W["surface"][1] for k in ("surface, offset, with its reference", "surface, offset"))
print(f"a static offset of {bump:.3g}: E moves by {d_ref:.3f} noise std with the reference surface, by {d_off:.1f} without")
check(d_ref < 0.1 and d_off > 3, "reference_points: a static offset of the data's wall is subtracted (E within 0.1 std of the offset-free surfaces'), and without them E takes it for motion (> 3 std)")
finish()
