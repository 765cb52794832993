#!/usr/bin/python3
"""2D bifurcation (paper §5.2, ν = 0.49): the forward run on 2 ranks is stable, writes
observations and fields, and respects the geometry's mirror symmetry about y = 0."""
import os
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

out = outdir("bif")
_, so, _ = run(["-options_file", f"{OPTIONS}/bifurcation2d.opts", "-mesh", f"{MESHES}/bifurcation2d.geo",
                "-output_dir", out], ranks=2)
etamax = [float(m) for m in re.findall(r"^step\s+\d+\s.*max\|eta\| = (\S+)", so, re.M)]
print("max|eta| per step:", " ".join(f"{e:.2e}" for e in etamax))
check(len(etamax) == 10 and max(etamax) < 0.03, "stable: max|eta| stays of order P R^2(1-nu^2)/(E h) = 1.1e-2")
check(all(os.path.exists(f"{out}/{f}") for f in ("interface.h5", "fields.h5", "fields.xmf")), "observations, fields and XDMF written")
d = read_interface(f"{out}/interface.h5")
P, N, D = d["points"], d["normals"], d["displacement"]
up, lo = P[:, 1] > 1e-9, P[:, 1] < -1e-9
for k in (2, 6):
    s = np.einsum("ij,ij->i", D[k], N)
    a, b = np.abs(s[up]).max(), np.abs(s[lo]).max()
    check(abs(a - b) < 0.05 * max(a, b), f"t = {d['times'][k]:.3f}: upper/lower branch peaks {a:.3e} / {b:.3e} agree within 5%")
finish()
