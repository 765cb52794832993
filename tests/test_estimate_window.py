#!/usr/bin/python3
"""ifsi estimate -estimate_mode window on the 2D pipe (2 ranks):
- Taylor test of the forward-sensitivity gradient S^T W (B eta - d) over a window of 10 instants,
  for the constant and the piecewise-linear (hat) parameterisations: remainder O(h^2) (a wrong
  state derivative of the step residual would leave O(h));
- consistency: noise-free same-mesh data give E to better than 0.01 % from E0 = 1e4 and 1e7;
- both again under -time_scheme bdf2 (Taylor with instants between steps);
- sparse instants (q = 2 and 4: every other / fourth step observed): in both modes every step
  since the previous instant uses the instant's estimate, so E is recovered to 1e-6 (Taylor test
  of the per-instant gradient through four steps)."""
import json

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run

E_true = 1.3e6
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo"]
bounds = ["-E_min", 1e3, "-E_max", 1e8]


def estimate(args):
    return run(base + args, ranks=2, command="estimate")[1]


def rates(so):
    return [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]


def summary(d):
    with open(f"{d}/estimate.json") as f:
        return json.load(f)


data_dir = outdir("data")
run(base + ["-output_fields", 0, "-output_dir", data_dir, "-synthetic_data", f"{data_dir}/q2.h5", "-noise_level", 0, "-sample_steps", 2], ranks=2)
data = f"{data_dir}/interface.h5"

for E0 in (1e4, 1e7):
    out = outdir("est")
    so = estimate(["-data", data, "-E0", E0, *bounds, "-estimate_mode", "window", "-estimate_variable", "log", "-output_dir", out] + (["-taylor_test"] if E0 > 1e6 else []))
    if E0 > 1e6:
        r = rates(so)
        print("window, constant E: Taylor remainder rates", " ".join(f"{v:.3f}" for v in r))
        check(len(r) >= 3 and min(r) > 1.9, "window mode, constant E: sensitivity gradient, Taylor remainder O(h^2)")
    s = summary(out)
    w = s["windows"][0]
    err = abs(w["E"] / E_true - 1)
    print(f"window, E0 = {E0:g}: E = {w['E']:.8e} (rel. error {err:.1e}), {w['iterations']} iterations, {w['state_solves']} state + {w['sensitivity_solves']} sensitivity solves")
    check(len(s["windows"]) == 1 and w["n_instants"] == 10 and err < 1e-4, f"window mode, E0 = {E0:g}: E recovered to better than 0.01%")

# BDF2: the sensitivities carry the histories (w, eta, d, w_mesh at two levels) and the BDF
# update of B eta; Taylor test over 4 instants at dt = 4e-4 (instants between steps, 10 steps of
# history), and same-scheme data recovered from E0 = 1e7
b2 = ["-time_scheme", "bdf2"]
b2_dir = outdir("data")
run(base + b2 + ["-T", 4e-3, "-output_fields", 0, "-output_dir", b2_dir], ranks=2)
out = outdir("est")
so = estimate(b2 + ["-data", f"{b2_dir}/interface.h5", "-T", 4e-3, "-dt", 4e-4, "-E0", 1e6, *bounds, "-estimate_mode", "window", "-estimate_variable", "log",
                    "-window_continuation", 0, "-taylor_test", "-window_max_it", 1, "-output_dir", out])  # (the test only: one iteration of its fit)
r = rates(so)
print("window, BDF2: Taylor remainder rates", " ".join(f"{v:.3f}" for v in r))
check(len(r) >= 3 and min(r) > 1.9, "window mode, BDF2: sensitivity gradient, Taylor remainder O(h^2)")
out = outdir("est")
estimate(b2 + ["-data", f"{b2_dir}/interface.h5", "-T", 4e-3, "-E0", 1e7, *bounds, "-estimate_mode", "window", "-estimate_variable", "log", "-output_dir", out])
w = summary(out)["windows"][0]
err = abs(w["E"] / E_true - 1)
print(f"window, BDF2, E0 = 1e7: E = {w['E']:.8e} (rel. error {err:.1e}), {w['iterations']} iterations")
check(err < 1e-4, "window mode, BDF2: same-scheme data, E recovered to better than 0.01%")

# piecewise-linear E along the pipe
truth = [1e6, 2e6, 1.5e6]
popts = ["-E_param", "hat", "-E_hat_axis", 0, "-E_hat_nodes", "0,3,6"]
ddir = outdir("hat")
run(base + popts + ["-E_values", ",".join(f"{v:g}" for v in truth), "-output_fields", 0, "-output_dir", ddir], ranks=2)
out = outdir("est")
so = estimate(popts + ["-data", f"{ddir}/interface.h5", "-E0", 1.2e6, *bounds, "-estimate_mode", "window", "-estimate_variable", "log", "-taylor_test", "-output_dir", out])
r = rates(so)
w = summary(out)["windows"][0]
err = max(abs(t / v - 1) for t, v in zip(w["theta"], truth))
print(f"window, hat E: Taylor rates {' '.join(f'{v:.3f}' for v in r)}; theta {w['theta']}, max rel. error {err:.1e}")
check(len(r) >= 3 and min(r) > 1.9, "window mode, hat E: sensitivity gradient, Taylor remainder O(h^2)")
check(err < 1e-4, "window mode, hat E: E(x) recovered to better than 0.01%")

# instants sparser than steps: every other step observed (q = 2), and every fourth (q = 4).
# Every step since the previous instant belongs to the instant's problem in both modes, so
# noise-free same-mesh data give E to 1e-6 (per-instant mode used to run the unobserved steps
# with the previous estimate: 66 % error at q = 2).
run(base + ["-output_fields", 0, "-output_dir", outdir("data"), "-synthetic_data", f"{data_dir}/q4.h5", "-noise_level", 0, "-sample_steps", 4], ranks=2)
for q in (2, 4):
    dq = f"{data_dir}/q{q}.h5"
    out_pi, out_w = outdir("est"), outdir("est")
    so = estimate(["-data", dq, "-E0", 1e5, *bounds, "-output_dir", out_pi] + (["-taylor_test"] if q == 4 else []))
    if q == 4:
        r = rates(so)
        print("per-instant, 4 steps per instant: Taylor remainder rates", " ".join(f"{v:.3f}" for v in r))
        check(len(r) >= 3 and min(r) > 1.9, "per-instant mode, 4 steps per instant: gradient through the instant's steps, Taylor remainder O(h^2)")
    estimate(["-data", dq, "-E0", 1e6, *bounds, "-estimate_mode", "window", "-window_instants", 1, "-estimate_variable", "log", "-output_dir", out_w])
    pi, wi = summary(out_pi), summary(out_w)
    err_pi = max(abs(i["E"] / E_true - 1) for i in pi["instants"])
    err_w = max(abs(i["E"] / E_true - 1) for i in wi["windows"])
    print(f"q = {q}, noise-free same-mesh data: per-instant max rel. error {err_pi:.2e} over {len(pi['instants'])} instants; window (one instant each) {err_w:.1e} over {len(wi['windows'])} windows")
    check(len(wi["windows"]) == 10 // q and err_w < 1e-6, f"q = {q}: window mode recovers E to 1e-6 at every window")
    check(len(pi["instants"]) == 10 // q and err_pi < 1e-6, f"q = {q}: per-instant mode recovers E to 1e-6 at every instant (all steps since the last instant use its E)")
import h5py
with h5py.File(f"{out_w}/estimate.h5") as f:
    same = list(f["theta"][:, 0]) == [w["E"] for w in wi["windows"]] or \
        max(abs(a / b - 1) for a, b in zip(f["theta"][:, 0], [w["E"] for w in wi["windows"]])) < 1e-9
    solves = list(f["sensitivity_solves"][...]) == [w["sensitivity_solves"] for w in wi["windows"]]
check(same and solves, "estimate.h5 holds the same estimates and counts as estimate.json")
finish()
