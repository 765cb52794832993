#!/usr/bin/python3
"""Check a gmsh .msh file (format 4.1 or 2.2, ASCII) for use with DMPlexCreateGmshFromFile.

Prints physical group names, dims, tags, element counts and measures
(length/area/volume), and performs consistency checks:
  * required physical names present with >0 elements (--require a,b,c)
  * only first-order simplices (triangles in 2D, tets in 3D) as cells
  * no duplicated node coordinates
  * no unused nodes
  * every boundary facet of the cell mesh belongs to exactly one boundary group
    (groups other than --interface-name)
  * interface facets are interior facets shared by one cell of each of the two
    cell groups given by --cell-groups (default fluid,wall)
  * no facet in two boundary groups, no interior facet in a boundary group
Exit status is non-zero if any check fails.

Usage: check_mesh.py mesh.msh [--require fluid,wall,interface,...]
                              [--cell-groups fluid,wall] [--interface-name interface]
"""
import argparse
import math
import sys
from collections import defaultdict

# gmsh element type -> (dim, nnodes, name)
ETYPES = {1: (1, 2, "line"), 2: (2, 3, "triangle"), 3: (2, 4, "quad"),
          4: (3, 4, "tet"), 5: (3, 8, "hex"), 6: (3, 6, "prism"),
          7: (3, 5, "pyramid"), 8: (1, 3, "line3"), 9: (2, 6, "triangle6"),
          11: (3, 10, "tet10"), 15: (0, 1, "point")}


def read_sections(path):
    sections = {}
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines):
        s = lines[i].strip()
        if s.startswith("$") and not s.startswith("$End"):
            name = s[1:]
            j = i + 1
            while lines[j].strip() != "$End" + name:
                j += 1
            sections[name] = [l for l in lines[i + 1:j]]
            i = j
        i += 1
    return sections


class Mesh:
    def __init__(self):
        self.version = None
        self.names = {}        # (dim, tag) -> name
        self.nodes = {}        # node tag -> (x,y,z)
        self.elements = []     # (type, [nodes], [physical tags], dim)


def parse(path):
    sec = read_sections(path)
    m = Mesh()
    fmt = sec["MeshFormat"][0].split()
    m.version = fmt[0]
    if fmt[1] != "0":
        sys.exit("binary .msh not supported by this checker")
    for l in sec.get("PhysicalNames", [])[1:]:
        if not l.strip():
            continue
        d, t, n = l.split(None, 2)
        m.names[(int(d), int(t))] = n.strip().strip('"')
    if m.version.startswith("4"):
        parse4(sec, m)
    elif m.version.startswith("2"):
        parse2(sec, m)
    else:
        sys.exit("unsupported msh version %s" % m.version)
    return m


def parse2(sec, m):
    nl = sec["Nodes"]
    for l in nl[1:1 + int(nl[0])]:
        p = l.split()
        m.nodes[int(p[0])] = tuple(map(float, p[1:4]))
    el = sec["Elements"]
    for l in el[1:1 + int(el[0])]:
        p = list(map(int, l.split()))
        et, nt = p[1], p[2]
        tags = p[3:3 + nt]
        conn = p[3 + nt:]
        phys = [tags[0]] if nt > 0 else []
        m.elements.append((et, conn, phys, ETYPES[et][0]))


def parse4(sec, m):
    # entities -> physical tags
    ent_phys = {}
    toks = " ".join(sec["Entities"]).split()
    pos = 0
    counts = [int(x) for x in toks[0:4]]
    pos = 4
    for dim in range(4):
        for _ in range(counts[dim]):
            tag = int(toks[pos]); pos += 1
            pos += 3 if dim == 0 else 6      # coordinates / bbox
            nphys = int(toks[pos]); pos += 1
            ent_phys[(dim, tag)] = [int(x) for x in toks[pos:pos + nphys]]
            pos += nphys
            if dim > 0:
                nb = int(toks[pos]); pos += 1 + nb
    # nodes
    toks = " ".join(sec["Nodes"]).split()
    nblocks = int(toks[0]); pos = 4
    for _ in range(nblocks):
        edim, etag, param, n = map(int, toks[pos:pos + 4]); pos += 4
        tags = [int(x) for x in toks[pos:pos + n]]; pos += n
        for k in range(n):
            m.nodes[tags[k]] = tuple(float(x) for x in toks[pos:pos + 3])
            pos += 3
            if param:
                pos += edim
    # elements
    lines = sec["Elements"]
    nblocks = int(lines[0].split()[0]); li = 1
    for _ in range(nblocks):
        edim, etag, et, n = map(int, lines[li].split()); li += 1
        phys = ent_phys.get((edim, etag), [])
        for k in range(n):
            p = list(map(int, lines[li].split())); li += 1
            m.elements.append((et, p[1:], phys, edim))


def measure(et, conn, X):
    P = [X[c] for c in conn]
    d = ETYPES[et][0]
    if d == 0:
        return 0.0
    sub = lambda a, b: (a[0] - b[0], a[1] - b[1], a[2] - b[2])
    cross = lambda a, b: (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    norm = lambda a: math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
    if et == 1:
        return norm(sub(P[1], P[0]))
    if et == 2:
        return 0.5 * norm(cross(sub(P[1], P[0]), sub(P[2], P[0])))
    if et == 4:
        a, b, c = sub(P[1], P[0]), sub(P[2], P[0]), sub(P[3], P[0])
        cr = cross(b, c)
        return abs(a[0] * cr[0] + a[1] * cr[1] + a[2] * cr[2]) / 6.0
    return float("nan")


def quality(cells, m):
    """min/max interior angle (triangles) or dihedral angle (tets), degrees."""
    X = m.nodes
    sub = lambda a, b: [a[i] - b[i] for i in range(3)]
    dot = lambda a, b: sum(a[i] * b[i] for i in range(3))
    cross = lambda a, b: [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    def ang(u, v):
        c = dot(u, v) / math.sqrt(dot(u, u) * dot(v, v))
        return math.degrees(math.acos(max(-1.0, min(1.0, c))))
    lo, hi = 180.0, 0.0
    for i in cells:
        P = [X[c] for c in m.elements[i][1]]
        if len(P) == 3:
            angs = [ang(sub(P[(k + 1) % 3], P[k]), sub(P[(k + 2) % 3], P[k])) for k in range(3)]
        elif len(P) == 4:
            angs = []
            for a_, b_ in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]:
                o = [k for k in range(4) if k not in (a_, b_)]
                e = sub(P[b_], P[a_])
                n1 = cross(e, sub(P[o[0]], P[a_]))
                n2 = cross(e, sub(P[o[1]], P[a_]))
                angs.append(ang(n1, n2))
        else:
            continue
        lo = min(lo, min(angs)); hi = max(hi, max(angs))
    return lo, hi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("msh")
    ap.add_argument("--require", default="")
    ap.add_argument("--cell-groups", default="fluid,wall")
    ap.add_argument("--interface-name", default="interface")
    a = ap.parse_args()
    m = parse(a.msh)
    errors = []

    tdim = max(ETYPES[e[0]][0] for e in m.elements)
    print("file: %s  (msh %s)  topological dim %d" % (a.msh, m.version, tdim))
    print("nodes: %d" % len(m.nodes))
    bytype = defaultdict(int)
    for e in m.elements:
        bytype[ETYPES[e[0]][2]] += 1
    print("elements by type: " + ", ".join("%s=%d" % kv for kv in sorted(bytype.items())))

    # physical groups
    grp_count = defaultdict(int)
    grp_meas = defaultdict(float)
    grp_elems = defaultdict(list)
    for idx, (et, conn, phys, d) in enumerate(m.elements):
        if not phys:
            errors.append("element without physical group saved (Mesh.SaveAll?)")
        for p in phys:
            grp_count[(d, p)] += 1
            grp_meas[(d, p)] += measure(et, conn, m.nodes)
            grp_elems[(d, p)].append(idx)
    print("%-12s %4s %5s %9s %14s" % ("name", "dim", "tag", "elements", "measure"))
    name_of = {}
    for key in sorted(set(grp_count) | set(m.names)):
        nm = m.names.get(key, "<unnamed>")
        name_of[key] = nm
        print("%-12s %4d %5d %9d %14.8g" % (nm, key[0], key[1], grp_count.get(key, 0), grp_meas.get(key, 0.0)))
    byname = defaultdict(list)
    for key, nm in name_of.items():
        byname[nm].append(key)
    for nm, keys in byname.items():
        if len(keys) > 1:
            errors.append("physical name %r used by several groups %s" % (nm, keys))
    for req in [r for r in a.require.split(",") if r]:
        if req not in byname or sum(grp_count.get(k, 0) for k in byname[req]) == 0:
            errors.append("required physical group %r missing or empty" % req)

    # cell checks
    cells = [i for i, e in enumerate(m.elements) if e[3] == tdim]
    want = {2: 2, 3: 4}[tdim]
    bad = [i for i in cells if m.elements[i][0] != want]
    if bad:
        errors.append("%d cells are not first-order simplices" % len(bad))
    neg = 0
    for i in cells:
        if measure(m.elements[i][0], m.elements[i][1], m.nodes) <= 1e-14:
            neg += 1
    if neg:
        errors.append("%d degenerate cells" % neg)
    qmin, qmax = quality(cells, m)
    print("cell quality: min angle %.2f deg, max angle %.2f deg%s" %
          (qmin, qmax, " (dihedral)" if tdim == 3 else ""))

    # duplicate / unused nodes
    seen = {}
    dup = 0
    for t, x in m.nodes.items():
        k = tuple(round(c, 9) for c in x)
        if k in seen:
            dup += 1
        seen[k] = t
    used = set()
    for i in cells:
        used.update(m.elements[i][1])
    unused = len(set(m.nodes) - used)
    print("duplicate node coordinates: %d, nodes not in any cell: %d" % (dup, unused))
    if dup:
        errors.append("%d duplicated nodes" % dup)
    if unused:
        errors.append("%d nodes not attached to a cell" % unused)

    # facet topology
    nf = tdim  # nodes per facet of a simplex
    facet_cells = defaultdict(list)
    cell_group = {}
    for i in cells:
        conn = m.elements[i][1]
        cell_group[i] = [name_of.get((tdim, p)) for p in m.elements[i][2]]
        for skip in range(len(conn)):
            f = frozenset(conn[:skip] + conn[skip + 1:])
            facet_cells[f].append(i)
    nonmanifold = sum(1 for v in facet_cells.values() if len(v) > 2)
    if nonmanifold:
        errors.append("%d facets shared by >2 cells" % nonmanifold)
    bnd = {f for f, v in facet_cells.items() if len(v) == 1}
    facet_groups = defaultdict(list)
    for key, idxs in grp_elems.items():
        if key[0] != tdim - 1:
            continue
        for i in idxs:
            facet_groups[frozenset(m.elements[i][1])].append(name_of[key])
    for f in facet_groups:
        if f not in facet_cells:
            errors.append("a facet element is not a facet of any cell (non-conforming?)")
            break
    iface = a.interface_name
    cg = a.cell_groups.split(",")
    n_unlabeled = n_multi = n_int_bad = n_iface_bad = 0
    for f in bnd:
        g = [x for x in facet_groups.get(f, []) if x != iface]
        if len(g) == 0:
            n_unlabeled += 1
        elif len(g) > 1:
            n_multi += 1
        if iface in facet_groups.get(f, []):
            n_iface_bad += 1
    n_iface = 0
    for f, g in facet_groups.items():
        if f in bnd:
            continue
        n_iface += 1 if iface in g else 0
        if any(x != iface for x in g):
            n_int_bad += 1
        if iface in g:
            groups = sorted(sum((cell_group[c] for c in facet_cells[f]), []))
            if groups != sorted(cg):
                n_iface_bad += 1
    # all fluid/wall interior facets must be labeled interface
    n_iface_missing = 0
    for f, v in facet_cells.items():
        if len(v) == 2 and sorted(sum((cell_group[c] for c in v), [])) == sorted(cg):
            if iface not in facet_groups.get(f, []):
                n_iface_missing += 1
    print("boundary facets: %d, interface facets: %d" % (len(bnd), n_iface))
    for cnt, msg in [(n_unlabeled, "boundary facets without a boundary group"),
                     (n_multi, "boundary facets in more than one boundary group"),
                     (n_int_bad, "interior facets carrying a boundary group"),
                     (n_iface_bad, "interface facets not between %s" % a.cell_groups),
                     (n_iface_missing, "%s-%s facets not labeled %s" % (cg[0], cg[-1], iface))]:
        if cnt:
            errors.append("%d %s" % (cnt, msg))

    if errors:
        for e in errors:
            print("ERROR: " + e)
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
