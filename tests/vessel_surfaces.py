"""Lumen surfaces for the mesh-vessel tests, made with numpy alone (independent of gmsh): a
straight tube as a triangle soup, and the faults a segmented surface can carry."""
import math
import struct

import numpy as np


def tube(R=0.3, L=2.0, nth=32, nz=20, radius=None, z_of=None, caps=False):
    """Open tube along x (rings of nth points at nz + 1 stations), outward normals. radius(x)
    varies the radius; z_of(theta) moves the last ring (a non-planar end); caps closes both
    ends with flat fans."""
    th = 2 * math.pi * np.arange(nth) / nth
    rings = []
    for k in range(nz + 1):
        x = L * k / nz
        r = radius(x) if radius else R
        ring = np.stack([np.full(nth, x), r * np.cos(th), r * np.sin(th)], axis=1)
        if k == nz and z_of is not None:
            ring[:, 0] += z_of(th)
        rings.append(ring)
    tris = []
    for k in range(nz):
        a, b = rings[k], rings[k + 1]
        for j in range(nth):
            j1 = (j + 1) % nth
            # outward: (b - a) x (c - a) points away from the axis
            tris.append((a[j], a[j1], b[j1]))
            tris.append((a[j], b[j1], b[j]))
    if caps:
        for k, sgn in ((0, -1), (nz, 1)):
            c = rings[k].mean(axis=0)
            for j in range(nth):
                j1 = (j + 1) % nth
                tris.append((c, rings[k][j], rings[k][j1]) if sgn > 0 else (c, rings[k][j1], rings[k][j]))
    return np.array(tris)


def torus(R=1.0, r=0.3, n1=40, n2=16):
    """A closed surface without ends."""
    tris = []
    P = lambda i, j: np.array([(R + r * math.cos(2 * math.pi * j / n2)) * math.cos(2 * math.pi * i / n1),
                               (R + r * math.cos(2 * math.pi * j / n2)) * math.sin(2 * math.pi * i / n1),
                               r * math.sin(2 * math.pi * j / n2)])
    for i in range(n1):
        for j in range(n2):
            a, b, c, d = P(i, j), P(i + 1, j), P(i + 1, j + 1), P(i, j + 1)
            tris.append((a, b, c))
            tris.append((a, c, d))
    return np.array(tris)


def write_stl(path, soup, binary=True):
    soup = np.asarray(soup, dtype=np.float64)
    if binary:
        with open(path, "wb") as f:
            f.write(b"ifsi test surface".ljust(80, b" "))
            f.write(struct.pack("<I", len(soup)))
            for t in soup:
                n = np.cross(t[1] - t[0], t[2] - t[0])
                n = n / (np.linalg.norm(n) or 1.0)
                f.write(struct.pack("<12fH", *n, *t.ravel(), 0))
    else:
        with open(path, "w") as f:
            f.write("solid test\n")
            for t in soup:
                f.write("facet normal 0 0 0\n outer loop\n")
                for v in t:
                    f.write(f"  vertex {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}\n")
                f.write(" endloop\nendfacet\n")
            f.write("endsolid test\n")


def reverse_tets(src, dst):
    """Copy a gmsh 4.1 ASCII mesh with every tetrahedron's orientation reversed (its last two
    nodes swapped): the negatively oriented cells gmsh can write."""
    out, in_el, left = [], False, 0
    etype = None
    with open(src) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines):
        l = lines[i]
        out.append(l)
        if l.strip() == "$Elements":
            i += 1
            out.append(lines[i])  # numEntityBlocks numElements minTag maxTag
            nblocks = int(lines[i].split()[0])
            for _ in range(nblocks):
                i += 1
                hdr = lines[i].split()
                out.append(lines[i])
                etype, n = int(hdr[2]), int(hdr[3])
                for _ in range(n):
                    i += 1
                    w = lines[i].split()
                    if etype == 4:
                        w[3], w[4] = w[4], w[3]
                    out.append(" ".join(w))
        i += 1
    with open(dst, "w") as f:
        f.write("\n".join(out))
