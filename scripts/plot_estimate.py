#!/usr/bin/python3
"""What an estimate says at a glance: E per instant (or window) with its three error measures, and
the residual (data - fit) in space and time.

    scripts/plot_estimate.py DIR/estimate.json [--E-true 1.3e6] -o estimate.png
        [--fit DIR/fit.h5 [--data measurements.h5] --residual-output residual.png]

estimate.png, left: E_k against t with two bars per record: the noise bar (±2 std: the total std
when the record carries one, i.e. with what the earlier instants hand on, else the Laplace std) and,
wider and lighter, the discretisation bar from `-error_check` (±2 × the record's change on refitting
at dt/2 combined with its spatial error: the Richardson estimate where an order was observed for
the record, else the larger of its h/2 and 2h changes); the true value and the weighted mean as
lines. Right: chi^2 per datum of each record (1 = the misfit is at the noise level).
residual.png: (data - fit) / sigma at the data points, binned along the first coordinate (the
vessel's axis), against t; beside it its RMS per instant (1 = noise). Every observation kind
(displacements: their normal component; normal components; surfaces: the signed distance to
the model's wall, each frame's own points; diameters and areas: per station), from the residual the
estimate writes into fit.h5 (--data only for a fit.h5 of an older run, displacements only). A model error shows as a
pattern in space and time; noise as salt and pepper.
"""
import argparse
import json
import math
import sys
import warnings

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
except ImportError as exc:
    sys.exit(f"plot_estimate.py: needs {exc.name}; run it with /usr/bin/python3 (Debian's python3-numpy, -matplotlib)")


def number(x):
    return float("nan") if x is None else float(x)


def discretisation_per_record(ec, n):
    """±1 discretisation error per record, relative (nan where -error_check did not run)."""
    if not ec:
        return np.full(n, np.nan)

    def per(key):
        v = ec.get(key, {}).get("relative_change_per_record")
        return np.array([number(x) for x in v]) if v and len(v) == n else None
    dt = per("dt_half")
    hh, h2 = per("h_half"), per("h_double")
    ho = ec.get("h_order", {})
    rich = ho.get("relative_error_estimate_per_record")
    rich = np.array([number(x) for x in rich]) if rich and len(rich) == n else None
    order = ho.get("order_per_record")
    order = np.array([number(x) for x in order]) if order and len(order) == n else None
    h = np.zeros(n)
    if hh is not None:
        h = np.abs(hh) if h2 is None else np.maximum(np.abs(hh), np.abs(h2))
    if rich is not None and order is not None:  # where the record's own order is observed and sensible
        ok = np.isfinite(rich) & np.isfinite(order) & (order > 0.5) & (order < 6)
        h = np.where(ok, np.abs(rich), h)
    d = np.zeros(n) if dt is None else np.abs(dt)
    return np.sqrt(d**2 + h**2)


def read_obs(path):
    import h5py
    with h5py.File(path, "r") as f:
        o = {k: np.asarray(f[k][...], dtype=float) for k in ("points", "times", "displacement", "normals") if k in f}
        o["sigma"] = np.asarray(f["sigma"][...], dtype=float) if "sigma" in f else None
    o["times"] = o["times"].reshape(-1)
    return o


def residual_from_fit(fit_path):
    """fit.h5's own residual (written since Dec 2026, every kind): (data - fit) at the fit's
    instants in units of σ where the data had σ, NaN where a datum is absent (a surface point
    off its frame); the normal component for displacements. None for an older fit.h5."""
    import h5py
    with h5py.File(fit_path, "r") as f:
        if "residual" not in f:
            return None
        sig = "residual_over_sigma" in f
        r = np.asarray(f["residual_over_sigma" if sig else "residual"][...], dtype=float)
        pts = np.asarray(f["points"][...], dtype=float)
        t = np.asarray(f["times"][...], dtype=float).reshape(-1)
        if r.ndim == 3:
            if "normals" not in f:
                sys.exit(f"plot_estimate.py: {fit_path}: displacement residuals without normals")
            r = np.einsum("tpd,pd->tp", r, np.asarray(f["normals"][...], dtype=float))
        kind = next((k for k in ("normal_displacement", "surface_distance", "diameter_change", "area_change") if k in f), "displacement")
    what = {"displacement": "(data − fit)·n", "normal_displacement": "(data − fit) along n", "surface_distance": "(surface distance − fit)", "diameter_change": "(width − fit)", "area_change": "(area − fit)"}[kind]
    return pts, t, r, what + (" / σ" if sig else " [cm]"), sig


def residual_plot(data_path, fit_path, out):
    got = residual_from_fit(fit_path)
    if got is not None:
        pts, times, r, label, sig = got
    else:  # an older fit.h5: the displacement data's residual from both files
        if not data_path:
            sys.exit(f"plot_estimate.py: {fit_path} holds no residual (an older run): give the data too (--data)")
        d, f = read_obs(data_path), read_obs(fit_path)
        if "displacement" not in d or "displacement" not in f:  # docs/inverse.md "Observation kinds"
            sys.exit(f"plot_estimate.py: {fit_path} holds no residual and {data_path} another kind than displacements: re-run the estimate (its fit.h5 then holds the residual)")
        if d["points"].shape != f["points"].shape or np.max(np.abs(d["points"] - f["points"])) > 1e-9 * max(1.0, np.max(np.abs(d["points"]))):
            sys.exit(f"plot_estimate.py: {data_path} and {fit_path} are not on the same points")
        ks = [int(np.argmin(np.abs(f["times"] - t))) for t in d["times"]]
        if any(abs(f["times"][k] - t) > 1e-9 + 1e-6 * abs(t) for k, t in zip(ks, d["times"])):
            sys.exit(f"plot_estimate.py: {fit_path} lacks some instants of {data_path}")
        r = np.einsum("tpd,pd->tp", d["displacement"] - f["displacement"][ks], d["normals"])
        sig = d["sigma"] is not None
        if sig:
            r = r / np.where(d["sigma"] > 0, d["sigma"], np.nan)
        label = "(data − fit)·n / σ" if sig else "(data − fit)·n [cm]"
        pts, times = d["points"], d["times"]
    d = {"points": pts, "times": times, "sigma": True if sig else None}
    x = d["points"][:, 0]
    nb = int(min(60, max(5, len(np.unique(np.round(x, 9))) // 4)))
    edges = np.linspace(x.min(), x.max() + 1e-12, nb + 1)
    b = np.clip(np.digitize(x, edges) - 1, 0, nb - 1)
    img = np.full((len(d["times"]), nb), np.nan)
    with warnings.catch_warnings():  # (a bin without a point of that frame, for surfaces: NaN)
        warnings.simplefilter("ignore", RuntimeWarning)
        for j in range(nb):
            s = b == j
            if s.any():
                img[:, j] = np.nanmean(r[:, s], axis=1)
        rms = np.sqrt(np.nanmean(r**2, axis=1))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9.5, 3.6), gridspec_kw={"width_ratios": [3, 1]})
    lim = np.nanmax(np.abs(img)) if np.isfinite(img).any() else 1.0
    t_ms = 1e3 * d["times"]
    dt = np.diff(t_ms).min() if len(t_ms) > 1 else 1.0
    tb = np.concatenate([t_ms - dt / 2, [t_ms[-1] + dt / 2]]) if len(t_ms) > 1 else np.array([t_ms[0] - 0.5, t_ms[0] + 0.5])
    m = ax.pcolormesh(edges, tb, img, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="flat")
    fig.colorbar(m, ax=ax, label="mean over the bin of " + label)
    ax.set_xlabel("position along the axis (first coordinate) [cm]")
    ax.set_ylabel("t [ms]")
    ax.set_title("residual in space and time")
    ax2.plot(rms, t_ms, "o-", ms=3)
    ax2.axvline(1.0 if d["sigma"] is not None else 0.0, color="gray", ls="--", lw=1)
    ax2.set_xlabel("RMS of " + ("r/σ" if d["sigma"] is not None else "r"))
    ax2.set_ylim(ax.get_ylim())
    ax2.set_title("per instant")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    print(f"plot_estimate.py: wrote {out} (RMS of {label} per instant {np.nanmin(rms):.3g} .. {np.nanmax(rms):.3g})")


ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("summary", help="estimate.json")
ap.add_argument("--E-true", type=float, help="the true modulus (synthetic data), drawn as a line")
ap.add_argument("-o", "--output", default="estimate.png")
ap.add_argument("--data", help="the measurements (HDF5) for the residual picture")
ap.add_argument("--fit", help="the fit's interface history (DIR/fit.h5)")
ap.add_argument("--residual-output", default="residual.png")
a = ap.parse_args()
try:
    with open(a.summary) as fh:
        s = json.load(fh)
    recs = s["windows"] if s.get("mode") == "window" else s["instants"]  # (a window's record: its last instant's t)
except (OSError, KeyError, ValueError) as e:
    sys.exit(f"plot_estimate.py: {a.summary}: {e}")
if not recs:
    sys.exit(f"plot_estimate.py: {a.summary} has no records")
t = 1e3 * np.array([r["t"] for r in recs])
E = np.array([number(r["E"]) for r in recs])
lap = np.array([number(r.get("laplace_std")) for r in recs])
tot = np.array([number(r.get("std_total")) for r in recs])
noise = np.where(np.isfinite(tot), tot, lap)
disc = discretisation_per_record(s.get("error_check"), len(recs)) * np.abs(E)
chi2 = np.array([number(r.get("chi2_per_datum")) for r in recs])

fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), gridspec_kw={"width_ratios": [2.2, 1]})
w = 0.35 * (np.diff(t).min() if len(t) > 1 else 1.0)
if np.isfinite(disc).any():
    for tk, Ek, dk in zip(t, E, disc):
        if np.isfinite(dk):
            ax.add_patch(plt.Rectangle((tk - w, Ek - 2 * dk), 2 * w, 4 * dk, color="tab:orange", alpha=0.35, lw=0))
    ax.plot([], [], "s", color="tab:orange", alpha=0.5, label="±2 × discretisation (Δt/2, h)")
ax.errorbar(t, E, yerr=2 * noise, fmt="o", ms=4, capsize=3, color="tab:blue", label="E, ±2 std (noise" + (", with what earlier instants hand on)" if np.isfinite(tot).any() else ")"))
if a.E_true:
    ax.axhline(a.E_true, color="k", lw=1, ls="--", label="true E")
wm = s.get("sequence", {}).get("weighted_mean")
if wm is not None:
    ax.axhline(wm, color="tab:blue", lw=1, ls=":", label=f"weighted mean {wm:.4g}")
ax.set_xlabel("t [ms]")
ax.set_ylabel("E [dyn/cm²]")
ax.set_title(f"E per {'window' if s.get('mode') == 'window' else 'instant'} ({s.get('time_scheme', '')}, Δt = {s.get('dt', float('nan')):g})")
ax.legend(frameon=False, fontsize=8)
if np.isfinite(chi2).any():
    ax2.plot(t, chi2, "o-", ms=4)
    ax2.axhline(1.0, color="gray", ls="--", lw=1)
    ax2.set_yscale("log")
    ax2.set_ylabel("χ² per datum")
    ax2.set_title("misfit against the noise level")
else:
    ax2.text(0.5, 0.5, "no σ in the data:\nno χ²", ha="center", va="center", transform=ax2.transAxes)
ax2.set_xlabel("t [ms]")
fig.tight_layout()
fig.savefig(a.output, dpi=130)
print(f"plot_estimate.py: wrote {a.output} ({len(recs)} records; noise std {np.nanmean(noise / np.abs(E)) * 100:.2f} %, "
      f"discretisation {np.nanmean(disc / np.abs(E)) * 100 if np.isfinite(disc).any() else math.nan:.2f} % of E on average)")
if a.data or a.fit:
    if not a.fit:
        sys.exit("plot_estimate.py: the residual picture needs the fit (--fit DIR/fit.h5)")
    residual_plot(a.data, a.fit, a.residual_output)
