#!/usr/bin/python3
"""ifsi diagnose names and locates a one-sided plaque (2 ranks). Data: `ifsi forward` on the refined
mesh (h = 0.1) with a wall modulus E(x) = E p(x) of its own (-E_param profile), 2 % noise, the first
5 ms of the pipe at the paper's dt; diagnosis on the coarse mesh (h = 0.2) with the default library,
the data corrected for the coarse model's mesh defect. The located candidate (stiffness_patches, 12
axial bins of 0.5 cm per side) is scanned over the runs of patches along each side and along both:
- plaque A, E x3 on the top wall for 2 < x < 3.5 (the issue's case; its ends are bin edges):
  added in round 1 on the top wall, both ends within one bin (0.5) of the truth, dE within three
  error bars of 2E, and afterwards the misfit at the noise level;
- plaque B, E x2 on the bottom wall for 3.7 < x < 5.2 (ends inside bins): added in round 1 on the
  bottom wall, both ends within one bin of the truth, misfit at the noise level at the end;
- in both, the final E within three error bars of the truth (noise std misfit-scaled, and the
  discretisation change);
- bad input: a profile that is not positive on the wall."""
import math

from ifsi_testlib import MESHES, OPTIONS, check, finish, outdir, read_report, run

E_true = 1.3e6
BIN = 0.5  # 6 cm / 12 bins
base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", "0.2", "-T", "5e-3"]


def data(name, profile, seed):
    d = outdir(name)
    run(base + ["-dm_refine", 1, "-E_param", "profile", "-E_profile", profile, "-output_fields", 0, "-output_dir", d,
                "-synthetic_data", f"{d}/m.h5", "-noise_level", 0.02, "-noise_seed", seed], ranks=2)
    return f"{d}/m.h5"


def diagnose(path):
    d = outdir("diag-plaque")
    run(base + ["-data", path, "-output_dir", d, "-diagnose_defect", "h", "-diagnose_plots", 0], ranks=2, command="diagnose")
    return read_report(d)


def located(rd):
    return next(c for c in rd["candidates"] if c["name"] == "stiffness_patches")


def bar(q):
    """the error bar of a fitted parameter: the misfit-scaled noise std and the discretisation change"""
    return math.hypot(q["misfit_scaled_std"], q["discretisation_change"] or 0.0)


def case(tag, profile, seed, side, x0, x1):
    print(f"plaque {tag}: {profile}")
    rep = diagnose(data(f"plaque-{tag}", profile, seed))
    r1, last = rep["rounds"][0], rep["rounds"][-1]
    loc = located(r1).get("location", {})
    check(r1["added"] == "stiffness_patches", f"plaque {tag}: stiffness_patches added in round 1 (added {r1['added']})")
    check(loc.get("side") == side, f"plaque {tag}: on the {side} wall (located on: {loc.get('side')})")
    a, b = loc.get("x", [math.nan, math.nan])
    check(abs(a - x0) <= BIN and abs(b - x1) <= BIN, f"plaque {tag}: located at {a:.3g} < x < {b:.3g}, truth {x0} < x < {x1}: ends within one bin ({BIN})")
    check(last["misfit"]["p_value"] > 0.01, f"plaque {tag}: final misfit at the noise level (chi2/dof {r1['misfit']['chi2_per_dof']:.3f} -> {last['misfit']['chi2_per_dof']:.4f})")
    qE = next(q for q in last["parameters"] if q["name"] == "E")
    check(abs(qE["value"] - E_true) < 3 * bar(qE), f"plaque {tag}: E = {qE['value']:.6g}, within 3 error bars ({bar(qE):.3g}) of {E_true:g}")
    return rep


rep = case("A", "1 + 2*(y>0)*(x>2)*(x<3.5)", 5, "top", 2.0, 3.5)
qd = next(q for q in rep["rounds"][1]["parameters"] if q["name"].startswith("dE_top"))
check(abs(qd["value"] - 2 * E_true) < 3 * bar(qd), f"plaque A: {qd['name']} = {qd['value']:.5g}, within 3 error bars ({bar(qd):.3g}) of 2E = {2 * E_true:g}")
case("B", "1 + (y<0)*(x>3.7)*(x<5.2)", 6, "bottom", 3.7, 5.2)

rc, _, se = run(base + ["-E_param", "profile", "-E_profile", "x - 3", "-output_fields", 0, "-output_dir", outdir("bad-profile")], ranks=2, check=False)
lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
check(rc != 0 and len(lines) == 1 and "not positive" in lines[0], "bad input, a profile below zero: " + (lines[0] if lines else se[-200:]))
finish()
