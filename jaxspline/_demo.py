"""``jaxspline demo``: the paper's three examples, a tuning example, figures and a checked summary.

* Fig. 1 (Section 3): a C^2 spline in the plane through four frames (points and velocities),
  with its left and right components (the data of the paper's figure are not given; these are
  ours).
* Fig. 2 (Section 4.1): the rigid-body motion between two frames on SO(3) x R^3, postures at
  time steps of 1/6, and the same frames on SE(3). The rotation parts of the paper's v_0, v_1
  are read as exponentials of the angular velocities: Rz(π/2) -> ω_0 = (0, 0, π/2) and
  Rx(3π/4) -> ω_1 = (3π/4, 0, 0).
* Fig. 3 (Section 4.2): the segment on S^2 with its boundary velocities, and the speed.
* Tuning: the interior velocities and knot times of a spline in R^3 tuned (L-BFGS) to minimise
  the acceleration energy ∫‖s̈‖² dt, the points staying interpolated.

Every example is checked: the interpolation conditions (points, velocities), the vanishing
(covariant) accelerations at the knots (eq. 11; Theorems 4.1-4.2 and the remarks after them),
C^2 continuity, the distance from the manifold along the curve, and the tuned energy. Each
check has a stated tolerance; :func:`run_demo` returns 1 if one fails.

The plotting helpers here use matplotlib's object-oriented API on an Agg canvas (no pyplot,
no global backend change); matplotlib is imported lazily (the ``plot`` extra).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time

import numpy as np

from ._plots import _equal_3d, _matplotlib, draw_box, new_figure, save_figure

__all__ = [
    "run_demo",
    "fig1_data",
    "fig2_data",
    "fig3_data",
    "tuning_data",
]


# --- data ----------------------------------------------------------------------------------------


def fig1_data():
    """Four frames in the plane (Fig. 1 style): times (4,), points (4, 2), velocities (4, 2)."""
    times = np.array([0.0, 1.0, 2.0, 3.0])
    points = np.array([[0.0, 0.0], [2.0, 2.0], [4.0, 0.5], [6.0, 2.5]])
    velocities = np.array([[1.0, 3.0], [2.5, 0.0], [2.0, -0.5], [2.0, 2.0]])
    return times, points, velocities


def fig2_data():
    """Fig. 2 on SO(3) x R^3: times (2,), points (R (2, 3, 3), x (2, 3)), velocities
    (ω (2, 3), ẋ (2, 3))."""
    r1 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    points = (np.stack([np.eye(3), r1]), np.array([[0.0, 0.0, 0.0], [10.0, -3.0, 0.0]]))
    velocities = (
        np.array([[0.0, 0.0, np.pi / 2], [3 * np.pi / 4, 0.0, 0.0]]),
        np.array([[3.0, 3.0, 0.0], [3.0, -3.0, 0.0]]),
    )
    return np.array([0.0, 1.0]), points, velocities


def fig2_se3_data():
    """The frames of :func:`fig2_data` on SE(3): homogeneous matrices (2, 4, 4) and spatial
    twists (ω, v) (2, 6) with v = ẋ − ω × x (so that the translation velocity is ẋ)."""
    times, (r, x), (w, xdot) = fig2_data()
    g = np.zeros((2, 4, 4))
    g[:, :3, :3], g[:, :3, 3], g[:, 3, 3] = r, x, 1.0
    twist = np.concatenate([w, xdot - np.cross(w, x)], axis=-1)
    return times, g, twist


def fig3_data():
    """Fig. 3 on S^2: times (2,), points (2, 3), velocities (2, 3)."""
    points = np.array([[1.0, 0.0, 0.0], [0.5, np.sqrt(3) / 2, 0.0]])
    velocities = np.array([[0.0, -0.8, 1.2], [-np.sqrt(3) / 4, 0.25, -1.0]])
    return np.array([0.0, 1.0]), points, velocities


def tuning_data():
    """Six frames in R^3 with zero velocities at uneven times (a deliberately poor start)."""
    times = np.array([0.0, 0.5, 1.0, 2.5, 3.0, 4.0])
    points = np.array(
        [
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.5],
            [2.0, 0.0, 1.0],
            [3.0, 1.5, 0.5],
            [4.0, 0.5, 0.0],
            [5.0, 1.0, 1.0],
        ]
    )
    return times, points, np.zeros_like(points)


# --- checks --------------------------------------------------------------------------------------


@dataclasses.dataclass
class Check:
    """One line of the summary: ``value <= tol`` passes (``value >= tol`` for a lower bound)."""

    section: str
    name: str
    value: float
    tol: float
    lower: bool = False

    @property
    def ok(self) -> bool:
        if not np.isfinite(self.value):
            return False
        return bool(self.value >= self.tol if self.lower else self.value <= self.tol)


def _max_abs(*pairs) -> float:
    out = 0.0
    for a, b in pairs:
        out = max(out, float(np.max(np.abs(np.asarray(a) - np.asarray(b)))))
    return out


def _tree_max(tree) -> float:
    import jax

    return max(float(np.max(np.abs(np.asarray(x)))) for x in jax.tree.leaves(tree))


def _continuity_jump(spline, order: int) -> float:
    """max_{interior knots, j <= order} |s^(j)(t_i^-) − s^(j)(t_i^+)| (R^d), exactly from the
    segment polynomials."""
    c = np.asarray(spline.segment_coefficients(real_time=True))  # (n-1, deg+1, d)
    h = np.diff(np.asarray(spline.times))
    deg = c.shape[1] - 1
    worst = 0.0
    for i in range(c.shape[0] - 1):
        for j in range(order + 1):
            left = sum(c[i, a] * math.perm(a, j) * h[i] ** (a - j) for a in range(j, deg + 1))
            right = c[i + 1, j] * math.factorial(j)
            worst = max(worst, float(np.max(np.abs(left - right))))
    return worst


def _fig1(path, spline, times, points, velocities, curve):
    import jax.numpy as jnp

    fig = new_figure(9.0, 4.2)
    ax_a, ax_b = fig.subplots(1, 2, sharex=True, sharey=True)
    for i in range(len(times) - 1):
        h = times[i + 1] - times[i]
        t = times[i] + h * np.linspace(0.0, 1.0 - 1e-9, 60)
        left, right = (np.asarray(x) for x in spline.components(jnp.asarray(t)))
        ax_a.plot(*left.T, "--", color="tab:blue", lw=1.2, label="left component l_i" * (i == 0))
        ax_a.plot(*right.T, "--", color="tab:red", lw=1.2, label="right component r_i" * (i == 0))
    ax_b.plot(*curve.T, color="k", lw=1.8, label="spline s (C^2, m = 2)")
    for ax in (ax_a, ax_b):
        ax.quiver(
            *points.T,
            *velocities.T,
            angles="xy",
            scale_units="xy",
            scale=2.5,
            color="tab:green",
            width=0.006,
            label="velocities (scaled 1/2.5)",
        )
        ax.plot(*points.T, "o", color="k", ms=5, label="points p_i")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2)
    ax_a.set_title("(a) boundary conditions, left and right components", fontsize=9)
    ax_b.set_title("(b) resulting spline", fontsize=9)
    save_figure(fig, path)


def _fig2(path, so3xr3, se3):
    """``so3xr3``: (rotations (N, 3, 3), positions (N, 3)) along the curve; ``se3``: (N, 4, 4);
    the first 7 entries are the postures at t = k/6."""
    fig = new_figure(10.0, 4.2)
    g = np.asarray(se3)
    panels = [
        ("SO(3) x R^3 (the paper's Fig. 2)", np.asarray(so3xr3[0]), np.asarray(so3xr3[1])),
        ("SE(3) (screw-motion geodesics)", g[:, :3, :3], g[:, :3, 3]),
    ]
    allpts = np.concatenate([panels[0][2], panels[1][2]])
    for k, (title, rots, xs) in enumerate(panels):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot(*xs[7:].T, color="0.4", lw=1.0)
        for r, x in zip(rots[:7], xs[:7], strict=True):
            draw_box(ax, r, x)
        _equal_3d(ax, allpts, pad=1.0)
        ax.view_init(elev=25, azim=-60)
        ax.set_title(title + ", postures at steps of 1/6", fontsize=9)
        for label, setter in (("x", ax.set_xlabel), ("y", ax.set_ylabel), ("z", ax.set_zlabel)):
            setter(label, fontsize=8)
        ax.tick_params(labelsize=6)
    save_figure(fig, path)


def _fig3(path, curve, points, velocities, speed_t, speed):
    fig = new_figure(9.0, 4.0)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 32), np.linspace(0, np.pi, 16))
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v), color="0.8", lw=0.4)
    ax.plot(*np.asarray(curve).T, color="k", lw=2.0, label="spline")
    ax.quiver(*points.T, *velocities.T, length=0.5, color="tab:green", label="velocities (x0.5)")
    ax.scatter(*points.T, color="tab:red", s=20, depthshade=False)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=30)
    ax.set_title("spline on S^2 with its boundary velocities", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_ticks([-1, 0, 1])
    ax.tick_params(labelsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(speed_t, speed, color="k")
    ax2.set_xlabel("t")
    ax2.set_ylabel("|ds/dt|")
    ax2.set_title("speed", fontsize=9)
    ax2.grid(alpha=0.3)
    save_figure(fig, path)


def _fig_tuning(path, before, after, history):
    import jax.numpy as jnp

    fig = new_figure(9.0, 3.8)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for spline, style, label in ((before, "--", "initial"), (after, "-", "tuned")):
        t = jnp.linspace(spline.times[0], spline.times[-1], 300)
        ax.plot(*np.asarray(spline(t)).T, style, label=label)
    pts = np.asarray(before.points)
    ax.scatter(*pts.T, color="k", s=12, depthshade=False)
    ax.legend(fontsize=7)
    ax.set_title("R^3: before and after tuning", fontsize=9)
    ax.tick_params(labelsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    loss = np.asarray(history.loss)
    ax2.semilogy(np.arange(loss.size), loss, color="k")
    ax2.set_xlabel("L-BFGS step")
    ax2.set_ylabel("∫|s''|² dt")
    ax2.set_title("acceleration energy (velocities and knot times free)", fontsize=9)
    ax2.grid(alpha=0.3)
    save_figure(fig, path)


def _jet_impl(spline, t, order):
    return tuple(spline.derivative(t, j) for j in range(order + 1))


_JET = []


def _euclidean_jet(spline, t, order):
    """[s, s', ..., s^(order)] at t in one jitted program (R^d)."""
    from ._compile import jit

    if not _JET:
        _JET.append(jit(_jet_impl, static_argnums=2))
    return [np.asarray(x) for x in _JET[0](spline, t, order)]


def _evaluate_impl(spline, t):
    import jax

    s = spline(t)
    return dict(
        point=s,
        velocity=spline.velocity(t),
        acceleration=spline.covariant_acceleration(t),
        off_manifold=jax.vmap(spline.manifold.point_error)(s),
    )


_EVALUATE = []


def evaluate(spline, t) -> dict:
    """Points, velocities and covariant accelerations (tangent coordinates) and the distance
    from the manifold at times ``t``, in ONE jitted program (numpy results): compiling the
    methods one by one costs about three times as long."""
    import jax

    from ._compile import jit

    if not _EVALUATE:
        _EVALUATE.append(jit(_evaluate_impl))
    out = _EVALUATE[0](spline, jax.numpy.asarray(t, dtype=spline.dtype))
    return jax.tree.map(np.asarray, out)


# --- the demo ------------------------------------------------------------------------------------


def run_demo(out_dir="out", plots: bool = True, stream=None) -> int:
    """Run the demo: write ``fig1_euclidean.png``, ``fig2_rigid_body.png``, ``fig3_sphere.png``
    and ``tuning.png`` to ``out_dir`` (unless ``plots=False``) and print the summary to
    ``stream`` (default stdout). Returns 0 if every check is within its tolerance, else 1.

    Enables float64 (``jax_enable_x64``): the tolerances are float64 accuracy claims.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from ._spline import interpolate
    from .manifolds import Euclidean, Product, Sphere

    out = stream if stream is not None else sys.stdout
    start = time.perf_counter()
    if plots:
        _matplotlib()  # fail early, before any computation, if matplotlib is missing
        os.makedirs(out_dir, exist_ok=True)
    checks: list[Check] = []
    written: list[str] = []
    notes: list[str] = []
    timings: dict[str, float] = {}
    clock = [time.perf_counter()]

    def lap(section):
        now = time.perf_counter()
        timings[section] = timings.get(section, 0.0) + now - clock[0]
        clock[0] = now
        # progress on stderr (the summary on stdout comes at the end)
        print(
            f"jaxspline: demo: {section.split('  ')[0]} done ({now - start:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    def emit(line=""):
        print(line, file=out, flush=True)

    emit("jaxspline demo: the examples of Jakubiak, Silva Leite & Rodrigues (2006), in float64")

    # --- Fig. 1 -----------------------------------------------------------------------------
    sec = "Fig. 1  R^2, C^2 spline through 4 frames (Section 3, Theorem 3.1)"
    times, points, velocities = fig1_data()
    s1 = interpolate(jnp.asarray(times), jnp.asarray(points), jnp.asarray(velocities), m=2)
    tq = np.linspace(times[0], times[-1], 400)
    d = _euclidean_jet(s1, jnp.asarray(np.concatenate([times, tq])), 3)
    n1 = len(times)
    checks += [
        Check(sec, "max |s(t_i) - p_i|", _max_abs((d[0][:n1], points)), 1e-12),
        Check(sec, "max |s'(t_i) - v_i|", _max_abs((d[1][:n1], velocities)), 1e-12),
        Check(sec, "max |s''(t_i)|  (eq. 11: 0 for k < j <= m)", _tree_max(d[2][:n1]), 1e-10),
        Check(sec, "max jump of s, s', s'' at interior knots (C^2)", _continuity_jump(s1, 2), 1e-9),
    ]
    notes.append(
        f"Fig. 1: max |s'''(t_i)| = {_tree_max(d[3][:n1]):.3g} (eq. 11: nonzero in "
        "general, so C^2 and not C^3)"
    )
    if plots:
        p = os.path.join(out_dir, "fig1_euclidean.png")
        _fig1(p, s1, times, points, velocities, d[0][n1:])
        written.append(p)
    lap(sec)

    # --- Fig. 2 -----------------------------------------------------------------------------
    from . import manifolds as _m

    so3_cls, se3_cls = getattr(_m, "SO3", None), getattr(_m, "SE3", None)
    if so3_cls is None or se3_cls is None:  # pragma: no cover - a partial installation
        notes.append("Fig. 2 skipped: SO3/SE3 are not available in this version")
    else:
        sec = "Fig. 2  rigid body on SO(3) x R^3 and on SE(3), m = 2 (Section 4.1)"
        times, points, vel = fig2_data()
        man = Product(so3_cls(), Euclidean(3))
        s2 = interpolate(
            jnp.asarray(times),
            tuple(map(jnp.asarray, points)),
            tuple(map(jnp.asarray, vel)),
            m=2,
            manifold=man,
        )
        # knots, the 7 postures at steps of 1/6, and 200 more samples for the path
        t_all = np.concatenate([times, np.arange(7) / 6.0, np.linspace(0.0, 1.0, 200)])
        e2 = evaluate(s2, t_all)
        knots = lambda tree: tuple(x[:2] for x in tree)  # noqa: E731
        checks += [
            Check(
                sec,
                "SO(3)xR^3  max |s(t_i) - p_i|",
                _max_abs(*zip(knots(e2["point"]), points, strict=True)),
                1e-12,
            ),
            Check(
                sec,
                "SO(3)xR^3  max |velocity(t_i) - v_i|  (eq. 24)",
                _max_abs(*zip(knots(e2["velocity"]), vel, strict=True)),
                1e-10,
            ),
            Check(
                sec, "SO(3)xR^3  max |D s'/dt (t_i)|", _tree_max(knots(e2["acceleration"])), 1e-10
            ),
            Check(
                sec,
                "SO(3)xR^3  max distance from the manifold (209 samples)",
                float(np.max(e2["off_manifold"])),
                1e-12,
            ),
        ]
        times3, g, twist = fig2_se3_data()
        s3 = interpolate(
            jnp.asarray(times3), jnp.asarray(g), jnp.asarray(twist), m=2, manifold=se3_cls()
        )
        e3 = evaluate(s3, t_all)
        x3, tw3 = e3["point"][:2, :3, 3], e3["velocity"][:2]
        xdot = tw3[:, 3:] + np.cross(tw3[:, :3], x3)  # spatial twist: ẋ = ω × x + v
        checks += [
            Check(sec, "SE(3)      max |s(t_i) - p_i|", _max_abs((e3["point"][:2], g)), 1e-12),
            Check(sec, "SE(3)      max |velocity(t_i) - twist_i|", _max_abs((tw3, twist)), 1e-10),
            Check(
                sec,
                "SE(3)      max |dx/dt(t_i) - v_i| (translation part)",
                _max_abs((xdot, vel[1])),
                1e-10,
            ),
            Check(
                sec,
                "SE(3)      max distance from the manifold (209 samples)",
                float(np.max(e3["off_manifold"])),
                1e-12,
            ),
        ]
        gap = float(np.max(np.linalg.norm(e2["point"][1] - e3["point"][:, :3, 3], axis=-1)))
        notes.append(
            f"Fig. 2: the SO(3)xR^3 and SE(3) paths of the body differ by up to "
            f"{gap:.3g} (different geodesics, same frames)"
        )
        if plots:
            p = os.path.join(out_dir, "fig2_rigid_body.png")
            _fig2(p, tuple(x[2:] for x in e2["point"]), e3["point"][2:])
            written.append(p)
        lap(sec)

    # --- Fig. 3 -----------------------------------------------------------------------------
    sec = "Fig. 3  segment on S^2, m = 2 (Section 4.2, Theorem 4.2)"
    times, points, vel = fig3_data()
    s4 = interpolate(
        jnp.asarray(times), jnp.asarray(points), jnp.asarray(vel), m=2, manifold=Sphere(2)
    )
    tq = np.linspace(0.0, 1.0, 201)
    e4 = evaluate(s4, np.concatenate([times, tq]))
    speed = np.linalg.norm(e4["velocity"][2:], axis=-1)
    checks += [
        Check(sec, "max |s(t_i) - p_i|", _max_abs((e4["point"][:2], points)), 1e-12),
        Check(sec, "max |s'(t_i) - v_i|  (eq. 34)", _max_abs((e4["velocity"][:2], vel)), 1e-10),
        Check(sec, "max |D s'/dt (t_i)|  (Theorem 4.2)", _tree_max(e4["acceleration"][:2]), 1e-10),
        Check(sec, "max | |s(t)| - 1 |  (203 samples)", float(np.max(e4["off_manifold"])), 1e-12),
    ]
    peak = int(np.argmax(speed))
    notes.append(
        f"Fig. 3: the speed goes {speed[0]:.3g} -> peak {speed[peak]:.3g} at "
        f"t = {float(tq[peak]):.2f} -> {speed[-1]:.3g} (the paper: high acceleration "
        "in the middle part)"
    )
    if plots:
        p = os.path.join(out_dir, "fig3_sphere.png")
        _fig3(p, e4["point"][2:], points, vel, tq, speed)
        written.append(p)
    lap(sec)

    # --- tuning -----------------------------------------------------------------------------
    try:
        from ._objectives import energy, peak_acceleration
        from ._tune import tune
    except ImportError:  # pragma: no cover - a partial installation
        notes.append("tuning skipped: jaxspline.tune is not available in this version")
    else:
        sec = "Tuning  R^3, 6 frames: velocities and knot times free, L-BFGS, 40 steps"
        times, points, vel = tuning_data()
        s5 = interpolate(jnp.asarray(times), jnp.asarray(points), jnp.asarray(vel), m=2)
        tuned, history = tune(
            s5, "acceleration", free=("velocities", "times"), steps=40, progress=False
        )
        e0, e1 = float(energy(s5, 2)), float(energy(tuned, 2))
        a0, a1 = float(peak_acceleration(s5)), float(peak_acceleration(tuned))
        new_t = np.asarray(tuned.times)
        checks += [
            Check(
                sec,
                "max |s(t_i) - p_i| after tuning (new knot times)",
                _max_abs((tuned(tuned.times), points)),
                1e-12,
            ),
            Check(
                sec,
                "end times fixed: max |t_0, t_n-1 change|",
                _max_abs((new_t[[0, -1]], times[[0, -1]])),
                1e-12,
            ),
            Check(sec, "energy after / before  (must drop below 1/2)", e1 / e0, 0.5),
            Check(
                sec,
                "min knot spacing h_i after tuning (lower bound)",
                float(np.min(np.diff(new_t))),
                1e-3,
                lower=True,
            ),
        ]
        notes.append(
            f"Tuning: energy ∫|s''|² dt {e0:.4g} -> {e1:.4g}; peak acceleration "
            f"{a0:.4g} -> {a1:.4g}; {int(history.num_steps)} L-BFGS steps; knot times "
            f"{np.array2string(times, precision=2)} -> "
            f"{np.array2string(new_t, precision=2)}"
        )
        if plots:
            p = os.path.join(out_dir, "tuning.png")
            _fig_tuning(p, s5, tuned, history)
            written.append(p)
        lap(sec)

    # --- summary ----------------------------------------------------------------------------
    width = max(len(c.name) for c in checks)
    section = None
    for c in checks:
        if c.section != section:
            section = c.section
            emit()
            emit(f"{section}  [{timings.get(section, 0.0):.1f} s]")
        status = "ok" if c.ok else "FAILED"
        bound = ">=" if c.lower else "<="
        emit(f"  {c.name:<{width}}  {c.value:10.3e}  {bound} {c.tol:7.1e}  {status}")
    emit()
    for note in notes:
        emit(note)
    for p in written:
        emit(f"wrote {p}")
    failed = [c for c in checks if not c.ok]
    elapsed = time.perf_counter() - start
    if failed:
        emit(
            f"FAILED: {len(failed)} of {len(checks)} checks exceed their tolerance "
            f"({elapsed:.1f} s)"
        )
        return 1
    emit(f"all {len(checks)} checks within tolerance ({elapsed:.1f} s)")
    return 0
