#!/usr/bin/python3
"""ifsi diagnose on data with a hidden effect (2 ranks). Data: `ifsi forward` on the refined mesh
(h = 0.1: -mesh_h 0.2 -dm_refine 1) with 5 % noise (the paper's uniform model, sigma in the file),
6 ms of the pipe at the paper's dt; diagnosis on the coarse mesh (h = 0.2), data corrected for the coarse model's mesh defect
(-diagnose_defect h: the data are at the model's dt).
- no hidden effect: nothing named, misfit at the noise level; tissue stiffness reported as
  confounded with E (in 2D its radial action is the ring term's);
- Kelvin-Voigt wall viscosity hidden: named first (or reported confounded with tissue damping,
  which damps the same radial motion), final misfit at the noise level, E error at least 5x
  smaller than the E-only fit's;
- two hidden effects (wall viscosity and a 5 % inlet-pressure error): both added, in two rounds;
- an effect outside the library (axially clamped wall ends): "unexplained", nothing added;
- the three error bars of E: the discretisation change is the move to the uncorrected fit, its h/2 and
  dt/2 parts (both defects on) those of runs with one defect each;
- the window fit on the mismatched model stopped by its iteration limit (ifsi estimate
  -window_max_it 1, ifsi diagnose -diagnose_max_it 1) still reports its best iterate, flagged;
- bad input: unknown effect, negative bounds, the tissue group missing from the mesh."""
import json
import os

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_report, run

E_true = 1.3e6
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", "0.2", "-T", "6e-3"]


def data(name, extra):
    d = outdir(name)
    run(base + ["-dm_refine", 1, "-output_fields", 0, "-output_dir", d, "-synthetic_data", f"{d}/m.h5", "-noise_level", 0.05, "-noise_seed", 3] + extra, ranks=2)
    return f"{d}/m.h5"


def diagnose(path, extra=(), plots=False):  # (the pictures cost a python3 + matplotlib start per run: drawn, and checked, once)
    d = outdir("diag")
    _, so, _ = run(base + ["-data", path, "-output_dir", d, "-diagnose_defect", "h", "-diagnose_plots", int(plots), *extra], ranks=2, command="diagnose")
    return read_report(d, significant=True), d, so


def E_of(rd):
    return next(q["value"] for q in rd["parameters"] if q["name"] == "E")


def at_noise(rd, alpha=0.01):
    return rd["misfit"]["p_value"] > alpha


# --- no hidden effect
print("no hidden effect:")
path0 = data("none", [])
rep, d0, so0 = diagnose(path0, plots=True)
r1 = rep["rounds"][0]
check(rep["effects_added"] == [] and rep["verdict"].startswith("no missing effect"), "no hidden effect: nothing named, 'no missing effect detected'")
check(at_noise(r1), f"no hidden effect: misfit at the noise level (chi2/dof {r1['misfit']['chi2_per_dof']:.4f})")
ks = next(c for c in r1["candidates"] if c["name"] == "tissue_stiffness")
check(ks["confounded_with_fitted"] and not ks["significant"], f"tissue stiffness reported as confounded with E (identifiable share {ks['identifiable_share']:.1e})")
check(os.path.exists(f"{d0}/report.md") and os.path.exists(f"{d0}/residual_round1.h5"), "report.md and the residual map are written")
pngs = [f for f in ("residual_round1.png", "drift_round1.png", "misfit.png") if os.path.exists(f"{d0}/{f}")]
check(len(pngs) == 3 and "no pictures" not in so0, f"the round's pictures are drawn (scripts/plot_diagnose.py): {pngs}")
# the three error bars of a fitted parameter: noise std, misfit-scaled std, and the change on the
# defect-corrected data, which must be the difference to a fit of the uncorrected data
# (-diagnose_defect none) up to the fit's stopping rule (1 % of the noise std)
pE = next(q for q in r1["parameters"] if q["name"] == "E")
rep_none, _, _ = diagnose(path0, ["-diagnose_defect", "none", "-diagnose_max_rounds", 0])
E_none = E_of(rep_none["rounds"][0])
pN = next(q for q in rep_none["rounds"][0]["parameters"] if q["name"] == "E")
print(f"error bars of E: noise std {pE['std']:.4g}, misfit-scaled {pE['misfit_scaled_std']:.4g}, discretisation change {pE['discretisation_change']:.4g} "
      f"(fit without the defect correction: E = {E_none:.6g}, |difference| {abs(pE['value'] - E_none):.4g}); dominant: {pE['dominant_error']}")
check(pE["misfit_scaled_std"] >= pE["std"] and pE["dominant_error"] in ("noise", "misfit (chi2/dof above 1)", "discretisation"), "error bars: misfit-scaled std >= noise std, a dominant one named")
check(abs(abs(pE["value"] - E_none) - pE["discretisation_change"]) <= 0.03 * pE["std"] + 1e-9 * E_true, "error bars: the discretisation change is the difference to the uncorrected fit")
check(pN["discretisation_change"] is None, "error bars: no discretisation change without the defect correction (null)")
# its h/2 and dt/2 parts: with both defects on, each is fitted alone; each part must be the change of a
# run with that defect only (the h run above, a dt run here), to 3 % of the noise std
rep_hdt, _, _ = diagnose(path0, ["-diagnose_defect", "h,dt", "-diagnose_max_rounds", 0])
rep_dt, _, _ = diagnose(path0, ["-diagnose_defect", "dt", "-diagnose_max_rounds", 0])
pB = next(q for q in rep_hdt["rounds"][0]["parameters"] if q["name"] == "E")
pT = next(q for q in rep_dt["rounds"][0]["parameters"] if q["name"] == "E")
print(f"error bars of E with h,dt: total {pB['discretisation_change']:.4g}, h/2 part {pB['discretisation_change_h']:.4g} (h alone {pE['discretisation_change']:.4g}), "
      f"dt/2 part {pB['discretisation_change_dt']:.4g} (dt alone {pT['discretisation_change']:.4g}); dominant: {pB['dominant_error']}")
check(abs(pB["discretisation_change_h"] - pE["discretisation_change"]) <= 0.03 * pE["std"] + 1e-9 * E_true
      and abs(pB["discretisation_change_dt"] - pT["discretisation_change"]) <= 0.03 * pE["std"] + 1e-9 * E_true,
      "error bars: the h/2 and dt/2 parts are the changes of the runs with one defect each")
check(pE["discretisation_change_dt"] is None and pT["discretisation_change_h"] is None, "error bars: the part of a defect that is off is null")

# --- wall viscosity hidden
print("hidden Kelvin-Voigt wall viscosity E_v = 100:")
kv = data("kv", ["-effects", "wall_viscosity", "-wall_viscosity", 100])
rep, _, _ = diagnose(kv)
first = rep["rounds"][0]
named = rep["effects_added"][:1] == ["wall_viscosity"] or (rep["effects_added"][:1] == ["tissue_damping"] and "wall_viscosity" in first["confounded"])
check(named, f"wall viscosity named first (added {rep['effects_added']}, confounded {first['confounded']})")
last = rep["rounds"][-1]
err0, err1 = abs(E_of(first) / E_true - 1), abs(E_of(last) / E_true - 1)
check(at_noise(last), f"after adding it the misfit is at the noise level (chi2/dof {first['misfit']['chi2_per_dof']:.3f} -> {last['misfit']['chi2_per_dof']:.4f})")
check(err1 * 5 < err0, f"E error {100 * err0:.2f} % (E only) -> {100 * err1:.3f} % with the effect: factor {err0 / max(err1, 1e-12):.0f} (> 5)")

# --- two hidden effects
print("hidden wall viscosity and a 5 % inlet-pressure error:")
rep, _, _ = diagnose(data("two", ["-effects", "wall_viscosity,inlet_pressure_scale", "-wall_viscosity", 100, "-inlet_pressure_scale", 0.05]))
added = set(rep["effects_added"])
check(len(rep["effects_added"]) == 2 and "inlet_pressure_scale" in added and added & {"wall_viscosity", "tissue_damping"}, f"two hidden effects: both found in two rounds (added {rep['effects_added']})")
check(at_noise(rep["rounds"][-1]), f"two hidden effects: final misfit at the noise level (chi2/dof {rep['rounds'][-1]['misfit']['chi2_per_dof']:.4f})")

# --- an effect outside the library
print("outside the library: axially clamped wall ends:")
rep, _, _ = diagnose(data("clamped", ["-bc_list", "inlet,outlet,wall_ends", "-bc_wall_ends_type", "clamped", "-bc_wall_ends_components", 0]))
check(rep["effects_added"] == [] and "misfit unexplained" in rep["verdict"], f"outside the library: nothing named, 'unexplained' ({rep['verdict']})")

# --- iteration limits: the best iterate, flagged
d = outdir("est")
run(base + ["-data", kv, "-E0", 1e6, "-E_min", 1e3, "-E_max", 1e8, "-estimate_mode", "window", "-window_continuation", 0, "-window_max_it", 1, "-output_dir", d], ranks=2, command="estimate")
with open(f"{d}/estimate.json") as f:
    w = json.load(f)["windows"][0]
check(w["converged"] is False and w["E"] > 0, f"ifsi estimate window fit on the iteration limit: best iterate E = {w['E']:.4g} written, converged false ({w['stop']})")
rep, _, so = diagnose(kv, ["-diagnose_max_it", 1, "-diagnose_max_rounds", 0, "-diagnose_defect", "none"])
r1 = rep["rounds"][0]
check(r1["fit"]["converged"] is False and E_of(r1) > 0 and "WARNING" in so, "ifsi diagnose fit on the iteration limit: best iterate reported with a warning")

# --- bad input
for what, extra, msg in [("unknown effect", ["-effects", "plaque"], "unknown effect 'plaque'"),
                         ("negative bounds", ["-E_min", -1], "need 0 < E_min < E_max"),
                         ("tissue group missing", ["-effects", "tissue_damping", "-tissue_boundary", "adventitia"], "no physical group 'adventitia'")]:
    rc, _, se = run(base + ["-data", kv, "-output_dir", outdir("bad"), *extra], ranks=2, check=False, command="diagnose")
    lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
    check(rc != 0 and len(lines) == 1 and msg in lines[0], f"bad input, {what}: " + (lines[0] if lines else se[-200:]))
finish()
