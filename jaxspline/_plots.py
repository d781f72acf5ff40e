"""Figures (matplotlib, no pyplot state): the demo's figures and ``plot_spline`` of the
command line's ``--plot``. matplotlib is an optional extra (``jaxspline[plot]``)."""

from __future__ import annotations

import numpy as np

from ._sampling import sample_spline

__all__ = ["plot_spline", "draw_box", "new_figure", "save_figure", "DPI"]

DPI = 80


def _matplotlib(hint: str = "or run the demo with --no-plots"):
    """(Figure class, FigureCanvasAgg), or a clear ImportError."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError(
            f"the figures need matplotlib: pip install 'jaxspline[plot]' ({hint})"
        ) from None
    return Figure, FigureCanvasAgg


def new_figure(width: float, height: float):
    """A matplotlib Figure on an Agg canvas (no pyplot state)."""
    figure_cls, canvas_cls = _matplotlib()
    fig = figure_cls(figsize=(width, height), dpi=DPI, layout="constrained")
    canvas_cls(fig)
    return fig


def save_figure(fig, path) -> None:
    """Write ``fig`` as PNG to ``path`` atomically."""
    from ._io import atomic_write

    with atomic_write(path, binary=True) as f:
        fig.savefig(f, format="png", dpi=DPI)


_BOX = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
_FACE_COLORS = ["#4c72b0", "#4c72b0", "#dd8452", "#dd8452", "#55a868", "#55a868"]


def draw_box(ax, rotation, position, size=(0.8, 0.4, 0.2), alpha=0.85):
    """Draw a box with half-sizes ``size`` at the pose (rotation (3, 3), position (3,)) on a
    3D axis; opposite faces share a colour, so the orientation is visible."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    corners = (_BOX * np.asarray(size)) @ np.asarray(rotation).T + np.asarray(position)
    polys = [corners[f] for f in _FACES]
    ax.add_collection3d(
        Poly3DCollection(
            polys, facecolors=_FACE_COLORS, edgecolors="k", linewidths=0.4, alpha=alpha
        )
    )


def _equal_3d(ax, points, pad=1.0):
    points = np.asarray(points).reshape(-1, 3)
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    # no axis thinner than a quarter of the widest one (a planar curve stays visible)
    grow = np.maximum(0.25 * np.max(hi - lo) - (hi - lo), 0.0) / 2
    lo, hi = lo - grow, hi + grow
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)


def _flat_norm(tree) -> np.ndarray:
    import jax

    leaves = [np.asarray(x).reshape(np.asarray(x).shape[0], -1) for x in jax.tree.leaves(tree)]
    return np.linalg.norm(np.concatenate(leaves, axis=1), axis=1)


def plot_spline(path, splines, frames=None, num: int = 400) -> None:
    """Draw one or more splines (``[(label, spline), ...]``, same manifold) to a PNG.

    Left: the path (R^2 in the plane; R^3, S^2, the translation of SE(3) or of a product's
    R^2/R^3 factor in 3D; otherwise the point coordinates against t). Right: the speed (the
    norm of the velocity in tangent coordinates) against t, knots marked.
    """

    from .manifolds import Euclidean, Product, Sphere

    man = splines[0][1].manifold

    def position(points):
        """(N, 2|3) positions to draw, or None."""
        if isinstance(man, Euclidean) and man.d in (2, 3):
            return np.asarray(points)
        if isinstance(man, Sphere) and man.d == 2:
            return np.asarray(points)
        if type(man).__name__ == "SE3":
            return np.asarray(points)[:, :3, 3]
        if isinstance(man, Product):
            for f, p in zip(man.factors, points, strict=True):
                if isinstance(f, Euclidean) and f.d in (2, 3):
                    return np.asarray(p)
        return None

    fig = new_figure(9.0, 3.8)
    curves = []
    for label, spline in splines:
        t = np.linspace(float(spline.times[0]), float(spline.times[-1]), num)
        t_all = np.concatenate([np.asarray(spline.times), t])
        pts, (vel,) = sample_spline(spline, t_all, 1, progress=False)
        curves.append((label, spline, t, pts, vel))
    n_knots = len(splines[0][1].times)
    probe = position(curves[0][3])
    if probe is not None and probe.shape[1] == 3:
        ax = fig.add_subplot(1, 2, 1, projection="3d")
    else:
        ax = fig.add_subplot(1, 2, 1)
    ax2 = fig.add_subplot(1, 2, 2)
    drawn = []
    for label, spline, t, pts, vel in curves:
        pos = position(pts)
        if pos is not None:
            ax.plot(*pos[n_knots:].T, label=label)
            ax.plot(*pos[:n_knots].T, "o", color="k", ms=3)
            drawn.append(pos)
        else:
            from ._io import flatten

            flat = flatten(pts)[n_knots:]
            for c in range(flat.shape[1]):
                ax.plot(t, flat[:, c], lw=1.0, label=label if c == 0 else None)
            ax.set_xlabel("t")
            ax.set_ylabel("point coordinates")
        speed = _flat_norm(vel)[n_knots:]
        ax2.plot(t, speed, label=label)
        for tk in np.asarray(spline.times):
            ax2.axvline(tk, color="0.85", lw=0.8, zorder=0)
    if drawn and drawn[0].shape[1] == 3:
        _equal_3d(ax, np.concatenate(drawn), pad=0.1)
    elif drawn:
        ax.set_aspect("equal", adjustable="datalim")
    name = frames.name if frames is not None else repr(man)
    ax.set_title(f"{name}: path", fontsize=9)
    ax2.set_title("speed (norm of the velocity in tangent coordinates)", fontsize=9)
    ax2.set_xlabel("t")
    ax2.grid(alpha=0.3)
    if len(splines) > 1:
        ax.legend(fontsize=7)
        ax2.legend(fontsize=7)
    save_figure(fig, path)
