"""Small harness for the ifsi regression/verification tests (run by ctest).

Each test runs the real `ifsi` binary (optionally under mpirun) on a case built from
options, reads its HDF5 output and compares with something independent (an analytical
solution, a rate, another run). Numbers are checked with explicit tolerances.
"""
import os
import signal
import subprocess
import sys
import tempfile
import time

try:
    import h5py  # noqa: F401
    import numpy as np  # noqa: F401
except ImportError:
    sys.stderr.write("ifsi tests need h5py and numpy: run them with /usr/bin/python3\n")
    sys.exit(2)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("IFSI_BIN", os.path.join(ROOT, "build", "ifsi"))
MESHES = os.path.join(ROOT, "meshes")
OPTIONS = os.path.join(ROOT, "options")
# odls_base_sigkill_timeout 0: when a rank exits non-zero, Open MPI kills the others at once
# instead of SIGTERM and a second's wait for SIGKILL (every failing 2-rank run paid that second:
# test bad_input 40 -> 21 s); ifsi's ranks all pass MPI_Finalize after its error line is out
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1", OMPI_MCA_odls_base_sigkill_timeout="0")
# pml ob1 (unless the caller chose one): the point-to-point layer Open MPI selects on one node anyway,
# named so that MPI_Init does not first probe the network ones (cm, ucx): 0.2 s less per launch
# (a 2-rank run of one 2D step 0.60 -> 0.40 s); the suite launches ifsi some hundreds of times
ENV.setdefault("OMPI_MCA_pml", "ob1")
ENV.setdefault("IFSI_MESH_CACHE", os.path.join(tempfile.gettempdir(), "ifsi-test-meshes"))

_failures = []
_outdirs = []  # removed by finish() when every check passed (a failed test keeps its output)


def run(args, ranks=1, cwd=None, check=True, command="forward"):
    """Run `ifsi COMMAND ARGS` (forward, estimate, diagnose) on `ranks` MPI ranks (mpirun when
    ranks > 1); returns (returncode, stdout, stderr). With check, a non-zero exit stops the test
    with the command and the tails of its output."""
    cmd = [BIN, command] + [str(a) for a in args]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--bind-to", "none"] + cmd
    t0 = time.time()
    p = subprocess.run(cmd, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if os.environ.get("IFSI_TEST_TIMES"):  # where a test's time goes (docs/verification.md, top)
        print(f"[time] {time.time() - t0:6.1f} s  {command} x{ranks}  {' '.join(str(a) for a in args)[-200:]}", flush=True)
    if check and p.returncode != 0:
        sys.stderr.write("command failed: %s\n%s\n%s\n" % (" ".join(cmd), p.stdout[-3000:], p.stderr[-3000:]))
        sys.exit(1)
    if os.environ.get("IFSI_EXPECT_CLEAN_STDERR"):  # scripts/check-sanitizers: no PETSc leak dump, no sanitizer report
        out = p.stdout + p.stderr
        for marker in ("Total space allocated", "AddressSanitizer", "runtime error:", "LeakSanitizer"):
            if marker in out:
                i = out.index(marker)
                sys.stderr.write("%s reported by: %s\n%s\n" % (marker, " ".join(cmd), out[max(0, i - 500):i + 2500]))
                sys.exit(1)
    return p.returncode, p.stdout, p.stderr


def run_until(args, stop, ranks=2, command="forward", log=None, poll=0.002):
    """Start `ifsi COMMAND ARGS` on `ranks` MPI ranks in a session of its own and SIGKILL its ranks
    (mpirun's children: mpirun then aborts the job) as soon as stop() holds. True if it was killed
    before it ended. log: a file for its output, line-buffered, so a killed run's is kept."""
    cmd = ["mpirun", "-n", str(ranks), "--bind-to", "none"] + (["stdbuf", "-oL"] if log else []) + [BIN, command] + [str(a) for a in args]
    out = open(log, "w") if log else subprocess.DEVNULL
    try:
        p = subprocess.Popen(cmd, env=ENV, stdout=out, stderr=subprocess.STDOUT if log else subprocess.DEVNULL, start_new_session=True)
        while p.poll() is None and not stop():
            time.sleep(poll)
        killed = p.poll() is None
        if killed:
            for pid in subprocess.run(["pgrep", "-P", str(p.pid)], stdout=subprocess.PIPE, text=True).stdout.split():
                os.kill(int(pid), signal.SIGKILL)
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    finally:
        if log:
            out.close()
    return killed


def outdir(name):
    """a fresh output directory; finish() removes it when the test passes (IFSI_KEEP_TEST_OUTPUT=1
    keeps it), so repeated ctest runs do not fill the temporary directory"""
    d = tempfile.mkdtemp(prefix="ifsi-%s-" % name)
    _outdirs.append(d)
    return d


def read_interface(path):
    import h5py
    with h5py.File(path, "r") as f:
        return {k: f[k][...] for k in f.keys()}


def read_fields(path, step=-1):
    import h5py
    with h5py.File(path, "r") as f:
        X = f["geometry/vertices"][...]
        out = {"X": X}
        for name in f["vertex_fields"].keys():
            out[name] = f["vertex_fields"][name][step]
        return out


def read_report(d, significant=False):
    """report.json of an `ifsi diagnose` run in d, one line per round printed (parameters, chi2/dof,
    p, decision; with significant, the names of the significant candidates)"""
    import json
    with open(f"{d}/report.json") as f:
        rep = json.load(f)
    for rd in rep["rounds"]:
        pars = ", ".join(f"{q['name']} = {q['value']:.5g} +- {q['std']:.2g}" for q in rd["parameters"])
        sig = f"significant: {[c['name'] for c in rd['candidates'] if c['significant']]}; " if significant else ""
        print(f"  round {rd['round']}: {pars}; chi2/dof {rd['misfit']['chi2_per_dof']:.4f} (p {rd['misfit']['p_value']:.3g}); {sig}{rd['decision']}")
    return rep


def peak(t, s, where=""):
    """time and value of the maximum of a sampled signal s(t): the parabola through the largest
    sample and its two neighbours (the peak must lie inside the record)"""
    import numpy as np
    j = int(np.argmax(s))
    assert 0 < j < len(t) - 1, f"peak {where} not inside the run"
    a, b, _ = np.polyfit(t[j - 1:j + 2], s[j - 1:j + 2], 2)
    return -b / (2 * a), s[j]


def check(cond, what):
    print(("PASS " if cond else "FAIL ") + what)
    if not cond:
        _failures.append(what)


def rate(errors, hs):
    import numpy as np
    e, h = np.asarray(errors, float), np.asarray(hs, float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


def finish():
    n_fail = len(_failures)
    print("%d failed" % n_fail if n_fail else "all checks passed")
    if n_fail:
        print("output kept in: %s" % " ".join(_outdirs))
    elif os.environ.get("IFSI_KEEP_TEST_OUTPUT", "0") in ("", "0"):
        import shutil
        for d in _outdirs:
            shutil.rmtree(d, ignore_errors=True)
    sys.exit(1 if n_fail else 0)
