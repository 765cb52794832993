#!/usr/bin/env python3
"""The README job's shipped measurements (options/pipe2d-measurements.h5, fitted by scripts/run-pipe)
are what the forward model makes today: scripts/make-pipe-data's run, stopped after its first
sample (1 ms: 40 steps at dt/4 on the mesh refined once more, 123 k unknowns, 2 ranks), gives the
shipped first instant (the same sampled points, time, noise draws and sigma; the displacement to
1e-3 of the noise std, i.e. a model change that moves the wall by a thousandth of the noise fails).
The later instants (the pulse's end at 5 ms and BDF2's restart there) are not re-made: a change
that only acts after 1 ms is not seen here. When this fails after an intended change of the
forward model: scripts/make-pipe-data --ship (3.4 min) and commit the file."""
import os
import subprocess
import sys

import h5py
import numpy as np

from ifsi_testlib import ROOT, ENV, check, outdir, finish

SHIPPED = os.path.join(ROOT, "options", "pipe2d-measurements.h5")
d = outdir("pipe-data")
p = subprocess.run([os.path.join(ROOT, "scripts", "make-pipe-data"), d, "-T", "1e-3"], env=dict(ENV, IFSI_NP="2"),
                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
if p.returncode != 0:
    sys.stderr.write("scripts/make-pipe-data failed:\n%s\n" % p.stdout[-3000:])
    sys.exit(1)

with h5py.File(SHIPPED, "r") as s, h5py.File(os.path.join(d, "measurements.h5"), "r") as n:
    check(len(s["times"]) == 10 and np.allclose(np.diff(s["times"][...]), 1e-3, rtol=1e-9, atol=0), "shipped file: 10 instants, 1 ms apart")
    for key in ("E", "dt", "mu", "nu", "rho_f", "rho_s", "noise_level", "noise_seed", "sample_points", "sample_steps"):
        check(s.attrs[key] == n.attrs[key], f"attribute {key}: shipped {s.attrs[key]} = remade {n.attrs[key]}")
    check(len(n["times"]) == 1 and abs(n["times"][0] - s["times"][0]) < 1e-12, "the remade run's one instant is the shipped first one")
    check(s["points"].shape == n["points"].shape and np.max(np.abs(s["points"][...] - n["points"][...])) < 1e-12, "the same sampled points")
    sig = s["sigma"][0]
    check(np.max(np.abs(sig - n["sigma"][0])) <= 1e-9 * np.max(sig), "the same sigma (noise std per point)")
    diff = np.max(np.abs(s["displacement"][0] - n["displacement"][0]))
    check(diff <= 1e-3 * np.max(sig), f"the same displacement: max difference {diff:.3e} cm <= 1e-3 of the noise std ({np.max(sig):.3e})")
finish()
