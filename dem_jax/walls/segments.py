"""Wall segment geometry: straight lines and circular arcs, closest points, joint rules.

A segment runs from a to b. Its ``bulge`` says how it curves (the DXF convention):
bulge = tan(theta / 4) for an arc of included angle theta swept counter-clockwise from a to
b (negative: clockwise); bulge = 0 is the straight line. |bulge| = 1 is a half circle, so
|bulge| < 1 is a minor arc, > 1 a major arc; a full circle is two arcs. The bulge is
unchanged by rigid motion, so a body moves an arc by moving its end points.

For a chord e = b - a of length L and bulge beta (seed, section 2: "segments that are
lines, circular segments or discs"):
  radius R = L (1 + beta^2) / (4 |beta|),
  centre c = (a + b) / 2 + perp(e) (1 - beta^2) / (4 beta),  perp(e) = (-e_y, e_x);
the arc is the part of that circle on the right of the chord line a -> b for beta > 0
(left for beta < 0): cross(e, q - a) * beta < 0 for a point q strictly inside the arc.

Contact with a segment is two-sided (a drum shell from inside, a disc obstacle from outside).
The closest point q of a segment to a particle centre p is an interior point of the segment
(feature 0) or one of its end points (feature 1: a, 2: b). Where two segments of one object
share an end point (a joint of a polyline), a particle near the joint could see both; the
rule in :func:`joint_shadowed` keeps exactly one contact there.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

INTERIOR, END_A, END_B = 0, 1, 2


def arc_center_radius(ax, ay, bx, by, bulge):
    """Centre (cx, cy) and radius R [m] of the circle through a, b with this bulge (nonzero;
    broadcasting)."""
    ex, ey = bx - ax, by - ay
    k = (1.0 - bulge * bulge) / (4.0 * bulge)
    cx = 0.5 * (ax + bx) - ey * k
    cy = 0.5 * (ay + by) + ex * k
    radius = (ex * ex + ey * ey) ** 0.5 * (1.0 + bulge * bulge) / (4.0 * abs(bulge))  # numpy or jax
    return cx, cy, radius


def closest_point(px, py, ax, ay, bx, by, bulge, xp=jnp):
    """Closest point of segment a-b (line or arc) to p, with broadcasting.

    Returns (qx, qy, feature): feature is INTERIOR, END_A or END_B (int32). A projection that
    lands within a round-off band (64 machine epsilons of the chord) of an end point counts as
    that end point: two segments meeting at a joint then agree that a particle over the joint
    touches the shared point, where round-off could otherwise put it inside both.
    ``xp``: the array module, ``jax.numpy`` (traced, differentiable) or ``numpy`` (the host's
    door checks: no programs to compile).
    """
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    band = 64 * xp.finfo(xp.result_type(px, ax, float)).eps
    # straight line: clamp the projection parameter
    s = ((px - ax) * ex + (py - ay) * ey) / l2
    line_feature = xp.where(s <= band, END_A, xp.where(s >= 1 - band, END_B, INTERIOR))
    s = xp.clip(s, 0.0, 1.0)
    lx, ly = ax + s * ex, ay + s * ey
    # arc: radial projection onto the circle, kept when it lies on the arc's side of the chord
    is_arc = bulge != 0
    beta = xp.where(is_arc, bulge, 1.0)  # double where: finite gradients for straight segments
    cx, cy, radius = arc_center_radius(ax, ay, bx, by, beta)
    dx, dy = px - cx, py - cy
    d2 = dx * dx + dy * dy
    ok = d2 > 0
    d = xp.sqrt(xp.where(ok, d2, 1.0))
    ux, uy = xp.where(ok, dx / d, 1.0), xp.where(ok, dy / d, 0.0)
    rx, ry = cx + radius * ux, cy + radius * uy
    off_ends = xp.minimum((rx - ax) ** 2 + (ry - ay) ** 2, (rx - bx) ** 2 + (ry - by) ** 2) > band * band * l2
    on_arc = ((ex * (ry - ay) - ey * (rx - ax)) * beta < 0) & off_ends
    near_a = (px - ax) ** 2 + (py - ay) ** 2 <= (px - bx) ** 2 + (py - by) ** 2
    arc_x = xp.where(on_arc, rx, xp.where(near_a, ax, bx))
    arc_y = xp.where(on_arc, ry, xp.where(near_a, ay, by))
    arc_feature = xp.where(on_arc, INTERIOR, xp.where(near_a, END_A, END_B))
    qx = xp.where(is_arc, arc_x, lx)
    qy = xp.where(is_arc, arc_y, ly)
    feature = xp.where(is_arc, arc_feature, line_feature).astype(xp.int32)
    return qx, qy, feature


def closest_on_walls(px, py, walls, seg):
    """:func:`closest_point` of p to segments ``seg`` (an index array) of ``walls``."""
    return closest_point(px, py, walls.a[seg, 0], walls.a[seg, 1], walls.b[seg, 0], walls.b[seg, 1], walls.bulge[seg])


def wall_pair_points(pos, walls, pid, sid):
    """Geometry of the particle-wall pair slots (pid, sid): (Mw,) each.

    Returns (p, seg, px, py, qx, qy, live): clamped particle and segment indices, the particle
    centre, its closest point on the segment, and ``live`` = a real slot whose contact is not
    handed to a joined segment (:func:`joint_shadowed`).
    """
    n, s = pos.shape[0], walls.n
    p = jnp.minimum(pid, n - 1)
    seg = jnp.minimum(sid, s - 1)
    px, py = pos[p, 0], pos[p, 1]
    qx, qy, feature = closest_on_walls(px, py, walls, seg)
    live = (sid < s) & ~joint_shadowed(px, py, walls, seg, feature)
    return p, seg, px, py, qx, qy, live


def joint_shadowed(px, py, walls, seg, feature):
    """True where the contact of p with segment ``seg`` at an end point is handed to the
    segment joined there (so a joint is counted once, never twice and never not at all).

    Rule: a contact at a joined end point is dropped when the particle's closest point on the
    joined segment k is interior to k (k is nearer, or equally near, and takes the contact), or
    when k's closest point is the same joint and k has the lower index (a tie at a convex
    corner). Contacts with interior points, and at free ends, are always kept.
    """
    end = jnp.clip(feature - 1, 0, 1)
    k = walls.joint[seg, end]
    joined = (feature != INTERIOR) & (k >= 0)
    kk = jnp.maximum(k, 0)
    _, _, k_feature = closest_on_walls(px, py, walls, kk)
    same_joint = k_feature == walls.joint_end[seg, end]
    return joined & ((k_feature == INTERIOR) | (same_joint & (kk < seg)))


def find_joints(a, b, body, tol: float = 1e-9):
    """Host: for each end point of each segment, the segment of the same body sharing it.

    a, b: (S, 2) end points; body: (S,) int. Returns joint (S, 2) int32 (segment index, -1
    for a free end; column 0 for end a, 1 for end b), joint_end (S, 2) int32 (which end of the
    joined segment: END_A or END_B), and a, b with the shared points made bitwise equal. Ends
    closer than ``tol`` times the largest coordinate scale are shared.
    """
    a, b = np.array(a, np.float64).reshape(-1, 2), np.array(b, np.float64).reshape(-1, 2)
    s = a.shape[0]
    joint = np.full((s, 2), -1, np.int32)
    joint_end = np.full((s, 2), END_A, np.int32)
    if s < 2:
        return joint, joint_end, a, b
    ends = np.concatenate([a, b])  # end e of segment i is row e * S + i
    owner = np.concatenate([np.arange(s), np.arange(s)])
    which = np.repeat([0, 1], s)
    bodies = np.concatenate([body, body])
    scale = max(1.0, float(np.max(np.abs(ends)))) if ends.size else 1.0
    dist = np.linalg.norm(ends[:, None] - ends[None], axis=-1)
    close = (dist <= tol * scale) & (owner[:, None] != owner[None]) & (bodies[:, None] == bodies[None])
    for row in range(2 * s):
        partners = np.flatnonzero(close[row])
        if partners.size:
            other = partners[0]
            joint[owner[row], which[row]] = owner[other]
            joint_end[owner[row], which[row]] = END_A + which[other]
            later = partners[partners > row]
            ends[later] = ends[row]
    return joint, joint_end, ends[:s], ends[s:]
