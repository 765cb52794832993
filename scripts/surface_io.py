"""Reading segmented surfaces (shared by scripts/mesh-vessel and scripts/surface-frames):
STL (ASCII or binary) without dependencies, VTP through VTK (python3-vtk9), VTU/PLY/OBJ through
meshio (python3-meshio); a surface is returned as a triangle soup (T x 3 x 3). Every problem is
a SurfaceError with a one-line message naming the file."""
import os
import struct

import numpy as np


class SurfaceError(Exception):
    """A problem with the input surface: reported in one line, exit status 2."""


def read_stl(path):
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 15:
        raise SurfaceError(f"{path}: empty or truncated STL file")
    # binary STL: 80-byte header, uint32 count, 50 bytes a triangle (an ASCII file may also
    # start with "solid", so the size decides)
    if len(data) >= 84:
        n = struct.unpack("<I", data[80:84])[0]
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), count=n, offset=84)
            return rec["v"].astype(np.float64).reshape(-1, 3, 3)
    text = data.decode("ascii", errors="replace").split()
    verts = []
    i = 0
    try:
        while i < len(text):
            if text[i] == "vertex":
                verts.append((float(text[i + 1]), float(text[i + 2]), float(text[i + 3])))
                i += 4
            else:
                i += 1
    except (ValueError, IndexError):
        raise SurfaceError(f"{path}: unreadable ASCII STL near token {i}")
    if not verts or len(verts) % 3:
        raise SurfaceError(f"{path}: no triangles found (or a vertex count not a multiple of 3)")
    return np.array(verts, dtype=np.float64).reshape(-1, 3, 3)


def read_other(path):
    ext = os.path.splitext(path)[1].lower()
    if ext == ".vtp":
        try:
            import vtk  # Debian: python3-vtk9
        except ImportError:
            raise SurfaceError(f"{path}: reading VTP needs VTK's Python module (Debian package python3-vtk9)")
        from vtk.util.numpy_support import vtk_to_numpy
        r = vtk.vtkXMLPolyDataReader()
        r.SetFileName(path)
        r.Update()
        tri = vtk.vtkTriangleFilter()
        tri.SetInputData(r.GetOutput())
        tri.Update()
        pd = tri.GetOutput()
        if pd.GetNumberOfPoints() == 0:
            raise SurfaceError(f"{path}: no points (not a VTP surface?)")
        pts = vtk_to_numpy(pd.GetPoints().GetData()).astype(np.float64)
        cells = vtk_to_numpy(pd.GetPolys().GetData()).reshape(-1, 4)[:, 1:]
        return pts[cells]
    try:
        import meshio  # Debian: python3-meshio
    except ImportError:
        raise SurfaceError(f"{path}: reading {ext} needs meshio (Debian package python3-meshio); STL is read without it")
    try:
        m = meshio.read(path)
    except Exception as e:  # meshio raises many kinds
        raise SurfaceError(f"{path}: meshio could not read it ({type(e).__name__}: {e})")
    tris = [c.data for c in m.cells if c.type == "triangle"]
    if not tris:
        raise SurfaceError(f"{path}: no triangles in the file")
    return np.asarray(m.points, dtype=np.float64)[:, :3][np.vstack(tris)]


def read_surface(path):
    """the triangle soup of a surface file, by its extension"""
    if not os.path.exists(path):
        raise SurfaceError(f"{path}: no such file")
    return read_stl(path) if path.lower().endswith(".stl") else read_other(path)
