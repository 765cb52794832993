#!/usr/bin/python3
"""The iterative step solver of options/solver-fieldsplit.opts (FGMRES, Schur fieldsplit with the
velocity block split into wall and fluid dofs) on the 3D tube, 2 ranks, against the default
MUMPS LU of the whole step system:
- forward: the same wall motion (to the Krylov tolerance, 1e-10 relative residual), with a
  bounded number of outer iterations per step; and with the wall's LU kept across steps
  (-fwd_wall_refactor_growth), the same motion with fewer factorisations;
- the adjoint through the assembled transpose (3.18's Schur fieldsplit has no transpose apply):
  the per-instant estimate's Taylor remainders are O(h²), and its estimates from noisy data are
  the LU's (with noise the gradient at the optimum is not zero: solving with M instead of Mᵀ for
  the adjoint makes the fit at t = 2 ms fail; at the first instant, from rest, M is symmetric up
  to the sign of the pressure rows, so the Taylor test there cannot see that mistake);
- the forward sensitivities (window mode) to their own looser tolerance: the LU's estimate."""
import json
import re

import numpy as np
from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_interface, run

case = ["-options_file", f"{OPTIONS}/tube3d.opts", "-mesh", f"{MESHES}/tube3d.geo", "-T", 0.003]
iterative = ["-options_file", f"{OPTIONS}/solver-fieldsplit.opts", "-fwd_ksp_converged_reason"]

lu_dir, it_dir = outdir("lu"), outdir("fieldsplit")
run(case + ["-output_fields", 0, "-output_dir", lu_dir, "-synthetic_data", f"{lu_dir}/noisy.h5", "-noise_level", 0.05], ranks=2)
_, so_ref, _ = run(case + iterative + ["-fwd_wall_refactor_growth", 0, "-output_fields", 0, "-output_dir", it_dir, "-log_view"], ranks=2)
its = [int(m) for m in re.findall(r"Linear fwd_ solve converged due to \w+ iterations (\d+)", so_ref)]
D_lu = read_interface(f"{lu_dir}/interface.h5")["displacement"]
D_it = read_interface(f"{it_dir}/interface.h5")["displacement"]
diff = np.abs(D_it - D_lu).max() / np.abs(D_lu).max()
print(f"outer iterations per step {its}; max |d_fieldsplit - d_LU| / max |d_LU| = {diff:.2e}")
check(len(its) == 3 and max(its) <= 40, "fieldsplit: every step converges in <= 40 outer iterations")
check(diff < 1e-7, "fieldsplit: the wall motion of the LU solve (relative 1e-7)")

# the wall split's LU kept across steps (-fwd_wall_refactor_growth, 1.2 in solver-fieldsplit.opts;
# the runs above refactor every step): a preconditioner inside FGMRES, so the same motion to the
# Krylov tolerance, with fewer numeric factorisations
def factorisations(so):
    """MatLUFactorNum calls in the step solve's -log_view stage (the wall's LU and the fluid's ILU)"""
    stage = so.split("--- Event Stage 4: Step solve")[1].split("--- Event Stage 5")[0]
    m = re.search(r"^MatLUFactorNum\s+(\d+)", stage, re.M)
    return int(m.group(1)) if m else -1


lag_dir = outdir("fieldsplit-lag")
_, so_lag, _ = run(case + iterative + ["-output_fields", 0, "-output_dir", lag_dir, "-log_view"], ranks=2)
its_lag = [int(m) for m in re.findall(r"Linear fwd_ solve converged due to \w+ iterations (\d+)", so_lag)]
D_lag = read_interface(f"{lag_dir}/interface.h5")["displacement"]
diff_lag = np.abs(D_lag - D_it).max() / np.abs(D_it).max()
n_ref, n_lag = factorisations(so_ref), factorisations(so_lag)
print(f"wall LU kept across steps: outer iterations {its_lag} (refactored every step: {its}); numeric factorisations {n_lag} against {n_ref}; "
      f"max |d_lag - d| / max |d| = {diff_lag:.2e}")
check(0 < n_lag < n_ref and len(its_lag) == 3 and max(its_lag) <= 1.2 * max(its) + 1 and diff_lag < 1e-8,
      "fieldsplit, wall LU kept across steps: fewer factorisations, the same motion (relative 1e-8)")


def estimate(extra):
    out = outdir("est")
    _, so, _ = run(case + extra + ["-per_instant_horizon", 1, "-data", f"{lu_dir}/noisy.h5", "-E0", 1e5, "-E_min", 1e3, "-E_max", 1e8, "-output_dir", out], ranks=2, command="estimate")
    with open(f"{out}/estimate.json") as f:
        return so, [i["E"] for i in json.load(f)["instants"]]


so, E_it = estimate(iterative + ["-taylor_test"])
rates = [float(l.split("rate")[1]) for l in so.splitlines() if l.startswith("taylor") and "rate" in l]
print("fieldsplit adjoint: Taylor remainder rates:", " ".join(f"{r:.3f}" for r in rates))
check(len(rates) >= 3 and min(rates) > 1.9, "fieldsplit adjoint (assembled transpose): Taylor remainder O(h^2)")
_, E_lu = estimate([])
rel = max(abs(a / b - 1) for a, b in zip(E_it, E_lu))
print(f"E per instant, fieldsplit {['%.6e' % e for e in E_it]}, LU {['%.6e' % e for e in E_lu]}: max rel. difference {rel:.2e}")
check(len(E_it) == len(E_lu) == 3 and rel < 1e-6, "fieldsplit: the LU's estimates (relative 1e-6)")

# window mode: forward sensitivities, solved by the same Krylov solver to -fwd_sens_rtol (1e-6 in
# solver-fieldsplit.opts, the state to 1e-10) from the previous step's sensitivity; one parameter,
# so the step solves alternate state, sensitivity
def window(extra):
    out = outdir("win")
    _, so, _ = run(case + extra + ["-estimate_mode", "window", "-window_continuation", 0, "-data", f"{lu_dir}/noisy.h5", "-E0", 1.25e6, "-output_dir", out], ranks=2, command="estimate")
    with open(f"{out}/estimate.json") as f:
        return so, json.load(f)["windows"][0]["E"]


so_w, Ew_it = window(iterative)
_, Ew_lu = window([])
its_w = [int(m) for m in re.findall(r"Linear fwd_ solve converged due to \w+ iterations (\d+)", so_w)]
state_its, sens_its = sum(its_w[0::2]), sum(its_w[1::2])
relw = abs(Ew_it / Ew_lu - 1)
print(f"window E, fieldsplit {Ew_it:.8e}, LU {Ew_lu:.8e}: rel. difference {relw:.2e}; outer iterations: state solves {state_its}, sensitivity solves {sens_its} ({len(its_w)} solves)")
check(relw < 1e-6, "fieldsplit window mode (sensitivities to 1e-6): the LU's estimate (relative 1e-6)")
check(len(its_w) % 2 == 0 and 0 < sens_its < 0.8 * state_its, "fieldsplit window mode: the sensitivity solves, to their looser tolerance, need fewer outer iterations than the state's")
finish()
