#!/usr/bin/python3
"""Draw a 3D FSI mesh (gmsh .msh from scripts/mesh-vessel or a .geo's mesh): the interface
coloured by group, the open ends, and a cut through the lumen and wall showing the boundary
layer and the wall layers. matplotlib only (no VTK needed).
With --fields (an `ifsi forward` run's fields.h5 on that mesh): one instant instead, the
interface on its moved geometry coloured by the wall displacement's magnitude and by the wall
shear stress's (docs/theory.md §2.9), the displacement drawn --scale times.

    /usr/bin/python3 scripts/plot_vessel.py vessel.msh -o vessel.png [--cut z=0]
    /usr/bin/python3 scripts/plot_vessel.py vessel.msh --fields OUT/fields.h5 [--step -1] [--scale 1] -o instant.png
"""
import argparse
import sys

import numpy as np


def read_msh(path):
    import gmsh
    gmsh.initialize(["plot_vessel", "-nopopup"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.open(path)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        index = np.zeros(int(tags.max()) + 1, np.int64)
        index[tags] = np.arange(len(tags))
        xyz = xyz.reshape(-1, 3)
        groups = {}
        for dim, tag in gmsh.model.getPhysicalGroups():
            name = gmsh.model.getPhysicalName(dim, tag)
            conn = []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
                types, _, nodes = gmsh.model.mesh.getElements(dim, ent)
                for t, n in zip(types, nodes):
                    k = {2: 3, 4: 4}.get(int(t))
                    if k:
                        conn.append(index[np.asarray(n, np.int64)].reshape(-1, k))
            if conn:
                groups[name] = (dim, np.vstack(conn))
        return xyz, groups
    finally:
        gmsh.finalize()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mesh")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--cut", default="z=0", help="the section plane of the right panel, AXIS=VALUE")
    ap.add_argument("--fields", help="fields.h5 of a forward run on this mesh: draw one instant")
    ap.add_argument("--step", type=int, default=-1, help="the output step of --fields (default the last)")
    ap.add_argument("--scale", type=float, default=1.0, help="displacement magnification of --fields (1)")
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    xyz, groups = read_msh(args.mesh)
    if args.fields:
        return draw_instant(args, xyz, groups, plt, Poly3DCollection)
    fig = plt.figure(figsize=(14, 6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    colours = {"interface": "#d9a0a0"}
    palette = ["#4c72b0", "#55a868", "#c44e52", "#8172b2", "#ccb974", "#64b5cd"]
    k = 0
    for name, (dim, conn) in groups.items():
        if dim != 2 or name in ("wall_outer", "wall_ends"):
            continue
        col = colours.get(name) or palette[k % len(palette)]
        k += name not in colours
        pc = Poly3DCollection(xyz[conn], facecolor=col, edgecolor="k", linewidth=0.1, alpha=0.9 if name != "interface" else 0.5, label=name)
        ax.add_collection3d(pc)
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.set_title("interface (Σ) and open ends")
    ax.view_init(elev=35, azim=-60)
    handles = [plt.Rectangle((0, 0), 1, 1, color=(colours.get(n) or palette[i % len(palette)])) for i, n in enumerate([n for n, (d, _) in groups.items() if d == 2 and n not in ("wall_outer", "wall_ends", "interface")])]
    ax.legend(handles, [n for n, (d, _) in groups.items() if d == 2 and n not in ("wall_outer", "wall_ends", "interface")], loc="upper left")

    # the section: tetrahedra cut by the plane, drawn as their intersection polygons
    axis, value = args.cut.split("=")
    a = "xyz".index(axis)
    value = float(value)
    ax2 = fig.add_subplot(1, 2, 2)
    other = [i for i in range(3) if i != a]
    for name, col in (("fluid", "#a6c8e6"), ("wall", "#e6b3a6")):
        if name not in groups:
            continue
        tets = groups[name][1]
        d = xyz[tets][:, :, a] - value
        cut = (d.min(axis=1) < 0) & (d.max(axis=1) > 0)
        polys = []
        for t, dd in zip(tets[cut], d[cut]):
            P = xyz[t]
            pts = []
            for i in range(4):
                for j in range(i + 1, 4):
                    if dd[i] * dd[j] < 0:
                        s = dd[i] / (dd[i] - dd[j])
                        pts.append(P[i] + s * (P[j] - P[i]))
            pts = np.array(pts)[:, other]
            cen = pts.mean(axis=0)
            ang = np.arctan2(pts[:, 1] - cen[1], pts[:, 0] - cen[0])
            polys.append(pts[np.argsort(ang)])
        ax2.add_collection(PolyCollection(polys, facecolor=col, edgecolor="k", linewidth=0.15, label=name))
    ax2.autoscale()
    ax2.set_aspect("equal")
    ax2.set_xlabel(f"{'xyz'[other[0]]} [cm]")
    ax2.set_ylabel(f"{'xyz'[other[1]]} [cm]")
    ax2.set_title(f"section {args.cut}: lumen (blue) with its boundary layer, wall (red)")
    fig.tight_layout()
    fig.savefig(args.output, dpi=130)
    print(f"plot_vessel: wrote {args.output}")
    return 0


def vertex_fields(path, step, xyz):
    """the fields.h5 vertex fields at output step `step`, reordered to the .msh nodes xyz (matched
    by coordinates: the run's vertices are the mesh's nodes, in the distributed order); the time"""
    import h5py
    with h5py.File(path, "r") as f:
        X = f["geometry/vertices"][...]
        t = float(f["time"][...].ravel()[step]) if "time" in f else float("nan")
        F = {k: f["vertex_fields"][k][step] for k in f["vertex_fields"].keys()}
    key = lambda p: tuple(np.round(p, 9))
    where = {key(p): i for i, p in enumerate(X)}
    idx = np.array([where.get(key(p), -1) for p in xyz])
    return idx, F, t


def draw_instant(args, xyz, groups, plt, Poly3DCollection):
    if "interface" not in groups:
        sys.exit("plot_vessel: the mesh has no 'interface' group")
    tri = groups["interface"][1]
    idx, F, t = vertex_fields(args.fields, args.step, xyz)
    if (idx[np.unique(tri)] < 0).any():
        sys.exit(f"plot_vessel: {args.fields} is not a run on {args.mesh} (interface nodes not among its vertices)")
    for name in ("wall_displacement_vector", "wall_shear_stress_vector"):
        if name not in F:
            sys.exit(f"plot_vessel: {args.fields} has no {name.rsplit('_', 1)[0]} (an older run?)")
    u = F["wall_displacement_vector"][idx[tri]]  # (faces, 3, 3)
    w = F["wall_shear_stress_vector"][idx[tri]]
    P = xyz[tri] + args.scale * u
    fig = plt.figure(figsize=(14, 6))
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    for k, (vals, label, cmap) in enumerate(((np.linalg.norm(u, axis=2).mean(axis=1) * 1e4, "|wall displacement| [µm]", "viridis"),
                                            (np.linalg.norm(w, axis=2).mean(axis=1), "|wall shear stress| [dyn/cm²]", "magma"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        norm = plt.Normalize(vals.min(), vals.max())
        pc = Poly3DCollection(P, facecolor=plt.get_cmap(cmap)(norm(vals)), edgecolor="none")
        ax.add_collection3d(pc)
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_xlabel("x [cm]")
        ax.set_ylabel("y [cm]")
        ax.view_init(elev=35, azim=-60)
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=ax, shrink=0.6, label=label)
        when = f"t = {1e3 * t:g} ms" if np.isfinite(t) else f"output step {args.step}"  # a running run's file has no /time yet
        ax.set_title(f"{label.split(' [')[0]} at {when}" + (f" (shape ×{args.scale:g})" if args.scale != 1 else ""))
    fig.tight_layout()
    fig.savefig(args.output, dpi=130)
    print(f"plot_vessel: wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
