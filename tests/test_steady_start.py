#!/usr/bin/python3
"""-initial_state steady: the run starts from the steady state of its boundary data at t = 0.

The flexible 2D pipe (pipe2d-paper.opts: Navier–Stokes, ALE, the wall with the ring term, L = 2,
h = 0.1; μ = 1 so that Re = 10 and the flow redevelops within half a width of the inlet, where the
wall is held by the profile's zero), a constant flow-rate inlet Q0 = 10 and an RCR outlet (R_p = 20, C = 1e-3, R_d = 200,
P_d = 0), the wall ends tethered axially, 2 ranks. The steady state has exact parts to check:
1. the Windkessel is in equilibrium with the outflow: P_c = P_d + R_d Q_out, the outlet pressure
   P = P_d + (R_p + R_d) Q_out, and Q_out is the imposed Q0 to round-off (the flow inlet's section
   held in the ALE extension: with only its normal held, its nodes slide with the extension and
   the imposed profile carried 0.26 % more, docs/theory.md §2.8);
2. the fluid is Poiseuille flow in the channel widened by the wall's displacement η: the
   pressure gradient along the axis (away from the ends) is 12 μ Q_out / (H + 2η)³;
3. the wall is the static ring-term strip of tests/test_wall_static.py under the local pressure p:
   v(y) = A cosh(k (|y| − 0.5 − hs)), A = p/(E' k sinh(k hs)), at the interface at mid-length;
4. it is a fixed point of the time-stepping: five BDF2 steps of Δt = 1e-3 from it keep η, Q and P
   (to the steady start's tolerance); the same five steps from rest stay far from it (the
   Windkessel charges with R_d C = 0.2 s), so the check can fail;
5. -restart continues the run without repeating the steady start (the checkpoint holds it), also
   from the steady start's own checkpoint (step 0), of a run killed before its first step's;
6. `ifsi estimate -estimate_mode window` differentiates the steady start (Taylor test, recovery);
   each evaluation's steady start warm from the last one's (fewer state solves, the same E);
   a fit killed inside its first evaluation's steady start (checkpoints after every pseudo-step)
   resumes there with -restart, to the same E and iterations; per-instant estimation refuses it
   with a one-line error;
7. `ifsi diagnose` takes it: the Taylor test of its candidates' sensitivities through it;
8. and diagnoses from it with its defect model (-diagnose_defect h, data of the refined mesh): a
   hidden wall viscosity under an oscillating inflow is named.
"""
import json
import os
import re

import numpy as np
import h5py
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_fields, run, run_until

Q0, Rp, C, Rd, Pd = 10.0, 20.0, 1e-3, 200.0, 0.0
mu, L, H, hs, E, nu, R = 1.0, 2.0, 1.0, 0.1, 1.3e6, 0.3, 0.5
# pipe2d-paper.opts without its pressure inlet's lines, so that no option goes unused (the run is
# checked for unused options: a restart, which skips the steady start, must still use its options)
opts = os.path.join(outdir("steady-opts"), "case.opts")
with open(f"{OPTIONS}/pipe2d-paper.opts") as src, open(opts, "w") as dst:
    dst.writelines(l for l in src if not l.startswith(("-bc_inlet_value", "-bc_inlet_backflow", "-bc_inlet_type")))
case = ["-options_file", opts, "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.1,
        "-mesh_geo_set", f"L={L}", "-mu", mu, "-time_scheme", "bdf2", "-dt", 1e-3, "-T", 5e-3,
        "-bc_list", "inlet,outlet,wall_ends", "-bc_inlet_type", "flow", "-bc_inlet_flow_value", Q0,
        "-bc_outlet_type", "rcr", "-bc_outlet_rcr_Rp", Rp, "-bc_outlet_rcr_C", C, "-bc_outlet_rcr_Rd", Rd, "-bc_outlet_rcr_Pd", Pd,
        "-bc_outlet_backflow", "velocity", "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0,
        "-ale_bc_inlet_components", "0,1"]
RCR = re.compile(r"^rcr +(\d+) +t = (\S+) +outlet +Q = (\S+) +P_c = (\S+) +P = (\S+)", re.M)
ETA = re.compile(r"^step +\d+ .*max\|eta\| = (\S+)", re.M)


def forward(extra, out=None):
    out = out or outdir("steady-start")
    _, so, _ = run(case + ["-output_dir", out, *extra], ranks=2)
    rcr = np.array([[float(x) for x in m] for m in RCR.findall(so)])  # step, t, Q, P_c, P
    return out, so, rcr, np.array([float(x) for x in ETA.findall(so)])


out, so, rcr, eta = forward(["-initial_state", "steady"])
k = int(re.search(r"steady state after (\d+) pseudo-steps", so).group(1))
print(f"steady state after {k} pseudo-steps")
s0 = rcr[rcr[:, 0] == 0][0]
P_exact = Pd + (Rp + Rd) * Q0
eQ, ePc, eP = abs(s0[2] - Q0) / Q0, abs(s0[3] - (Pd + Rd * s0[2])) / (Rd * s0[2]), abs(s0[4] - (Pd + (Rp + Rd) * s0[2])) / s0[4]
print(f"1. t = 0: Q_out = {s0[2]:.10g} (Q0 {Q0}: error {eQ:.1e}), P_c = {s0[3]:.10g} "
      f"(P_d + R_d Q_out: error {ePc:.1e}), P = {s0[4]:.10g} (P_d + (R_p + R_d) Q_out: error {eP:.1e})")
check(ePc < 1e-6 and eP < 1e-6, "1. the Windkessel is in equilibrium with the outflow at t = 0")
check(eQ < 1e-9, "1. the outflow is the imposed inflow")

f0 = read_fields(f"{out}/fields.h5", step=0)
X, p, U = f0["X"], f0["pressure_scalar"], f0["wall_displacement_vector"]
sigma = np.abs(np.abs(X[:, 1]) - H / 2) < 1e-9
mid = sigma & (np.abs(X[:, 0] - L / 2) < 1e-9)
eta_mid = np.mean(np.abs(U[mid, 1]))
# the pressure gradient along the axis away from the ends (the outlet's traction condition bends the
# last cells' profile), against Poiseuille's in the channel widened by the wall
axis = (np.abs(X[:, 1]) < 1e-9) & (X[:, 0] > 0.2 * L - 1e-9) & (X[:, 0] < 0.8 * L + 1e-9)
slope = -np.polyfit(X[axis, 0], p[axis], 1)[0]
slope_exact = 12 * mu * s0[2] / (H + 2 * eta_mid) ** 3
e_slope = abs(slope - slope_exact) / slope_exact
print(f"2. pressure gradient along the axis {slope:.6g}, Poiseuille in the channel widened by 2 eta = {2 * eta_mid:.3e}: {slope_exact:.6g} "
      f"(rigid {12 * mu * Q0 / H**3:.6g}): error {e_slope:.1e}")
check(e_slope < 2e-2, "2. the fluid is Poiseuille flow in the channel widened by the wall")

Ep = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
kk = np.sqrt(E / ((1 - nu**2) * R**2) / Ep)
p_mid = np.mean(p[mid])
v_exact = p_mid / (Ep * kk * np.sinh(kk * hs)) * np.cosh(kk * hs)
e_v = abs(eta_mid - v_exact) / v_exact
print(f"3. interface displacement at mid-length {eta_mid:.6e}, static ring-term strip under p = {p_mid:.6g}: {v_exact:.6e} (error {e_v:.1e})")
check(e_v < 2e-3, "3. the wall in static equilibrium with the fluid's pressure")

drift_eta = np.max(np.abs(eta - eta[0])) / eta[0]
steps = rcr[rcr[:, 0] > 0]
drift_P = np.max(np.abs(steps[:, 4] - s0[4])) / s0[4]
drift_Q = np.max(np.abs(steps[:, 2] - s0[2])) / s0[2]
_, _, rcr_rest, eta_rest = forward([])
off_rest = abs(eta_rest[-1] - eta[-1]) / eta[-1]
print(f"4. 5 BDF2 steps from the steady state: max|eta| drift {drift_eta:.1e}, P drift {drift_P:.1e}, Q drift {drift_Q:.1e}; "
      f"from rest: max|eta| = {eta_rest[-1]:.4e} at step 5 ({off_rest:.0%} off the steady {eta[-1]:.4e}), P = {rcr_rest[-1, 4]:.6g}")
check(drift_eta < 1e-6 and drift_P < 1e-6 and drift_Q < 1e-8, "4. the steady state is a fixed point of the time-stepping")
check(off_rest > 0.1, "4. ... and the run from rest is not (the check can fail)")

d = outdir("steady-restart")
# the start's own options given both times, as an options file would: the restart skips the start
# but must not refuse its options as unused
_, so1, r1, _ = forward(["-initial_state", "steady", "-steady_rtol", 1e-8, "-steady_max_steps", 60, "-max_steps", 2], out=d)
_, so2, r2, _ = forward(["-initial_state", "steady", "-steady_rtol", 1e-8, "-steady_max_steps", 60, "-restart"], out=d)
both = np.vstack([r1[r1[:, 0] > 0], r2])
diff = np.max(np.abs(both[:, 2:] - steps[:, 2:]) / np.abs(steps[:, 2:])) if both.shape == steps.shape else np.inf
print(f"5. restart: {len(r1) - 1} + {len(r2)} steps, the second without a steady start: {'steady state after' not in so2}; max relative difference {diff:.1e}")
check("steady state after" not in so2 and diff < 1e-10, "5. -restart goes on from the checkpoint without a second steady start")
# the steady state is checkpointed as step 0 (a 3D steady start takes tens of minutes): a run
# killed (SIGKILL) after it and before any step's checkpoint resumes at step 0 without a second
# steady start, to the uninterrupted history (the killed run longer, so that it is caught mid-way)
d0 = outdir("steady-killed-start")
start0 = ["-initial_state", "steady", "-steady_rtol", 1e-8, "-steady_max_steps", 60]
run_until(case + start0 + ["-T", 0.2, "-checkpoint_every", 1000, "-output_fields", 0, "-output_dir", d0], lambda: os.path.exists(f"{d0}/checkpoint.h5"))
step0 = -1  # (none: the run ended first, or wrote no checkpoint of its steady start)
if os.path.exists(f"{d0}/checkpoint.h5"):
    with h5py.File(f"{d0}/checkpoint.h5", "r") as f:
        step0 = int(f.attrs["step"])
_, so3, r3, _ = forward(start0 + ["-restart"], out=d0)
diff0 = np.max(np.abs(r3[:, 2:] - steps[:, 2:]) / np.abs(steps[:, 2:])) if r3.shape == steps.shape else np.inf
print(f"5. killed after its steady start (checkpoint at step {step0}): resumed {'at step 0' if 'resuming at step 0' in so3 else '(not at step 0)'}, {len(r3)} steps, max relative difference {diff0:.1e}")
check(step0 == 0 and "resuming at step 0" in so3 and "steady state after" not in so3 and diff0 < 1e-10, "5. the steady start's checkpoint (step 0): a run killed after it resumes without a second steady start")

# 6. window mode differentiates the steady start: s*(θ) and ∂s*/∂θ, the fixed point of the
# pseudo-steps' sensitivity recursion. Data of a ramped inflow (the state moves after t = 0, and
# η* itself depends on E) on the same mesh: the Taylor remainder is O(h²) (with ∂s*/∂θ left out
# it is first order: rates 0.94-1.00 measured) and E is recovered from E0 = 1e6 (a consistency
# check). The per-instant paths and diagnose differentiate a run from rest only: they refuse it.
ramp = ["-initial_state", "steady", "-bc_inlet_flow_value", "10*(1+100*t)"]
d6 = outdir("steady-data")
run(case + ramp + ["-output_fields", 0, "-output_dir", d6], ranks=2)
d6e = outdir("steady-estimate")
rc, so, se = run(case + ramp + ["-data", f"{d6}/interface.h5", "-estimate_mode", "window", "-E0", 1e6, "-E_min", 1e4, "-E_max", 1e8,
                               "-taylor_test", "-output_dir", d6e], ranks=2, check=False, command="estimate")
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
E_fit = float("nan")
if rc == 0:
    with open(f"{d6e}/estimate.json") as f:
        E_fit = json.load(f)["windows"][0]["theta"][0]
print(f"6. window estimate from the steady start: Taylor rates {' '.join(f'{r:.3f}' for r in rates)}; E = {E_fit:.8e} (true {E:g}, error {abs(E_fit / E - 1):.1e})" + ("" if rc == 0 else se[-600:]))
check(rc == 0 and len(rates) >= 3 and min(rates) > 1.9, "6. window mode: the steady start's sensitivity (Taylor remainder O(h^2))")
check(abs(E_fit / E - 1) < 1e-6, "6. window mode from the steady start recovers E from its own data")
# with a damping fitted beside E (c_s: its steady-state sensitivity is 0, the wall at rest there,
# so its convergence is measured against the state's size, not its own)
rc, so, se = run(case + ramp + ["-data", f"{d6}/interface.h5", "-estimate_mode", "window", "-E0", 1e6, "-E_min", 1e4, "-E_max", 1e8, "-effects", "tissue_damping",
                               "-taylor_test", "-window_max_it", 1, "-output_dir", outdir("steady-damping")], ranks=2, check=False, command="estimate")
rates_cs = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print(f"6. (E, c_s) from the steady start: Taylor rates {' '.join(f'{r:.3f}' for r in rates_cs)}" + ("" if rc == 0 else se[-400:]))
check(rc == 0 and len(rates_cs) >= 3 and min(rates_cs) > 1.9, "6. window mode: (E, c_s) sensitivities through the steady start (Taylor remainder O(h^2))")
# each evaluation's pseudo-steps start from the last one's steady state moved along its
# sensitivities (-estimate_steady_warm, the default): the same fixed point in fewer pseudo-steps
solves = {}
for warm in (1, 0):
    dw = outdir("steady-warm")
    _, so_w, _ = run(case + ramp + ["-data", f"{d6}/interface.h5", "-estimate_mode", "window", "-E0", 1e5, "-E_min", 1e4, "-E_max", 1e8,
                                    "-estimate_steady_warm", warm, "-output_dir", dw], ranks=2, command="estimate")
    if warm:
        gn_warm = [l.split(" it ", 1)[1] for l in so_w.splitlines() if " it " in l and "lambda" in l]  # (its Gauss-Newton lines: iterate, f, |g|)
    with open(f"{dw}/estimate.json") as f:
        w = json.load(f)["windows"][0]
    solves[warm] = (w["theta"][0], w["state_solves"], w["iterations"])
print(f"6. from E0 = 1e5: warm pseudo-steps E = {solves[1][0]:.10e} in {solves[1][1]} state solves, from rest each time {solves[0][0]:.10e} in {solves[0][1]}")
check(abs(solves[1][0] / solves[0][0] - 1) < 1e-8 and abs(solves[1][0] / E - 1) < 1e-6 and solves[1][1] < 0.8 * solves[0][1],
      "6. the warm steady starts give the cold ones' E in fewer state solves")
# killed (SIGKILL) inside the first evaluation's steady start, after its second pseudo-step's
# checkpoint (-window_checkpoint_interval 0: after every pseudo-step), before any Gauss-Newton
# step: the fit's start is saved with the checkpoint, and -restart resumes the pseudo-steps there
dk = outdir("steady-killed")
est_k = case + ramp + ["-data", f"{d6}/interface.h5", "-estimate_mode", "window", "-E0", 1e5, "-E_min", 1e4, "-E_max", 1e8, "-output_dir", dk]


def pseudo_steps_saved():
    for name in os.listdir(dk) if os.path.isdir(dk) else []:
        if name.startswith("evaluation-") and name.endswith(".h5"):
            try:
                with h5py.File(f"{dk}/{name}", "r") as f:
                    return int(f["array_scalars"][4])  # (its pseudo-steps done; 0: the steady start finished)
            except (OSError, KeyError):
                pass
    return 0


killed = run_until(est_k + ["-window_checkpoint_interval", 0], lambda: pseudo_steps_saved() >= 2, command="estimate")
k_saved = pseudo_steps_saved()
rc, so, se = run(est_k + ["-restart"], ranks=2, check=False, command="estimate")
E_k, its_k = float("nan"), -1
if rc == 0:
    with open(f"{dk}/estimate.json") as f:
        w = json.load(f)["windows"][0]
    E_k, its_k = w["theta"][0], w["iterations"]
resumed = [l.strip() for l in so.splitlines() if "resumed from" in l]
gn_k = [l.split(" it ", 1)[1] for l in so.splitlines() if " it " in l and "lambda" in l]  # (the first: the evaluation resumed in its steady start)
print(f"6. killed after pseudo-step {k_saved} of the first steady start: {resumed[0] if resumed else '(not resumed)'}; E = {E_k:.10e} in {its_k} iterations, uninterrupted {solves[1][0]:.10e} in {solves[1][2]}" + ("" if rc == 0 else se[-400:]))
print(f"   first Gauss-Newton line: {gn_k[:1]}, uninterrupted {gn_warm[:1]}")
check(killed and k_saved >= 2 and any(f"in its steady start, after pseudo-step {k_saved}" in l for l in resumed) and abs(E_k / solves[1][0] - 1) < 1e-12 and its_k == solves[1][2] and gn_k[:1] == gn_warm[:1],
      "6. a fit killed in its first steady start resumes there (-restart): the uninterrupted first Gauss-Newton line (f, |g| of the evaluation resumed, as printed), E (1e-12) and iterations")
rc, so, se = run(case + ramp + ["-data", f"{d6}/interface.h5", "-output_dir", outdir("steady-refused")], ranks=2, check=False, command="estimate")
msg = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
print(f"6. estimate (per-instant) -initial_state steady: exit {rc}, {msg[0].strip() if msg else se.strip()[-200:]}")
check(rc != 0 and len(msg) == 1 and "initial_state steady" in msg[0], "6. per-instant estimation refuses -initial_state steady with a one-line error")
# 7. ifsi diagnose marches through the same window problem: its candidates' sensitivities through
# the steady start, E and the two dampings (whose ∂s*/∂θ is 0). At -steady_rtol 1e-9: J's relative
# error is then ~1e-11 (the pseudo-steps stop at 1e-2 of it), below the smallest step's remainder
# (at the default 1e-8 the remainder of that step sits at J's floor)
rc, so, se = run(case + ramp + ["-data", f"{d6}/interface.h5", "-noise_std", 1e-5, "-effects", "tissue_damping,wall_viscosity", "-diagnose_taylor_test",
                                "-steady_rtol", 1e-9, "-output_dir", outdir("steady-diagnose")], ranks=2, check=False, command="diagnose")
per, cur = {}, None
for l in so.splitlines():
    if l.startswith("taylor test of"):
        cur = l.split()[3]
    elif l.startswith("taylor") and "rate" in l:
        per.setdefault(cur, []).append(float(l.split("rate")[1]))
print("7. diagnose from the steady start, Taylor rates: " + "; ".join(f"{k} {' '.join(f'{r:.3f}' for r in v)}" for k, v in per.items()) + ("" if rc == 0 else se[-400:]))
check(rc == 0 and set(per) == {"E", "c_s", "E_v"} and all(len(v) >= 3 and min(v) > 1.9 for v in per.values()), "7. diagnose: every candidate's sensitivity through the steady start (Taylor remainder O(h^2))")
# 8. ... and diagnoses from it, with its defect model: an oscillating inflow from the steady
# start, a hidden Kelvin-Voigt wall viscosity E_v = 100 in data of the refined mesh (h = 0.1:
# -mesh_h 0.2 -dm_refine 1; 5 % noise), diagnosed at h = 0.2 with -diagnose_defect h (the h/2
# model's defect, itself from the steady start): named, the misfit at the noise level after it,
# E_v and E within 3 std of the truth. (Without the defect, -diagnose_defect none, the coarse
# model's spatial error is taken for a tissue damping and a stiffer patch: measured Dec 2026,
# docs/diagnose.md)
osc = ["-initial_state", "steady", "-T", 0.01, "-bc_inlet_flow_value", "10*(1+0.5*sin(1256.6*t))", "-mesh_h", 0.2]
d8 = outdir("steady-kv")
run(case + osc + ["-dm_refine", 1, "-effects", "wall_viscosity", "-wall_viscosity", 100, "-output_fields", 0, "-output_dir", d8, "-synthetic_data", f"{d8}/m.h5",
                  "-noise_level", 0.05, "-noise_seed", 3], ranks=2)
d8d = outdir("steady-kv-diagnose")
rc, so, se = run(case + osc + ["-data", f"{d8}/m.h5", "-diagnose_defect", "h", "-diagnose_plots", 0, "-output_dir", d8d], ranks=2, check=False, command="diagnose")
ok8, what8 = False, se[-400:]
if rc == 0:
    with open(f"{d8d}/report.json") as f:
        r8 = json.load(f)
    last = r8["rounds"][-1]
    q = {p["name"]: (p["value"], p["std"]) for p in last["parameters"]}
    zE = (q["E"][0] - E) / q["E"][1] if "E" in q else float("inf")
    zv = (q["E_v"][0] - 100) / q["E_v"][1] if "E_v" in q else float("inf")
    what8 = (f"added {r8['effects_added']}, chi2/dof {r8['rounds'][0]['misfit']['chi2_per_dof']:.3f} -> {last['misfit']['chi2_per_dof']:.4f} (p {last['misfit']['p_value']:.2f}), "
             f"E {q.get('E', (float('nan'),))[0]:.6e} ({zE:+.2f} std), E_v {q.get('E_v', (float('nan'),))[0]:.4g} ({zv:+.2f} std)")
    ok8 = r8["effects_added"][:1] == ["wall_viscosity"] and last["misfit"]["p_value"] > 0.01 and abs(zE) < 3 and abs(zv) < 3
print("8. diagnose from the steady start with its h defect, hidden wall viscosity: " + what8)
check(ok8, "8. diagnose from the steady start, data of the refined mesh, -diagnose_defect h: names the hidden wall viscosity; the misfit at the noise level; E and E_v within 3 std")
finish()
