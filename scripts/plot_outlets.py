#!/usr/bin/python3
"""The history of a forward run from its log: each Windkessel outlet's flux Q and pressure P
(the `rcr` lines), and max|η| per step (the `step` lines); a resumed run's log (the steps after
its last checkpoint written twice) is read with the resumed run's lines.

    scripts/plot_outlets.py forward.log -o outlets.png [--flow-file options/carotid-flow.dat [--periodic]]

--flow-file draws the imposed inflow Q(t) beside the outlets' fluxes (their sum lags it by what
the vessel stores). Pressures in mmHg as well as dyn/cm² (1 mmHg = 1333.22 dyn/cm²).
"""
import argparse
import re
import sys

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
except ImportError as exc:
    sys.exit(f"plot_outlets.py: needs {exc.name}; run it with /usr/bin/python3 (Debian's python3-numpy, -matplotlib)")

RCR = re.compile(r"^rcr +(\d+) +t = (\S+) +(\S+) +Q = (\S+) +P_c = (\S+) +P = (\S+)", re.M)
STEP = re.compile(r"^step +(\d+) +t = (\S+) .*max\|eta\| = (\S+)", re.M)
ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("log")
ap.add_argument("--flow-file", help="the inflow's (t, Q) file, drawn beside the outlets' fluxes")
ap.add_argument("--periodic", action="store_true", help="the flow file is one period")
ap.add_argument("-o", "--output", default="outlets.png")
a = ap.parse_args()
try:
    text = open(a.log, errors="replace").read()
except OSError as e:
    sys.exit(f"plot_outlets.py: {e}")
# a log of a run resumed with -restart has the steps between its last checkpoint and the kill
# twice: the later line of a step (the resumed run's) replaces the earlier
rcr, stp = {}, {}
for m in RCR.finditer(text):
    rcr[(m[3], int(m[1]))] = (float(m[2]), float(m[4]), float(m[6]))
for m in STEP.finditer(text):
    stp[int(m[1])] = (float(m[2]), float(m[3]))
out = {}
for (name, n) in sorted(rcr, key=lambda k: k[1]):
    out.setdefault(name, []).append(rcr[(name, n)])
steps = np.array([stp[n] for n in sorted(stp)]).reshape(-1, 2)
if not out and not len(steps):
    sys.exit(f"plot_outlets.py: {a.log} has no 'rcr' or 'step' lines (is it the stdout of ifsi forward?)")
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
tmax = 0.0
for name, rows in out.items():
    r = np.array(rows)
    tmax = max(tmax, r[:, 0].max())
    axes[0].plot(1e3 * r[:, 0], r[:, 1], label=f"{name} (out)")
    axes[1].plot(1e3 * r[:, 0], r[:, 2] / 1333.22, label=name)
if out and len(out) > 1:
    ts = sorted(set(t for rows in out.values() for t, _, _ in rows))
    tot = [sum(q for rows in out.values() for t2, q, _ in rows if t2 == t) for t in ts]
    axes[0].plot(1e3 * np.array(ts), tot, "k:", label="sum of the outlets")
if a.flow_file:
    d = np.loadtxt(a.flow_file, comments="#", delimiter=None)
    tt = np.linspace(0, tmax if tmax > 0 else d[-1, 0], 400)
    q = np.interp(np.mod(tt - d[0, 0], d[-1, 0] - d[0, 0]) + d[0, 0] if a.periodic else tt, d[:, 0], d[:, 1])
    axes[0].plot(1e3 * tt, q, "k-", lw=1, label="inflow Q(t)")
axes[0].set_xlabel("t [ms]"), axes[0].set_ylabel("Q [mL/s]"), axes[0].set_title("flow"), axes[0].legend(frameon=False, fontsize=8)
axes[1].set_xlabel("t [ms]"), axes[1].set_ylabel("P [mmHg, relative to the model's reference]"), axes[1].set_title("outlet pressure P = R_p Q + P_c")
if out:
    axes[1].legend(frameon=False, fontsize=8)
if len(steps):
    axes[2].plot(1e3 * steps[:, 0], steps[:, 1])
axes[2].set_xlabel("t [ms]"), axes[2].set_ylabel("max|η| [cm]"), axes[2].set_title("largest wall displacement")
fig.tight_layout()
fig.savefig(a.output, dpi=130)
print(f"plot_outlets.py: wrote {a.output} ({len(out)} outlets, {len(steps)} steps)")
