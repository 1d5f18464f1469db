"""A dragline bucket filling on its cables (seed, section 6, Figures 12-14).

Frame: x runs up the slope towards the machine, y normal to it; the slope (seed: 22 degrees)
tilts gravity, g = 9.81 (-sin a, -cos a), so the overburden is a flat bed of ``bed_length`` x
``bed_depth`` on a rough floor (a saw-tooth of fixed segments one small diameter high) between
two retaining walls. Lengths in m, masses per metre of depth (kg/m), forces N/m.

Buckets (bucket frame: x from the back towards the lip, y up from the floor):
- ``esco``: 5 m long, 2 m high, a curved back running into the floor, a 0.6 m lip inclined
  down ``lip_deg`` (the seed gives the length and the curved back; the rest is ours);
- ``hp``: 5.5 m long, 1.6 m high, a straight lower back with a curved top, a 0.25 m lip
  inclined 25 degrees to the bottom (the seed's numbers).
Each is one free body (x, y and angle) of ``bucket_mass`` (seed: about 10 t per metre), its
mass spread evenly along its outline (centre of mass and inertia from that), on two cables:
- drag: from the hitch (``hitch`` in the bucket frame, near the lip) to a fairlead far up the
  slope, hauled in at ``drag_speed`` (seed: 1.75 m/s) until ``lift_time``, then held;
- hoist: from the trunnion (``trunnion``) to the boom point high ahead, paid out while
  dragging so that it follows the bucket with ``hoist_slack`` to spare (it carries nothing
  unless the bucket dives), its slack reeled in over ``TAKE_UP`` s at ``lift_time`` (seed: 6 s)
  and then hauled in at ``hoist_speed``.
- dump rope: from the arch (``arch``, the front top) to the boom point like the hoist, with
  ``dump_slack`` while dragging (it holds the nose when the bucket dives), so that the lifted
  bucket hangs on two ropes and keeps its attitude.
This rigging is ours (the seed says only that it was "chosen to give relatively stable bucket
motion"); ``rigging_variants`` moves the hitch to show the sensitivity.

Outcomes, each normalised by the bucket's weight W = m g: the drag (the particles' force on the
bucket against its direction of travel, -F . x), the mass in the bucket (particles whose centres
lie inside the bucket's outline closed from lip tip to back top, in the bucket frame), the load
(the particles' force along gravity, heaped material included), their
linear growth over the filling phase (the drag coefficient: the slope of drag / W in 1/s; the
peak drag: the fitted line at ``lift_time``), and the final spoil mass.

Scalings: kn = 1e7 N/m, 20 steps per collision of the lightest pair; discs, not rocks; a
2-D slice of the bucket; the bucket's mass spread along its outline.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate
from ..contact import collision_time, make_params
from ..errors import raise_failed
from ..measure import chain_bins, impact_wear_bins, smooth_sequence, smoothing_lambda, to_body_frame, wall_power_bins
from ..simulate import rollout, run
from ..state import join_walls, make_config, make_walls
from ..walls.bodies import make_bodies, make_cables
from .files import Key

G = 9.81
TAKE_UP = 1.0  # [s]
MM_PER_1000H = 1e3 * 3.6e6  # [m/s] -> [mm per 1000 h]


def _arc_points(center, radius, start, stop, n):
    t = np.linspace(start, stop, n)
    return np.stack([center[0] + radius * np.cos(t), center[1] + radius * np.sin(t)], axis=1)


def bucket_outline(kind: str, lip_deg: float = 17.0) -> np.ndarray:
    """(P, 2) [m] the bucket's outline in its frame, from the top of the back round to the lip
    tip (``lip_deg``: the ESCO lip's inclination below the floor; the HP's is the seed's 25)."""
    if kind == "esco":
        back = _arc_points((1.0, 1.0), 1.0, 0.5 * math.pi + 0.25, 1.5 * math.pi, 9)  # curved back into the floor
        top = np.array([[back[0, 0] + 0.05, 2.0]])
        a = math.radians(lip_deg)
        lip = np.array([[4.5, 0.0], [4.5 + 0.6 * math.cos(a), -0.6 * math.sin(a)]])
        return np.concatenate([top, back, lip])
    if kind == "hp":
        a = math.radians(25.0)
        curve = _arc_points((0.6, 1.0), 0.6, 0.5 * math.pi, math.pi, 5)  # curved top of the back
        return np.concatenate([np.array([[0.7, 1.6]]), curve, [[0.0, 0.0], [5.25, 0.0],
                                                             [5.25 + 0.25 * math.cos(a), -0.25 * math.sin(a)]]])
    raise ValueError(f"bucket_outline: kind must be 'esco' or 'hp', got {kind!r}")


def wire_mass_properties(points, mass: float):
    """(centre of mass (2,), moment of inertia about it [kg m^2]) of a polyline whose ``mass``
    is spread evenly along its length (each straight piece a uniform rod)."""
    p = np.asarray(points, np.float64)
    a, b = p[:-1], p[1:]
    length = np.linalg.norm(b - a, axis=1)
    share = mass * length / length.sum()
    mid = 0.5 * (a + b)
    cm = (share[:, None] * mid).sum(axis=0) / mass
    inertia = float(np.sum(share * (np.sum((mid - cm) ** 2, axis=1) + length**2 / 12)))
    return cm, inertia


@dataclasses.dataclass(frozen=True)
class Dragline:
    """The bucket, the overburden, the rigging and the run plan (SI units; seed defaults)."""

    bucket: str = "esco"
    lip_deg: float = 17.0  # the ESCO lip's inclination below its floor (ours)
    sizes: tuple = (0.1, 0.3)  # diameter range [m], uniform by number; (0.2, 0.2): mono-sized
    density: float = 2500.0
    slope_deg: float = 22.0
    drag_speed: float = 1.75
    lift_time: float = 6.0
    hoist_speed: float = 1.0  # [m/s] assumed
    duration: float = 10.0
    bed_length: float = 20.0
    bed_depth: float = 2.0
    bed_solid_fraction: float = 0.82  # to size the fill (discs, by area)
    bucket_mass: float = 1.0e4  # [kg/m]
    start_x: float = 0.5  # [m] the back of the bucket from the bed's downslope end
    hitch: tuple = (4.2, 0.7)  # [m] drag attachment, bucket frame
    trunnion: tuple = (2.2, 1.4)  # [m] hoist attachment, bucket frame
    arch: tuple = (4.3, 1.8)  # [m] dump-rope attachment at the front (None: no dump rope), bucket frame
    dump_slack: float = 0.5  # [m] the dump rope's slack while dragging
    hoist_follow: float = 1.0  # the hoist and dump ropes pay out for a bucket moving at this x drag_speed
    hoist_slack: float = 0.2  # [m] the hoist's slack while dragging
    cable_stiffness: float = 5.0e6  # [N/m per m]
    cable_damping_ratio: float = 0.3
    mu: float = 0.6
    eps: float = 0.3
    kn: float = 1.0e7
    steel_flow_stress: float = 1.5e9  # [Pa] the bucket's steel for the wear (ours: a toughened steel)
    wear_window: Optional[tuple] = None  # [s] the window whose impacts are counted step by step (None: the
    # middle third of the filling phase)
    steps_per_collision: int = 20
    record_every: int = 100
    settle_steps: int = 60_000

    def __post_init__(self):
        bad = [k for k in ("density", "drag_speed", "duration", "bed_length", "bed_depth", "bucket_mass",
                           "cable_stiffness", "kn", "hoist_speed", "steel_flow_stress") if not getattr(self, k) > 0]
        if self.bucket not in ("esco", "hp"):
            bad.append("bucket")
        if not (len(self.sizes) == 2 and 0 < self.sizes[0] <= self.sizes[1] < 0.25 * self.bed_depth):
            bad.append("sizes")
        if not 0 <= self.slope_deg < 45:
            bad.append("slope_deg")
        if not 0 < self.lift_time < self.duration:
            bad.append("lift_time")
        w = self.window
        if not (len(w) == 2 and 0 < w[0] < w[1] <= self.lift_time):
            bad.append("wear_window (within the filling phase, before lift_time)")
        if self.start_x + self.length + self.drag_speed * self.duration > self.bed_length + 2 * self.length:
            bad.append("duration (the bucket would leave the bed far behind)")
        if bad:
            raise ValueError(f"Dragline: invalid {', '.join(bad)} ({self!r})")

    @property
    def window(self) -> tuple:
        """[s] the impact-wear window: ``wear_window``, or the middle third of the filling phase."""
        return tuple(self.wear_window) if self.wear_window is not None else (self.lift_time / 3, 2 * self.lift_time / 3)

    @property
    def outline(self) -> np.ndarray:
        return bucket_outline(self.bucket, self.lip_deg)

    @property
    def length(self) -> float:
        p = self.outline
        return float(p[:, 0].max() - p[:, 0].min())

    @property
    def gravity(self) -> tuple:
        a = math.radians(self.slope_deg)
        return (-G * math.sin(a), -G * math.cos(a))

    @property
    def dt(self) -> float:
        m = self.density * math.pi * (self.sizes[0] / 2) ** 2
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.duration / self.dt / self.record_every))) * self.record_every

    @property
    def domain(self):
        reach = self.start_x + self.length + self.drag_speed * self.duration + 12.0  # the lift swings it ahead
        return (-2.0 * self.length, -1.0), (max(self.bed_length, reach) + 2.0, self.bed_depth + 8.0)

    @property
    def weight(self) -> float:
        return self.bucket_mass * G


def params(dl: Dragline, mu=None, eps=None, dtype=None):
    return make_params(kn=dl.kn, mu=dl.mu if mu is None else mu, eps=dl.eps if eps is None else eps,
                       gravity=dl.gravity, dtype=dtype)


def ground(dl: Dragline, wall_height=None):
    """The rough floor (a saw-tooth of teeth one smallest diameter long and half as high) and
    the two retaining walls of the bed (``wall_height`` high, default the bed's depth), and a
    wall far down the slope that catches the spill."""
    h = dl.bed_depth if wall_height is None else wall_height
    tooth = dl.sizes[0]
    k = np.arange(math.floor(-2.0 * dl.length / tooth), math.ceil(dl.domain[1][0] / tooth) + 1)
    x = tooth * k  # teeth on a grid from x = 0, so that every bucket finds the same floor
    y = np.where(k % 2 == 0, 0.0, 0.5 * tooth)
    pts = np.stack([x, y], axis=1)
    floor = make_walls(pts[:-1], pts[1:])
    ends = make_walls([[0.0, 0.0], [dl.bed_length, 0.0]], [[0.0, h], [dl.bed_length, h]])
    catch = make_walls([[x[0] + tooth, 0.0]], [[x[0] + tooth, 3.0]])  # spill rolling down the slope stops here
    return join_walls(floor, ends, catch)


def prepare(dl: Dragline, key, progress: bool = False):
    """The overburden, settled at rest under the slope's gravity (not differentiated):
    (particles, the bed's surface height [m])."""
    d0, d1 = dl.sizes
    poly = np.array([[0.0, 0.5 * d0], [dl.bed_length, 0.5 * d0], [dl.bed_length, 2.2 * dl.bed_depth],
                     [0.0, 2.2 * dl.bed_depth]])
    sizes = generate.constant(d0) if d0 == d1 else generate.uniform(d0, d1)
    group = generate.Subgroup(sizes, density=dl.density)
    mean_area = math.pi / 4 * (d0 * d0 + d0 * d1 + d1 * d1) / 3
    count = int(dl.bed_length * dl.bed_depth * dl.bed_solid_fraction / mean_area)
    loose = generate.fill_polygon(key, poly, [group], count=count)
    lo, hi = dl.domain
    bed = generate.settle(loose, ground(dl, 2.2 * dl.bed_depth), params(dl), lo, hi, dt=dl.dt, max_steps=dl.settle_steps,
                          check_every=5_000, progress=progress)
    return bed, surface_height(bed)


def surface_height(particles) -> float:
    """The bed's free surface [m]: the mean over columns one largest diameter wide of the
    highest particle top in each (the middle 80 % of the bed)."""
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    act = np.asarray(particles.active)
    pos, r = pos[act], r[act]
    width = 2 * r.max()
    col = np.floor(pos[:, 0] / width).astype(int)
    cols = np.unique(col)
    keep = cols[int(0.1 * cols.size): max(int(0.9 * cols.size), int(0.1 * cols.size) + 1)]
    return float(np.mean([(pos[col == c, 1] + r[col == c]).max() for c in keep]))


def rig(dl: Dragline, particles, dtype=None):
    """(walls, bodies, the outline about the centre of mass): the ground and the bucket on its
    drag and hoist cables, parallel to the bed with its lowest point 2 cm above the highest
    particle below it."""
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    below = (pos[:, 0] > dl.start_x - 0.5) & (pos[:, 0] < dl.start_x + dl.length + 0.5)
    top = float(np.max(pos[below, 1] + r[below]))
    origin = np.array([dl.start_x, top + 0.02 - dl.outline[:, 1].min()])
    pts = dl.outline + origin
    cm, inertia = wire_mass_properties(pts, dl.bucket_mass)
    bucket = make_walls(pts[:-1], pts[1:], body=0)
    hitch = origin + np.asarray(dl.hitch)
    carried = [(origin + np.asarray(q), slack) for q, slack in ((dl.trunnion, dl.hoist_slack), (dl.arch, dl.dump_slack))
               if q is not None]
    fairlead = hitch + np.array([80.0, 0.0])
    boom = np.array([carried[0][0][0] + 40.0, 40.0])
    times = np.arange(0.0, dl.duration + 0.25, 0.25)
    hauled = dl.drag_speed * np.minimum(times, dl.lift_time)  # the drag brake holds from the lift on
    lengths = [np.linalg.norm(fairlead - hitch) - hauled]
    lift = np.maximum(times - dl.lift_time, 0.0)
    take_up = np.clip(1.0 - lift / TAKE_UP, 0.0, 1.0)  # the slack is reeled in over TAKE_UP s at the lift
    for q, slack in carried:  # hoist and dump rope follow their point's planned path (moving with the drag)
        planned = q + np.outer(dl.hoist_follow * hauled, [1.0, 0.0])
        lengths.append(np.linalg.norm(boom - planned, axis=1) + slack * take_up - dl.hoist_speed * lift)
    c = 2 * dl.cable_damping_ratio * math.sqrt(dl.cable_stiffness * dl.bucket_mass)
    cables = make_cables(np.zeros(len(lengths), int), [hitch] + [q for q, _ in carried], [fairlead] + [boom] * len(carried),
                         dl.cable_stiffness, c, lengths=lengths, times=[times] * len(lengths), dtype=dtype)
    bodies = make_bodies([cm], free=[[1, 1, 1]], mass=[dl.bucket_mass], inertia=[inertia], cables=cables,
                         dtype=dtype)
    return join_walls(ground(dl), bucket), bodies, pts - cm


def observe(state, params):
    """Per record: the bucket's pose, velocity, the particles' force on it, the cable tensions,
    and the particles' positions in the bucket frame (for the mass inside)."""
    b = state.bodies  # the bucket starts at angle 0, so its frame is that of its outline at t = 0
    return {"ref": b.ref[0], "angle": b.angle[0], "v_ref": b.v_ref[0], "force": b.force[0], "tension": b.cables.tension,
            "local": to_body_frame(state, state.particles.pos, 0)}


def wear_bins(dl: Dragline) -> tuple:
    """(bin size [m], bins per segment) of the bucket's wear: d_min / 2 (the seed's bin size,
    section 3), enough for its longest segment."""
    bin_size = 0.5 * dl.sizes[0]
    return bin_size, int(math.ceil(np.max(np.linalg.norm(np.diff(dl.outline, axis=0), axis=1)) / bin_size))


@functools.lru_cache(maxsize=16)
def wear_observer(config, n_bucket: int, bin_size: float, bins: int):
    """:func:`observe` plus ``power`` (n_bucket, bins) [W/m]: the power the particles dissipate
    on each of the bucket's segments (the last ``n_bucket`` of the walls) in bins from each
    segment's first end. Cached, so that every fill with this config runs one program."""

    def obs(state, p):
        return {**observe(state, p), "power": wall_power_bins(state, p, config, bin_size, bins)[-n_bucket:]}

    return obs


@functools.lru_cache(maxsize=16)
def _impact_window(config, n_blocks: int, record_every: int, n_bucket: int, bin_size: float, bins: int,
                   flow_stress: float):
    obs = wear_observer(config, n_bucket, bin_size, bins)

    def window(state, p):
        def one(carry, _):
            s, acc = carry
            nxt = rollout(s, p, config, 1)[0]
            return (nxt, acc + impact_wear_bins(s, nxt, flow_stress, bin_size, bins)[-n_bucket:]), None

        def block(carry, _):
            carry, _ = jax.lax.scan(one, carry, None, length=record_every)
            return carry, obs(carry[0], p)

        zero = jnp.zeros((n_bucket, bins), state.particles.pos.dtype)
        return jax.lax.scan(block, (state, zero), None, length=n_blocks)

    return jax.jit(window)


def impact_window(dl: Dragline, state, p, config, n_steps: int, n_bucket: int):
    """Continue a fill for ``n_steps`` (whole records), one step at a time, summing the Finnie
    wear (:func:`dem_jax.measure.impact_wear_bins`, efficiency 1) of every particle impact on
    the bucket's segments (the last ``n_bucket`` of the walls). Returns (final state, records
    as :func:`wear_observer` writes them, impact wear (n_bucket, bins) [m^2 per metre])."""
    bin_size, bins = wear_bins(dl)
    fn = _impact_window(config, n_steps // dl.record_every, dl.record_every, n_bucket, bin_size, bins,
                        float(dl.steel_flow_stress))
    (final, wear), rec = fn(state, p)
    raise_failed(final.diag, config, "dragline: the impact-wear window")
    return final, jax.tree_util.tree_map(np.asarray, rec), np.asarray(wear)


def _along_bucket(dl: Dragline, per_segment) -> tuple:
    """(values per bin, mid-points s [m], bin lengths [m]) of per-segment bins (n_bucket, bins),
    along the bucket from the lip tip round to the top of the back."""
    bin_size, _ = wear_bins(dl)
    outline = np.asarray(dl.outline)
    segments = make_walls(outline[:-1], outline[1:])
    chain = list(range(len(outline) - 2, -1, -1))
    values, s = chain_bins(np.asarray(per_segment), segments, chain, bin_size)
    lengths = np.diff(np.append(s, np.sum(np.linalg.norm(np.diff(outline, axis=0), axis=1))))  # segments end in part bins
    keep = lengths > 1e-3 * bin_size  # round-off slivers where a segment is a whole number of bins long
    return np.asarray(values)[keep], s[keep] + 0.5 * lengths[keep], lengths[keep]


def bucket_wear(dl: Dragline, t, power, impacts, window_s: float) -> dict:
    """The wear along the bucket from the lip tip (seed, section 6, Figure 15), both idealised
    (efficiency 1: multiply by the seed's 0.1 for a real rate), in mm of steel per 1000 h:
    ``impact``: the Finnie wear of the impacts (``impacts`` (n_bucket, bins) [m^2], summed over
    ``window_s`` seconds of the filling phase), the seed's model; ``dissipated``: the power
    the particles dissipate on each bin (``power`` (R, n_bucket, bins) at times ``t``,
    averaged over the filling phase, t <= lift_time) over the flow stress: the wear if all of
    it, sliding included, went into cutting (an upper bound). Each smoothed so that > 90 % of
    variation below d_max goes (the seed's smoothing); the peaks and where they lie."""
    lam = smoothing_lambda(wear_bins(dl)[0], dl.sizes[1])
    out = {}
    for name, per_segment, scale in (
        ("impact", impacts, MM_PER_1000H / window_s),
        ("dissipated", np.asarray(power)[np.asarray(t) <= dl.lift_time].mean(axis=0) / dl.steel_flow_stress, MM_PER_1000H),
    ):
        values, s, lengths = _along_bucket(dl, per_segment)
        rate = values / lengths * scale
        smooth = np.asarray(smooth_sequence(rate, lam))
        k = int(np.argmax(smooth))
        out[name] = {"wear": rate, "wear_smoothed": smooth, "peak": float(smooth[k]), "peak_at": float(s[k])}
    out["s"] = s
    return out


def mass_inside(local, mass, active, outline_cm) -> np.ndarray:
    """(R,) [kg/m] the mass of the particles whose centres lie in the bucket's outline (closed
    from the lip tip back to the top of the back), from ``local`` (R, N, 2) positions in the
    bucket frame about its centre of mass."""
    from matplotlib.path import Path

    path = Path(np.asarray(outline_cm))  # closed implicitly from the last point to the first
    m = np.asarray(mass) * np.asarray(active)
    return np.array([float(np.sum(m[path.contains_points(np.asarray(q))])) for q in local])


def config_for(dl: Dragline, particles, walls):
    """The run's config: a skin of 0.4 smallest diameters, 16 neighbour slots."""
    lo, hi = dl.domain
    return make_config(particles, dl.dt, lo, hi, walls=walls, skin=0.4 * dl.sizes[0], max_neighbors=16)


def fill(dl: Dragline, particles, mu=None, eps=None, snapshot_times=(), progress: bool = False) -> dict:
    """Drag and lift the bucket through the bed. Returns the time series (t [s], drag / W,
    mass in the bucket / m_bucket, the bucket's position, angle [rad], cable tensions [N/m]),
    the headline outcomes (drag coefficient [1/s], peak drag / W, final spoil mass / m), the
    idealised wear along the bucket (``wear``: :func:`bucket_wear`; ``peak_wear`` [mm per
    1000 h] and ``peak_wear_at`` [m from the lip tip], the impacts' Finnie wear, counted step
    by step over ``wear_window``) and, for each of ``snapshot_times`` [s], the particles' and
    the bucket outline's world positions."""
    t0 = time.perf_counter()
    pr = params(dl, mu, eps)
    walls, bodies, outline_cm = rig(dl, particles)
    cfg = config_for(dl, particles, walls)
    n_bucket = len(outline_cm) - 1
    bin_size, bins = wear_bins(dl)
    w0, w1 = (dl.record_every * int(round(t / dl.dt / dl.record_every)) for t in dl.window)
    kw = dict(record_every=dl.record_every, grow=True, progress=progress)
    head = run(particles, pr, cfg, w0, walls=walls, bodies=bodies, observe=wear_observer(cfg, n_bucket, bin_size, bins),
               max_overlap=0.2, **kw)
    state, rec_window, impacts = impact_window(dl, head.state, pr, head.config, w1 - w0, n_bucket)
    res = run(state, pr, head.config, dl.n_steps - w1, observe=wear_observer(head.config, n_bucket, bin_size, bins), **kw)
    rec = jax.tree_util.tree_map(lambda *a: np.concatenate(a), head.records, rec_window, res.records)
    times = (np.arange(dl.n_steps // dl.record_every) + 1) * dl.record_every * dl.dt
    p = res.state.particles
    mass = mass_inside(rec["local"], p.mass, p.active, outline_cm)
    travel = np.asarray([-1.0, 0.0])  # the particles resist the bucket's travel up the slope (+x)
    down = np.asarray(dl.gravity) / G
    out = {"t": times, "drag": np.asarray(rec["force"]) @ travel / dl.weight,
           "load": np.asarray(rec["force"]) @ down / dl.weight,
           "mass": mass / dl.bucket_mass, "ref": np.asarray(rec["ref"]), "angle": np.asarray(rec["angle"]),
           "tension": np.asarray(rec["tension"]), "snapshots": []}
    for ts in snapshot_times:
        k = int(np.argmin(np.abs(out["t"] - ts)))
        c, s = np.cos(out["angle"][k]), np.sin(out["angle"][k])
        turn = np.array([[c, -s], [s, c]])
        out["snapshots"].append({"t": float(out["t"][k]), "pos": out["ref"][k] + np.asarray(rec["local"][k]) @ turn.T,
                                 "bucket": out["ref"][k] + np.asarray(outline_cm) @ turn.T})
    out.update(headline(dl, out))
    out["wear"] = bucket_wear(dl, times, rec["power"], impacts, (w1 - w0) * dl.dt)
    out["peak_wear"], out["peak_wear_at"] = out["wear"]["impact"]["peak"], out["wear"]["impact"]["peak_at"]
    out["wall_time"] = time.perf_counter() - t0
    return out


def headline(dl: Dragline, series: dict) -> dict:
    """Drag coefficient (the slope of drag / W over the filling phase, from 1 s to the lift,
    1/s), the peak drag (that line at the lift), the final spoil mass / m inside the outline and
    the final load / W (the particles' push along gravity, which the ropes carry once the bucket
    is clear of the ground: the seed's measure from the cable tensions), each the mean of the
    last second, and the largest bucket pitch [degrees]."""
    t = series["t"]
    fill_phase = (t >= 1.0) & (t <= dl.lift_time)
    slope, icept = np.polyfit(t[fill_phase], series["drag"][fill_phase], 1)
    last = t >= t[-1] - 1.0
    return {"drag_coefficient": float(slope), "peak_drag": float(slope * dl.lift_time + icept),
            "final_mass": float(np.mean(series["mass"][last])), "final_load": float(np.mean(series["load"][last])),
            "max_pitch_deg": float(np.degrees(np.max(np.abs(series["angle"]))))}



DRAGLINE_FILE = (
    Key("bucket", "bucket", "bucket", "text", "", "\"esco\" (5 m, curved back) or \"hp\" (5.5 m, inclined lip)"),
    Key("bucket", "lip_deg", "lip_deg", "number", "", "the ESCO lip's inclination below its floor [deg]"),
    Key("bucket", "bucket_mass", "bucket_mass", "mass", "kg", "bucket mass per metre of depth"),
    Key("rigging", "drag_speed", "drag_speed", "speed", "m/s", "drag rope speed"),
    Key("rigging", "lift_time", "lift_time", "time", "s", "time of the lift"),
    Key("rigging", "hoist_speed", "hoist_speed", "speed", "m/s", "hoist speed after the lift"),
    Key("rigging", "cable_stiffness", "cable_stiffness", "stiffness", "N/m", "rope stiffness (per metre of depth)"),
    Key("rigging", "cable_damping_ratio", "cable_damping_ratio", "number", "", "rope damping ratio"),
    Key("bed", "sizes", "sizes", "length", "cm", "smallest and largest diameter (uniform by number)", many=True),
    Key("bed", "density", "density", "density", "kg/m^3", "particle density"),
    Key("bed", "slope_deg", "slope_deg", "number", "", "slope of the bed [deg]"),
    Key("bed", "bed_length", "bed_length", "length", "m", "length of the bed"),
    Key("bed", "bed_depth", "bed_depth", "length", "m", "depth of the bed"),
    Key("contact", "mu", "mu", "number", "", "friction"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "duration", "duration", "time", "s", "time run"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
    Key("numerics", "record_every", "record_every", "count", "", "steps between records"),
    Key("numerics", "settle_steps", "settle_steps", "count", "", "most steps to settle the bed"),
)
"""The settings file of ``dem-jax run dragline`` (:mod:`dem_jax.scenarios.files`)."""
