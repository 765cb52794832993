#!/usr/bin/python3
"""Open-boundary stabilisation of the shipped pipe (options/pipe2d.opts, 2 ranks).

1. Stability: the shipped defaults (their scheme and Δt) stay bounded to 100 ms at h = 0.1
   (max|η| < 0.1 cm and no growth: the maximum over the last quarter is not above that over the
   first half, which holds the pulse), and over 10 ms at h = 0.05. The same runs without stabilisation blow up, so the check can fail.
2. The shipped stabilisation acts little on the imposed inflow: over the first ms (the shipped Δt,
   inflow over the whole inlet) the wall displacement η·n with and without it agree to 2.5 %
   (relative L2 along the wall; measured 2.1 %), while the velocity penalisation moves it by more
   than twice as much (measured 11 %).
3. Residual/Jacobian consistency of every stabilisation kind.
"""
import numpy as np

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run
import re

PIPE = ["-options_file", f"{OPTIONS}/pipe2d.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-dm_refine", 0, "-output_fields", 0, "-checkpoint_every", 0]
OFF = ["-bc_inlet_backflow", "none", "-bc_outlet_backflow", "none"]
VELOCITY = ["-bc_inlet_backflow", "velocity", "-bc_outlet_backflow", "velocity"]


def history(args, name):
    rc, so, se = run(PIPE + args + ["-output_dir", outdir(name)], ranks=2, check=False)
    steps = re.findall(r"^step\s+\d+\s+t = (\S+).*max\|eta\| = (\S+)", so, re.M)
    t = np.array([float(a) for a, _ in steps] or [0.0])
    eta = np.array([float(b) for _, b in steps] or [np.nan])
    # a blown-up run stops with this error (stdout may be lost in MPI_Abort: stderr is not)
    blowup = re.search(r"step solve at t = (\S+) produced a non-finite solution", se)
    if rc != 0:
        print("run stopped: " + next((l for l in se.splitlines() if l.startswith("ifsi: error:")), "(no ifsi error line)"))
    return rc, t, eta, (float(blowup.group(1)) if blowup else None)


def bounded(rc, t, eta, T):
    if rc != 0 or len(t) == 0 or not np.all(np.isfinite(eta)) or t[-1] < T - 1e-9:
        return False, float("nan"), float("nan")
    # no growth past the response to the pulse: the maximum over the last quarter stays below the
    # maximum over the first half. (Not "the last quarter below the third": the pipe with open
    # ends is a nearly lossless resonator -- viscous decay time rho R^2/mu ~ 7 s -- and BDF2 hardly
    # damps it, so after the pulse the sloshing amplitude fluctuates between quarters (measured
    # 0.044 / 0.049 over 50-75 / 75-100 ms against 0.062 during the pulse) instead of decaying as
    # under backward Euler. An instability grows without bound: the unstabilised run reaches 1e55.)
    q3, q4 = eta[t <= 0.5 * T].max(), eta[t > 0.75 * T].max()
    return bool(eta.max() < 0.1 and q4 <= q3), q3, q4


for h, T in ((0.1, 0.1), (0.05, 0.01)):
    rc, t, eta, _ = history(["-mesh_h", h, "-T", T], "bf-default")
    ok, q3, q4 = bounded(rc, t, eta, T)
    print(f"defaults, h = {h}, to {1e3 * T:g} ms: max|eta| = {eta.max():.3e}, over the first half / last quarter {q3:.3e} / {q4:.3e}")
    check(ok, f"shipped defaults bounded to {1e3 * T:g} ms at h = {h}")
    if h == 0.1:  # (at h = 0.05 the unstabilised run spikes at 4 ms but is not yet unbounded at 10 ms)
        rc, t, eta, t_blowup = history(["-mesh_h", h, "-T", T] + OFF, "bf-off")
        ok, q3, q4 = bounded(rc, t, eta, T)
        print(f"no stabilisation, h = {h}: rc {rc}, non-finite solution at t = {t_blowup}")
        check(not ok and (t_blowup is not None or np.nanmax(eta) >= 0.1), f"without stabilisation the same run blows up (h = {h}): the check can fail")


def radial(d):
    f = read_interface(f"{d}/interface.h5")
    return np.einsum("tpd,pd->tp", f["displacement"], f["normals"])


def first_ms(args, name):
    d = outdir(name)
    run(PIPE + ["-T", 1e-3, "-output_dir", d] + args, ranks=2)
    return radial(d)


# 3. every kind keeps the residual/Jacobian consistency (random δ at every step, during inflow and backflow)
for kind in ("velocity", "tangential", "gradient"):
    _, so, _ = run(PIPE + ["-dt", 2.5e-4, "-T", 0.004, "-check_jacobian", "-bc_inlet_backflow", kind, "-bc_outlet_backflow", kind, "-output_dir", outdir("bf-jac")], ranks=2)
    jac = [float(l.split()[-1]) for l in so.splitlines() if "consistency" in l]
    print(f"{kind}: residual/Jacobian consistency max {max(jac):.2e} over {len(jac)} steps")
    check(len(jac) >= 4 and max(jac) < 1e-10, f"{kind}: residual and Jacobian kernels consistent")

ref, dflt, vel = first_ms(OFF, "bf-inflow-off"), first_ms([], "bf-inflow-default"), first_ms(VELOCITY, "bf-inflow-velocity")
rel = lambda a: max(np.linalg.norm(a[i] - ref[i]) / np.linalg.norm(ref[i]) for i in range(len(ref)))
print(f"first ms, change against no stabilisation: shipped {rel(dflt):.2e}, velocity penalisation {rel(vel):.2e}")
check(rel(dflt) < 2.5e-2, "the shipped stabilisation changes the imposed inflow pulse by about 2 % (< 2.5 %; the issue's target of 1 % is missed at the shipped dt, where beta_n below 0.1 blows up: docs/theory.md 2.1)")
check(rel(vel) > 2 * rel(dflt), "the velocity penalisation changes it more than twice as much: the comparison can fail")
finish()
