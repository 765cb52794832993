#!/usr/bin/python3
"""`ifsi estimate -restart` (issue 15, item 5): an estimation interrupted part-way resumes from
<output_dir>/estimate.partial.json (written every -checkpoint_every estimates) and gives the
uninterrupted run's estimates, in each of the three fitting paths:
  - per-instant with instants 10 steps apart (the stepped path; the aneurysm case's), killed by
    SIGKILL after a checkpoint: a real kill;
  - per-instant Gauss–Newton (window mode, one instant per window), the stepped path with its
    statistical stop and linearised steps, and per-instant with one step per instant (the
    one-step adjoint), resumed from a summary cut after 4 estimates.
The resumed run replays the restored estimates through the state (no refit) and fits on; its
state differs from the uninterrupted run's by the direct solver's round-off only (its MUMPS
analysis is made on another matrix), and two uninterrupted runs on 2 ranks already differ by
≈ 4e-7 of the Laplace std (MUMPS in parallel is not bitwise reproducible; TAO's stopping
decisions amplify it): the check is to 1e-4 of the std. A replay off by one instant's θ moves
them by 1.6 std (seen).
A missing partial summary, or one of another estimation, is refused with a clear error."""
import json
import os
import shutil
import signal
import subprocess
import time

import numpy as np
from ifsi_testlib import BIN, ENV, MESHES, OPTIONS, check, finish, outdir, run

# the membrane aneurysm (the paper's §6.2.2 case) on a coarse mesh, its first 50 or 10 ms; data
# on the same mesh (a restart check, not an accuracy one) with 10 % noise
case = ["-options_file", f"{OPTIONS}/aneurysm2d-membrane.opts", "-mesh", f"{MESHES}/aneurysm2d-axisymmetric.geo", "-mesh_h", 0.4]
data = outdir("data")
NI = 7  # instants fitted (of the 10 made: the noise is scaled over the whole run, so the runs are not shortened)
import h5py  # noqa: E402
for q, T in ((5, 0.05), (1, 0.01)):
    run(case + ["-T", T, "-output_fields", 0, "-output_dir", data, "-synthetic_data", f"{data}/meas_q{q}_all.h5", "-noise_level", 0.1,
                "-noise_seed", 1, "-noise_scale", "global", "-sample_steps", q], ranks=2)
    with h5py.File(f"{data}/meas_q{q}_all.h5") as fi, h5py.File(f"{data}/meas_q{q}.h5", "w") as fo:
        for k in fi:
            fo[k] = fi[k][:NI] if k in ("times", "displacement", "sigma", "mask") else fi[k][...]
T_of = {f"{data}/meas_q5.h5": NI * 0.005, f"{data}/meas_q1.h5": NI * 0.001}  # each file's end: its last instant
# TAO's fits stopped tight (the default relative decrease of J, 1e-12, leaves θ uncertain to
# ≈ 1e-6: a round-off change of the start then moves the estimate by that much)
est = case + ["-E0", 2e7, "-E_min", 1e5, "-E_max", 1e9, "-estimate_ftol", 0, "-estimate_xtol", 1e-12]
# and, for the BLMVM paths, the statistical rule off: it stops anywhere within 10 % of the std of
# the optimum, and two runs whose line searches take one decision differently at round-off then
# stop at points apart by more than the check (2.8e-4 std, seen once on a loaded machine)
tight = ["-estimate_stop_std", 0]


def records(d, name="estimate.json"):
    with open(f"{d}/{name}") as f:
        j = json.load(f)
    return j, j["windows" if j["mode"] == "window" else "instants"]


def compare(ref, res, what):
    """θ of every estimate against the uninterrupted run's, in units of its Laplace std: a replay
    that missed a step's state or used another θ moves the refitted estimates by a fraction of
    their std or more; round-off, by ≈ 1e-9 … 1e-6 of it"""
    _, a = records(ref)
    _, b = records(res)
    same_t = [r["t"] for r in a] == [r["t"] for r in b]
    ta, tb = np.array([r["theta"] for r in a]), np.array([r["theta"] for r in b])
    sd = np.array([r["theta_std"] for r in a], dtype=float)
    rel = np.max(np.abs(ta - tb) / np.abs(ta)) if same_t else np.inf
    z = np.max(np.abs(ta - tb) / sd) if same_t else np.inf
    print(f"{what}: {len(b)} estimates, same times {same_t}, max |difference| {rel:.1e} of theta, {z:.1e} of its Laplace std")
    check(same_t and z < 1e-4, f"{what}: the resumed estimation gives the uninterrupted one's estimates (to 1e-4 of their std)")


# 1. the stepped path with the moving horizon of 3 instants (the replay rebuilds its start states), killed: SIGKILL as soon as the partial summary holds 4 of the NI instants
opts = est + tight + ["-data", f"{data}/meas_q5.h5", "-T", T_of[f"{data}/meas_q5.h5"], "-checkpoint_every", 2, "-per_instant_horizon", 3]
ref, part = outdir("ref"), outdir("killed")
run(opts + ["-output_dir", ref], ranks=2, command="estimate")
cmd = ["mpirun", "-n", "2", "--bind-to", "none", BIN, "estimate"] + [str(x) for x in opts + ["-output_dir", part]]
p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
done = 0
while p.poll() is None and done < 4:  # (output is block-buffered in a pipe: watch the file, renamed into place when complete)
    time.sleep(0.02)
    if os.path.exists(f"{part}/estimate.partial.json"):
        done = len(records(part, "estimate.partial.json")[1])
finished = p.poll() is not None
if not finished:
    os.killpg(p.pid, signal.SIGKILL)
p.wait()
if os.path.exists(f"{part}/estimate.partial.json"):  # (a checkpoint may have landed before the kill did)
    done = len(records(part, "estimate.partial.json")[1])
check(not finished and not os.path.exists(f"{part}/estimate.json"), "stepped per-instant estimation killed by SIGKILL after its second checkpoint, before its end")
_, so, _ = run(opts + ["-output_dir", part, "-restart"], ranks=2, command="estimate")
resumed = [l for l in so.splitlines() if "resuming after" in l]
print(resumed[0] if resumed else "(no resume line)")
fitted = sum(l.startswith("instant t =") for l in so.splitlines())
check(bool(resumed) and fitted == NI - done, f"the resumed run replays {done} instants and fits the other {NI - done}")
compare(ref, part, "stepped per-instant, killed and resumed")
check(not os.path.exists(f"{part}/estimate.partial.json"), "the partial summary is removed once the results are written")


# 2, 3. resumed from the uninterrupted run's summary cut after 4 estimates
def cut_and_resume(extra, what, data_file, base=None):
    opts = (base or est) + ["-data", data_file, "-T", T_of[data_file]] + extra
    ref, res = outdir("ref"), outdir("cut")
    run(opts + ["-output_dir", ref], ranks=2, command="estimate")
    j, recs = records(ref)
    j["windows" if j["mode"] == "window" else "instants"] = recs[:4]
    os.makedirs(res, exist_ok=True)
    with open(f"{res}/estimate.partial.json", "w") as f:
        json.dump(j, f)
    _, so, _ = run(opts + ["-output_dir", res, "-restart"], ranks=2, command="estimate")
    check("resuming after 4 estimate(s)" in so, f"{what}: resumes after the 4 restored estimates")
    compare(ref, res, f"{what}, resumed after 4")
    return res


cut_and_resume(["-estimate_mode", "window", "-window_instants", 1], "per-instant Gauss-Newton (window mode, 1 instant per window)", f"{data}/meas_q5.h5")
# the stepped path with the statistical rule and its linearised steps (the default): a record whose
# step was not evaluated is replayed from where it was (linearised_from), then moved as in the run.
# A linearised step moves one parameter: one E over the wall (the case file without its hat profile)
const = os.path.join(data, "constant-E.opts")
with open(f"{OPTIONS}/aneurysm2d-membrane.opts") as src, open(const, "w") as dst:
    dst.writelines(l for l in src if not l.startswith(("-E_param", "-E_hat", "-E_values")))
res = cut_and_resume([], "stepped per-instant Gauss-Newton (one E), linearised steps", f"{data}/meas_q5.h5", base=["-options_file", const] + est[2:])
_, recs = records(res)
nlin = sum("linearised_from" in r for r in recs[:4])
check(nlin >= 1, f"{nlin} of the 4 replayed records were linearised steps (the replay of one is tested)")
one = ["-per_instant_horizon", 1] + tight  # the one-step adjoint path: each instant alone (the default)
res = cut_and_resume(one, "per-instant, one step per instant", f"{data}/meas_q1.h5")

# a run killed after its fit (during its -error_check refits) has only estimate.json: -restart
# replays all of it, fits nothing and writes the same estimates
keep = outdir("first")
shutil.copy(f"{res}/estimate.json", f"{keep}/estimate.json")
_, so, _ = run(est + one + ["-data", f"{data}/meas_q1.h5", "-T", T_of[f"{data}/meas_q1.h5"], "-output_dir", res, "-restart"], ranks=2, command="estimate")
check(f"resuming after {NI} estimate(s)" in so and not any(l.startswith("instant t =") for l in so.splitlines()), f"a finished estimation resumed: all {NI} replayed, none refitted")
compare(keep, res, "a finished estimation, resumed")

# bad input: no partial summary; one of another estimation (E0 differs)
rc, _, se = run(est + ["-data", f"{data}/meas_q1.h5", "-output_dir", outdir("empty"), "-restart"], ranks=2, command="estimate", check=False)
check(rc != 0 and "-restart: cannot read" in se, "-restart without a partial summary: a clear error")
os.replace(f"{res}/estimate.json", f"{res}/estimate.partial.json")
rc, _, se = run(est + one + ["-data", f"{data}/meas_q1.h5", "-T", T_of[f"{data}/meas_q1.h5"], "-output_dir", res, "-restart", "-E0", 1e7], ranks=2, command="estimate", check=False)
check(rc != 0 and "written by another estimation" in se, "-restart from another estimation's summary (E0 differs): a clear error")
finish()
