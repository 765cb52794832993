#!/usr/bin/python3
"""A forward run stopped part-way (-max_steps) and resumed (-restart) gives the same interface
history as an uninterrupted run (2 ranks), for backward Euler and BDF2; a restart on another rank
count is refused. The membrane aneurysm (options/aneurysm2d-membrane.opts, a long run) killed
with SIGKILL part-way (after a -checkpoint_every checkpoint): its streamed history is readable
up to there; resumed: the same history."""
import os
import signal
import subprocess
import time

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-output_fields", 0]
full, part = outdir("full"), outdir("part")
run(base + ["-output_dir", full], ranks=2)
_, so, _ = run(base + ["-output_dir", part, "-max_steps", 6], ranks=2)
check("stopped after 6 steps" in so, "first invocation stops after 6 steps with a checkpoint")
rc, _, se = run(base + ["-output_dir", part, "-restart"], ranks=1, check=False)
check(rc != 0 and "restart on the same number" in se, "restart on another rank count is refused with a clear error")
_, so, _ = run(base + ["-output_dir", part, "-restart"], ranks=2)
check("resuming at step 6" in so and sum(l.startswith("step") for l in so.splitlines()) == 4, "second invocation runs the remaining 4 steps")
a, b = read_interface(f"{full}/interface.h5"), read_interface(f"{part}/interface.h5")
same_t = np.array_equal(a["times"], b["times"])
diff = np.max(np.abs(a["displacement"] - b["displacement"])) / np.max(np.abs(a["displacement"])) if same_t else np.inf
print(f"resumed vs uninterrupted: same times {same_t}, max rel. difference {diff:.1e}")
check(same_t and diff < 1e-12, "resumed run reproduces the uninterrupted one")

# BDF2: the checkpoint must carry the histories (w, eta, d, w_mesh at the previous step, d two back)
b2 = base + ["-time_scheme", "bdf2"]
full, part = outdir("full"), outdir("part")
run(b2 + ["-output_dir", full], ranks=2)
run(b2 + ["-output_dir", part, "-max_steps", 6], ranks=2)
_, so, _ = run(b2 + ["-output_dir", part, "-restart"], ranks=2)
a, b = read_interface(f"{full}/interface.h5"), read_interface(f"{part}/interface.h5")
same_t = np.array_equal(a["times"], b["times"])
diff = np.max(np.abs(a["displacement"] - b["displacement"])) / np.max(np.abs(a["displacement"])) if same_t else np.inf
print(f"BDF2: resumed vs uninterrupted: same times {same_t}, max rel. difference {diff:.1e}")
check("resuming at step 6" in so and same_t and diff < 1e-12, "BDF2: resumed run reproduces the uninterrupted one")

# a real kill: the membrane aneurysm, 200 steps, checkpoints every 25; SIGKILL to the whole job as
# soon as the first checkpoint exists, then -restart
from ifsi_testlib import BIN, ENV  # noqa: E402

# (slip penalty 1e5 instead of the shipped 1e8: the resumed run redoes MUMPS's analysis on another
# step's matrix, and the penalty's conditioning amplifies that round-off: 1.1e-12 at 1e8, 3.3e-15 at 1e5)
an = ["-options_file", f"{OPTIONS}/aneurysm2d-membrane.opts", "-mesh", f"{MESHES}/aneurysm2d-axisymmetric.geo", "-T", 0.2, "-output_fields", 0, "-membrane_slip_penalty", 1e5]
full, part = outdir("full"), outdir("part")
run(an + ["-output_dir", full], ranks=2)
cmd = ["mpirun", "-n", "2", "--bind-to", "none", BIN, "forward"] + [str(x) for x in an + ["-output_dir", part, "-checkpoint_every", 25]]
p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
while p.poll() is None and not os.path.exists(f"{part}/checkpoint.h5"):  # (output is block-buffered in a pipe: watch the file)
    time.sleep(0.02)
finished_first = p.poll() is not None
if not finished_first:
    os.killpg(p.pid, signal.SIGKILL)
p.wait()
check(not finished_first and not os.path.exists(f"{part}/interface.h5"), "aneurysm run killed by SIGKILL after its first checkpoint, before its end")
# the history is streamed: the killed run's interface.h5.partial is readable and holds every
# instant up to at least its checkpoint, the same as the uninterrupted run's
def read_when_free(path, wait=60.0):
    """read_interface once the killed ranks have exited (mpirun's own exit can come first, and a
    rank alive holds the HDF5 file lock)"""
    t0 = time.time()
    while True:
        try:
            return read_interface(path)
        except (BlockingIOError, OSError) as e:
            if "lock" not in str(e) or time.time() - t0 > wait:
                raise
            time.sleep(0.2)


killed = read_when_free(f"{part}/interface.h5.partial") if os.path.exists(f"{part}/interface.h5.partial") else None
ref = read_interface(f"{full}/interface.h5")
nk = len(killed["times"]) if killed else 0
ok = killed is not None and nk >= 25 and killed["displacement"].shape[0] >= nk and np.array_equal(killed["times"], ref["times"][:nk]) \
    and np.max(np.abs(killed["displacement"][:nk] - ref["displacement"][:nk])) <= 1e-12 * np.max(np.abs(ref["displacement"]))
check(ok, f"the killed run left a readable streamed history of {nk} instants (>= its checkpoint's 25), equal to the uninterrupted run's")
_, so, _ = run(an + ["-output_dir", part, "-restart", "-checkpoint_every", 25], ranks=2)
resumed = [l for l in so.splitlines() if "resuming at step" in l]
print(resumed[0] if resumed else "(no resume line)")
a, b = read_interface(f"{full}/interface.h5"), read_interface(f"{part}/interface.h5")
same_t = np.array_equal(a["times"], b["times"])
diff = np.max(np.abs(a["displacement"] - b["displacement"])) / np.max(np.abs(a["displacement"])) if same_t else np.inf
print(f"membrane aneurysm, killed and resumed: same times {same_t}, max rel. difference {diff:.1e}")
check(bool(resumed) and same_t and diff < 1e-12, "membrane: the killed and resumed run reproduces the uninterrupted one")
finish()
