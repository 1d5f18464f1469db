"""Commodity sampling by a cutter passing through a falling stream (seed, section 9, Figs 19-20).

Ore leaves a conveyor belt at ``belt_speed`` (seed: 3 m/s) and falls; a cutter, two blades
``blade_thickness`` thick (seed: 2 cm) with an ``aperture`` between them (seed: 2 D, D the top
size, 2 cm), passes through the stream at ``cutter_speed`` (seed: 0.6 m/s). Whatever enters
the aperture is the sample. Its score is the mass-weighted mean diameter of the sample over
that of the whole stream, x 100 (seed: "effectively an average diameter ... normalised by the
value expected for perfect sampling"): 100 is unbiased, below 100 under-samples the large.

Our 2-D reading (the seed gives no more; say it with every result):
- The plane is the trajectory's: the belt is a fixed segment whose surface moves at
  ``belt_speed`` (Walls.vel), ending at x = 0, y = 0; the ore is a loose layer ``layer_depth``
  deep on ``belt_length`` of belt, moving with it from t = 0, so the stream lasts
  belt_length / belt_speed. Sizes: uniform by number in [size_ratio D, D].
- The cutter moves horizontally, in the stream's direction, through the stream ``drop``
  below the belt. "At a 30 degree angle": its slot is tilted ``slot_angle`` from the vertical
  so that it opens towards the oncoming ore (the stream meets it about that steeply in the
  cutter's frame at the default drop).
- The cutter is a bucket: the two blades and a floor, one rigid body. The sample is what lies
  inside the slot at the end of the run, after the cutter has left the stream: every particle
  is counted once, by where it is, and none is lost (what misses the cutter falls through
  the open bottom, ``SimConfig.outflow_y``; the records count both).
- Design "A" (the seed's first cutter): 60 degree tips bevelled on the outside only, the edge
  on the slot's inner face. Design "B" (the seed's "sharper symmetric edges"): 40 degree tips
  bevelled on both sides, the edge on the blade's centre line. Both have the same clear slot
  width ``aperture``, so B's edges stand t/2 further out on each side.
- Material (the seed does not give it): ore of density 4000 kg/m^3, mu = 0.5 and eps = 0.4
  against ore and against steel. kn = 1.5e7 N/m per metre: a head-on impact of a 2 cm disc at
  the 5 m/s the ore meets the blades with compresses it by ~7 % of its radius; 20 steps per
  collision of the lightest pair.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import generate
from ..contact import ContactParams, collision_time, make_params
from ..particles import Particles
from ..state import SimConfig, SimState, join_walls, make_config, make_walls
from ..walls import shapes
from ..walls.bodies import make_bodies
from .files import Key

G = 9.81
DESIGNS = {"A": ("outside", 60.0), "B": ("symmetric", 40.0)}  # bevel, tip angle [deg]


@dataclasses.dataclass(frozen=True)
class Cutter:
    """The belt, the stream, the cutter and the run plan (SI units; defaults: our reading of
    the seed's case, see the module doc)."""

    design: str = "A"
    top_size: float = 0.02  # D
    size_ratio: float = 0.5  # smallest / top size
    belt_speed: float = 3.0
    belt_length: float = 1.5
    layer_depth: float = 0.06
    layer_fraction: float = 0.45  # loose solid fraction of the layer as generated
    drop: float = 0.9  # height of the cutter's edges below the belt
    cutter_speed: float = 0.6
    slot_angle: float = 30.0  # [deg] from the vertical
    aperture: float = 0.04  # clear slot width, 2 D
    blade_thickness: float = 0.02
    slot_depth: float = 0.5  # edges to the bucket's floor
    density: float = 4000.0
    mu: float = 0.5
    eps: float = 0.4
    kn: float = 1.5e7
    steps_per_collision: int = 20
    records: int = 100
    linger: float = 0.3  # [s] run on after the cutter has left the stream (the rejects fall clear)
    max_linger: float = 0.5  # [s] at most this much longer while particles are still in flight

    def __post_init__(self):
        if self.design not in DESIGNS:
            raise ValueError(f"Cutter.design must be one of {sorted(DESIGNS)}; got {self.design!r}")
        bad = [k for k in ("top_size", "belt_speed", "belt_length", "layer_depth", "drop", "cutter_speed", "aperture",
                           "blade_thickness", "slot_depth", "density", "kn", "linger") if not getattr(self, k) > 0]
        if not 0 < self.size_ratio <= 1:
            bad.append("size_ratio (in (0, 1])")
        if not 0 <= self.slot_angle < 80:
            bad.append("slot_angle (in [0, 80) degrees)")
        if not 0 < self.layer_fraction < 0.55:
            bad.append("layer_fraction (in (0, 0.55): a loose random fill)")
        if self.layer_depth < 1.5 * self.top_size:
            bad.append("layer_depth (at least 1.5 top sizes)")
        if self.aperture <= self.top_size:
            bad.append("aperture (wider than the top size, or the slot jams)")
        if bad:
            raise ValueError(f"Cutter: invalid {', '.join(bad)}")
        if self.t_leave > self.t_stream_end:
            raise ValueError(
                f"Cutter: the stream ends at t = {self.t_stream_end:.3f} s, before the cutter has crossed it "
                f"(t = {self.t_leave:.3f} s); lengthen belt_length to at least "
                f"{2 * self.belt_speed * self.half_crossing / self.cutter_speed:.3f} m")

    @classmethod
    def small(cls, **kw) -> "Cutter":
        """A small, quick case for tests: a short belt, a short drop, a shallow bucket."""
        base = dict(belt_length=0.9, layer_depth=0.04, layer_fraction=0.35, drop=0.25, slot_depth=0.25, linger=0.05, records=20)
        base.update(kw)
        return cls(**base)

    # ---- geometry and timing -------------------------------------------------------------

    @property
    def d_min(self) -> float:
        return self.size_ratio * self.top_size

    @property
    def tilt(self) -> float:
        """[rad] counter-clockwise rotation of the slot (its opening leans up-stream)."""
        return math.radians(self.slot_angle)

    @property
    def t_fall(self) -> float:
        """[s] fall time from the middle of the layer at the belt's end to the cutter's edges."""
        return math.sqrt(2 * (self.drop + self.layer_depth / 2) / G)

    @property
    def x_stream(self) -> float:
        """[m] where the middle of the stream crosses the height of the cutter's edges."""
        return self.belt_speed * self.t_fall

    @property
    def t_stream_end(self) -> float:
        return self.t_fall + self.belt_length / self.belt_speed

    @property
    def t_mid(self) -> float:
        """[s] when the cutter's aperture is over the middle of the stream: the middle of the
        stream's stay at the cutter's height, after its front has passed."""
        return self.t_fall + 0.5 * self.belt_length / self.belt_speed

    @property
    def half_crossing(self) -> float:
        """[m] the cutter's travel from first touching the stream to its aperture centre over
        the stream's middle: half the stream's width (layer depth spread by the fall), the
        half aperture, a blade and a top size."""
        vy = math.sqrt(2 * G * self.drop)
        stream = self.layer_depth * self.belt_speed / vy
        return 0.5 * (stream + self.aperture) + self.blade_thickness + self.top_size

    @property
    def t_leave(self) -> float:
        return self.t_mid + self.half_crossing / self.cutter_speed

    @property
    def x0(self) -> float:
        """[m] the aperture centre at t = 0."""
        return self.x_stream - self.cutter_speed * self.t_mid

    @property
    def duration(self) -> float:
        return self.t_leave + self.linger

    @property
    def dt(self) -> float:
        m = self.density * math.pi * (self.d_min / 2) ** 2
        return float(collision_time(self.kn, m / 2, 1.0)) / self.steps_per_collision

    @property
    def u_max(self) -> float:
        """[m/s] a bound on any particle's speed: the belt's speed plus the fall to the open
        bottom, plus twice the cutter's speed (a blade can hit a particle head on)."""
        fall = self.layer_depth + 0.05 - self.floor_y
        return math.sqrt(self.belt_speed**2 + 2 * G * fall) + 2 * self.cutter_speed

    @property
    def skin(self) -> float:
        return 0.5 * self.d_min

    @property
    def rebuild_every(self) -> int:
        """Steps between neighbour rebuilds: at u_max a particle moves 90 % of skin/2."""
        return max(1, int(0.9 * 0.5 * self.skin / (self.u_max * self.dt)))

    @property
    def record_every(self) -> int:
        n = max(1, round(self.duration / self.dt / self.records / self.rebuild_every))
        return n * self.rebuild_every

    @property
    def n_steps(self) -> int:
        return int(math.ceil(self.duration / self.dt / self.record_every)) * self.record_every

    @property
    def tip_height(self) -> float:
        """[m] how far below the edges the slot's straight inner faces begin (the inner bevel
        of a symmetric tip; 0 for design A, whose edge lies on the inner face)."""
        bevel, angle = DESIGNS[self.design]
        return 0.0 if bevel == "outside" else 0.5 * self.blade_thickness / math.tan(math.radians(angle / 2))

    def blade_outline(self) -> np.ndarray:
        """(P, 2) [m] the bucket's outline in its own frame: slot axis +y, the edges at y = 0
        around x = 0, counter-clockwise."""
        w, t, depth = 0.5 * self.aperture, self.blade_thickness, self.slot_depth
        bevel, angle = DESIGNS[self.design]
        if bevel == "outside":  # edge on the inner face, one bevel outside
            right = [(w + t, -t / math.tan(math.radians(angle))), (w, 0.0)]
        else:  # edge on the centre line, both faces bevelled
            h = self.tip_height
            right = [(w + t, -h), (w + 0.5 * t, 0.0), (w, -h)]
        left = [(-x, y) for x, y in reversed(right)]
        return np.array([(-(w + t), -depth - t), (w + t, -depth - t), *right, (w, -depth), (-w, -depth), *left])

    def to_world(self, local, ref) -> np.ndarray:
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        local = np.asarray(local, np.float64)
        return np.asarray(ref) + local @ np.array([[c, s], [-s, c]])

    @property
    def floor_y(self) -> float:
        """[m] the lowest point of the cutter."""
        return float(self.to_world(self.blade_outline(), (0.0, -self.drop))[:, 1].min())

    @property
    def domain(self):
        lo = (-self.belt_length - 0.3, self.floor_y - 0.1)
        # nothing outruns the belt's speed for the whole run
        t = self.duration + self.max_linger + self.linger
        x_far = max(self.belt_speed * t, self.x0 + self.cutter_speed * t + self.slot_depth) + 0.3
        return lo, (x_far, 0.6)


def cutter_params(cutter: Cutter, dtype=None) -> ContactParams:
    return make_params(kn=cutter.kn, mu=cutter.mu, eps=cutter.eps, mu_wall=cutter.mu, eps_wall=cutter.eps, dtype=dtype)


def cutter_walls(cutter: Cutter, dtype=None):
    """(walls, bodies): the belt (segment 0, fixed, its surface moving at belt_speed) and the
    bucket (body 0, moving at cutter_speed)."""
    belt = make_walls([(-cutter.belt_length - 0.2, 0.0)], [(0.0, 0.0)], vel=[(cutter.belt_speed, 0.0)], dtype=dtype)
    ref = (cutter.x0, -cutter.drop)
    bucket = shapes.polyline(cutter.to_world(cutter.blade_outline(), ref), closed=True, body=0, dtype=dtype)
    bodies = make_bodies([ref], vel=[(cutter.cutter_speed, 0.0)], dtype=dtype)
    return join_walls(belt, bucket), bodies


def stream(cutter: Cutter, key, dtype=None) -> Particles:
    """The ore on the belt: a loose random layer moving with it (RSA fill, no overlaps)."""
    poly = [(-cutter.belt_length, 0.0), (0.0, 0.0), (0.0, cutter.layer_depth), (-cutter.belt_length, cutter.layer_depth)]
    sizes = generate.uniform(cutter.d_min, cutter.top_size) if cutter.size_ratio < 1 else generate.constant(cutter.top_size)
    layer = generate.fill_polygon(key, poly, [generate.Subgroup(sizes, density=cutter.density)],
                                  area_fraction=cutter.layer_fraction, dtype=dtype)
    vel = jnp.zeros_like(layer.pos).at[:, 0].set(cutter.belt_speed)
    return layer.replace(vel=vel)


def config_for(cutter: Cutter, particles: Particles, walls) -> SimConfig:
    """A fixed rebuild schedule (ensembles), a skin of half the smallest diameter, the open
    bottom 5 cm under the cutter."""
    lo, hi = cutter.domain
    skin = cutter.skin
    cfg = make_config(particles, cutter.dt, lo, hi, skin=skin, walls=walls, rebuild="fixed",
                      rebuild_every=cutter.rebuild_every, max_neighbors=8,
                      max_wall_contacts=max(256, particles.n), outflow_y=cutter.floor_y - 0.05)
    return cfg.replace(cell_size=cutter.top_size + skin)  # any particle set of these sizes


def in_sample(cutter: Cutter, state: SimState):
    """(N,) bool: the active particles whose centre lies inside the slot, below its tips."""
    p, b = state.particles, state.bodies
    c, s = math.cos(cutter.tilt), math.sin(cutter.tilt)
    d = p.pos - b.ref[0]
    x, y = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]  # the bucket's frame
    w = 0.5 * cutter.aperture
    return p.active & (jnp.abs(x) < w) & (y < -cutter.tip_height) & (y > -cutter.slot_depth)


def left_run(state: SimState, config: SimConfig):
    """(N,) bool: the particles that fell through the open bottom."""
    return ~state.particles.active & (state.particles.pos[:, 1] < config.domain_lo[1])


def score(cutter: Cutter, state: SimState, stream_particles: Particles):
    """100 x (mass-weighted mean diameter of the sample) / (that of the whole stream)."""
    sample = in_sample(cutter, state)
    m, d = state.particles.mass, 2 * state.particles.radius
    m0, d0 = stream_particles.mass, 2 * stream_particles.radius
    act0 = stream_particles.active
    ref = jnp.sum(jnp.where(act0, m0 * d0, 0.0)) / jnp.sum(jnp.where(act0, m0, 0.0))
    got = jnp.sum(jnp.where(sample, m * d, 0.0)) / jnp.maximum(jnp.sum(jnp.where(sample, m, 0.0)), 1e-30)
    return 100.0 * got / ref


def make_observe(cutter: Cutter, config: SimConfig):
    """observe(state, params) -> {"sampled", "left", "active"} counts (the bookkeeping that
    proves every particle is in exactly one place)."""

    def observe(state: SimState, params) -> dict:
        return {"sampled": jnp.sum(in_sample(cutter, state)), "left": jnp.sum(left_run(state, config)),
                "active": jnp.sum(state.particles.active)}

    return observe


@dataclasses.dataclass
class EnsembleResult:
    """What :func:`run_members` returns (M members).

    scores: (M,) the score of each member, NaN for a failed member. sampled, unresolved: (M,)
    particles in the sample, and active particles neither in the sample nor gone at the end
    (resting on the cutter's outside, or still in flight when ``max_linger`` ran out).
    n_particles: (M,). records: {"sampled", "left", "active"} (M, R). times: (R,) [s].
    failed: {member: message} for members whose run set an error flag (their scores are
    NaN; the others stand). n_steps: the steps every member ran. wall_time: [s].
    final: the ensemble's final state; config: the SimConfig it ran with.
    """

    scores: np.ndarray
    sampled: np.ndarray
    unresolved: np.ndarray
    n_particles: np.ndarray
    records: dict
    times: np.ndarray
    failed: dict
    n_steps: int
    wall_time: float
    final: SimState
    config: SimConfig


def member_streams(cutter: Cutter, keys, dtype=None):
    """One ore layer per key, padded to a common N (inactive rows parked at the domain's
    top corner). Returns (list of Particles, (M,) the real particle counts)."""
    from ..ensemble import pad

    layers = [stream(cutter, k, dtype) for k in keys]
    n = max(p.n for p in layers)
    (x0, _), (_, y1) = cutter.domain
    park = (x0 + 0.01, y1 - 0.01)
    return [pad(p, n, park=park) for p in layers], np.array([p.n for p in layers])


def run_members(cutter: Cutter, streams, params=None, devices=None, progress: bool = False) -> EnsembleResult:
    """Run every member's stream through the cutter in one vmapped program
    (dem_jax.ensemble.run_ensemble), then on in steps of ``linger`` until every member's
    particles are in the sample or gone, or ``cutter.max_linger`` [s] more has run out.
    A capacity (neighbours, cell, wall pairs) that overflowed in any member is grown and the
    whole ensemble run again; any other flag fails that member alone (named in ``failed``).

    Args:
      streams: padded Particles from :func:`member_streams` (one per member, same N).
    """
    import time

    from ..ensemble import stack_members
    from ..errors import CAPACITY_BITS, adapted_config, describe, merged_flags, worst
    from ..simulate import init_state

    t0 = time.perf_counter()
    dtype = streams[0].pos.dtype
    walls, bodies = cutter_walls(cutter, dtype)
    params = cutter_params(cutter, dtype) if params is None else params
    cfg = config_for(cutter, streams[0], walls)
    init = jax.jit(lambda p: init_state(p, walls, params, cfg, bodies))
    initial = [init(p) for p in streams]
    for _ in range(4):  # a capacity that overflowed in any member grows, and the ensemble runs again
        out = _run_schedule(cutter, initial, params, cfg, devices, progress)
        state, records, flags, done, cfg = out
        capacity = merged_flags(flags) & CAPACITY_BITS
        if not capacity:
            break
        cfg = adapted_config(cfg, worst(state.diag))
        if progress:
            print(f"  cutter {cutter.design}: {capacity!r}; again with max_neighbors={cfg.max_neighbors}, "
                  f"max_wall_contacts={cfg.max_wall_contacts}", flush=True)
    rec = {k: np.concatenate([r[k] for r in records], axis=1) for k in records[0]}
    scores = np.array(jax.vmap(lambda s, p: score(cutter, s, p))(state, stack_members(streams)), np.float64)
    failed = {}
    for m in np.flatnonzero(flags):
        diag = jax.tree_util.tree_map(lambda a: a[m], state.diag)
        failed[int(m)] = describe(diag, cfg)[0]
        scores[m] = np.nan
    times = (np.arange(rec["active"].shape[1]) + 1) * cutter.record_every * cutter.dt
    return EnsembleResult(
        scores=scores, sampled=rec["sampled"][:, -1], unresolved=rec["active"][:, -1] - rec["sampled"][:, -1],
        n_particles=np.array([int(np.sum(np.asarray(p.active))) for p in streams]), records=rec, times=times,
        failed=failed, n_steps=done, wall_time=time.perf_counter() - t0, final=state, config=cfg)


def _run_schedule(cutter: Cutter, initial, params, cfg, devices, progress):
    """The crossing, then extensions of ``linger`` while particles are still on the move."""
    from ..ensemble import run_ensemble, stack

    state, cfg = stack(initial, cfg)
    observe = make_observe(cutter, cfg)
    extra = int(math.ceil(cutter.linger / cutter.dt / cutter.record_every)) * cutter.record_every
    n_runs = 1 + int(math.ceil(cutter.max_linger / cutter.linger))
    records, done, flags = [], 0, np.zeros(len(initial), np.int64)
    for i in range(n_runs):
        n = cutter.n_steps if i == 0 else extra
        state, rec, f = run_ensemble(state, params, cfg, n, observe=observe, record_every=cutter.record_every,
                                     devices=devices, check=False)
        flags |= f
        records.append(jax.tree_util.tree_map(np.asarray, rec))
        done += n
        if progress:
            print(f"  cutter {cutter.design}: {done} steps ({done * cutter.dt:.3f} s)", flush=True)
        last = records[-1]
        done_members = (last["active"][:, -1] == last["sampled"][:, -1]) | (flags != 0)
        if i > 0:  # or nothing moved in or out during a whole extension (the rest lie on the cutter)
            done_members |= np.all(last["active"] == last["active"][:, :1], axis=1) & \
                np.all(last["sampled"] == last["sampled"][:, :1], axis=1)
        if np.all(done_members):
            break
    return state, records, flags, done, cfg


CUTTER_FILE = (
    Key("cutter", "design", "design", "text", "", "A (outside bevel, 60 deg tip) or B (symmetric, 40 deg)"),
    Key("cutter", "cutter_speed", "cutter_speed", "speed", "m/s", "cutter speed across the stream"),
    Key("cutter", "aperture", "aperture", "length", "mm", "clear slot width"),
    Key("cutter", "slot_angle", "slot_angle", "number", "", "slot from the vertical [deg]"),
    Key("cutter", "drop", "drop", "length", "m", "cutter edges below the belt"),
    Key("cutter", "slot_depth", "slot_depth", "length", "m", "edges to the bucket's floor"),
    Key("stream", "top_size", "top_size", "length", "mm", "largest particle diameter"),
    Key("stream", "size_ratio", "size_ratio", "number", "", "smallest over top size (uniform in between)"),
    Key("stream", "belt_speed", "belt_speed", "speed", "m/s", "belt speed"),
    Key("stream", "belt_length", "belt_length", "length", "m", "length of the ore layer"),
    Key("stream", "layer_depth", "layer_depth", "length", "mm", "depth of the ore layer"),
    Key("stream", "layer_fraction", "layer_fraction", "number", "", "loose solid fraction of the layer"),
    Key("stream", "density", "density", "density", "kg/m^3", "ore density"),
    Key("contact", "mu", "mu", "number", "", "friction"),
    Key("contact", "eps", "eps", "number", "", "restitution"),
    Key("contact", "kn", "kn", "stiffness", "N/m", "normal stiffness (per metre of depth)"),
    Key("run", "records", "records", "count", "", "records over the crossing"),
    Key("run", "linger", "linger", "time", "s", "run on after the cutter has left the stream"),
    Key("run", "max_linger", "max_linger", "time", "s", "at most this much longer while particles are in flight"),
    Key("numerics", "steps_per_collision", "steps_per_collision", "count", "", "time steps per contact"),
)
"""The settings file of ``dem-jax run cutter`` (:mod:`dem_jax.scenarios.files`)."""
