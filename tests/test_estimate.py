#!/usr/bin/python3
"""ifsi estimate on the 2D pipe (2 ranks):
- Taylor test of the adjoint gradient: remainder |J(E+h) − J(E) − h dJ/dE| = O(h²), for the
  constant, per-group and piecewise-linear (hat) parameterisations;
- consistency ("inverse crime"): noise-free data made on the inversion's own mesh give E to
  better than 0.01 % at every instant from E0 = 1e4 and 1e7;
- the same two under -time_scheme bdf2 (Taylor at an instant between steps);
- points just off the wall (in the lumen) are observed at their nearest point of Σ;
- bad bounds and bad measurement files give one clear error line and a non-zero exit."""
import json
import shutil

import h5py
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true = 1.3e6
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo"]


def estimate(args, ranks=2, check_rc=True):  # the paper's Problem 2: each instant alone (the default; pinned)
    return run(base + ["-per_instant_horizon", 1] + args, ranks=ranks, check=check_rc, command="estimate")


data_dir = outdir("data")
run(base + ["-output_fields", 0, "-output_dir", data_dir, "-synthetic_data", f"{data_dir}/noisy.h5", "-noise_level", 0.05], ranks=2)
data = f"{data_dir}/interface.h5"

# consistency from far initial guesses
for E0 in (1e4, 1e7):
    out = outdir("est")
    estimate(["-data", data, "-E0", E0, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out])
    with open(f"{out}/estimate.json") as f:
        s = json.load(f)
    errs = [abs(i["E"] / E_true - 1) for i in s["instants"]]
    its = [i["iterations"] for i in s["instants"]]
    print(f"E0 = {E0:g}: max rel. error {max(errs):.2e} over {len(errs)} instants, iterations {its}")
    check(len(errs) == 10 and max(errs) < 1e-4, f"E0 = {E0:g}: E recovered to better than 0.01% at every instant")
    E_consistency = [i["E"] for i in s["instants"]]

# points off the wall by a little (image points scatter about Σ; a coarser Σ's chords pass inside
# a finer one's vertices): every point moved 0.01 into the lumen (a tenth of a facet) is observed
# at its nearest point of Σ, which on the pipe's flat walls is where it was: the same estimate
inside = f"{data_dir}/inside.h5"
shutil.copy(data, inside)
with h5py.File(inside, "r+") as f:
    p = f["points"][...]
    p[:, 1] -= 0.01 * np.sign(p[:, 1])
    f["points"][...] = p
out = outdir("est")
_, so, _ = estimate(["-data", inside, "-E0", 1e7, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out])
with open(f"{out}/estimate.json") as f:
    E_inside = [i["E"] for i in json.load(f)["instants"]]
moved = [l for l in so.splitlines() if "observed at its nearest point of the interface" in l]
diff = max(abs(a / b - 1) for a, b in zip(E_inside, E_consistency)) if len(E_inside) == len(E_consistency) else float("nan")
check(len(moved) == 1 and f"{len(p)} of {len(p)} observation points lie off the wall" in moved[0] and diff < 1e-9,
      f"points 0.01 inside the lumen are observed on Σ: {moved[0].split(': ', 2)[-1] if moved else 'no message'}; E per instant as from the points on Σ to {diff:.1e}")

# BDF2 (-time_scheme bdf2): the adjoint gradient with the BDF factor alpha dt/a0 and the
# displacement history, at an instant off the step grid (dt = 4e-4: t = 1 ms is step 3, alpha =
# 0.5, with two earlier steps in the history); same-scheme data recovered; backward Euler on the
# BDF2 data is not (the check sees the scheme)
b2 = ["-time_scheme", "bdf2"]
b2_dir = outdir("data")
run(base + b2 + ["-T", 4e-3, "-output_fields", 0, "-output_dir", b2_dir], ranks=2)
b2_data = f"{b2_dir}/interface.h5"
_, so, _ = estimate(b2 + ["-data", b2_data, "-T", 4e-3, "-dt", 4e-4, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", outdir("est"), "-taylor_test"])
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("BDF2, off-grid instant: Taylor remainder rates:", " ".join(f"{r:.3f}" for r in rates))
check(len(rates) >= 3 and min(rates) > 1.9, "BDF2: adjoint gradient, Taylor remainder O(h^2)")
for scheme in ("bdf2", "be"):
    out = outdir("est")
    estimate(["-time_scheme", scheme, "-data", b2_data, "-T", 4e-3, "-E0", 1e4, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out])
    with open(f"{out}/estimate.json") as f:
        errs = [abs(i["E"] / E_true - 1) for i in json.load(f)["instants"]]
    print(f"BDF2 data fitted with {scheme}: max rel. error {max(errs):.2e} over {len(errs)} instants")
    if scheme == "bdf2":
        check(len(errs) == 4 and max(errs) < 1e-4, "BDF2: same-scheme data, E recovered to better than 0.01% at every instant")
    else:
        check(max(errs) > 1e-2, "backward Euler does not fit BDF2 data (the recovery check depends on the scheme)")

# a NaN that is masked out must not reach the misfit
def masked_nan(f):
    d = f["displacement"][...]; d[3, 5, 1] = np.nan; f["displacement"][...] = d
    m = np.ones(d.shape[:2], dtype=np.int8); m[3, 5] = 0; f["mask"] = m
import shutil as _sh, h5py as _h5
mpath = f"{outdir('masked')}/masked.h5"
_sh.copy(data, mpath)
with _h5.File(mpath, "r+") as f:
    masked_nan(f)
# (and the Taylor test of the adjoint gradient, at the first instant: the NaN is at the fourth, so
# the test's data are the unmasked file's; one run for both)
out = outdir("est")
_, so, _ = estimate(["-data", mpath, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out, "-taylor_test"])
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("Taylor remainder rates:", " ".join(f"{r:.3f}" for r in rates))
check(len(rates) >= 3 and min(rates) > 1.9, "adjoint gradient: Taylor remainder O(h^2)")
with open(f"{out}/estimate.json") as f:
    errs = [abs(i["E"] / E_true - 1) for i in json.load(f)["instants"]]
check(max(errs) < 1e-4, f"masked NaN ignored: E recovered, max rel. error {max(errs):.1e}")

# Tikhonov (2.10): a dominant weight pulls E to the reference value
out = outdir("est")
estimate(["-data", data, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-reg_tikhonov", 1e9, "-reg_E_ref", 8e5, "-output_dir", out])
with open(f"{out}/estimate.json") as f:
    errs = [abs(i["E"] / 8e5 - 1) for i in json.load(f)["instants"]]
check(max(errs) < 1e-3, f"Tikhonov with a dominant weight: E -> E_reg (max rel. distance {max(errs):.1e})")

# the log-norm term of Prop. 6 with a dominant weight: E -> E_reg as well
out = outdir("est")
estimate(["-data", data, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-reg_log", 1e9, "-reg_E_ref", 8e5, "-output_dir", out])
with open(f"{out}/estimate.json") as f:
    errs = [abs(i["E"] / 8e5 - 1) for i in json.load(f)["instants"]]
check(max(errs) < 1e-3, f"log-norm regularisation (Prop. 6) with a dominant weight: E -> E_reg (max rel. distance {max(errs):.1e})")

# Morozov's discrepancy principle on 5% noise (first 3 instants): at each instant either the
# chosen weight makes the fit explain the data exactly to the noise level, 2J = n_obs (to the
# bisection's resolution), or no weight is needed because the unregularised fit is already
# above it (then the weight is 0)
short = f"{outdir('short')}/noisy3.h5"
with h5py.File(f"{data_dir}/noisy.h5") as fi, h5py.File(short, "w") as fo:
    for k in fi:
        fo[k] = fi[k][:3] if k in ("times", "displacement", "sigma", "mask") else fi[k][...]
out = outdir("est")
estimate(["-data", short, "-T", 0.003, "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-reg_morozov", 1, "-output_dir", out])
with open(f"{out}/estimate.json") as f:
    s = json.load(f)
npts = 242 * 2
ok = True
for i in s["instants"]:
    chi = 2 * i["J"] / npts
    print(f"Morozov: t = {i['t']:.3f}  weight x {i['reg_scale']:.3e}  2J/n_obs = {chi:.4f}  E = {i['E']:.6e}")
    ok &= (i["reg_scale"] > 0 and abs(chi - 1) < 0.01) or (i["reg_scale"] == 0 and chi >= 1)
check(ok and len(s["instants"]) == 3, "Morozov: 2J = n_obs at every instant with a weight, or weight 0 when the unregularised misfit is above")

# the paper's Remark 3: BFGS on log E
out = outdir("est")
estimate(["-data", data, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-estimate_method", "bfgs-log", "-output_dir", out])
with open(f"{out}/estimate.json") as f:
    errs = [abs(i["E"] / E_true - 1) for i in json.load(f)["instants"]]
check(max(errs) < 1e-4, f"bfgs-log (BFGS on log E): E recovered, max rel. error {max(errs):.1e}")

# the other parameterisations: Taylor test and recovery of a known E(x) from same-mesh data
for kind, popts, truth in [("groups", ["-E_param", "groups", "-E_groups", "wall_lower,wall_upper"], [1e6, 2e6]),
                           ("hat", ["-E_param", "hat", "-E_hat_axis", 0, "-E_hat_nodes", "0,3,6"], [1e6, 2e6, 1.5e6])]:
    ddir = outdir(kind)
    run(base + popts + ["-E_values", ",".join(f"{v:g}" for v in truth), "-output_fields", 0, "-output_dir", ddir], ranks=2)
    out = outdir("est")
    _, so, _ = estimate(popts + ["-data", f"{ddir}/interface.h5", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out, "-taylor_test"])
    rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
    with open(f"{out}/estimate.json") as f:
        s = json.load(f)
    err = max(abs(t / v - 1) for i in s["instants"] for t, v in zip(i["theta"], truth))
    print(f"{kind}: Taylor rates {' '.join(f'{r:.3f}' for r in rates)}; max rel. error of {s['parameters']} over the instants {err:.1e}")
    check(len(rates) >= 3 and min(rates) > 1.9, f"{kind}: adjoint gradient, Taylor remainder O(h^2)")
    check(err < 1e-4, f"{kind}: E(x) recovered to better than 0.01% at every instant")

# cell-wise E field (one parameter per wall cell): the gradient is an element loop, not one
# matrix per parameter. Taylor test along a direction, then component by component against
# central differences, on 2 ranks and on 1 (the numbering by centroid does not depend on the
# partition, so the components must agree).
def cell_check(ranks):
    _, so, se = estimate(["-data", data, "-E_param", "cells", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-taylor_test", "-gradient_check", 4,
                          "-output_dir", outdir("cells")], ranks=ranks)
    rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
    comps = {l.split()[2]: (float(l.split()[4]), float(l.split()[7]), float(l.split()[10])) for l in so.splitlines() if l.startswith("gradient check  ")}
    ncells = [int(l.split("parameter(s)")[0].split(",")[-1]) for l in so.splitlines() if "parameter(s)" in l]
    return rates, comps, ncells, so + se
r2, c2, n2, log2 = cell_check(2)
r1, c1, n1, log1 = cell_check(1)
print("cells:", n2, "parameters; Taylor rates", " ".join(f"{r:.3f}" for r in r2))
for k, (adj, fd, rel) in c2.items():
    print(f"  {k}: adjoint {adj:.6e}  FD {fd:.6e}  rel. diff {rel:.1e}  (1 rank: adjoint {c1.get(k, (float('nan'),))[0]:.6e})")
check(len(r2) >= 3 and min(r2) > 1.9, "cells: element-loop adjoint gradient, Taylor remainder O(h^2)")
big = max(abs(v[0]) for v in c2.values()) if c2 else 0
check(len(c2) == 4 and all(rel < 1e-5 for adj, fd, rel in c2.values() if abs(adj) > 1e-3 * big),
      "cells: adjoint gradient components agree with central differences (the significant ones to 1e-5)")
check(set(c1) == set(c2) and all(abs(c1[k][0] - c2[k][0]) <= 1e-8 * big for k in c2), "cells: the same gradient components on 1 and 2 ranks")

# bad input
bad_dir = outdir("bad")
def variant(name, fn):
    path = f"{bad_dir}/{name}.h5"
    shutil.copy(data, path)
    with h5py.File(path, "r+") as f:
        fn(f)
    return path

def nan_disp(f):
    d = f["displacement"][...]; d[3, 5, 1] = np.nan; f["displacement"][...] = d
def late_time(f):
    t = f["times"][...]; t[-1] = 1.0; f["times"][...] = t
def off_wall(f):
    p = f["points"][...]; p[7] = [3.0, 0.0]; f["points"][...] = p
def wrong_dim(f):
    d = f["displacement"][...]; del f["displacement"]; f["displacement"] = d[:, :, :1]

cases = [
    ("E_min >= E_max", ["-data", data, "-E_min", 1e7, "-E_max", 1e6], "0 < -E_min < -E_max"),
    ("E_min <= 0", ["-data", data, "-E_min", 0, "-E_max", 1e6], "0 < -E_min < -E_max"),
    ("E0 outside the bounds", ["-data", data, "-E0", 1e9, "-E_min", 1e3, "-E_max", 1e8], "outside [-E_min, -E_max]"),
    ("missing measurement file", ["-data", f"{bad_dir}/none.h5"], "cannot open measurement file"),
    ("NaN in the data", ["-data", variant("nan", nan_disp)], "is not finite"),
    ("time outside the run", ["-data", variant("late", late_time)], "lies outside the run"),
    ("point off the wall", ["-data", variant("off", off_wall)], "is not on the wall"),
    ("wrong displacement shape", ["-data", variant("dim", wrong_dim)], "expected"),
    ("window option in per-instant mode", ["-data", data, "-window_instants", 2], "applies to -estimate_mode window only"),
    ("window mode with a per-instant method", ["-data", data, "-estimate_mode", "window", "-estimate_method", "sd"], "per-instant optimiser"),
    ("groups that do not tile the wall", ["-data", data, "-E_param", "groups", "-E_groups", "wall_lower"], "must tile the wall"),
]
# (independent runs that fail at their input, mostly MPI start-up latency: three at a time)
from concurrent.futures import ThreadPoolExecutor
pool = ThreadPoolExecutor(max_workers=3)
jobs = [(what, msg, pool.submit(estimate, args + ["-output_dir", f"{bad_dir}/out{i}"], check_rc=False)) for i, (what, args, msg) in enumerate(cases)]
for what, msg, job in jobs:
    rc, so, se = job.result()
    lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
    ok = rc != 0 and len(lines) == 1 and msg in lines[0] and "Caught signal" not in se
    check(ok, f"{what}: " + (lines[0] if lines else se[-300:]))
finish()
