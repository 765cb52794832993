#!/usr/bin/python3
"""1 rank vs 2 ranks (METIS partition) give the same interface displacement on the 2D pipe."""
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

res = {}
for n in (1, 2):
    out = outdir(f"par{n}")
    run(["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-output_fields", 0,
         "-output_dir", out], ranks=n)
    res[n] = read_interface(f"{out}/interface.h5")
same_pts = res[1]["points"].shape == res[2]["points"].shape and np.allclose(res[1]["points"], res[2]["points"], atol=1e-14)
check(same_pts, "same interface points (sorted, partition independent)")
d1, d2 = res[1]["displacement"], res[2]["displacement"]
diff = np.max(np.abs(d1 - d2)) / np.max(np.abs(d1))
print(f"max |eta_1rank - eta_2ranks| / max|eta| = {diff:.2e}")
check(diff < 1e-9, "interface displacement agrees to solver precision")
finish()
