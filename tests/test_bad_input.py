#!/usr/bin/python3
"""Bad input gives one clear error line and a non-zero exit, never a crash, and never
destroys earlier results."""
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ifsi_testlib import ENV, MESHES, OPTIONS, ROOT, check, finish, outdir, run

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vessel_surfaces as vs  # noqa: E402

base = ["-options_file", f"{OPTIONS}/pipe2d-paper.opts", "-mesh", f"{MESHES}/pipe2d.geo", "-mesh_h", 0.2, "-T", 0.002]  # (h = 0.2: a cheaper set-up for ~90 runs)
# an earlier good result in the output directory must survive every failed run
good = outdir("good")
run(base + ["-output_dir", good])
before = {f: os.path.getsize(os.path.join(good, f)) for f in os.listdir(good)}
# an options file that names another, missing one (PETSc would report it in many lines)
nested = os.path.join(outdir("nested"), "case.opts")
with open(nested, "w") as f:
    f.write("# a case built on another\n-options_file options/no-such-case.opts\n-dt 5e-5\n")
# options files PETSc refuses inside PetscInitialize (then aborts, in many lines): each gets its line
malformed = {}
for tag, text in (("word", "-dt 5e-5\nmesh_h 0.2\n"), ("two", "-dt 5e-5 -T 0.002\n"), ("values", "-E_regions a b\n")):
    malformed[tag] = os.path.join(os.path.dirname(nested), f"{tag}.opts")
    with open(malformed[tag], "w") as f:
        f.write("# -dt 1 -T 2: a comment\n-E_min -1e3\n-E_regions \"a b\"\n" + text)

# options files PETSc takes that the check must not refuse: YAML (by its name, by its first
# line), an alias in any case, a quoted value, an empty "" first token, -Options_File in any case
accepted = {}
for tag, text in (("case.yaml", "mesh_h: 0.2\n"), ("doc", "---\nmesh_h: 0.2\n"), ("alias", 'aLias -ifsi_test_alias -mesh_h\n"" -E_regions "a b"\n'),
                  ("outer", f"-Options_File {os.path.dirname(nested)}/alias\n")):
    accepted[tag] = os.path.join(os.path.dirname(nested), tag)
    with open(accepted[tag], "w") as f:
        f.write(text)
for tag in ("case.yaml", "doc", "outer"):
    rc, _, se = run(base + ["-options_file", accepted[tag], "-output_dir", outdir("accepted")], ranks=2, check=False)
    check(rc == 0 and "ifsi: error" not in se, f"an options file PETSc takes is not refused ({tag}): " + se.strip()[-300:])

# flow-rate files with an error each
bad_flow = {}
for tag, rows in (("unsorted", "0 1\n0.002 2\n0.001 3\n"), ("nan", "0 1\n0.002 nan\n"), ("open", "0 1\n0.002 2\n")):
    bad_flow[tag] = os.path.join(os.path.dirname(nested), f"{tag}.dat")
    with open(bad_flow[tag], "w") as f:
        f.write(rows)
rcr = ["-bc_outlet_type", "rcr", "-bc_outlet_rcr_Rp", 200, "-bc_outlet_rcr_C", 1e-6, "-bc_outlet_rcr_Rd", 2000]

cases = [
    ("missing mesh file", ["-mesh", "/nonexistent/pipe.msh"], "mesh file not found"),
    ("mesh lacks a physical group", ["-label_wall", "vessel_wall"], "no physical group 'vessel_wall'"),
    ("boundary group not in mesh", ["-bc_list", "inlet,outlet1", "-bc_outlet1_type", "free"], "no physical group 'outlet1'"),
    ("unknown boundary condition kind", ["-bc_inlet_type", "suction"], "unknown boundary condition kind 'suction'"),
    ("boundary listed twice", ["-bc_list", "inlet,outlet,inlet"], "boundary 'inlet' is listed twice in -bc_list"),
    ("zero time step", ["-dt", 0], "-dt must be positive"),
    ("negative time step", ["-dt", -1e-3], "-dt must be positive"),
    ("final time shorter than a step", ["-T", 1e-4, "-dt", 1e-3], "is shorter than half a step"),
    ("geometric stiffness with the membrane wall", ["-wall_geometric_stiffness", "-wall_model", "membrane"], "-wall_geometric_stiffness has the thick wall's plane and 3D forms only"),
    ("zero Young modulus", ["-E", 0], "-E must be positive"),
    ("negative Young modulus", ["-E", -1e6], "-E must be positive"),
    ("unknown backflow stabilisation", ["-bc_inlet_backflow", "upwind"], "unknown backflow stabilisation 'upwind'"),
    ("negative backflow coefficient", ["-bc_outlet_backflow_beta", -1], "-bc_outlet_backflow_beta must be >= 0"),
    ("bad expression", ["-bc_inlet_value", "2e4*(t<=0.005"], "invalid expression"),
    ("unknown option", ["-rho_fluid", 1.0], "unknown or unused option(s): -rho_fluid"),
    ("unknown time scheme", ["-time_scheme", "bdf3"], "unknown -time_scheme bdf3 (be, bdf2)"),
    ("unknown initial state", ["-initial_state", "steady_state"], "unknown -initial_state steady_state (rest, steady)"),
    ("steady start that does not converge", ["-initial_state", "steady", "-steady_max_steps", 1], "-initial_state steady: no steady state within 1 pseudo-steps"),
    ("geometry monitor under BDF2", ["-time_scheme", "bdf2", "-monitor_geometry"], "-monitor_geometry checks the backward-Euler identity"),
    ("unknown effect", ["-effects", "plaque"], "unknown effect 'plaque' in -effects"),
    ("effect without its value", ["-effects", "wall_viscosity"], "give its value with -wall_viscosity"),
    ("negative effect value", ["-effects", "tissue_stiffness", "-tissue_stiffness", -1e4], "effect tissue_stiffness: value -10000. outside its bounds"),
    ("effect group not in mesh", ["-effects", "tissue_damping", "-tissue_damping", 10, "-tissue_boundary", "adventitia"], "no physical group 'adventitia'"),
    ("missing options file", ["-options_file", "/nonexistent/case.opts"], "cannot open options file '/nonexistent/case.opts'"),
    ("options file naming a missing one", ["-options_file", nested], "cannot open options file 'options/no-such-case.opts' (named in"),
    ("options file with a word for an option", ["-options_file", malformed["word"]], f"options file '{malformed['word']}', line 5: 'mesh_h' is not an option"),
    ("options file with two options on a line", ["-options_file", malformed["two"]], f"options file '{malformed['two']}', line 4: two options on one line ('-dt', '-T')"),
    ("options file with two values", ["-options_file", malformed["values"]], f"options file '{malformed['values']}', line 4: '-E_regions' has more than one value ('b')"),
    ("negative Windkessel resistance", rcr + ["-bc_outlet_rcr_Rp", -1], "-bc_outlet_rcr_Rp must be >= 0"),
    ("negative Windkessel compliance", rcr + ["-bc_outlet_rcr_C", -1e-6], "-bc_outlet_rcr_C must be >= 0"),
    ("Windkessel parameter not a number", rcr + ["-bc_outlet_rcr_Rd", "nan"], "-bc_outlet_rcr_Rd must be finite"),
    ("missing flow-rate file", ["-bc_inlet_type", "flow", "-bc_inlet_flow_file", "/nonexistent/q.dat"], "cannot open the flow-rate file '/nonexistent/q.dat'"),
    ("flow-rate times not increasing", ["-bc_inlet_type", "flow", "-bc_inlet_flow_file", bad_flow["unsorted"]], "unsorted.dat:3: times must increase strictly"),
    ("flow rate not a number", ["-bc_inlet_type", "flow", "-bc_inlet_flow_file", bad_flow["nan"]], "nan.dat:2: value is not finite"),
    ("periodic flow rate that does not close", ["-bc_inlet_type", "flow", "-bc_inlet_flow_file", bad_flow["open"], "-bc_inlet_flow_periodic"], "its last Q (2) must repeat its first (1)"),
    ("Womersley profile without a periodic file", ["-bc_inlet_type", "flow", "-bc_inlet_flow_value", "1", "-bc_inlet_flow_profile", "womersley"], "-bc_inlet_flow_profile womersley needs a periodic waveform"),
    ("unknown inflow profile", ["-bc_inlet_type", "flow", "-bc_inlet_flow_value", "1", "-bc_inlet_flow_profile", "plug"], "unknown -bc_inlet_flow_profile 'plug' (poiseuille|womersley)"),
]
# lumen surfaces scripts/mesh-vessel must refuse (and ifsi with -mesh FILE.stl)
surf = outdir("surfaces")
tube = vs.tube(0.3, 2.0, 24, 12)
flipped = tube.copy()
flipped[5] = flipped[5][[0, 2, 1]]
fin = np.vstack([tube, [[tube[0][1], tube[0][2], tube[0][1] + np.array([0.0, 0.5, 0.5])]]])  # on an interior edge
faults = {
    "nonplanar.stl": (vs.tube(0.3, 2.0, 24, 12, z_of=lambda th: 0.05 * np.sin(2 * th)), "is not planar"),
    "millimetres.stl": (vs.tube(3.0, 20.0, 24, 12), "do not look like centimetres"),
    "normals.stl": (flipped, "inconsistent normals"),
    "pinched.stl": (vs.tube(0.3, 2.0, 24, 12, radius=lambda x: 0.3 * (1 - 1.7 * math.exp(-((x - 1.0) / 0.3) ** 2))), "intersects itself"),
    "torus.stl": (vs.torus(), "closed but has 0 flat end caps"),
    "fin.stl": (fin, "non-manifold surface"),
    "two.stl": (np.vstack([tube, tube + np.array([0.0, 2.0, 0.0])]), "2 disconnected pieces"),
    "empty.stl": (None, "empty or truncated STL"),
}
good_msh = os.path.join(surf, "vessel.msh")
with open(good_msh, "w") as f:
    f.write("an earlier mesh\n")
for name, (soup, msg) in faults.items():
    path = os.path.join(surf, name)
    if soup is None:
        open(path, "w").close()
    else:
        vs.write_stl(path, soup)
    p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/mesh-vessel", path, "-o", good_msh], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    check(p.returncode == 2 and len(lines) == 1 and lines[0].startswith("mesh-vessel: error:") and msg in lines[0], f"mesh-vessel {name}: " + (lines[0] if lines else f"rc={p.returncode}"))
p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/mesh-vessel", "/nonexistent/lumen.stl", "-o", good_msh], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
check(p.returncode == 2 and "no such file" in p.stderr, "mesh-vessel: a missing surface file: " + p.stderr.strip())
p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/mesh-vessel", os.path.join(surf, "two.stl"), "-o", good_msh, "--h-radius", "-0.4"], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
check(p.returncode == 2 and "--h-radius must be >= 0" in p.stderr and len(p.stderr.strip().splitlines()) == 1, "mesh-vessel: a negative --h-radius: " + p.stderr.strip())
with open(good_msh) as f:
    check(f.read() == "an earlier mesh\n", "mesh-vessel: an earlier mesh of the same name is untouched by the refused surfaces")
cases.append(("lumen surface with a non-planar end", ["-mesh", os.path.join(surf, "nonplanar.stl"), "-mesh_vessel_names", "inlet,outlet"], "cannot mesh the surface"))
cases.append(("bad -mesh_vessel_set", ["-mesh", os.path.join(surf, "nonplanar.stl"), "-mesh_vessel_set", "h"], "-mesh_vessel_set expects NAME=VALUE"))

# the runs are independent and mostly MPI start-up latency: three at a time (checked in order below)
pool = ThreadPoolExecutor(max_workers=3)
jobs = [(ranks, what, msg, pool.submit(run, base + extra + ["-output_dir", good], ranks=ranks, check=False)) for ranks in (1, 2) for what, extra, msg in cases]
for ranks, what, msg, job in jobs:
    rc, so, se = job.result()
    lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
    crashed = "Caught signal" in se or "Segmentation" in se or "PETSC ERROR" in se
    ok = rc != 0 and len(lines) == 1 and msg in lines[0] and not crashed
    if ranks == 1:
        ok = ok and len([l for l in se.splitlines() if l.strip()]) == 1
    check(ok, f"[{ranks} rank(s)] {what}: " + (lines[0] if lines else f"rc={rc}, stderr={se[-300:]!r}"))
# data files of each observation kind with an error each (ifsi estimate refuses them before fitting)
import h5py  # noqa: E402

with h5py.File(os.path.join(good, "interface.h5")) as f:
    P, N, T, U = (f[k][...] for k in ("points", "normals", "times", "displacement"))
bad_data = os.path.join(os.path.dirname(nested), "data")
os.makedirs(bad_data)


def data_file(name, **ds):
    path = os.path.join(bad_data, name)
    with h5py.File(path, "w") as f:
        for k, v in ds.items():
            f[k] = v
    return path


Y = np.concatenate([P + U[k] for k in range(len(T))])
fr = np.repeat(np.arange(len(T), dtype=float), len(P))
Ynan = Y.copy()
Ynan[len(P) + 3, 1] = np.nan
st = dict(station_points=[[3.0, 0.0]], station_axes=[[0.0, 1.0]], diameter=np.ones((len(T), 1)))
data_cases = [
    ("surface in millimetres", data_file("mm.h5", surface_points=10 * Y, frame=fr, times=T), "frame 0 (t = 0.001): surface point 0 (", "wrong units or registration?"),
    ("surface frames out of order", data_file("order.h5", surface_points=Y, frame=fr, times=T[::-1]), "times must increase (times[1] = 0.001 after 0.002: frames out of order?)", ""),
    ("surface point not a number", data_file("nan.h5", surface_points=Ynan, frame=fr, times=T), f"frame 1: surface_points[{len(P) + 3}] is not finite", ""),
    ("empty surface frame", data_file("empty.h5", surface_points=Y[:len(P)], frame=fr[:len(P)], times=T), "frame 1 (t = 0.002) has no points (an empty segmentation?)", ""),
    ("surface frame index out of range", data_file("frame.h5", surface_points=Y, frame=fr + 1, times=T), f"frame[{len(P)}] = 2 is not a frame index (0 .. 1)", ""),
    ("two kinds in one file", data_file("two.h5", points=P, displacement=U, times=T, surface_points=Y, frame=fr), "holds more than one kind of data", ""),
    ("normal components without normals", data_file("nonormals.h5", points=P, normal_displacement=U[:, :, 1], times=T), "normal_displacement needs the normals", ""),
    ("diameter station outside the lumen", data_file("station.h5", times=T, **dict(st, station_points=[[3.0, 5.0]])), "station 0 (3., 5.): its line along station_axes does not cross the wall on both sides", ""),
    ("diameter line along the wall", data_file("grazing.h5", times=T, **dict(st, station_axes=[[1.0, 0.0]])), "does not cross the wall on both sides", ""),
    ("unknown observation component", os.path.join(good, "interface.h5"), "-obs_component must be all or normal (got tangential)", "", ["-obs_component", "tangential"]),
    ("re-linearising points", os.path.join(good, "interface.h5"), "-obs_relinearise re-linearises the distance of surface data", "", ["-obs_relinearise", 1]),
    ("re-linearising per instant", data_file("surf.h5", surface_points=Y, frame=fr, times=T), "-obs_relinearise needs window mode with one window", "", ["-obs_relinearise", 1]),
]
data_jobs = [(ranks, what, msg, msg2, pool.submit(run, base + ["-data", path, "-E_min", 1e4, "-E_max", 1e7, "-output_dir", good] + (extra[0] if extra else []), ranks=ranks, check=False, command="estimate"))
             for ranks in (2,) for what, path, msg, msg2, *extra in data_cases]  # (the collective paths; the forward cases above check 1 rank's single line too)
for ranks, what, msg, msg2, job in data_jobs:
    rc, so, se = job.result()
    lines = [l for l in se.splitlines() if l.startswith("ifsi: error:")]
    crashed = "Caught signal" in se or "Segmentation" in se or "PETSC ERROR" in se
    ok = rc != 0 and len(lines) == 1 and msg in lines[0] and msg2 in lines[0] and not crashed
    check(ok, f"[{ranks} rank(s)] estimate, {what}: " + (lines[0] if lines else f"rc={rc}, stderr={se[-300:]!r}"))
# scripts/surface-frames refuses bad frames in one line, leaving an earlier output untouched
prev = data_file("frames.h5", times=T)
np.savetxt(os.path.join(bad_data, "f0.csv"), P, delimiter=",")
Pn = P.copy()
Pn[2, 0] = np.nan
np.savetxt(os.path.join(bad_data, "nan.csv"), Pn, delimiter=",")
open(os.path.join(bad_data, "empty.csv"), "w").close()
f0 = os.path.join(bad_data, "f0.csv")
for what, frames, extra, msg in (
        ("a frame with NaN", [f0, os.path.join(bad_data, "nan.csv")], ["--dt", "0.001"], "non-finite (NaN or inf) coordinates at point 2"),
        ("an empty frame", [f0, os.path.join(bad_data, "empty.csv")], ["--dt", "0.001"], "an empty frame"),
        ("a missing frame", [f0, "/nonexistent/f1.vtp"], ["--dt", "0.001"], "/nonexistent/f1.vtp: no such file"),
        ("times out of order", [f0, f0], ["--times", "0.002,0.001"], "the times must be finite and increase"),
        ("fewer times than frames", [f0, f0], ["--times", "0.001"], "1 times for 2 frames")):
    p = subprocess.run(["/usr/bin/python3", f"{ROOT}/scripts/surface-frames", *frames, "-o", prev, "--dim", "2", *extra], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    check(p.returncode == 2 and len(lines) == 1 and lines[0].startswith("surface-frames: error:") and msg in lines[0], f"surface-frames, {what}: " + (lines[0] if lines else f"rc={p.returncode}"))
with h5py.File(prev) as f:
    check(list(f.keys()) == ["times"], "surface-frames: an earlier output of the same name is untouched by the refused frames")
after = {f: os.path.getsize(os.path.join(good, f)) for f in os.listdir(good)}
check(after == before, "earlier results untouched by the failed runs (no partial files left)")
shutil.rmtree(good, ignore_errors=True)
shutil.rmtree(surf, ignore_errors=True)
shutil.rmtree(os.path.dirname(nested), ignore_errors=True)
finish()
