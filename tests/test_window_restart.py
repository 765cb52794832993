#!/usr/bin/python3
"""`ifsi estimate -restart` inside a window's Gauss–Newton fit (issue 30: a 3D window fit takes
hours). With -checkpoint_every > 0 the partial summary is rewritten at every accepted step with the
fit in progress (its continuation stage, last iterate, damping, iterations) and, for surfaces
re-linearised about a first fit, the pass and the θ it re-linearised about. A run killed by SIGKILL
resumes there: not from the window's start, and not redoing a pass.

The case: the 2D pipe (pipe2d-paper, h = 0.1), surface data of its own motion (points midway
between the deformed nodes, 2 % noise), one window of 10 frames from E0 = 1e5 with the doubling
continuation (1, 2, 4, 8 frames, then all), then the re-linearised pass. Killed three times, each
time as soon as the partial summary shows the point to interrupt, each run resuming the last:
  1. after an accepted Gauss–Newton step of the first pass;
  2. after its next checkpoint (a later step or stage of the first pass);
  3. in the re-linearised pass;
then resumed to its end. Each resumed run says where it resumes, and it is where the killed one
was. The first pass (finished by run 3) and the estimate are the uninterrupted run's to 1e-4 of
the Laplace std (a resumed fit re-evaluates its last iterate: round-off of the 2-rank LU only),
with the same Gauss–Newton iterations; a resume that restarted a stage from its start, or
repeated a pass, makes more. Runs 1 and 2 also checkpoint inside their evaluations
(-window_checkpoint_interval 0: after every step); run 2 is killed in the middle of one. Run 2
takes the accepted iterate's evaluation whole from the file run 1 wrote at its end, run 3 resumes
the evaluation run 2 was killed in at its step (a 3D window's evaluation takes hours): the same
numbers, so the checks above hold unchanged. A fit in progress of another estimation (E0 differs)
is refused."""
import json
import os

import h5py
import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, run, run_until

case = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.1]
d = outdir("data")
run(case + ["-output_fields", 0, "-checkpoint_every", 0, "-output_dir", d], ranks=2)
with h5py.File(f"{d}/interface.h5") as f:
    P, U, T = f["points"][...], f["displacement"][...], f["times"][...]
sigma = 0.02 * np.abs(U).max()
rng = np.random.default_rng(1)
pts, frame = [], []
for k in range(len(T)):
    for side in (1, -1):  # each wall's deformed nodes in axial order, then the points midway between them
        idx = np.where(np.sign(P[:, 1]) == side)[0]
        idx = idx[np.argsort(P[idx, 0])]
        Y = P[idx] + U[k, idx]
        pts.append(0.5 * (Y[1:] + Y[:-1]))
        frame.append(np.full(len(idx) - 1, k))
pts, frame = np.concatenate(pts), np.concatenate(frame).astype(float)
pts[:, 1] += sigma * rng.standard_normal(len(pts))  # along the straight walls' normals
data = f"{d}/surface.h5"
with h5py.File(data, "w") as f:
    f["surface_points"], f["frame"], f["times"], f["sigma"] = pts, frame, T, np.full(len(pts), sigma)

est = case + ["-data", data, "-estimate_mode", "window", "-window_continuation_stages", "doubling", "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-checkpoint_every", 1]


def summary(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def killed_when(out, stop, extra=(), name="run"):
    """run the estimate, SIGKILL it as soon as its partial summary satisfies stop(summary): the
    summary it was killed at (None: it finished first) and its output"""
    log = f"{out}-{name}.log"

    def seen():  # (the summary is renamed into place when complete)
        s = summary(f"{out}/estimate.partial.json")
        return s is not None and stop(s)

    killed = run_until(est + ["-output_dir", out, *extra], seen, command="estimate", log=log, poll=0.005)
    # where the next run resumes: a later checkpoint may have landed before the kill did
    s = summary(f"{out}/estimate.partial.json") if killed and not os.path.exists(f"{out}/estimate.json") else None
    return s, open(log).read()


def window_lines(so):
    return [l for l in so.splitlines() if l.startswith("window 1/1:")]


def iterations(line):
    return int(line.split("iterations")[1].split()[0])


def fit_E(line):
    return float(line.split("E = ")[1].split()[0])


def evaluation_files(out):
    """the evaluation checkpoints in out: {path: (step, n1, mtime)} (each renamed into place complete)"""
    found = {}
    for name in os.listdir(out) if os.path.isdir(out) else []:
        if name.startswith("evaluation-") and name.endswith(".h5"):
            p = f"{out}/{name}"
            try:
                with h5py.File(p, "r") as f:
                    found[p] = (int(f.attrs["step"]), int(f["array_scalars"][3]), os.path.getmtime(p))
            except (OSError, KeyError):
                pass  # (replaced while read)
    return found


def in_flight(out):
    """an evaluation begun after the fit's last checkpoint, a few steps into its window"""
    t = os.path.getmtime(f"{out}/estimate.partial.json")
    return any(0 < step <= n1 - 2 and mt > t for step, n1, mt in evaluation_files(out).values())


def evaluations_from_files(so):
    """the evaluations a run took from checkpoint files: 'resumed from PATH at step k of n'"""
    ev = [l.split("evaluation: ", 1)[1].strip() for l in so.splitlines() if "evaluation: resumed from" in l]
    print("  evaluations from files: " + (" | ".join(ev) or "(none)"))
    return ev


def where(s):
    f = s["fit_in_progress"]
    return f"pass {s.get('relinearise_pass', 0)}, stage {f['stage'] + 1} ({f['stage_instants']} instants), {f['iterations_before'] + f['stage_iterations']} iterations, E = {f['theta'][0]:.6e}"


def continues(so, s):
    """the resumed run's first Gauss-Newton line is the checkpoint's: its stage (the frames it
    fits), iteration number, iterate and damping"""
    f = s["fit_in_progress"]
    fits = [l for l in so.splitlines() if l.startswith("window 1/1 (")]
    want = (f"0.00100..{0.001 * f['stage_instants']:.5f})", f"it {f['stage_iterations']:2d}", f"E = {f['theta'][0]:.8e}", f"lambda = {f['lambda']:.1e}")
    print(f"  first line: {fits[0] if fits else '(none)'}")
    return bool(fits) and all(w in fits[0] for w in want)


def resumes(so):
    return [l for l in so.splitlines() if l.startswith("ifsi estimate: resuming")]


ref = outdir("ref")
_, so_ref, _ = run(est + ["-output_dir", ref], ranks=2, command="estimate")
with open(f"{ref}/estimate.json") as f:
    j_ref = json.load(f)
w_ref = j_ref["windows"][0]
first_ref = window_lines(so_ref)[0]  # the first pass's
check(len(window_lines(so_ref)) == 2 and "re-linearised" in so_ref, "the uninterrupted run: a first pass and a re-linearised one")

part = outdir("killed")
pass0 = lambda s: s.get("relinearise_pass", 0) == 0 and "fit_in_progress" in s  # noqa: E731
ck = ["-window_checkpoint_interval", 0]  # runs 1 and 2 also checkpoint inside every evaluation (after every step)
s1, _ = killed_when(part, lambda s: pass0(s) and s["fit_in_progress"]["stage_iterations"] >= 1, ck, name="run1")
check(s1 is not None, f"run 1 killed after an accepted step of the first pass: {where(s1)}" if s1 else "run 1 killed after an accepted step")
left1 = evaluation_files(part)
s2, so2 = killed_when(part, lambda s: pass0(s) and s != s1 and in_flight(part), ["-restart"] + ck, name="run2")  # (s1: what run 2 resumed from; it writes nothing before it has moved on)
r2 = resumes(so2)
print("run 2: " + " | ".join(r2))
ok = s1 is not None and any(f"(stage {s1['fit_in_progress']['stage'] + 1}, {s1['fit_in_progress']['iterations_before'] + s1['fit_in_progress']['stage_iterations']} iterations made)" in l for l in r2)
check(ok and continues(so2, s1), "run 2 resumes where run 1 was killed (its stage, iteration, iterate and damping)")
ev2 = evaluations_from_files(so2)
# (its first evaluation is the checkpoint's iterate: the accepted one's, written whole at its end; a
# kill that landed just after the next stage began leaves that stage's start, the same θ, whose
# evaluation goes on from the shorter stage's file)
check(bool(ev2) and any(ev2[0].startswith(f"resumed from {p} at step {st} of ") for p, (st, n1, _) in left1.items() if st == n1), "run 2 takes its first evaluation, the accepted iterate's, from the file run 1 wrote at its end")
check(s2 is not None, f"run 2 killed after it moved on in the first pass, in the middle of an evaluation: {where(s2)}" if s2 else "run 2 killed after it moved on")
left2 = evaluation_files(part)
print("run 2 left: " + ", ".join(f"{os.path.basename(p)} at step {st} of {n1}" for p, (st, n1, _) in sorted(left2.items())))
s3, so3 = killed_when(part, lambda s: s.get("relinearise_pass", 0) == 1 and "fit_in_progress" in s and s != s2, ["-restart"], name="run3")
check(s2 is not None and continues(so3, s2), "run 3 resumes where run 2 was killed")
want = [f"resumed from {p} at step {st} of {n1}" for p, (st, n1, _) in left2.items() if 0 < st < n1]
ev3 = evaluations_from_files(so3)
check(len(want) == 1 and want[0] in ev3 and all(l.endswith("(complete)") for l in ev3[: ev3.index(want[0])]), "run 3 resumes the evaluation run 2 was killed in at its step (any before it taken whole from their files)")
check(s3 is not None, "run 3 killed in the re-linearised pass")
lines3 = window_lines(so3)
if lines3:
    z = abs(fit_E(lines3[0]) - fit_E(first_ref)) / float(first_ref.split("+-")[1].split()[0])
    print(f"first pass: E = {fit_E(lines3[0]):.8e}, {iterations(lines3[0])} iterations (the stages before run 3 counted); uninterrupted {fit_E(first_ref):.8e}, {iterations(first_ref)}: {z:.1e} of the std")
check(bool(lines3) and iterations(lines3[0]) == iterations(first_ref) and z < 1e-4, "the first pass, fitted over three runs, is the uninterrupted one: E to 1e-4 of its std, the same iterations")
_, so, _ = run(est + ["-output_dir", part, "-restart"], ranks=2, command="estimate")
r4 = resumes(so)
print("run 4: " + " | ".join(r4))
check(any("re-linearisation pass 1 of 1" in l for l in r4) and any("resuming window 1's fit" in l for l in r4) and len(window_lines(so)) == 1, "run 4 resumes in the re-linearised pass, inside its fit, and makes only that pass")
with open(f"{part}/estimate.json") as f:
    j = json.load(f)
w = j["windows"][0]
h, h_ref = np.array(j["first_window_history"], float), np.array(j_ref["first_window_history"], float)
check(h.shape == h_ref.shape and np.allclose(h, h_ref, rtol=1e-9), f"the resumed pass's iterates (first_window_history, {len(h)}) are the uninterrupted pass's")
z = abs(w["theta"][0] - w_ref["theta"][0]) / w_ref["theta_std"][0]
print(f"E = {w['theta'][0]:.8e} against {w_ref['theta'][0]:.8e} uninterrupted: {z:.1e} of the Laplace std {w_ref['theta_std'][0]:.3g}")
check(z < 1e-4 and w["iterations"] == w_ref["iterations"], "killed three times and resumed, the estimate is the uninterrupted run's (to 1e-4 of its std, the same iterations)")
check(not os.path.exists(f"{part}/estimate.partial.json") and not evaluation_files(part), "the partial summary and the evaluation checkpoints are removed once the results are written")

# a fit in progress of another estimation is refused
bad = outdir("bad")
s, _ = killed_when(bad, pass0)
rc, _, se = run(est + ["-output_dir", bad, "-restart", "-E0", 2e5], ranks=2, command="estimate", check=False)
check(s is not None and rc != 0 and "written by another estimation" in se, "-restart from another estimation's fit in progress (E0 differs): a clear error")
finish()
