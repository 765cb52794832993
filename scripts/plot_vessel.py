#!/usr/bin/python3
"""Draw a 3D FSI mesh (gmsh .msh from scripts/mesh-vessel or a .geo's mesh): the interface
coloured by group, the open ends, and a cut through the lumen and wall showing the boundary
layer and the wall layers. matplotlib only (no VTK needed).

    /usr/bin/python3 scripts/plot_vessel.py vessel.msh -o vessel.png [--cut z=0]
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
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    xyz, groups = read_msh(args.mesh)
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


if __name__ == "__main__":
    sys.exit(main())
