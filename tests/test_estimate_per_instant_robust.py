#!/usr/bin/python3
"""Per-instant estimates under model error and their bars (issue 31; docs/inverse.md "Per-instant
mode under model error"), 2 ranks, the shipped pipe physics (options/pipe2d.opts: BDF2, Δt = 0.1
ms) fitted on the structured h = 0.2 mesh, the first 3 ms, 5 % noise with σ in the files:
- foreign-like data (the structured h = 0.1 mesh at Δt/2: another mesh and step than the fit),
  instants every 2 steps. The paper's formulation (-per_instant_horizon 1: each instant alone,
  from the state the previous estimates left) feeds its errors forward: an inherited gain
  |dE_k/dE_{k−1}| above 1 (an error grows from instant to instant) and a sequence whose second half
  still swings by more than 30 % about the window fit; `estimate` warns (one line, pointing to
  window mode) because the spread exceeds its stds. The moving horizon (-per_instant_horizon 3: 3 instants per
  fit, from the state 3 instants back) keeps every inherited gain below 1, its second half within
  5 % of the window fit (its mean within 2 %), and warns too (the spread is the fit mesh's error at
  each instant, which no noise std holds);
- same-mesh, same-Δt noisy data (noise the only error), instants every 2 steps: the sequence's
  spread is what its total stds (the Laplace std with the uncertainty inherited from the earlier
  instants) allow, χ² per instant below the warning level and no warning, in both formulations;
  for the paper's, its conditional Laplace stds alone give χ² above 4;
- instants between steps (every 2.5 steps: half of them interpolated in time), noise-free, made
  from the same run's interface motion by the linear interpolation the fit assumes: the default
  mode recovers E to 1e-6 at every instant."""
import json

import h5py
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true = 1.3e6
fitmesh = ["-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0]
case = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-T", 3e-3]
noise = ["-noise_level", 0.05, "-noise_seed", 1, "-output_fields", 0, "-checkpoint_every", 0]


def forward(mesh, dt, every, name):
    d = outdir(name)
    run(case + mesh + noise + ["-dt", dt, "-sample_steps", every, "-output_dir", d, "-synthetic_data", f"{d}/m.h5"], ranks=2)
    return d


def estimate(data, extra=()):
    d = outdir("est")
    _, so, _ = run(case + fitmesh + ["-data", data, "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-checkpoint_every", 0, "-output_dir", d, *extra], ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        return json.load(f), so


def chi2(E, s):
    w = [1 / x ** 2 for x in s]
    m = sum(e * wi for e, wi in zip(E, w)) / sum(w)
    return sum((e - m) ** 2 * wi for e, wi in zip(E, w)) / (len(E) - 1)


warned = "WARNING: the per-instant E spread"
foreign = forward(["-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.1, "-dm_refine", 0], 5e-5, 4, "foreign") + "/m.h5"
win, _ = estimate(foreign, ["-estimate_mode", "window"])
E_win = win["windows"][0]["E"]
print(f"foreign data, window fit: E = {E_win:.5e} ({100 * (E_win / E_true - 1):+.2f} % against the truth: the fit mesh's spatial error)")
for H in (1, 3):
    s, so = estimate(foreign, ["-per_instant_horizon", H])
    E = [i["E"] for i in s["instants"]]
    g = [abs(i["inherited_gain"]) for i in s["instants"] if i["inherited_gain"] is not None]
    q = s["sequence"]
    late = E[len(E) // 2:]
    late_mean, late_dev = sum(late) / len(late), max(abs(e / E_win - 1) for e in late)
    print(f"foreign data, horizon {H} ({'the paper' if H == 1 else 'the moving horizon'}): E/1e6 = {' '.join(f'{e / 1e6:.3f}' for e in E)}")
    print(f"  max |gain| {max(g):.2f}, chi2 per instant {q['chi2_per_instant']:.3g}, second half: mean {100 * (late_mean / E_win - 1):+.2f} %, largest deviation {100 * late_dev:.1f} % from the window fit; warned: {warned in so}")
    check(s["per_instant_horizon"] == H, f"horizon {H}: the summary records it")
    check(warned in so and "-estimate_mode window" in so and q["consistent"] is False, f"horizon {H}, foreign data: the spread exceeds the stds and estimate warns, pointing to window mode")
    if H == 1:
        check(max(g) > 1 and late_dev > 0.3, "the paper's formulation on foreign data: an inherited gain above 1 and a second half still swinging by more than 30 % (the error fed forward)")
    else:
        check(max(g) < 1, "the moving horizon (3) on foreign data: every inherited gain below 1 (an error does not grow)")
        check(late_dev < 0.05 and abs(late_mean / E_win - 1) < 0.02, "the moving horizon (3) on foreign data: its second half within 5 % of the window fit, its mean within 2 %")

own = forward(fitmesh, 1e-4, 2, "own")
for H in (1, 3):
    s, so = estimate(f"{own}/m.h5", ["-per_instant_horizon", H])
    E = [i["E"] for i in s["instants"]]
    lap = [i["laplace_std"] for i in s["instants"]]
    q = s["sequence"]
    print(f"own-mesh data, horizon {H}: E/1e6 = {' '.join(f'{e / 1e6:.3f}' for e in E)}; chi2 per instant {q['chi2_per_instant']:.3g} with the total stds, {chi2(E, lap):.3g} with the Laplace ones; weighted mean {q['weighted_mean']:.5e} +- {q['weighted_mean_std']:.2e}")
    check(q["chi2_per_instant"] < q["warn_above"] and q["consistent"] and warned not in so, f"horizon {H}, own-mesh noisy data: the spread within what the total stds allow, no warning")
    if H == 1:
        check(chi2(E, lap) > 4, "the paper's formulation, own-mesh noisy data: its Laplace stds alone understate the spread (the inherited part is needed)")

# instants between steps: every 0.25 ms = 2.5 steps, from the noise-free interface motion at every
# step, linearly interpolated in time (the fit's own interpolation: exact for the discrete model)
with h5py.File(f"{own}/interface.h5", "r") as f:
    t, D = f["times"][...], f["displacement"][...]
    pts, nrm = f["points"][...], f["normals"][...]
tau = np.arange(1, 13) * 2.5e-4
Dt = np.array([np.array([np.interp(x, np.r_[0.0, t], np.r_[0.0, D[:, i, c]]) for i in range(D.shape[1]) for c in range(D.shape[2])]).reshape(D.shape[1:]) for x in tau])
between = f"{own}/between.h5"
with h5py.File(between, "w") as f:
    f["points"], f["normals"], f["times"], f["displacement"] = pts, nrm, tau, Dt
s, so = estimate(between)
err = max(abs(i["E"] / E_true - 1) for i in s["instants"])
print(f"instants every 0.25 ms (half between steps), noise-free: {len(s['instants'])} instants, max error {err:.1e}; {so.splitlines()[0][-150:]}")
check("(6 between steps, interpolated" in so and len(s["instants"]) == 12 and all(i["converged"] for i in s["instants"]) and err < 1e-6,
      "instants between steps (6 of 12 interpolated in time), the default mode: E recovered to 1e-6 at every instant")
finish()
