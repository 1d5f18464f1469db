"""Trajectories for other tools: ParaView's VTK time series and LAMMPS text dumps.

Both read an H5MD trajectory of :class:`dem_jax.io.trajectory.TrajectoryWriter` and write only
the active particles (their row in the run is the ``id``); in 2-D the third coordinate is 0.

* **VTK** (ParaView, VisIt, meshio): ``NAME.pvd``, a collection with one time step per frame,
  and ``NAME_frames/particles_FFFFF.vtu`` (points with the fields id, velocity, force, radius,
  mass, species, orientation [rad], semi_axes [m], sharpness) and, with walls,
  ``NAME_frames/walls_FFFFF.vtu`` (line cells: a straight segment is one, an arc 16, with
  the cell fields segment, material and body). Spheres (3-D): points with id, velocity, force,
  radius, mass, species, and, with planes, ``NAME_frames/planes_FFFFF.vtu``: each plane as the
  polygon where it cuts the domain box, each triangle as itself (cell fields plane, material,
  body, and its normal).
  XML, raw data base64-encoded.
* **LAMMPS dump** (OVITO, MDAnalysis, ASE, LAMMPS ``rerun``): one text file, a block per frame
  with the columns ``id type x y z vx vy vz fx fy fz radius mass quatw quati quatj quatk shapex
  shapey shapez`` (type = species + 1; the orientation as a quaternion about z; shape* the
  diameters along the body axes, LAMMPS' convention for ellipsoids; the z extent is the
  smaller one); spheres: ``id type x y z vx vy vz fx fy fz radius mass``. SI units throughout;
  a reader that assumes LAMMPS "real" units only scales them.

Every file is written atomically (:func:`dem_jax.io.atomic_path`); the ``.pvd`` last.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from ..plot import wall_polylines
from .files import atomic_path, write_text
from .trajectory import read_trajectory

FORMATS = ("vtk", "lammps-dump")
ARC_PIECES = 16


def _frames(tr: dict) -> int:
    return tr["position"].shape[0] if "position" in tr else 0


def _xyz(v):
    """(M, 2) -> (M, 3) with z = 0; (M, 3) unchanged."""
    if v.shape[1] == 3:
        return v
    return np.concatenate([v, np.zeros((len(v), 1), v.dtype)], axis=1)


def _data_array(name: str, values, components: int = 1, kind: str = "Float64") -> str:
    dtype = {"Float64": "<f8", "Int64": "<i8", "Int32": "<i4", "UInt8": "u1"}[kind]
    raw = np.ascontiguousarray(values, dtype=dtype).tobytes()
    blob = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    comp = f' NumberOfComponents="{components}"' if components > 1 else ""
    label = f' Name="{name}"' if name else ""
    return f'<DataArray type="{kind}"{label}{comp} format="binary">{blob}</DataArray>'


def _vtu(points, connectivity, offsets, cell_type: int, point_data=(), cell_data=()) -> str:
    """An UnstructuredGrid file; point_data / cell_data: (name, values, components, kind)."""
    n_cells = len(offsets)
    parts = ['<?xml version="1.0"?>',
             '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             "<UnstructuredGrid>", f'<Piece NumberOfPoints="{len(points)}" NumberOfCells="{n_cells}">',
             "<Points>", _data_array("", points, 3), "</Points>", "<Cells>",
             _data_array("connectivity", connectivity, kind="Int64"), _data_array("offsets", offsets, kind="Int64"),
             _data_array("types", np.full(n_cells, cell_type), kind="UInt8"), "</Cells>"]
    for tag, fields in (("PointData", point_data), ("CellData", cell_data)):
        if fields:
            parts += [f"<{tag}>"] + [_data_array(*f) for f in fields] + [f"</{tag}>"]
    parts += ["</Piece>", "</UnstructuredGrid>", "</VTKFile>"]
    return "\n".join(parts) + "\n"


VTK_VERTEX, VTK_LINE = 1, 3


def _particles_vtu(tr: dict, k: int) -> str:
    act = np.asarray(tr["active"], bool)
    ids = np.flatnonzero(act)
    n = len(ids)
    fields = [("id", ids, 1, "Int64")]
    for name in ("velocity", "force"):
        if name in tr:
            fields.append((name, _xyz(tr[name][k][act]), 3, "Float64"))
    fields += [("radius", tr["radius"][act], 1, "Float64"), ("mass", tr["mass"][act], 1, "Float64"),
               ("species", tr["species"][act], 1, "Int32")]
    if "orientation" in tr:
        fields.append(("orientation", tr["orientation"][k][act], 1, "Float64"))
    if "semi_axes" in tr:
        fields += [("semi_axes", _xyz(tr["semi_axes"][act]), 3, "Float64"),
                   ("sharpness", tr["sharpness"][act], 1, "Float64")]
    return _vtu(_xyz(tr["position"][k][act]), np.arange(n), np.arange(1, n + 1), VTK_VERTEX, point_data=fields)


def _walls_vtu(tr: dict, k: int) -> str:
    lines = wall_polylines(tr["walls/a"][k], tr["walls/b"][k], tr["walls/bulge"], points_per_arc=ARC_PIECES + 1)
    points = np.concatenate(lines)
    start = np.cumsum([0] + [len(line) for line in lines[:-1]])
    pieces = [np.stack([s + np.arange(len(line) - 1), s + np.arange(1, len(line))], 1) for s, line in zip(start, lines)]
    segment = np.concatenate([np.full(len(p), i) for i, p in enumerate(pieces)])
    conn = np.concatenate(pieces).ravel()
    cells = [("segment", segment, 1, "Int32"), ("material", tr["walls/material"][segment], 1, "Int32"),
             ("body", tr["walls/body"][segment], 1, "Int32")]
    return _vtu(_xyz(points), conn, 2 * np.arange(1, len(segment) + 1), VTK_LINE, cell_data=cells)


VTK_POLYGON = 7
BOX_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]  # corners differing in one axis


def plane_polygon(point, normal, lo, hi) -> np.ndarray:
    """(P, 3) [m] the corners, in order round the normal, of the polygon where the plane through
    ``point`` with ``normal`` cuts the box lo..hi (P = 0 when it misses the box)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[(hi if (c >> axis) & 1 else lo)[axis] for axis in range(3)] for c in range(8)])
    side = (corners - point) @ normal
    cuts = []
    for a, b in BOX_EDGES:
        if (side[a] <= 0) != (side[b] <= 0):
            t = side[a] / (side[a] - side[b])
            cuts.append(corners[a] + t * (corners[b] - corners[a]))
    cuts += [corners[c] for c in range(8) if side[c] == 0]
    if len(cuts) < 3:
        return np.zeros((0, 3))
    cuts = np.unique(np.round(np.array(cuts), 12), axis=0)
    centre = cuts.mean(axis=0)
    u = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    order = np.argsort(np.arctan2((cuts - centre) @ v, (cuts - centre) @ u))
    return cuts[order]


def _planes_vtu(tr: dict, k: int) -> str:
    """Frame k's planes, each cut by the domain box, and triangles (files written before
    triangles were stored hold planes only)."""
    lo, hi = tr["config"]["domain_lo"], tr["config"]["domain_hi"]
    points = tr["planes/point"][k]
    bounded = tr.get("planes/bounded", np.zeros(len(points), bool))
    edges = tr.get("planes/edges", np.zeros((len(points), 2, 3)))
    normal = tr["planes/normal"]
    if normal.ndim == 3:  # per frame: the walls turn
        normal, edges = normal[k], edges[k]
    polys = [np.concatenate([p[None], p + e]) if tri else plane_polygon(p, nrm, lo, hi)
             for p, nrm, tri, e in zip(points, normal, bounded, edges)]
    keep = [i for i, poly in enumerate(polys) if len(poly)]
    points = np.concatenate([polys[i] for i in keep]) if keep else np.zeros((0, 3))
    sizes = np.array([len(polys[i]) for i in keep], int)
    cells = [("plane", np.array(keep, int), 1, "Int32"), ("material", tr["planes/material"][keep], 1, "Int32"),
             ("body", tr["planes/body"][keep], 1, "Int32"), ("normal", normal[keep], 3, "Float64")]
    return _vtu(points, np.arange(len(points)), np.cumsum(sizes), VTK_POLYGON, cell_data=cells)


def to_vtk(trajectory_path, out) -> Path:
    """Write the trajectory as a ParaView time series ``out`` (.pvd) and its frame files;
    returns the .pvd path."""
    out = Path(out)
    if out.suffix.lower() != ".pvd":
        raise ValueError(f"{out}: a VTK time series is a .pvd file")
    tr = read_trajectory(trajectory_path)
    folder = out.with_name(out.stem + "_frames")
    walls = "walls/a" in tr
    planes = "planes/point" in tr
    entries = []
    for k in range(_frames(tr)):
        t = float(tr["time"][k])
        name = f"particles_{k:05d}.vtu"
        write_text(folder / name, _particles_vtu(tr, k))
        entries.append(f'<DataSet timestep="{t!r}" part="0" file="{folder.name}/{name}"/>')
        if walls:
            name = f"walls_{k:05d}.vtu"
            write_text(folder / name, _walls_vtu(tr, k))
            entries.append(f'<DataSet timestep="{t!r}" part="1" file="{folder.name}/{name}"/>')
        if planes:
            name = f"planes_{k:05d}.vtu"
            write_text(folder / name, _planes_vtu(tr, k))
            entries.append(f'<DataSet timestep="{t!r}" part="1" file="{folder.name}/{name}"/>')
    write_text(out, '<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0">\n<Collection>\n'
               + "\n".join(entries) + "\n</Collection>\n</VTKFile>\n")
    return out


def to_lammps_dump(trajectory_path, out) -> Path:
    """Write the trajectory as a LAMMPS text dump ``out`` (every frame in one file)."""
    out = Path(out)
    tr = read_trajectory(trajectory_path)
    act = np.asarray(tr["active"], bool)
    ids = np.flatnonzero(act) + 1
    lo = np.asarray(tr["config"]["domain_lo"], float)
    hi = np.asarray(tr["config"]["domain_hi"], float)
    bounds = ["pp" if tr["config"].get(f"periodic_{a}") else "ff" for a in "xyz"]
    if tr["shape"] == "sphere":
        return _spheres_dump(tr, out, act, ids, lo, hi, " ".join(bounds))
    semi = tr["semi_axes"][act]
    z_half = float(semi.min()) if len(semi) else 1.0
    zeros = np.zeros(len(ids))
    with atomic_path(out) as tmp, open(tmp, "w") as f:
        for k in range(_frames(tr)):
            angle = tr["orientation"][k][act] if "orientation" in tr else zeros
            f.write(f"ITEM: TIMESTEP\n{int(tr['step'][k])}\nITEM: NUMBER OF ATOMS\n{len(ids)}\n"
                    f"ITEM: BOX BOUNDS {bounds[0]} {bounds[1]} pp\n{lo[0]:.17g} {hi[0]:.17g}\n{lo[1]:.17g} {hi[1]:.17g}\n"
                    f"{-z_half:.17g} {z_half:.17g}\n"
                    "ITEM: ATOMS id type x y z vx vy vz fx fy fz radius mass quatw quati quatj quatk shapex shapey shapez\n")
            v = tr["velocity"][k][act] if "velocity" in tr else np.zeros((len(ids), 2))
            force = tr["force"][k][act] if "force" in tr else np.zeros((len(ids), 2))
            p = tr["position"][k][act]
            cols = np.column_stack([ids, tr["species"][act] + 1, p, zeros, v, zeros, force, zeros, tr["radius"][act],
                                    tr["mass"][act], np.cos(angle / 2), zeros, zeros, np.sin(angle / 2),
                                    2 * semi[:, 0], 2 * semi[:, 1], 2 * semi[:, 1]])
            np.savetxt(f, cols, fmt=["%d", "%d"] + ["%.17g"] * (cols.shape[1] - 2))
    return out


def _spheres_dump(tr, out, act, ids, lo, hi, bounds) -> Path:
    zeros3 = np.zeros((len(ids), 3))
    with atomic_path(out) as tmp, open(tmp, "w") as f:
        for k in range(_frames(tr)):
            f.write(f"ITEM: TIMESTEP\n{int(tr['step'][k])}\nITEM: NUMBER OF ATOMS\n{len(ids)}\n"
                    f"ITEM: BOX BOUNDS {bounds}\n" + "".join(f"{a:.17g} {b:.17g}\n" for a, b in zip(lo, hi))
                    + "ITEM: ATOMS id type x y z vx vy vz fx fy fz radius mass\n")
            cols = np.column_stack([ids, tr["species"][act] + 1, tr["position"][k][act],
                                    tr["velocity"][k][act] if "velocity" in tr else zeros3,
                                    tr["force"][k][act] if "force" in tr else zeros3, tr["radius"][act], tr["mass"][act]])
            np.savetxt(f, cols, fmt=["%d", "%d"] + ["%.17g"] * (cols.shape[1] - 2))
    return out


def export(trajectory_path, fmt: str, out=None) -> Path:
    """Export in ``fmt`` (one of :data:`FORMATS`) next to the trajectory unless ``out`` is given."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; choose from {list(FORMATS)}")
    src = Path(trajectory_path)
    if fmt == "vtk":
        return to_vtk(src, out or src.with_suffix(".pvd"))
    return to_lammps_dump(src, out or src.with_suffix(".lammpstrj"))
