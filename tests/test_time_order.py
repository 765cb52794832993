#!/usr/bin/python3
"""Temporal order of the coupled FSI step on the pipe (h = 0.2, 2 ranks): a smooth pulse
P = 2e4 sin^2(pi t/0.01), wall radial displacement along the wall at t = 2 ms for
dt = 2.5e-4 ... 3.125e-5 (halved three times), backward Euler and BDF2. Reference: Richardson
extrapolation of the two finest BDF2 runs, ref = u(dt_f) + (u(dt_f) - u(2 dt_f))/3. The measured
orders must be those of the schemes: BDF2 > 1.8, backward Euler in (0.8, 1.3). (A first-order
defect anywhere in the BDF2 step -- a history, an extrapolation, the wall update -- gives 1.)
Then a step pulse, P = 2e4 for t <= 1 ms (the paper's pulse shape), at t = 2 ms: BDF2 with a
backward-Euler step from the jump (-bdf_restart_times 0.001) must stay second order (> 1.8); without it
the stencil across the kink makes it first order at best (orders < 1.3; measured 0.5, 0.9 on the way
to 1), which is why the restart exists."""
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, rate, read_interface, run

T, dts = 2e-3, [2.5e-4, 1.25e-4, 6.25e-5, 3.125e-5]
base = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-dm_refine", 0, "-T", T,
        "-bc_inlet_value", "(t<0.01)*2e4*sin(pi*t/0.01)^2", "-output_fields", 0, "-checkpoint_every", 0]


def radial(scheme, dt, extra=()):
    out = outdir("order")
    run(base + ["-time_scheme", scheme, "-dt", dt, "-output_dir", out] + list(extra), ranks=2)
    f = read_interface(f"{out}/interface.h5")
    k = int(np.argmin(np.abs(f["times"] - T)))
    assert abs(f["times"][k] - T) < 1e-12
    return np.sum(f["displacement"][k] * f["normals"], axis=1)


runs = {"bdf2": [radial("bdf2", dt) for dt in dts], "be": [radial("be", dt) for dt in dts[:-1]]}  # BE: 3 runs suffice
ref = runs["bdf2"][-1] + (runs["bdf2"][-1] - runs["bdf2"][-2]) / 3
for s, lo, hi in (("be", 0.8, 1.3), ("bdf2", 1.8, 2.5)):
    us = runs[s] if s == "be" else runs[s][:-1]  # the finest BDF2 run is part of the reference
    e = [np.linalg.norm(u - ref) / np.linalg.norm(ref) for u in us]
    r = rate(e, dts[: len(e)])
    print(f"{s}: rel. L2 errors at t = {T:g} " + " ".join(f"{x:.3e}" for x in e) + ", orders " + " ".join(f"{x:.2f}" for x in r))
    check(all(lo < x < hi for x in r), f"{s}: temporal order in ({lo}, {hi})")

step = ["-bc_inlet_value", "2e4*(t<=0.001)"]
for name, extra, lo, hi in (("bdf2, restart at the jump", ["-bdf_restart_times", 0.001], 1.8, 2.5), ("bdf2, no restart", [], 0.0, 1.3)):
    us = [radial("bdf2", dt, step + extra) for dt in dts]
    ref = us[-1] + (us[-1] - us[-2]) / (3 if lo > 1.5 else 1)  # Richardson for the measured order
    e = [np.linalg.norm(u - ref) / np.linalg.norm(ref) for u in us[:-1]]
    r = rate(e, dts[: len(e)])
    print(f"step pulse, {name}: rel. L2 errors " + " ".join(f"{x:.3e}" for x in e) + ", orders " + " ".join(f"{x:.2f}" for x in r))
    check(all(lo < x < hi for x in r), f"step pulse, {name}: temporal order in ({lo}, {hi})")
finish()
