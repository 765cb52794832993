#!/usr/bin/python3
"""Convergence history of E_k at the first measurement instant (paper Fig. 5.1; E on a log axis), one panel per
estimate.json (e.g. runs from different initial guesses E0).

    scripts/plot_convergence.py RUN1/estimate.json [RUN2/estimate.json ...] [--E-true 1.3e6] -o fig.png
"""
import argparse
import json
import os
import sys

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit("plot_convergence.py: needs matplotlib; run it with /usr/bin/python3")

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("files", nargs="+")
ap.add_argument("--E-true", type=float, help="draw the true modulus as a horizontal line")
ap.add_argument("-o", "--output", default="convergence.png")
a = ap.parse_args()
runs = []
for f in a.files:
    try:
        with open(f) as fh:
            s = json.load(fh)
        runs.append((s["E0"], s["first_instant_history"]))
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"plot_convergence.py: {f}: {e}")
fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.4), squeeze=False)
for ax, (E0, h) in zip(axes[0], runs):
    ax.plot(range(len(h)), h, "o-", ms=4)
    ax.set_yscale("log")  # a jump to E_max or a slow start shows on a log axis, not on a linear one
    if a.E_true:
        ax.axhline(a.E_true, color="gray", lw=1, ls="--", label="$E_{data}$")
        ax.legend(frameon=False)
    ax.set_title(f"$E_0$ = {E0:g} dyne/cm$^2$")
    ax.set_xlabel("iteration $k$")
    ax.set_ylabel("$E_k$ [dyne/cm$^2$]")
    ax.grid(alpha=0.3)
fig.tight_layout()
tmp = a.output + ".tmp.png"
fig.savefig(tmp, dpi=130)
os.replace(tmp, a.output)
print("wrote", a.output)
