"""Boundary objects built from segments: polylines with arcs, circles, drums with lifter bars.

Each builder returns :class:`dem_jax.state.Walls` (join several with ``join_walls``). The
segments of one builder share ``material`` and ``body``; consecutive segments share end
points exactly, so they are joined (a particle crossing a joint feels one contact,
dem_jax.walls.segments). Angles in radians, lengths in metres, counter-clockwise positive.
"""

from __future__ import annotations

import math

import numpy as np

from ..state import Walls, make_walls
from . import segments


def _point(center, radius, angle):
    return np.asarray(center, np.float64) + radius * np.array([math.cos(angle), math.sin(angle)])


def polyline(points, bulge=0.0, closed: bool = False, material=0, body=-1, dtype=None) -> Walls:
    """Segments through ``points`` (P, 2) [m], in order; ``closed`` adds the segment back to
    the first point. ``bulge`` (scalar or one per segment) curves segment i from point i to
    point i+1 into an arc (tan of a quarter of its included angle, counter-clockwise positive)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    ends = np.concatenate([pts[1:], pts[:1]]) if closed else pts[1:]
    starts = pts[: len(ends)]
    if len(ends) == 0:
        raise ValueError("polyline needs at least 2 points")
    return make_walls(starts, ends, material=material, body=body, bulge=np.broadcast_to(bulge, (len(ends),)), dtype=dtype)


def arc(center, radius: float, start: float, sweep: float, n: int = 1, material=0, body=-1, dtype=None) -> Walls:
    """A circular arc of ``radius`` about ``center`` from angle ``start`` over ``sweep``
    (negative: clockwise), as ``n`` joined arc segments (each must sweep less than 2 pi)."""
    if not radius > 0:
        raise ValueError(f"arc: radius must be > 0 [m]; got {radius}")
    if n < 1 or abs(sweep) / n >= 2 * math.pi or sweep == 0:
        raise ValueError(f"arc: each of the n={n} pieces must sweep 0 < |angle| < 2 pi; got sweep {sweep}")
    angles = start + sweep * np.arange(n + 1) / n
    pts = np.stack([_point(center, radius, t) for t in angles])
    return polyline(pts, bulge=math.tan(sweep / n / 4), material=material, body=body, dtype=dtype)


def circle(center, radius: float, n: int = 2, material=0, body=-1, dtype=None) -> Walls:
    """A full circle (a drum shell seen from inside, a disc obstacle from outside) of ``n`` >= 2
    joined arcs, the first starting at the bottom (angle -pi/2)."""
    if n < 2:
        raise ValueError(f"circle: a full circle needs n >= 2 arcs; got {n}")
    angles = -0.5 * math.pi + 2 * math.pi * np.arange(n) / n
    pts = np.stack([_point(center, radius, t) for t in angles])
    return polyline(pts, bulge=math.tan(2 * math.pi / n / 4), closed=True, material=material, body=body, dtype=dtype)


def drum(center, radius: float, lifters: int = 0, lifter_height: float = 0.0, lifter_width: float = 0.0,
         first_lifter: float = -0.5 * math.pi, arcs_between: int = 1, material=0, body=-1, dtype=None) -> Walls:
    """A drum (mill or tumbler shell) of ``radius`` with ``lifters`` equally spaced bars.

    Each bar is a rectangle of ``lifter_width`` (along the shell) standing ``lifter_height``
    into the drum, centred at angle first_lifter + 2 pi k / lifters, with sides parallel to
    its radius; the shell between bars is ``arcs_between`` arcs. One closed, joined outline.
    Without lifters the shell is a circle of ``max(2, arcs_between)`` arcs.
    """
    if lifters == 0:
        return circle(center, radius, n=max(2, arcs_between), material=material, body=body, dtype=dtype)
    if not (0 < lifter_height < radius and 0 < lifter_width < 2 * radius * math.sin(math.pi / lifters)):
        raise ValueError(
            f"drum: lifter_height ({lifter_height}) must be in (0, radius) and lifter_width ({lifter_width}) "
            f"less than the spacing between {lifters} lifters on radius {radius}"
        )
    half = math.asin(0.5 * lifter_width / radius)
    gap = 2 * math.pi / lifters - 2 * half
    pts, bulges = [], []
    for k in range(lifters):
        phi = first_lifter + 2 * math.pi * k / lifters
        inward = -np.array([math.cos(phi), math.sin(phi)]) * lifter_height
        p1, p4 = _point(center, radius, phi - half), _point(center, radius, phi + half)
        pts += [p1, p1 + inward, p4 + inward, p4]
        bulges += [0.0, 0.0, 0.0]
        for j in range(1, arcs_between):  # the shell up to the next bar
            pts.append(_point(center, radius, phi + half + gap * j / arcs_between))
        bulges += [math.tan(gap / arcs_between / 4)] * arcs_between
    return polyline(np.stack(pts), bulge=np.asarray(bulges), closed=True, material=material, body=body, dtype=dtype)


def outline(walls: Walls, points_per_arc: int = 16) -> np.ndarray:
    """The polygon (P, 2) [m] traced by a chain of segments in order (each segment's start,
    and ``points_per_arc`` points along each arc), for filling the region inside an object:
    ``fill_polygon(key, outline(shapes.circle(c, R, n=8)), groups, ...)``. The chain must be
    in order, each segment starting where the last one ended (as the builders make them)."""
    a, b = np.asarray(walls.a0, np.float64), np.asarray(walls.b0, np.float64)
    bulge = np.asarray(walls.bulge, np.float64)
    if walls.n < 2 or not np.allclose(a[1:], b[:-1], rtol=0, atol=1e-9 * max(1.0, np.abs(a).max())):
        raise ValueError("outline: walls must be a chain of >= 2 segments, each starting where the previous ends")
    pts = []
    for i in range(walls.n):
        if bulge[i] == 0:
            pts.append(a[i][None])
            continue
        cx, cy, _ = segments.arc_center_radius(a[i, 0], a[i, 1], b[i, 0], b[i, 1], bulge[i])
        c = np.array([float(cx), float(cy)])
        start = np.arctan2(*(a[i] - c)[::-1])
        t = start + 4 * np.arctan(bulge[i]) * np.arange(points_per_arc) / points_per_arc
        pts.append(c + np.linalg.norm(a[i] - c) * np.stack([np.cos(t), np.sin(t)], axis=1))
    return np.concatenate(pts)
