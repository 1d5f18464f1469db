"""Figures (matplotlib, Agg): every experiment and the CLI draw through these functions.

Each ``plot_*`` takes plain numpy data and returns a Figure; :func:`save` writes it
atomically (temporary name, then rename).
"""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save(fig, path, dpi: int = 120) -> None:
    from .io.files import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
    _plt().close(fig)


def plot_fit(x, y_ref, sigma_ref, curves: dict, title: str = "", xlabel: str = "normal force N [N]",
             ylabels=("effective friction  nu = shear / normal",)):
    """A reference against model curves, one panel per outcome: y_ref and sigma_ref (R, O)
    or (R,) at the conditions x (R,) with error bars, curves {label: (y, sem or None)} of the
    same shape; ylabels (O,)."""
    plt = _plt()
    y_ref = np.asarray(y_ref, float).reshape(len(x), -1)
    sigma_ref = np.asarray(sigma_ref, float).reshape(y_ref.shape)
    n = y_ref.shape[1]
    fig, axes = plt.subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    for o, ax in enumerate(axes[0]):
        ax.errorbar(x, y_ref[:, o], yerr=sigma_ref[:, o], fmt="ko", capsize=4, label="reference")
        for label, (y, sem) in curves.items():
            y = np.asarray(y, float).reshape(y_ref.shape)[:, o]
            sem = None if sem is None else np.asarray(sem, float).reshape(y_ref.shape)[:, o]
            ax.errorbar(np.asarray(x) * 1.0, y, yerr=sem, fmt="s--", capsize=3, label=label, alpha=0.85)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabels[o])
        ax.set_title(title)
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_convergence(histories: list, names):
    """Loss and each parameter against iteration, one line per start.
    histories: [{"loss": (I,), "params": (I, P), "label": str}]."""
    plt = _plt()
    fig, axes = plt.subplots(1, 1 + len(names), figsize=(4.2 * (1 + len(names)), 3.6))
    for h in histories:
        it = np.arange(len(h["loss"]))
        axes[0].semilogy(it, h["loss"], "o-", label=h["label"])
        for j, name in enumerate(names):
            axes[1 + j].plot(it, np.asarray(h["params"])[:, j], "o-", label=h["label"])
    axes[0].set_xlabel("iteration")
    axes[0].set_ylabel("loss (chi^2 / 2)")
    for j, name in enumerate(names):
        axes[1 + j].set_xlabel("iteration")
        axes[1 + j].set_ylabel(name)
    axes[0].legend()
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def running_mean(x, k: int):
    """The mean of each value of x (1-D) and its k - 1 neighbours; near the ends, of the
    neighbours there are (no padding with zeros)."""
    window = np.ones(k)
    return np.convolve(x, window, mode="same") / np.convolve(np.ones(len(x)), window, mode="same")


def plot_shear_trace(displacement, shear, normal, stage_edges=None, load=None, title: str = ""):
    """Seed Figure 25: shear force and normal force [N] against chamber displacement [mm]
    (raw, thin, and smoothed); ``load``: the applied normal force, dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(displacement, shear, lw=0.4, color="tab:red", alpha=0.4)
    k = max(1, len(shear) // 200)
    ax.plot(displacement, running_mean(shear, k), color="tab:red", label="shear force")
    ax.plot(displacement, running_mean(normal, k), color="tab:blue", label="normal force")
    if load is not None:
        ax.plot(displacement, load, "--", color="tab:blue", lw=0.8, label="applied load")
    for e in stage_edges if stage_edges is not None else ():
        ax.axvline(e, color="0.7", lw=0.6)
    ax.set_xlabel("chamber displacement [mm]")
    ax.set_ylabel("force [N]")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def plot_power_speed(speeds, curves: dict, torque: dict = None, seed_points: dict = None, title: str = ""):
    """Seed Figures 5b / 6a: mill power [W/m] (and torque [N m/m]) against speed [% of
    critical]. curves / torque: {label: (mean (S,), sem (S,) or None)}; seed_points: {label:
    (speeds, values)} drawn as black markers."""
    plt = _plt()
    n = 2 if torque else 1
    fig, axes = plt.subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    pct = 100 * np.asarray(speeds)
    for label, (mean, sem) in curves.items():
        axes[0, 0].errorbar(pct, np.asarray(mean) / 1e3, yerr=None if sem is None else np.asarray(sem) / 1e3,
                            fmt="o-", capsize=3, label=label)
    for label, (x, y) in (seed_points or {}).items():
        axes[0, 0].plot(100 * np.asarray(x), np.asarray(y) / 1e3, "k*", ms=11, label=label)
    axes[0, 0].set_ylabel("power draw [kW per m of mill length]")
    for label, (mean, sem) in (torque or {}).items():
        axes[0, 1].errorbar(pct, np.asarray(mean) / 1e3, yerr=None if sem is None else np.asarray(sem) / 1e3,
                            fmt="s-", capsize=3, label=label)
    if torque:
        axes[0, 1].set_ylabel("torque [kN m per m]")
    for a in axes[0]:
        a.set_xlabel("mill speed N [% of critical]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_series(t, series: dict, xlabel: str = "time", ylabel: str = "", title: str = ""):
    """Time series {label: (T,)} against t on one axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, y in series.items():
        ax.plot(t, y, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def plot_lines(t, speed, rate, labels, title: str = ""):
    """Flow through sample lines: (a) the mean downward speed [m/s] and (b) the mass flow rate
    [kg/s per m] through each line, (W, L) against the window times t (W,) [s]; one label per
    line."""
    plt = _plt()
    fig, (ax_v, ax_m) = plt.subplots(1, 2, figsize=(11, 4))
    for line, label in enumerate(labels):
        ax_v.plot(t, speed[:, line], label=label)
        ax_m.plot(t, rate[:, line], label=label)
    ax_v.set(xlabel="t [s]", ylabel="mean downward speed [m/s]", title="(a) velocity through the lines")
    ax_m.set(xlabel="t [s]", ylabel="mass flow rate [kg/s per m]", title="(b) mass flow rate through the lines")
    for ax in (ax_v, ax_m):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def wall_polylines(a, b, bulge, points_per_arc: int = 24):
    """[(P, 2) points] one per segment: straight segments as their ends, arcs sampled."""
    from .walls.segments import arc_center_radius

    out = []
    for ai, bi, beta in zip(np.asarray(a, float), np.asarray(b, float), np.asarray(bulge, float)):
        if beta == 0:
            out.append(np.stack([ai, bi]))
            continue
        cx, cy, r = (float(v) for v in arc_center_radius(ai[0], ai[1], bi[0], bi[1], beta))
        start = np.arctan2(ai[1] - cy, ai[0] - cx)
        t = start + 4 * np.arctan(beta) * np.linspace(0, 1, points_per_arc)
        out.append(np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1))
    return out


def outlines(pos, semi_axes, sharpness, angle, points: int = 48) -> np.ndarray:
    """(N, points, 2) [m] the true outlines of super-ellipses (discs among them)."""
    from .particles.superellipse import boundary_points

    return np.stack([boundary_points(sa[0], sa[1], n, th, c, points)
                     for c, sa, n, th in zip(np.asarray(pos, float), np.asarray(semi_axes, float),
                                             np.asarray(sharpness, float), np.asarray(angle, float))])


def frame_shapes(trajectory: dict, k: int):
    """The ``shapes`` argument of :func:`plot_snapshot` for frame ``k`` of a trajectory
    (:func:`dem_jax.io.trajectory.read_trajectory`): None for discs."""
    if trajectory.get("shape", "disc") == "disc" or "orientation" not in trajectory:
        return None
    return trajectory["semi_axes"], trajectory["sharpness"], trajectory["orientation"][k]


def plot_snapshot(pos, radius, color=None, walls=None, active=None, label: str = "", title: str = "", cmap="viridis",
                  shapes=None, ax=None):
    """Particles drawn at true size, coloured by ``color`` (N,) (a material index, a speed, a
    force...; default one colour), with wall segments ``walls`` (a Walls, or the arrays (a, b,
    bulge)). Discs by default; ``shapes`` = (semi_axes (N, 2), sharpness (N,), angle (N,))
    draws each particle's true outline (``shapes=(p.semi_axes, p.sharpness, p.angle)``).
    ``ax``: draw into these axes (default a new figure)."""
    from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection

    plt = _plt()
    pos, radius = np.asarray(pos, float), np.asarray(radius, float)
    keep = np.ones(len(pos), bool) if active is None else np.asarray(active, bool)
    fig, ax = plt.subplots(figsize=(6, 6)) if ax is None else (ax.figure, ax)
    d = 2 * radius[keep]
    if shapes is None:
        discs = EllipseCollection(d, d, np.zeros_like(d), units="xy", offsets=pos[keep], offset_transform=ax.transData,
                                  cmap=cmap, edgecolors="k", linewidths=0.2)
    else:
        sa, n, th = (np.asarray(v, float)[keep] for v in shapes)
        discs = PolyCollection(outlines(pos[keep], sa, n, th), cmap=cmap, edgecolors="k", linewidths=0.2)
    if color is not None:
        discs.set_array(np.asarray(color, float)[keep])
        fig.colorbar(discs, ax=ax, label=label, shrink=0.8)
    else:
        discs.set_facecolor("tab:orange")
    ax.add_collection(discs)
    pts = pos[keep]
    lo, hi = pts.min(0) - radius.max(), pts.max(0) + radius.max()
    if walls is not None:
        lines = wall_polylines(*((walls.a, walls.b, walls.bulge) if hasattr(walls, "bulge") else walls))
        ax.add_collection(LineCollection(lines, colors="k", linewidths=1.2))
        allw = np.concatenate(lines)
        lo, hi = np.minimum(lo, allw.min(0)), np.maximum(hi, allw.max(0))
    pad = 0.03 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    return fig


def plot_section_3d(pos, radius, planes=None, color=None, label: str = "", title: str = "", along: int = 1):
    """3-D spheres seen along the axis ``along`` (default 1, y: the x-z plane), drawn at true
    size with the nearest on top, coloured by ``color`` (N,); with ``planes`` (triangles) the
    mesh's edges that lie in its nearest end plane along that axis (a drum's cross-section with
    its lifters)."""
    from .walls.planes import triangle_vertices

    pos, radius = np.asarray(pos, float), np.asarray(radius, float)
    shown = [a for a in range(3) if a != along]
    order = np.argsort(-pos[:, along])  # the farthest first, the nearest drawn last
    walls = None
    if planes is not None and bool(np.any(np.asarray(planes.bounded))):
        v = triangle_vertices(planes)[np.asarray(planes.bounded)]
        depth = v[..., along]
        end = np.isclose(depth, depth.min(), atol=1e-9 * max(1.0, float(np.abs(v).max())))
        ends = [(t, k) for t in range(len(v)) for k in range(3) if end[t, k] and end[t, (k + 1) % 3]]
        if ends:
            a = np.array([v[t, k][shown] for t, k in ends])
            b = np.array([v[t, (k + 1) % 3][shown] for t, k in ends])
            walls = (a, b, np.zeros(len(a)))
    fig = plot_snapshot(pos[order][:, shown], radius[order], None if color is None else np.asarray(color)[order],
                        walls, label=label, title=title)
    fig.axes[0].set_xlabel(f"{'xyz'[shown[0]]} [m]")
    fig.axes[0].set_ylabel(f"{'xyz'[shown[1]]} [m]")
    return fig


def plot_bands(x, bands: dict, xlabel: str = "", ylabel: str = "", title: str = ""):
    """Lines with shaded bands: bands = {label: (mean (X,), lo (X,), hi (X,))}."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.asarray(x, float)
    for label, (mean, lo, hi) in bands.items():
        ax.plot(x, mean, "o-", label=label)
        ax.fill_between(x, lo, hi, alpha=0.2)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def plot_member_scores(scores: dict, expected: float = 100.0, ylabel: str = "score", title: str = ""):
    """The seed's Figure 20a: each member's score (by member index) for each design in
    ``scores`` = {label: (M,)}, the expected value as a line, and each design's mean with its
    95 % Student-t interval as a band (NaN members are skipped)."""
    from .measure.stats import summarize

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (label, y) in enumerate(scores.items()):
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        s = summarize(y[ok])
        color = f"C{k}"
        ax.plot(np.flatnonzero(ok) + 1, y[ok], "o", color=color, ms=4,
                label=f"{label}: mean {s.mean:.1f} [{s.lo:.1f}, {s.hi:.1f}]")
        ax.axhline(s.mean, color=color, lw=1)
        ax.axhspan(s.lo, s.hi, color=color, alpha=0.15)
    ax.axhline(expected, color="k", lw=1, ls="--", label=f"perfect sampling ({expected:g})")
    ax.set_xlabel("member (particle set)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def plot_paired(a, b, labels=("A", "B"), expected: float = 100.0, title: str = ""):
    """The seed's Figure 20b: design B's score against design A's, member by member, with
    the 45 degree line (no difference) and the expected value on both axes."""
    plt = _plt()
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(a[ok], b[ok], "o", ms=4)
    lo = min(a[ok].min(), b[ok].min(), expected) - 1
    hi = max(a[ok].max(), b[ok].max(), expected) + 1
    ax.plot([lo, hi], [lo, hi], "k-", lw=1, label="45 degree line")
    ax.axvline(expected, color="0.5", ls="--", lw=0.8)
    ax.axhline(expected, color="0.5", ls="--", lw=0.8)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_aspect("equal")
    ax.set_xlabel(f"score, design {labels[0]}")
    ax.set_ylabel(f"score, design {labels[1]}")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def plot_parameter_paths(paths: dict, truth=None, names=("mu", "eps"), title: str = ""):
    """Optimiser paths in a two-parameter plane: paths = {label: (I, 2) values per
    iteration}; ``truth`` (2,) marked with a star and a +-0.03 box."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    for k, (label, p) in enumerate(paths.items()):
        p = np.asarray(p, float)
        ax.plot(p[:, 0], p[:, 1], "o-", color=f"C{k}", ms=4, label=label)
        ax.plot(p[0, 0], p[0, 1], "s", color=f"C{k}", ms=7)
    if truth is not None:
        ax.plot(truth[0], truth[1], "k*", ms=12, label="truth")
        ax.add_patch(plt.Rectangle((truth[0] - 0.03, truth[1] - 0.03), 0.06, 0.06, fill=False, ls="--", color="k"))
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


COLOR_LABELS = {"species": "material", "speed": "speed [m/s]", "force": "contact force [N]"}


def frame_color(trajectory: dict, k: int, kind: str) -> np.ndarray:
    """(N,) the colour values of frame k of a trajectory (dem_jax.io.trajectory.read_trajectory)
    by ``kind``: "species", "speed" (needs velocity) or "force" (needs force)."""
    need = {"speed": "velocity", "force": "force"}.get(kind)
    if kind not in COLOR_LABELS:
        raise ValueError(f"color must be one of {sorted(COLOR_LABELS)}; got {kind!r}")
    if need and need not in trajectory:
        raise ValueError(f"color {kind} needs the {need} field, which the trajectory lacks")
    if kind == "species":
        return np.asarray(trajectory["species"], float)
    return np.linalg.norm(trajectory[need][k], axis=1)


def _frame_walls(trajectory: dict, k: int):
    if "walls/a" not in trajectory:
        return None
    return trajectory["walls/a"][k], trajectory["walls/b"][k], trajectory["walls/bulge"]


def animate(trajectory: dict, path, color: str = "species", fps: int = 20, every: int = 1, title: str = "") -> str:
    """Write the frames of a trajectory (read_trajectory's dict) as an animation: MP4 through
    ffmpeg when ``path`` ends in .mp4 and ffmpeg is installed, else an animated GIF (Pillow,
    which matplotlib always has). An .mp4 asked for without ffmpeg is written as a .gif
    beside it, with a message saying so. Discs keep their true size; moving walls move.
    Returns the path written (atomically)."""
    import pathlib
    import warnings

    from matplotlib import animation

    from .io.files import atomic_path

    plt = _plt()
    path = pathlib.Path(path)
    if path.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"animate: {path} must end in .mp4 or .gif")
    if path.suffix.lower() == ".mp4" and not animation.writers.is_available("ffmpeg"):
        gif = path.with_suffix(".gif")
        warnings.warn(f"animate: ffmpeg is not installed, so {path} cannot be written; writing {gif} instead "
                      "(install ffmpeg for MP4)", stacklevel=2)
        path = gif
    pos = trajectory["position"]
    frames = list(range(0, pos.shape[0], max(1, int(every))))
    if not frames:
        raise ValueError("animate: the trajectory has no frames")
    # the view holds every frame
    act = np.asarray(trajectory["active"], bool)
    r_max = float(np.max(trajectory["radius"]))
    lo, hi = pos[:, act].min((0, 1)) - r_max, pos[:, act].max((0, 1)) + r_max
    if "walls/a" in trajectory:
        ends = np.concatenate([trajectory["walls/a"].reshape(-1, 2), trajectory["walls/b"].reshape(-1, 2)])
        lo, hi = np.minimum(lo, ends.min(0)), np.maximum(hi, ends.max(0))
    fig = plot_snapshot(pos[0], trajectory["radius"], frame_color(trajectory, 0, color), _frame_walls(trajectory, 0),
                        act, label=COLOR_LABELS[color], title=title, shapes=frame_shapes(trajectory, 0))
    ax = fig.axes[0]
    pad = 0.03 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    discs = ax.collections[0]
    lines = ax.collections[1] if len(ax.collections) > 1 else None
    values = [frame_color(trajectory, k, color)[act] for k in frames]
    discs.set_clim(min(v.min() for v in values), max(v.max() for v in values))

    def draw(i):
        k = frames[i]
        shapes = frame_shapes(trajectory, k)
        if shapes is None:
            discs.set_offsets(pos[k][act])
        else:
            discs.set_verts(outlines(pos[k][act], *(np.asarray(v)[act] for v in shapes)))
        discs.set_array(values[i])
        if lines is not None:
            lines.set_segments(wall_polylines(*_frame_walls(trajectory, k)))
        ax.set_title(f"{title} t = {trajectory['time'][k]:.4g} s".strip())
        return (discs,) if lines is None else (discs, lines)

    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    writer = animation.FFMpegWriter(fps=fps) if path.suffix.lower() == ".mp4" else animation.PillowWriter(fps=fps)
    try:
        with atomic_path(path) as tmp:
            media = tmp.with_suffix(path.suffix)  # the writers want the format's suffix
            try:
                anim.save(str(media), writer=writer)
                media.replace(tmp)
            finally:
                media.unlink(missing_ok=True)
    finally:
        plt.close(fig)
    return str(path)


def plot_curves(x, curves: dict, xlabel: str = "", ylabel: str = "", title: str = "", logx: bool = False,
                logy: bool = False):
    """Several curves over one x: curves = {label: (y, yerr or None, matplotlib fmt)}."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, (y, yerr, fmt) in curves.items():
        if yerr is None:
            ax.plot(x, y, fmt, label=label)
        else:
            ax.errorbar(x, y, yerr=yerr, fmt=fmt, label=label)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig


def plot_grid(values, lo, bin_size: float, label: str = "", title: str = "", walls=None):
    """A map of square bins (measure.collision_intensity, granular_temperature, ...):
    values (nx, ny) with bin (0, 0) at ``lo`` [m], optionally with wall segments over it."""
    from matplotlib.collections import LineCollection

    plt = _plt()
    v = np.asarray(values, float)
    nx, ny = v.shape
    x0, y0 = float(lo[0]), float(lo[1])
    fig, ax = plt.subplots(figsize=(6, 6 * ny / max(nx, 1) + 0.5))
    im = ax.imshow(v.T, origin="lower", extent=(x0, x0 + nx * bin_size, y0, y0 + ny * bin_size), cmap="magma",
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, label=label, shrink=0.8)
    if walls is not None:
        ax.add_collection(LineCollection(wall_polylines(*((walls.a, walls.b, walls.bulge) if hasattr(walls, "bulge")
                                                           else walls)), colors="w", linewidths=1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    return fig
