#!/usr/bin/python3
"""Three-element Windkessel (RCR) outlet and flow-rate inlet on the rigid 2D channel
(options/channel2d-rcr.opts: the pipe's fluid with its wall at no-slip, Stokes flow with ρ = 1e-3,
so that each step is quasi-steady Poiseuille flow), 2 ranks:

1. Flow-rate inlet: the flux through the RCR outlet, measured by the step system's flux functional
   Q = ∫ u_h·n ds (an integral independent of the inlet's own normalisation), equals the imposed
   Q(t) to round-off (incompressibility carries the inflow to the outlet); the velocity at the inlet
   is the parabola 3Q/(2H)(1 − (2y/H)²).
2. RCR exact response to a step inflow Q (from a two-row flow file): the outlet pressure follows
     P(t) = R_p Q + P_d + R_d Q + (P_c0 − P_d − R_d Q) e^{−t/(R_d C)}
   with errors at rate 1 in Δt under backward Euler and at rate 2 under BDF2; the fluid's pressure
   at the outlet nodes is the P the Windkessel reports, and at the inlet P + 12 μ L Q/H³
   (Poiseuille with the imposed flux).
3. A periodic flow file (a sine over one period, run for 1.2 periods, BDF2): Q(t) wraps around
   (equal to the file's periodic linear interpolant to round-off) and P(t) follows the ODE's
   solution for the sine at rate 2 (the file's interpolation error, 1e-4 of the amplitude, is
   below the scheme's).
4. Restart: 3 + 3 steps with -max_steps/-restart give the Windkessel history of the first 6 steps
   of the uninterrupted BDF2 run of 2. (P_c is part of the checkpoint).
"""
import os
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, rate, read_fields, run

Rp, C, Rd, Pd, Pc0 = 10.0, 0.01, 100.0, 2.0, 5.0
tau = Rd * C
mu, L, H = 1.0, 1.0, 1.0
case = ["-options_file", f"{OPTIONS}/channel2d-rcr.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2,
        "-bc_outlet_rcr_Rp", Rp, "-bc_outlet_rcr_C", C, "-bc_outlet_rcr_Rd", Rd, "-bc_outlet_rcr_Pd", Pd, "-bc_outlet_rcr_Pc0", Pc0,
        "-output_every", 100000]
RCR = re.compile(r"^rcr +(\d+) +t = (\S+) +outlet +Q = (\S+) +P_c = (\S+) +P = (\S+)", re.M)


def flow_file(rows, name):
    d = outdir("rcr-flow")
    path = os.path.join(d, name)
    with open(path, "w") as f:
        f.write("# t Q\n")
        for t, q in rows:
            f.write(f"{t:.17g} {q:.17g}\n")
    return path


def forward(extra, out=None):
    out = out or outdir("rcr")
    _, so, _ = run(case + ["-output_dir", out, *extra], ranks=2)
    h = np.array([[float(x) for x in m[1:]] for m in RCR.findall(so)])
    return out, h  # columns t, Q, P_c, P


Q0 = 1.0
step = flow_file([(0.0, Q0), (10.0, Q0)], "step.dat")


def p_exact(t):
    return Rp * Q0 + Pd + Rd * Q0 + (Pc0 - Pd - Rd * Q0) * np.exp(-t / tau)


T = 0.5
for scheme, order in (("be", 1), ("bdf2", 2)):
    dts, errs = [0.1, 0.05, 0.025], []
    for dt in dts:
        out, h = forward(["-time_scheme", scheme, "-dt", dt, "-T", T, "-bc_inlet_flow_value", "",
                          "-bc_inlet_flow_file", step])
        if scheme == "bdf2" and dt == 0.05:
            reference = h  # the uninterrupted run of the restart check (4.)
        n = int(round(T / dt))
        eq = np.max(np.abs(h[:, 1] - Q0)) if len(h) else np.inf
        e = abs(h[-1, 3] - p_exact(T)) if len(h) == n else np.inf
        errs.append(e)
        f = read_fields(f"{out}/fields.h5")
        X, p, u = f["X"], f["pressure_scalar"], f["velocity_vector"]
        fl = np.abs(X[:, 1]) <= H / 2 + 1e-12
        outl, inl = fl & (np.abs(X[:, 0] - L) < 1e-9), fl & (np.abs(X[:, 0]) < 1e-9)
        ep_out = np.max(np.abs(p[outl] - h[-1, 3])) / h[-1, 3]
        ep_in = np.max(np.abs(p[inl] - h[-1, 3] - 12 * mu * L * Q0 / H**3)) / h[-1, 3]
        eu = np.max(np.abs(u[inl, 0] - 1.5 * Q0 / H * (1 - (2 * X[inl, 1] / H) ** 2))) / (1.5 * Q0 / H)
        print(f"{scheme} dt = {dt}: {len(h)} steps, max |Q_out - Q| = {eq:.2e}, P(T) = {h[-1, 3]:.8f} (exact {p_exact(T):.8f}), "
              f"error {e:.3e}; fluid p at outlet - P: {ep_out:.1e}, at inlet - (P + 12 mu L Q/H^3): {ep_in:.1e}; inlet profile {eu:.1e}")
        check(len(h) == n and eq < 1e-10, f"{scheme} dt = {dt}: outlet flux = imposed Q to round-off ({eq:.1e})")
        check(ep_out < 1e-10 and ep_in < 1e-10 and eu < 1e-10, f"{scheme} dt = {dt}: fluid pressure = Windkessel P at the outlet, Poiseuille drop to the inlet, parabolic inlet profile")
    r = rate(errs, dts)
    print(f"{scheme}: observed rates " + " ".join(f"{x:.3f}" for x in r))
    check(all(abs(x - order) < 0.1 for x in r), f"{scheme}: P(t) converges to the RCR's exact response at rate {order}")

# 3. periodic sine inflow, BDF2
Tp, a, b = 0.5, 1.0, 0.5
om = 2 * np.pi / Tp
ts = np.linspace(0, Tp, 201)
sine = flow_file(list(zip(ts, a + b * np.sin(om * ts))), "sine.dat")
T3 = 0.6
errs, dts = [], [0.025, 0.0125]
for dt in dts:
    _, h = forward(["-time_scheme", "bdf2", "-dt", dt, "-T", T3, "-bc_inlet_flow_value", "", "-bc_inlet_flow_file", sine, "-bc_inlet_flow_periodic"])
    t = h[:, 0]
    q_file = np.interp(np.mod(t, Tp), ts, a + b * np.sin(om * ts))
    eq = np.max(np.abs(h[:, 1] - q_file))
    wt = om * tau
    K = Pc0 - Pd - Rd * a + Rd * b * wt / (1 + wt**2)
    pc = Pd + Rd * a + Rd * b * (np.sin(om * t) - wt * np.cos(om * t)) / (1 + wt**2) + K * np.exp(-t / tau)
    P = Rp * (a + b * np.sin(om * t)) + pc
    ep = np.max(np.abs(h[:, 3] - P)) / (Rd * b / np.sqrt(1 + wt**2))
    errs.append(ep)
    print(f"periodic sine, bdf2 dt = {dt}: {len(h)} steps over {T3 / Tp:.1f} periods, max |Q - file(t mod T)| = {eq:.2e}, "
          f"max |P - P_exact| / amplitude = {ep:.2e}")
    check(len(h) == int(round(T3 / dt)) and eq < 1e-10, f"dt = {dt}: periodic flow file: Q(t) wraps around (the periodic interpolant, to round-off)")
r = rate(errs, dts)[0]
print(f"periodic sine: observed rate {r:.3f}")
check(abs(r - 2) < 0.15 and errs[-1] < 2e-2, f"periodic sine: P(t) follows the RCR ODE's solution at rate 2 (error {errs[-1]:.1e} of the pressure amplitude at dt = {dts[-1]})")

# 4. restart: P_c is carried through the checkpoint
opts = ["-time_scheme", "bdf2", "-dt", 0.05, "-T", 0.3, "-bc_inlet_flow_value", "", "-bc_inlet_flow_file", step]
full = reference[:6]
d = outdir("rcr-restart")
_, first = forward(opts + ["-max_steps", 3], out=d)
_, second = forward(opts + ["-restart"], out=d)
both = np.vstack([first, second]) if len(first) and len(second) else np.zeros((0, 4))
diff = np.max(np.abs(both - full)) if both.shape == full.shape else np.inf
print(f"restart: {len(first)} + {len(second)} steps against {len(full)}, max difference {diff:.1e}")
check(diff < 1e-8 * np.max(np.abs(full)), "restart: the Windkessel history continues through the checkpoint")
finish()
