"""Trajectories in H5MD (the HDF5 convention for particle simulations, version 1.1).

Layout written by :class:`TrajectoryWriter`::

  h5md/                      version [1, 1]; author/ (name); creator/ (name, version)
  particles/all/
    box/                     dimension D (2 or 3), boundary ["periodic" | "none", "none", ...],
                             edges (D,) [m]
    position/ velocity/ force/   step (F,) int, time (F,) [s], value (F, N, D), attribute unit
    orientation/             step, time, value (F, N) [rad]: each particle's angle (2-D only)
    radius, mass, species    fixed (N,) datasets (species = material index), with units
    semi_axes, sharpness     fixed (N, 2) [m] and (N,): the shape (a disc: (r, r) and 2; 2-D only);
                             attribute shape ("disc" | "superellipse" | "sphere") on particles/all
    active                   fixed (N,) bool (padding rows are False)
  observables/bodies/        force (F, B, D) [N], torque (F, B) [N m], power (F, B) [W],
                             ref (F, B, D) [m], angle (F, B) [rad]; each with step, time;
                             with cables, tension (F, C) [N]
  observables/walls/         a, b (F, S, 2) [m]: the segments' end points (moving objects)
  observables/planes/        point (F, S, 3) [m]: a point of each plane (3-D); with turning
                             bodies also normal (F, S, 3) and edges (F, S, 2, 3) [m]
  parameters/                attributes: config (JSON of the SimConfig), dem-jax version;
                             walls/ a0, b0, bulge, body, material (the geometry at t = 0), or
                             planes/ point0, normal, surface, body, material, bounded, edges

Time-dependent data are chunked (one frame per chunk) and gzip-compressed. The file is
written in HDF5's single-writer/multiple-reader mode (SWMR, in the file format of HDF5 1.10: every object
created before the first frame, each frame flushed dataset by dataset), which orders what
reaches the disk so that the file is consistent at every instant: a run killed between
frames *or in the middle of writing one* leaves a file that :func:`read_trajectory` opens
with every completed frame (a frame cut short is dropped: the series are cut to the frames
that all of them hold). Tools that refuse a file a killed writer left "open" can clear that
mark with ``h5clear -s FILE`` (HDF5's command-line tools).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

# The HDF5 file format of HDF5 1.10 (the oldest that has SWMR): tools built on 1.10 (h5dump of
# Debian 12, older h5py and viewers) open the files; "latest" would give the bundled library's format.
LIBVER = ("v110", "v110")
FIELDS = ("position", "velocity", "force", "orientation")  # the per-frame particle series
UNITS = {"position": "m", "velocity": "m s-1", "force": "N", "radius": "m", "mass": "kg", "time": "s",
         "torque": "N m", "power": "W", "ref": "m", "angle": "rad", "a": "m", "b": "m",
         "orientation": "rad", "semi_axes": "m", "tension": "N", "point": "m", "point0": "m", "surface": "m s-1"}


class TrajectoryWriter:
    """Append frames of a run to an H5MD file. Use as ``run(..., callback=writer.append,
    chunk_steps=every)`` (one frame per chunk, the first at the start), or call ``append``.

    Args:
      path: the file (overwritten). particles, config: fix N, dt, the box.
      walls, bodies: optional, for observables and the geometry (segments in 2-D, planes in 3-D).
      fields: which of "position", "velocity", "force", "orientation" to store per frame
        (default: all that the particles have; spheres have no orientation).
      author: the h5md author name.
    """

    def __init__(self, path, particles, config, walls=None, bodies=None, fields=None,
                 author: str = "dem-jax user", compression: str = "gzip"):
        import h5py

        from .. import __version__
        from ..walls.planes import Planes

        d = particles.pos.shape[1]
        spheres = particles.shape == "sphere"
        known = FIELDS[:3] if spheres else FIELDS
        fields = known if fields is None else fields
        bad = set(fields) - set(known)
        if bad:
            raise ValueError(f"TrajectoryWriter: unknown fields {sorted(bad)} for {particles.shape}s; choose from "
                             f"{', '.join(known)}")
        self.fields, self.dt, self.frames = tuple(fields), float(config.dt), 0
        self._comp = compression
        self.file = f = h5py.File(path, "w", libver=LIBVER)
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1])
        h.create_group("author").attrs["name"] = author
        creator = h.create_group("creator")
        creator.attrs["name"], creator.attrs["version"] = "dem-jax", __version__
        g = f.create_group("particles/all")
        box = g.create_group("box")
        box.attrs["dimension"] = d
        box.attrs["boundary"] = np.array(["periodic" if p else "none" for p in config.periodic], dtype="S8")
        box.create_dataset("edges", data=np.subtract(config.domain_hi, config.domain_lo))
        box.attrs["origin"] = np.asarray(config.domain_lo, np.float64)
        n = particles.n
        g.attrs["shape"] = particles.shape
        static = ("radius", "mass", "material", "active") + (() if spheres else ("semi_axes", "sharpness"))
        for name in static:
            ds = g.create_dataset("species" if name == "material" else name, data=np.asarray(getattr(particles, name)))
            if name in UNITS:
                ds.attrs["unit"] = UNITS[name]
        self._series = {name: self._element(g, name, (n,) if name == "orientation" else (n, d),
                                            np.asarray(particles.pos).dtype) for name in self.fields}
        par = f.create_group("parameters")
        par.attrs["config"] = json.dumps(dataclasses.asdict(config))
        par.attrs["dem-jax"] = __version__
        self._walls = walls is not None and walls.n > 0
        self._bodies = bodies is not None and bodies.n > 0
        self._planes = self._walls and isinstance(walls, Planes)
        if self._planes:
            self._walls = False
            pg = par.create_group("planes")
            for name in ("point0", "normal", "surface", "body", "material", "bounded", "edges"):
                ds = pg.create_dataset(name, data=np.asarray(getattr(walls, name)))
                if name in UNITS:
                    ds.attrs["unit"] = UNITS[name]
            op = f.create_group("observables/planes")
            dtype = np.asarray(walls.point).dtype
            self._series["planes/point"] = self._element(op, "point", (walls.n, 3), dtype)
            self._turning = self._bodies and bool(np.any(np.asarray(bodies.omega) != 0))
            if self._turning:  # the normals and edges turn with the bodies
                self._series["planes/normal"] = self._element(op, "normal", (walls.n, 3), dtype)
                self._series["planes/edges"] = self._element(op, "edges", (walls.n, 2, 3), dtype)
        if self._walls:
            wg = par.create_group("walls")
            for name in ("a0", "b0", "bulge", "body", "material"):
                wg.create_dataset(name, data=np.asarray(getattr(walls, name)))
            ow = f.create_group("observables/walls")
            self._series.update({f"walls/{k}": self._element(ow, k, (walls.n, 2), np.asarray(walls.a).dtype) for k in ("a", "b")})
        if self._bodies:
            ob = f.require_group("observables/bodies")
            dt = np.asarray(bodies.ref).dtype
            shapes = {"force": (bodies.n, d), "torque": (bodies.n,), "power": (bodies.n,), "ref": (bodies.n, d),
                      "angle": (bodies.n,)}
            if bodies.cables.n:
                shapes["tension"] = (bodies.cables.n,)
            self._series.update({f"bodies/{k}": self._element(ob, k, s, dt) for k, s in shapes.items()})
        f.swmr_mode = True  # from here on the file on disk is consistent at every instant
        f.flush()

    @classmethod
    def reopen(cls, path, upto_step: int) -> "TrajectoryWriter":
        """Continue the trajectory ``path`` (written by this class, possibly by a killed run):
        keep its completed frames up to step ``upto_step`` and append after them."""
        import h5py

        recover(path)  # a clean, closed file of the completed frames
        self = cls.__new__(cls)
        self.file = f = h5py.File(path, "r+", libver=LIBVER)
        self._series = _series(f)
        self.fields = tuple(name for name in FIELDS if name in self._series)
        self.dt = float(json.loads(f["parameters"].attrs["config"])["dt"])
        self._walls, self._bodies = "observables/walls" in f, "observables/bodies" in f
        self._planes = "observables/planes" in f
        self._turning = "observables/planes/normal" in f
        steps = next(iter(self._series.values()))["step"][()]
        self.frames = int(np.searchsorted(steps, upto_step, side="right"))
        for g in self._series.values():
            for d in (g["step"], g["time"], g["value"]):
                d.resize(self.frames, axis=0)
        f.swmr_mode = True
        f.flush()
        return self

    @property
    def last_step(self) -> int:
        """The step of the last frame written (-1 before the first)."""
        steps = next(iter(self._series.values()))["step"]
        return int(steps[-1]) if steps.shape[0] else -1

    def _element(self, parent, name, shape, dtype):
        g = parent.create_group(name)
        g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(256,))
        t = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(256,))
        t.attrs["unit"] = "s"
        v = g.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                             chunks=(1,) + shape, compression=self._comp)
        if name in UNITS:
            v.attrs["unit"] = UNITS[name]
        return g

    def append(self, state) -> None:
        """Write one frame from a SimState and flush it to disk."""
        step = int(state.step)
        values = {"position": state.particles.pos, "velocity": state.particles.vel, "force": state.force}
        if "orientation" in self.fields:
            values["orientation"] = state.particles.angle
        if self._planes:
            values["planes/point"] = state.walls.point
            if self._turning:
                values.update({"planes/normal": state.walls.normal, "planes/edges": state.walls.edges})
        if self._walls:
            values.update({"walls/a": state.walls.a, "walls/b": state.walls.b})
        if self._bodies:
            b = state.bodies
            values.update({"bodies/force": b.force, "bodies/torque": b.torque, "bodies/power": b.power,
                           "bodies/ref": b.ref, "bodies/angle": b.angle, "bodies/tension": b.cables.tension})
        for name, g in self._series.items():
            v = g["value"]
            k = v.shape[0]
            for d in (g["step"], g["time"], v):
                d.resize(k + 1, axis=0)
            v[k] = np.asarray(values[name.split("/")[-1] if "/" not in name else name])
            g["step"][k] = step
            g["time"][k] = step * self.dt
            for d in (v, g["step"], g["time"]):
                d.flush()
        self.frames += 1
        self.file.flush()

    def close(self) -> None:
        if self.file.id.valid:
            self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _series(f) -> dict:
    """{name: H5MD element group} of every time series in an open trajectory file."""
    g = f["particles/all"]
    series = {name: g[name] for name in FIELDS if name in g}
    for group in ("bodies", "walls", "planes"):
        if f"observables/{group}" in f:
            series.update({f"{group}/{name}": e for name, e in f[f"observables/{group}"].items()})
    return series


def _completed_frames(elements) -> int:
    """The frames every series completed (a write cut short by a kill leaves some longer)."""
    return min((min(e[k].shape[0] for k in ("step", "time", "value")) for e in elements), default=0)


def read_trajectory(path) -> dict:
    """Read a trajectory written by :class:`TrajectoryWriter` into numpy arrays:
    {"step", "time", "position", ..., "orientation", "radius", "mass", "species", "active",
    "semi_axes", "sharpness", "shape", "box_edges", "config", "bodies/force", ..., "walls/a", ...,
    "planes/point", "planes/normal", ...} (the series the file holds; spheres have no orientation,
    semi_axes or sharpness)."""
    import h5py

    out = {}
    try:
        f = h5py.File(path, "r")
    except OSError:  # left marked "open for writing" by a killed writer: read it as SWMR does
        f = h5py.File(path, "r", libver="latest", swmr=True)
    with f:
        if "h5md" not in f or "particles/all" not in f:
            raise ValueError(f"{path}: not an H5MD trajectory (no h5md/ or particles/all/ group)")
        g = f["particles/all"]
        for name in ("radius", "mass", "species", "active"):
            out[name] = g[name][()]
        if g.attrs.get("shape") == "sphere":
            out["shape"] = "sphere"
        elif "semi_axes" in g:  # files written before shapes were stored hold discs
            out["semi_axes"], out["sharpness"] = g["semi_axes"][()], g["sharpness"][()]
            out["shape"] = str(g.attrs["shape"])
        else:
            out["semi_axes"], out["sharpness"] = np.stack([out["radius"]] * 2, axis=1), np.full_like(out["radius"], 2.0)
            out["shape"] = "disc"
        out["box_edges"] = g["box/edges"][()]
        series = _series(f)
        frames = _completed_frames(series.values())
        for name, e in series.items():
            out[name] = e["value"][:frames]
            out["step"], out["time"] = e["step"][:frames], e["time"][:frames]
        for group in ("walls", "planes"):
            if f"parameters/{group}" in f:
                for name, d in f[f"parameters/{group}"].items():
                    out.setdefault(f"{group}/{name}", d[()])  # a series per frame (turning planes) wins
        out["config"] = json.loads(f["parameters"].attrs["config"])
    return out


def recover(path) -> int:
    """Rewrite a trajectory a killed writer left behind as a clean, closed H5MD file (the
    completed frames only), atomically in place, so that any HDF5 tool opens it. Returns the
    number of frames kept."""
    import h5py

    from .files import atomic_path

    with h5py.File(path, "r", libver="latest", swmr=True) as src, atomic_path(path) as tmp:
        if "h5md" not in src or "particles/all" not in src:
            raise ValueError(f"{path}: not an H5MD trajectory (no h5md/ or particles/all/ group)")
        frames = _completed_frames(_series(src).values())
        with h5py.File(tmp, "w", libver=LIBVER) as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            for name in src:
                src.copy(src[name], dst, name=name)

            def cut(_, obj):
                if isinstance(obj, h5py.Dataset) and obj.maxshape and obj.maxshape[0] is None:
                    obj.resize(frames, axis=0)

            dst.visititems(cut)
    return frames
