#!/usr/bin/python3
"""`area` data (issue 30: the lumen's cross-section area at stations, as cine or phase-contrast MRI
give it) on the shipped 3D tube (options/tube3d.opts, the structured mesh at h = 0.3: 12 facets
round, vertex rings every 2/7), 2 ranks:
1. the observation against an independent integration: at a station on a vertex ring the
   model's area change is ∮ η·ν dl along the ring's chords, Simpson on each chord's vertex and
   midpoint values of interface.h5 (exact for the P2 motion): equal to round-off at every step;
   the section at rest is the regular 12-gon (0.75 for R = 0.5), and a plane tilted by 30° cuts
   the prism in 0.75 / cos 30°;
2. its derivative: the window Taylor test of E through area data (remainder rate 2);
3. the model's own motion as areas (4 stations, two of them between rings): E from E0 = 1e6 to 1e-6;
4. bad stations: a 2D model, a station outside the lumen (named in the error by its
   station_names), a plane along the vessel (its section is open at the ends), more names than
   stations -- a one-line error each, non-zero exit. (A grazing plane, refused below
   |P n| = 0.1, needs a section that closes at 84° from the vessel's: not on this tube.)"""
import math

import h5py
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

E_true = 1.3e6
TUBE = ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-T", 3e-3, "-checkpoint_every", 0]
d = outdir("area-forward")
run(TUBE + ["-output_fields", 0, "-output_dir", d], ranks=2)
f = read_interface(f"{d}/interface.h5")
P, ts, U = f["points"], f["times"], f["displacement"]


def ring_change(k, x):
    """∮ η·ν dl over the ring of Σ at x (a vertex ring): Simpson on each chord, and the polygon's area"""
    sel = np.where(np.abs(P[:, 0] - x) < 1e-9)[0]
    o = sel[np.argsort(np.arctan2(P[sel, 2], P[sel, 1]))]
    if np.hypot(*P[o[0], 1:]) < np.hypot(*P[o[1], 1:]):  # vertices (on the circle) and chord midpoints alternate
        o = np.roll(o, -1)
    dA, A0 = 0.0, 0.0
    for i in range(0, len(o), 2):
        a, m, b = o[i], o[i + 1], o[(i + 2) % len(o)]
        chord = P[b] - P[a]
        nu = np.cross(chord / np.linalg.norm(chord), [1.0, 0, 0])
        nu *= np.sign(nu @ (P[a] + P[b]))
        dA += np.linalg.norm(chord) / 6 * (U[k, a] @ nu + 4 * U[k, m] @ nu + U[k, b] @ nu)
        A0 += 0.5 * abs(P[a, 1] * P[b, 2] - P[a, 2] * P[b, 1])
    return dA, A0


def area_file(path, xs, normals, area, sigma=None, names=None):
    with h5py.File(path, "w") as g:
        g["times"], g["area"] = ts, area
        g["station_points"] = np.column_stack([xs, 0 * xs, 0 * xs])
        g["station_normals"] = normals
        if sigma is not None:
            g["sigma"] = np.full(area.shape, sigma)
        if names is not None:  # a list of str: variable-length strings; a bytes array: fixed-length
            g["station_names"] = names
    return path


def estimate(path, extra, name, check_rc=True):
    o = outdir(name)
    rc, so, se = run(TUBE + ["-data", path, "-estimate_mode", "window", "-output_dir", o] + extra, ranks=2, command="estimate", check=check_rc)
    return rc, so, se, o


# 1. against the rings; the sections at rest (a tilted plane through the ring's centre)
xs = np.array([2 / 7, 8 / 7, 1.0, 1.07])  # two vertex rings, a midpoint ring, between
tilt = math.radians(30)
normals = np.tile([1.0, 0, 0], (len(xs), 1))
normals[3] = [math.cos(tilt), math.sin(tilt), 0]
names = ["ring 2/7", "ring 8/7", "mid-ring", "tilted"]
path = area_file(f"{d}/rest.h5", xs, normals, np.full((len(ts), len(xs)), 0.8), names=names)
rc, so, _, o = estimate(path, ["-E0", E_true, "-E_min", E_true * (1 - 1e-9), "-E_max", E_true * (1 + 1e-9)], "area-at-E")
rest = [float(l.split("at rest ")[1].split(",")[0]) for l in so.splitlines() if "section area at rest" in l]
with h5py.File(f"{o}/fit.h5") as g:
    B = g["area_change"][...]
ring = np.array([[ring_change(k, x)[0] for x in xs[:2]] for k in range(len(ts))])
err = np.abs(B[:, :2] / ring - 1).max()
print(f"rest areas {rest}; ring changes (Simpson) {ring[-1]}, ifsi {B[-1, :2]}: largest relative difference {err:.2e}")
check(len(rest) == 4 and all(abs(a / 0.75 - 1) < 1e-9 for a in rest[:3]) and abs(rest[3] / (0.75 / math.cos(tilt)) - 1) < 1e-9,
      "the sections at rest (printed to 10 digits): the regular 12-gon (0.75), and 0.75 / cos 30 on the tilted plane")
check(all(f"station {i} '{n}'" in so for i, n in enumerate(names)), "station_names (variable-length strings) name each station in its line")
check(err < 1e-12, "the area change on a vertex ring is the chords' Simpson integral of the P2 motion (to round-off)")
check(np.all(B > 0) and np.all(np.diff(B, axis=0) > 0), "the sections widen under the inflow pulse, at every station and step")

# 2. the Taylor test through area data (the model's own, below)
own = area_file(f"{d}/own.h5", xs, normals, np.array(rest)[None] + B)
_, so, _, _ = estimate(own, ["-E0", 1e6, "-E_min", 1e4, "-E_max", 1e8, "-taylor_test", "-window_max_it", 1], "area-taylor")
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("Taylor rates " + " ".join(f"{x:.3f}" for x in rates))
check(len(rates) >= 3 and all(abs(x - 2) < 0.1 for x in rates[-3:]), "area data: the window sensitivity of E, remainder at rate 2")

# 3. the model's own motion as areas: E recovered
import json  # noqa: E402

_, so, _, o = estimate(own, ["-E0", 1e6, "-E_min", 1e4, "-E_max", 1e8], "area-fit")
E = json.load(open(f"{o}/estimate.json"))["E_mean"]
print(f"own motion as areas at 4 stations: E = {E:.8e} ({E / E_true - 1:+.2e})")
check(abs(E / E_true - 1) < 1e-6, "the model's own areas give E to 1e-6")

# 4. bad stations
bad = {
    "a 2D model": (["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-T", 3e-3], np.array([1.0]), [[1.0, 0, 0]], "need a 3D model"),
    "a station outside the lumen": (None, np.array([1.0]), [[1.0, 0, 0]], "station 0 'outside' (1., 0.8, 0.): its plane's section of the wall does not enclose the station point"),
    "two names for one station": (None, np.array([1.0]), [[1.0, 0, 0]], "station_names has 2 names for 1 stations"),
    "a plane along the vessel": (None, np.array([1.0]), [[0, 0, 1.0]], "open curve"),
}
for what, (case, bx, bn, msg) in bad.items():
    p = f"{d}/bad.h5"
    area_file(p, bx, np.array(bn), np.full((len(ts), 1), 0.8),
              names={"a station outside the lumen": np.array([b"outside"], dtype="S12"), "two names for one station": ["a", "b"]}.get(what))  # (fixed-length strings)
    if what == "a station outside the lumen":
        with h5py.File(p, "a") as g:
            g["station_points"][0, 1] = 0.8  # beyond the wall (R = 0.5, outer 0.6)
    args = (case if case else TUBE) + ["-data", p, "-estimate_mode", "window", "-output_dir", outdir("area-bad")]
    rc, _, se = run(args, ranks=2, check=False, command="estimate")
    line = next((l for l in se.splitlines() if l.startswith("ifsi: error:")), "")
    print(f"{what}: rc {rc}, {line}")
    check(rc != 0 and msg in line, f"area data, {what}: one-line error ('{msg}')")
finish()
