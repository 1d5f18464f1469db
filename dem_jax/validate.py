"""Checks at the door (DESIGN.md contract 6), run on the host before anything is traced.

Each error is a ValueError naming the field and the allowed range.
"""

from __future__ import annotations

import jax
import numpy as np

from .checks import require_finite
from .contact import check_model, get_model, model_of
from .particles import max_initial_overlap, max_initial_wall_overlap
from .particles import superellipse as se
from .timestep import MIN_STEPS_PER_COLLISION, shortest_collision_time
from .walls.planes import Planes


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def validate_params(params, config=None) -> None:
    """The contact model's own checks of concrete parameters (and, with ``config``, that the
    parameters belong to the model ``config.contact_model`` names)."""
    model = check_model(params, config) if config is not None else model_of(params)
    if not all(_concrete(v) for v in jax.tree_util.tree_leaves(params)):
        return  # traced (inside grad/jit): validated by the caller with concrete values
    model.validate(params)


def validate_particles(particles, config, params=None, max_overlap: float = 0.05) -> None:
    """Radii, masses, finiteness, domain, materials and initial overlaps.

    max_overlap: the largest allowed initial overlap as a fraction of the smaller radius.
    """
    act = np.asarray(particles.active)
    if not act.any():
        raise ValueError("Particles.active: no active particle")
    pos = np.asarray(particles.pos)
    for name in ("pos", "vel", "omega", "radius", "mass", "inertia"):
        require_finite(f"Particles.{name}", np.asarray(getattr(particles, name))[act])
    for name in ("radius", "mass", "inertia"):
        v = np.asarray(getattr(particles, name))[act]
        if np.any(v <= 0):
            i = int(np.flatnonzero(act)[np.argmax(v <= 0)])
            raise ValueError(f"Particles.{name} must be > 0; particle {i} has {v[v <= 0][0]}")
    r = np.asarray(particles.radius)[act]
    validate_shapes(particles)
    if config is not None:
        lo, hi = np.asarray(config.domain_lo), np.asarray(config.domain_hi)
        p = pos[act]
        if p.shape[1] != lo.size:
            raise ValueError(f"Particles.pos has {p.shape[1]} coordinates but the domain SimConfig.domain_lo has {lo.size}; "
                             "give a 3-D domain for spheres and a 2-D one for discs")
        beyond = ((p < lo) | (p > hi)) & ~np.asarray(config.periodic)
        outside = np.any(beyond, axis=1)
        if outside.any():
            i = int(np.flatnonzero(act)[np.argmax(outside)])
            raise ValueError(
                f"Particles.pos: particle {i} at {pos[i].tolist()} lies outside the domain "
                f"{config.domain_lo}..{config.domain_hi}; enlarge SimConfig.domain_lo/domain_hi"
            )
        if config.cell_size < 2 * r.max() + config.skin - 1e-12:
            raise ValueError(
                f"SimConfig.cell_size={config.cell_size} must be >= 2 * max radius + skin = "
                f"{2 * r.max() + config.skin}"
            )
    if params is not None:
        mat = np.asarray(particles.material)[act]
        if mat.min() < 0 or mat.max() >= params.n_materials:
            raise ValueError(
                f"Particles.material must be in [0, {params.n_materials}) (the size of the contact model's material tables); "
                f"got {mat.min()}..{mat.max()}"
            )
    worst = max_initial_overlap(particles)
    if worst > max_overlap:
        raise ValueError(
            f"Particles.pos: initial overlap {worst:.3g} of the smaller radius exceeds "
            f"max_overlap={max_overlap}; relax the packing or raise max_overlap"
        )


def validate_shapes(particles) -> None:
    """The shape arrays agree with ``Particles.shape``: discs have semi-axes (r, r) and
    sharpness 2; super-ellipses have aspect ratio and sharpness in range and a bounding
    radius that covers the shape."""
    if particles.shape == "sphere":
        return
    act = np.asarray(particles.active)
    idx = np.flatnonzero(act)
    sa = np.asarray(particles.semi_axes, np.float64)[act]
    n = np.asarray(particles.sharpness, np.float64)[act]
    r = np.asarray(particles.radius, np.float64)[act]
    require_finite("Particles.semi_axes", sa)
    require_finite("Particles.sharpness", n)
    if particles.shape == "disc":
        bad = (sa[:, 0] != r) | (sa[:, 1] != r) | (n != 2)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"Particles.shape='disc' but particle {idx[k]} has semi_axes {sa[k].tolist()} and sharpness {n[k]} "
                f"(a disc has ({r[k]}, {r[k]}) and 2); build non-round particles with dem_jax.make_superellipses")
        return
    if particles.shape != "superellipse":
        raise ValueError(f"Particles.shape={particles.shape!r} is not one of ['disc', 'superellipse', 'sphere']")
    se.check_ranges(sa[:, 0], sa[:, 1] / sa[:, 0], n)
    short = r < se.bounding_radius(sa[:, 0], sa[:, 1], n) * (1 - 1e-6)
    if short.any():
        k = int(np.argmax(short))
        raise ValueError(f"Particles.radius: particle {idx[k]} has bounding radius {r[k]} smaller than its shape's "
                         f"{se.bounding_radius(sa[k, 0], sa[k, 1], n[k])}; build it with dem_jax.make_superellipses")


MAX_BULGE = 100.0  # tan(theta / 4): theta = 358.9 degrees


def validate_walls(walls, params=None) -> None:
    if walls.n == 0:
        return
    if isinstance(walls, Planes):
        for name in ("point", "normal", "vel", "edges"):
            require_finite(f"Planes.{name}", getattr(walls, name))
        _check_wall_materials(walls, params)
        return
    for name in ("a", "b", "vel", "omega", "center", "bulge"):
        require_finite(f"Walls.{name}", getattr(walls, name))
    bulge = np.abs(np.asarray(walls.bulge))
    if np.any(bulge > MAX_BULGE):
        raise ValueError(
            f"Walls: segment {int(np.argmax(bulge > MAX_BULGE))} has |bulge| = {bulge.max():.4g} > {MAX_BULGE} "
            "(an arc of nearly 360 degrees on a tiny chord); build a full circle from two arcs (dem_jax.walls.shapes.circle)"
        )
    length = np.linalg.norm(np.asarray(walls.b) - np.asarray(walls.a), axis=1)
    if np.any(length <= 0):
        raise ValueError(f"Walls: segment {int(np.argmax(length <= 0))} has zero length (a == b)")
    _check_wall_materials(walls, params)


def _check_wall_materials(walls, params) -> None:
    if params is None:
        return
    mat = np.asarray(walls.material)
    if mat.min() < 0 or mat.max() >= params.n_wall_materials:
        raise ValueError(
            f"{type(walls).__name__}.material must be in [0, {params.n_wall_materials}) (the wall-material columns of "
            f"the contact model's tables); got {mat.min()}..{mat.max()}"
        )


def validate_config(config) -> None:
    if not config.dt > 0:
        raise ValueError(f"SimConfig.dt must be > 0 [s]; got {config.dt}")
    if not config.skin > 0:
        raise ValueError(f"SimConfig.skin must be > 0 [m]; got {config.skin}")
    for name in ("rebuild_every", "max_neighbors", "max_wall_contacts"):
        if int(getattr(config, name)) < 1:
            raise ValueError(f"SimConfig.{name} must be >= 1; got {getattr(config, name)}")
    if config.max_pairs is not None and int(config.max_pairs) < 1:
        raise ValueError(f"SimConfig.max_pairs must be >= 1 or None (N K / 2); got {config.max_pairs}")
    if config.max_pairs is not None and config.dim == 2:
        raise ValueError("SimConfig.max_pairs sizes the 3-D pair list; leave it None in 2-D")
    if config.rebuild not in ("adaptive", "fixed"):
        raise ValueError(f"SimConfig.rebuild must be 'adaptive' or 'fixed'; got {config.rebuild!r}")
    if config.force_velocities not in ("predicted", "half-step"):
        raise ValueError(f"SimConfig.force_velocities must be 'predicted' or 'half-step'; got {config.force_velocities!r}")
    lo, hi = np.asarray(config.domain_lo), np.asarray(config.domain_hi)
    if lo.shape not in ((2,), (3,)) or hi.shape != lo.shape or np.any(hi <= lo):
        raise ValueError(f"SimConfig.domain_lo < domain_hi must hold on every axis (2 or 3 of them); got "
                         f"{config.domain_lo}, {config.domain_hi}")
    if config.periodic_z and lo.size == 2:
        raise ValueError("SimConfig.periodic_z needs a 3-D domain; a 2-D one is periodic in x or y only")
    if config.outflow_y is not None and config.periodic_y:
        raise ValueError("SimConfig.outflow_y opens the bottom of a domain that periodic_y closes on itself; "
                         "choose one of them")
    if config.outflow_y is not None and lo.size == 3:
        raise ValueError("SimConfig.outflow_y is the 2-D open bottom; in 3-D use outflow_z")
    if config.outflow_y is not None and not lo[1] < config.outflow_y < hi[1]:
        raise ValueError(f"SimConfig.outflow_y={config.outflow_y} must lie inside the domain's height "
                         f"({config.domain_lo[1]}, {config.domain_hi[1]})")
    if config.outflow_z is not None and lo.size == 2:
        raise ValueError("SimConfig.outflow_z opens the bottom of a 3-D domain; in 2-D use outflow_y")
    if config.outflow_z is not None and config.periodic_z:
        raise ValueError("SimConfig.outflow_z opens the bottom of a domain that periodic_z closes on itself; "
                         "choose one of them")
    if config.outflow_z is not None and not lo[2] < config.outflow_z < hi[2]:
        raise ValueError(f"SimConfig.outflow_z={config.outflow_z} must lie inside the domain's height "
                         f"({config.domain_lo[2]}, {config.domain_hi[2]})")
    _ = config.grid_shape  # raises for a too-narrow periodic domain


def impact_speed_bound(particles, params, config) -> float:
    """[m/s] a bound on the approach speed of two particles: twice the speed a particle reaches
    from its fastest start falling the domain's largest extent (host). The collision time of a
    Hertz contact shortens with the impact speed; the step rule uses this bound."""
    speed = np.linalg.norm(np.asarray(particles.vel, np.float64), axis=1)[np.asarray(particles.active)].max()
    extent = float(np.max(np.subtract(config.domain_hi, config.domain_lo)))
    g = float(np.linalg.norm(np.asarray(params.gravity, np.float64)))
    return 2.0 * float(np.sqrt(speed**2 + 2.0 * g * extent))


def validate_timestep(particles, params, config, allow_large_dt: bool = False) -> None:
    """dt must resolve the shortest collision with >= 20 steps (unless explicitly allowed)."""
    if allow_large_dt or not all(_concrete(v) for v in jax.tree_util.tree_leaves(params)):
        return
    t_c = shortest_collision_time(particles, params, impact_speed_bound(particles, params, config))
    limit = t_c / MIN_STEPS_PER_COLLISION
    if config.dt > limit * (1 + 1e-9):
        raise ValueError(
            f"SimConfig.dt={config.dt:.4g} s exceeds the stable limit t_c/{MIN_STEPS_PER_COLLISION} = "
            f"{limit:.4g} s (t_c = {t_c:.4g} s for the lightest pair, {config.contact_model!r} contact model); "
            "use dem_jax.stable_timestep(...) or pass allow_large_dt=True"
        )
    speed = np.linalg.norm(np.asarray(particles.vel), axis=1)[np.asarray(particles.active)].max()
    travel = speed * config.dt * config.step_unit
    if travel > 0.5 * config.skin:
        raise ValueError(
            f"SimConfig.rebuild_every={config.step_unit}: the fastest particle ({speed:.3g} m/s) "
            f"moves {travel:.3g} m between rebuilds, more than skin/2 = {0.5 * config.skin:.3g} m; "
            "lower rebuild_every or dt, or raise skin"
        )


def validate_bodies(bodies, walls) -> None:
    if bodies is None:
        return
    for name in ("ref0", "angle0", "vel", "omega", "vib_amp", "vib_freq", "ramp_time", "orbit_radius", "orbit_omega", "load_values", "servo_k", "servo_c",
                 "mass", "inertia", "q_dot"):
        require_finite(f"Bodies.{name}", getattr(bodies, name))
    for name in ("point0", "anchor", "stiffness", "damping", "lengths"):
        require_finite(f"Cables.{name}", getattr(bodies.cables, name))
    if _concrete(bodies.ramp_time) and np.any(np.asarray(bodies.ramp_time) < 0):
        raise ValueError(f"Bodies.ramp_time must be >= 0 [s]; got {np.asarray(bodies.ramp_time).tolist()}")
    body = np.asarray(walls.body)
    if body.size and (body.min() < -1 or body.max() >= bodies.n):
        raise ValueError(f"{type(walls).__name__}.body must be -1 (fixed) or in [0, {bodies.n}) (the number of Bodies); "
                         f"got {body.min()}..{body.max()}")
    if isinstance(walls, Planes) and body.size and _concrete(bodies.omega):
        turning = np.append(np.asarray(bodies.omega) != 0, False)[np.where(body >= 0, body, bodies.n)]
        flat = turning & ~np.asarray(walls.bounded)
        if flat.any():
            i = int(np.argmax(flat))
            raise ValueError(f"Planes: plane {i} is infinite and on body {int(body[i])}, which turns (omega "
                             f"{float(np.asarray(bodies.omega)[body[i]]):g} rad/s): only triangles turn; build that wall "
                             "of triangles (dj.make_triangles, walls.planes.box_triangles) or give the body omega = 0")
    validate_cables(bodies, walls)


def validate_cables(bodies, walls, tolerance: float = 0.05) -> None:
    """Each cable pulls a body that exists, from a point on it: inside the bounding box of the
    body's segments at t = 0, grown by ``tolerance`` of its diagonal (a body without segments
    takes any point)."""
    c = bodies.cables
    if c.n == 0 or not _concrete(c.point0):
        return
    body, point = np.asarray(c.body), np.asarray(c.point0, np.float64)
    if body.min() < 0 or body.max() >= bodies.n:
        raise ValueError(f"Cables.body must be in [0, {bodies.n}) (the number of Bodies); got {body.tolist()}")
    seg_body = np.asarray(walls.body)
    ends = np.concatenate([np.asarray(walls.a0, np.float64), np.asarray(walls.b0, np.float64)])
    for i in range(c.n):
        mine = np.concatenate([seg_body, seg_body]) == body[i]
        if not mine.any():
            continue
        lo, hi = ends[mine].min(axis=0), ends[mine].max(axis=0)
        grow = tolerance * np.linalg.norm(hi - lo)
        if np.any(point[i] < lo - grow) or np.any(point[i] > hi + grow):
            raise ValueError(
                f"Cables.point0: cable {i} is attached at {point[i].tolist()}, outside body {body[i]} (its segments span "
                f"{lo.round(4).tolist()}..{hi.round(4).tolist()} at t = 0); attach it to a point of the body")


def validate_wall_overlap(particles, walls, max_overlap: float = 0.05) -> None:
    """No active particle may overlap a wall segment (fixed or on a body: the segments are
    given at t = 0) by more than ``max_overlap`` of its radius, the tolerance between particles."""
    if walls.n == 0 or not np.isfinite(max_overlap):
        return
    worst, i, seg = max_initial_wall_overlap(particles, walls)
    if worst > max_overlap and isinstance(walls, Planes):
        from .walls.planes import triangle_vertices

        what = (f"triangle {seg} (vertices {np.round(triangle_vertices(walls)[seg], 12).tolist()})"
                if bool(np.asarray(walls.bounded)[seg]) else
                f"plane {seg} (through {np.asarray(walls.point)[seg].tolist()}, normal {np.asarray(walls.normal)[seg].tolist()})")
        raise ValueError(
            f"Particles.pos: sphere {i} at {np.asarray(particles.pos)[i].tolist()} overlaps {what} by {worst:.3g} "
            f"of its radius, more than max_overlap={max_overlap}; move the sphere or the wall, or raise max_overlap")
    if worst > max_overlap:
        raise ValueError(
            f"Particles.pos: particle {i} at {np.asarray(particles.pos)[i].tolist()} overlaps wall segment {seg} "
            f"({np.asarray(walls.a)[seg].tolist()} -> {np.asarray(walls.b)[seg].tolist()}) by {worst:.3g} of its "
            f"radius, more than max_overlap={max_overlap}; move the particle or the wall, or raise max_overlap")


def validate_all(particles, walls, params, config, allow_large_dt=False, max_overlap=0.05, bodies=None) -> None:
    validate_config(config)
    validate_params(params, config)
    get_model(config.contact_model).history_shape_for(config.dim)  # the model has a form in this dimension
    if np.shape(params.gravity) != (config.dim,):
        raise ValueError(f"{type(params).__name__}.gravity has shape {np.shape(params.gravity)}, but the domain is "
                         f"{config.dim}-D: give gravity as {config.dim} components")
    validate_walls(walls, params)
    if (particles.shape == "sphere") != isinstance(walls, Planes):
        raise ValueError(f"Particles.shape={particles.shape!r} with {type(walls).__name__}: spheres take Planes "
                         "(dem_jax.walls.planes), discs and super-ellipses take Walls")
    if bodies is not None and bodies.n and bodies.dim != config.dim:
        raise ValueError(f"Bodies are {bodies.dim}-D (ref0 {tuple(bodies.ref0.shape)}) but the domain is {config.dim}-D: "
                         f"give each body's ref0, vel, axis ... with {config.dim} components")
    validate_bodies(bodies, walls)
    validate_particles(particles, config, params, max_overlap=max_overlap)
    validate_wall_overlap(particles, walls, max_overlap)
    validate_timestep(particles, params, config, allow_large_dt=allow_large_dt)
