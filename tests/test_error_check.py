#!/usr/bin/python3
"""ifsi estimate -error_check (2 ranks): the discretisation error bar of an estimate.
Data from a run with dt/4 (same mesh, 1 % Gaussian noise with sigma in the file) are fitted at
dt = 1 ms by backward Euler, whose time error biases E by several percent. The refit at dt/2
must move E towards the truth (it halves a first-order error), the reported discretisation
error must exceed the noise std (so the run says discretisation, not noise, limits it), and the
summary must carry the three error measures: Laplace std, the refit changes and chi^2. The h
part: on a mesh that is not a refinement the order in h is reported as not established; on a
refined one (-dm_refine 1) the coarser level is refitted too and the observed order and the
Richardson estimate must be those of the three refits' E (recomputed here from their files).
The refits are linearised by default (one forward run of each refined model along the fit, its
defect through the fit's sensitivities and chain tangents): they are compared with full refits
(-error_check_refit full) in window mode and per instant, and the chain's inherited gains
(from the fit-level chain tangents) with the fit's own (its inherited tangent per horizon)."""
import json
import os

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true = 1.3e6
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-T", "2e-3"]


ddir = outdir("data")
run(base + ["-dt", 2.5e-4, "-output_fields", 0, "-output_dir", ddir, "-synthetic_data", f"{ddir}/m.h5",
            "-noise_level", 0.01, "-noise_type", "gaussian", "-noise_seed", 3, "-sample_steps", 4], ranks=2)
out = outdir("est")
_, so, _ = run(base + ["-data", f"{ddir}/m.h5", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-output_dir", out, "-error_check"], ranks=2, command="estimate")
line = [l for l in so.splitlines() if "limits this estimate" in l]
print(line[0] if line else so[-1500:])
with open(f"{out}/estimate.json") as f:
    s = json.load(f)
ec = s.get("error_check", {})
E = s["E_mean"]
E_dt = ec.get("dt_half", {}).get("E_mean")
E_h = ec.get("h_half", {}).get("E_mean")
print(f"E = {E:.6e} ({100 * (E / E_true - 1):+.2f} %), refit dt/2: {E_dt:.6e}, h/2: {E_h:.6e}; noise std {ec.get('noise_std')}, chi2/datum {s.get('chi2_per_datum')}")
check(E_dt is not None and E_h is not None and ec["dt_half"]["dt"] == 5e-4 and ec["h_half"]["dm_refine"] == 1, "error_check: refits at dt/2 and on the refined mesh recorded")
check(abs(E_dt - E_true) < 0.75 * abs(E - E_true), "error_check: the dt/2 refit moves E towards the truth (first-order time error roughly halved)")
check(ec.get("limited_by") == "discretisation" and ec["discretisation_error"] > ec["noise_std"] > 0, "error_check: discretisation error above the noise std is reported as the limit")
check(s.get("chi2_per_datum") is not None and 0.5 < s["chi2_per_datum"] < 1e4 and s["sigma_from_data"], "summary: chi2 per datum with sigma from the data")
check(len(line) == 1, "error_check: one summary line with the three error measures")
ho = ec.get("h_order", {})
check(ho.get("established") is False and "coarser" in ho.get("why", "") and "h_double" not in ec, "error_check on an unrefined mesh: order in h not established, said so")
# a refined mesh: refits at 2h (-dm_refine 0), h, h/2 (-dm_refine 2) give the observed order
out_r = outdir("est_refined")
run(base + ["-data", f"{ddir}/m.h5", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-output_dir", out_r, "-error_check",
            "-mesh_h", 0.2, "-dm_refine", 1], ranks=2, command="estimate")
with open(f"{out_r}/estimate.json") as f:
    sr = json.load(f)
ecr = sr["error_check"]
E1 = sr["E_mean"]


def refit_E(d):
    """a refit's mean E from its own directory: a linearised refit's record, or a full refit's summary"""
    if os.path.exists(f"{d}/linearised_refit.json"):
        lr = json.load(open(f"{d}/linearised_refit.json"))
        m = len(lr["parameters"])
        return sum(lr["theta"][::m]) / len(lr["t"])
    return json.load(open(f"{d}/estimate.json"))["E_mean"]


check(ecr.get("refit_method") == "linearised", "error_check in one window: linearised refits by default")
E0 = refit_E(f"{out_r}/error_check_h_double")
E2 = refit_E(f"{out_r}/error_check_h_half")
import math
d1, d2 = E1 - E0, E2 - E1
hor = ecr.get("h_order", {})
print(f"refined mesh: E(2h) {E0:.6e}, E(h) {E1:.6e}, E(h/2) {E2:.6e}; h_order {hor}")
check(ecr["h_double"]["dm_refine"] == 0 and ecr["h_half"]["dm_refine"] == 2, "error_check on a refined mesh: refits on the coarser and the finer level recorded")
if d1 * d2 > 0 and abs(d2) < abs(d1):
    p = math.log2(d1 / d2)
    err = d2 * 2 ** p / (2 ** p - 1)
    check(hor.get("established") is True and abs(hor["order"] - p) < 1e-9 and abs(hor["error_estimate"] - err) < 1e-9 * E1, "error_check: observed order and Richardson estimate from the three fits")
    check(abs(ecr["discretisation_error"] - max(abs(err), abs(ecr["dt_half"]["change"]))) < 1e-9 * E1, "error_check: the h part of the bar is the Richardson estimate")
else:
    check(hor.get("established") is False and hor.get("why"), "error_check: non-monotone changes give no order, and say why")
# the same with full refits: the linearised changes are first order in the defect (exact for one
# window but for the refined model's own change of sensitivity): within 10 % of the full ones
out_rf = outdir("est_refined_full")
run(base + ["-data", f"{ddir}/m.h5", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-output_dir", out_rf, "-error_check",
            "-mesh_h", 0.2, "-dm_refine", 1, "-error_check_refit", "full"], ranks=2, command="estimate")
ecf = json.load(open(f"{out_rf}/estimate.json"))["error_check"]
for k in ("dt_half", "h_half", "h_double"):
    a, b = ecr[k]["relative_change"], ecf[k]["relative_change"]
    print(f"window, {k}: linearised {100 * a:+.3f} %, full {100 * b:+.3f} %")
    check(ecf.get("refit_method") == "full" and abs(a / b - 1) < 0.1, f"error_check {k} in one window: the linearised refit within 10 % of the full refit's change")
# per-instant mode: each instant's change on the dt/2 refit, recomputed from the two runs' files
out_pi = outdir("est_pi")
_, so_pi, _ = run(base + ["-data", f"{ddir}/m.h5", "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-per_instant_horizon", 1, "-output_dir", out_pi, "-error_check", "-error_check_h", 0, "-error_check_refit", "full"], ranks=2, command="estimate")
with open(f"{out_pi}/estimate.json") as f:
    spi = json.load(f)
with open(f"{out_pi}/error_check_dt_half/estimate.json") as f:
    shalf = json.load(f)
rec = spi["error_check"]["dt_half"]
want = [h["E"] / b["E"] - 1 for b, h in zip(spi["instants"], shalf["instants"])]
got = rec.get("relative_change_per_record", [])
print(f"per-instant dt/2 changes {got}, from the files {want}; worst {rec.get('worst_record')}")
check(len(got) == len(want) == 2 and all(abs(g - w) < 1e-12 for g, w in zip(got, want)), "error_check per instant: every instant's dt/2 change recorded")
check(rec.get("worst_record", {}).get("relative_change") == max(got, key=abs) if got else False, "error_check per instant: the largest change is the worst record")
its = [h["iterations"] for h in shalf["instants"]]
print(f"dt/2 refit: Gauss-Newton iterations per instant {its} (from the fit's E per instant)")
check(shalf["instants"] and all(i <= 2 for i in its), "error_check per instant: the dt/2 refit starts each instant from the fit's E and needs at most two Gauss-Newton steps")
# the refits' linearised Gauss-Newton step (the default: one step per instant, not evaluated, where
# its estimated second-order error is below the stop rule) against refits iterated to the stop
# rule, on data of another mesh and step (h = 0.1 at dt/2, fitted at h = 0.2, the default horizon):
# per-instant changes up to ~50 %, most instants linearised
fdir = outdir("foreign")
fcase = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-T", 2e-3, "-mesh", f"{MESHES}/pipe2d.geo", "-dm_refine", 0]
run(fcase + ["-mesh_h", 0.1, "-dt", 5e-5, "-sample_steps", 4, "-noise_level", 0.05, "-noise_seed", 1, "-output_fields", 0, "-output_dir", fdir, "-synthetic_data", f"{fdir}/m.h5"], ranks=2)
refits = {}
for tag, extra in (("linearised", []), ("iterated", ["-error_check_iterate"])):
    d = outdir("est_" + tag)
    _, so_f, _ = run(fcase + ["-mesh_h", 0.2, "-data", f"{fdir}/m.h5", "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", d, "-error_check", "-error_check_h", 0] + extra, ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        refits[tag] = json.load(f)
    for k in ("dt_half",):  # (the step's linearisation is the refit's, whichever option changed: Δt/2 alone, for the suite's budget)
        with open(f"{d}/error_check_{k}/estimate.json") as f:
            refits[tag][k] = json.load(f)["instants"]
    if tag == "linearised":  # the default tries the chain-linearised refits first: here the first instants change by far more than first order allows
        fallback = [l for l in so_f.splitlines() if "error check by full refits (a linearised change" in l]
        print(fallback)
        check(len(fallback) == 1 and refits[tag]["error_check"]["refit_method"] == "full", "error_check: linearised changes beyond their range (25 % of an estimate) (or beyond its bounds) fall back to full refits, said in one line")
lin, it = refits["linearised"], refits["iterated"]
for k in ("dt_half",):
    dev = [abs(a["E"] - b["E"]) / c["laplace_std"] for a, b, c in zip(lin[k], it[k], lin["instants"])]
    bars = (lin["error_check"][k]["relative_change"], it["error_check"][k]["relative_change"])
    nlin = sum("linearised" in h["stop"] for h in lin[k])
    solves = [sum(h["state_solves"] for h in r[k]) for r in (lin, it)]
    print(f"{k} refit, linearised vs iterated: bar {100 * bars[0]:+.3f} % vs {100 * bars[1]:+.3f} %; per instant |dE| / Laplace std max {max(dev):.3f}; "
          f"{nlin} of {len(dev)} instants linearised; state solves {solves[0]} vs {solves[1]}")
    check(len(dev) >= 10 and abs(bars[0] / bars[1] - 1) < 0.05 and max(dev) < 0.5, f"error_check {k}: the linearised refits' bar within 5 % of the iterated one's, every instant within 0.5 Laplace std")
    check(nlin >= len(dev) // 2 and solves[0] < 0.7 * solves[1], f"error_check {k}: most instants linearised, the refit's state solves cut by 30 % or more")
# the chain-linearised refits (the default) against full ones (each instant a linearised Gauss-Newton
# step on the refined model) where the changes are within range: the same data from 1 ms on (the
# wave's arrival before is far from first order), horizon 3 (the chain's inherited part matters:
# gains -0.7 ... -1.5); dt/2 only. Per instant within half a Laplace std, the bar within 10 %; and
# the chain's inherited gains (from the fit-level chain tangents) the fit's own (its inherited
# tangent along each horizon): two computations of one derivative
import h5py
with h5py.File(f"{fdir}/m.h5") as src, h5py.File(f"{fdir}/from1ms.h5", "w") as dst:
    t = src["times"][()]
    keep = t > 0.999e-3
    for key in src:
        v = src[key][()]
        dst[key] = v[keep] if v.ndim >= 1 and v.shape[0] == len(t) and key not in ("points", "normals") else v
    for a, v in src.attrs.items():
        dst.attrs[a] = v
chain = {}
for tag, extra in (("chain", []), ("full", ["-error_check_refit", "full"])):
    d = outdir("est_" + tag)
    run(fcase + ["-mesh_h", 0.2, "-data", f"{fdir}/from1ms.h5", "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", d, "-error_check", "-error_check_h", 0] + extra, ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        chain[tag] = json.load(f)
    chain[tag]["dir"] = d
ch, fu = chain["chain"], chain["full"]
lr = json.load(open(f"{ch['dir']}/error_check_dt_half/linearised_refit.json"))
fr = json.load(open(f"{fu['dir']}/error_check_dt_half/estimate.json"))["instants"]
dev = [abs(e - b["E"]) / c["laplace_std"] for e, b, c in zip(lr["theta"], fr, ch["instants"])]
bars = (ch["error_check"]["dt_half"]["relative_change"], fu["error_check"]["dt_half"]["relative_change"])
print(f"dt/2 refit, chain-linearised vs full: bar {100 * bars[0]:+.3f} % vs {100 * bars[1]:+.3f} %; per instant |dE| / Laplace std {[round(x, 2) for x in dev]}")
check(ch["error_check"].get("refit_method") == "linearised" and fu["error_check"].get("refit_method") == "full", "error_check: chain-linearised refits by default where they apply, full ones when asked")
check(len(dev) == 6 and max(dev) < 0.5 and abs(bars[0] / bars[1] - 1) < 0.1, "error_check dt/2: the chain-linearised refit within half a Laplace std of the full refit per instant, its bar within 10 %")
# the recursion through the chain intervals, recomputed from the record (which estimate ran which interval)
Hz = lr["horizon"]
redo = []
for k, (own, cpl) in enumerate(zip(lr["own_change"], lr["chain_coupling"])):
    redo.append(own - sum(c * redo[j + Hz - 1] for j, c in enumerate(cpl)))
check(Hz == 3 and len(lr["chain_coupling"][-1]) == len(redo) - Hz and all(abs(a - b) <= 1e-9 * max(1.0, abs(b)) for a, b in zip(redo, lr["change"])),
      "error_check: each instant's change is its own less the earlier changes' through the chain intervals before its horizon")
pairs = [(a.get("inherited_gain"), b) for a, b in zip(ch["instants"], lr["inherited_gain_chain"]) if a.get("inherited_gain") is not None]
print(f"inherited gains: the fit's {[round(a, 4) for a, _ in pairs]}, the chain's {[round(b, 4) for _, b in pairs]}")
check(len(pairs) >= 3 and all(b is not None and abs(a - b) < 0.01 + 0.05 * abs(a) for a, b in pairs), "error_check: the chain tangents' inherited gains agree with the fit's own")
# several windows (2 instants each, E alone): the chain of windows, each window's start carrying the
# earlier windows' changes through their chain tangents; per window within a quarter of its std
wins = {}
for tag, extra in (("chain", []), ("full", ["-error_check_refit", "full"])):
    d = outdir("win_" + tag)
    run(fcase + ["-mesh_h", 0.2, "-data", f"{fdir}/from1ms.h5", "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-window_instants", 2, "-output_dir", d, "-error_check", "-error_check_h", 0] + extra, ranks=2, command="estimate")
    with open(f"{d}/estimate.json") as f:
        wins[tag] = json.load(f)
wc, wf = wins["chain"], wins["full"]
a, b = wc["error_check"]["dt_half"]["relative_change_per_record"], wf["error_check"]["dt_half"]["relative_change_per_record"]
devw = [abs(x - y) * w["E"] / w["theta_std"][0] for x, y, w in zip(a, b, wc["windows"])]
print(f"windows of 2 instants, dt/2: linearised {[round(100 * x, 3) for x in a]} %, full {[round(100 * x, 3) for x in b]} %; |difference| / std {[round(x, 3) for x in devw]}")
check(wc["error_check"]["refit_method"] == "linearised" and len(devw) == 3 and max(devw) < 0.25, "error_check, several windows: each window's linearised change within a quarter of its std of the full refit's")
# the sequence's spread against the noise stds and each instant's discretisation bar together
# (s_k^2 = total std_k^2 + (E_k dt/2 change_k)^2, recomputed here), and the one verdict line
sq = spi["error_check"].get("sequence_with_discretisation", {})
Es = [i["E"] for i in spi["instants"]]
ss = [math.hypot(i["std_total"] if i.get("std_total") is not None else i["laplace_std"], e * abs(c)) for i, e, c in zip(spi["instants"], Es, got)]
wm = sum(e / s ** 2 for e, s in zip(Es, ss)) / sum(1 / s ** 2 for s in ss)
chi2_both = sum((e - wm) ** 2 / s ** 2 for e, s in zip(Es, ss)) / (len(Es) - 1)
verdict = [l for l in so_pi.splitlines() if "per-instant E spread" in l]
print(f"sequence: chi2 {sq.get('chi2_per_instant')} with the discretisation bars (recomputed {chi2_both:.6g}), {sq.get('chi2_per_instant_noise_only')} against the noise alone; {verdict}")
check(sq and abs(sq["chi2_per_instant"] / chi2_both - 1) < 1e-9 and sq["chi2_per_instant"] < sq["chi2_per_instant_noise_only"]
      and len(verdict) == 1 and (("within its noise and discretisation bars" in verdict[0]) == sq["consistent"]) and (("WARNING" in verdict[0]) != sq["consistent"]),
      "error_check per instant: the sequence judged against its noise and discretisation bars, one verdict line that agrees with estimate.json")
bad_rc, _, bad_se = run(base + ["-data", f"{ddir}/m.h5", "-E_param", "cells", "-output_dir", outdir("bad"), "-error_check"], ranks=2, check=False, command="estimate")
err = [l for l in bad_se.splitlines() if "error_check" in l]
check(bad_rc != 0 and len(err) >= 1, "error_check with -E_param cells: clear error, non-zero exit")
finish()
