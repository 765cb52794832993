#!/usr/bin/python3
"""`ifsi diagnose` on the membrane wall (paper eq. 6.1; -wall_model membrane, the axisymmetric
tube of options/tube2d-axisymmetric-membrane.opts, lumen alone): data made on the mesh refined
once (h = 0.1, 5 % noise, 6 ms), diagnosed at h = 0.2 with the default library (on the membrane
without the tissue effects, which are the wall's own Robin terms there: docs/diagnose.md).
- no hidden effect: nothing named, the misfit at the noise level;
- a hidden wall viscosity E_v = 100 (Kelvin–Voigt: E_v β ∂_tη̂): named, E_v within three error
  bars (noise and h/2 discretisation) of 100, the misfit at the noise level after it, and E closer
  to the truth than before."""

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_report, run

E_true, Ev_true = 1.3e6, 100.0
base = ["-options_file", f"{OPTIONS}/tube2d-axisymmetric-membrane.opts", "-mesh", f"{MESHES}/tube2d-axisymmetric.geo", "-mesh_h", "0.2", "-T", "6e-3"]


def data(name, extra):
    d = outdir(name)
    run(base + ["-dm_refine", 1, "-output_fields", 0, "-output_dir", d, "-synthetic_data", f"{d}/m.h5", "-noise_level", 0.05, "-noise_seed", 3] + extra, ranks=2)
    return f"{d}/m.h5"


def diagnose(path):
    d = outdir("diag")
    run(base + ["-data", path, "-output_dir", d, "-diagnose_defect", "h", "-diagnose_plots", 0], ranks=2, command="diagnose")
    return read_report(d)


def par(rd, name):
    return next(q for q in rd["parameters"] if q["name"] == name)


print("membrane, no hidden effect:")
rep = diagnose(data("mnone", []))
cands = [c["name"] for c in rep["rounds"][0]["candidates"]]
check(not any(n.startswith("tissue_") for n in cands), f"membrane: the tissue effects are not default candidates ({cands})")
check(rep["effects_added"] == [] and rep["rounds"][0]["misfit"]["p_value"] > 0.01, f"membrane, no hidden effect: nothing named, misfit at the noise level (added {rep['effects_added']})")

print("membrane, hidden wall viscosity E_v = 100:")
rep = diagnose(data("mkv", ["-effects", "wall_viscosity", "-wall_viscosity", Ev_true]))
check(rep["effects_added"][:1] == ["wall_viscosity"], f"membrane: the wall viscosity named first (added {rep['effects_added']})")
last, first = rep["rounds"][-1], rep["rounds"][0]
if rep["effects_added"][:1] == ["wall_viscosity"]:
    ev = par(last, "E_v")
    bar = ev["std"] + abs(ev.get("discretisation_change", 0.0) or 0.0)
    check(abs(ev["value"] - Ev_true) < 3 * bar, f"membrane: E_v = {ev['value']:.4g} within 3 x ({bar:.3g}) of {Ev_true}")
check(last["misfit"]["p_value"] > 0.01, f"membrane: misfit at the noise level after the diagnosis (chi2/dof {last['misfit']['chi2_per_dof']:.4f})")
e0, e1 = abs(par(first, "E")["value"] - E_true), abs(par(last, "E")["value"] - E_true)
check(e1 < e0, f"membrane: E error {e0 / E_true:.3%} -> {e1 / E_true:.3%}")
finish()
